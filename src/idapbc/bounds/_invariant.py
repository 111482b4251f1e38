"""The invariant set of the closed loop, computed: the sublevel set of ``Hd`` through the initial state(s).

Along the IDA-PBC closed loop ``Hd' <= 0`` (2.11), so a trajectory from ``x0 = (q0, p0)`` never leaves the
connected component of ``{Hd - Hd(q*, 0) <= c}`` that holds ``x0``, ``c = Hd(x0) - Hd(q*, 0)`` (the largest over
several initial states).  Its projection on ``q`` lies in ``{Vd - Vd* <= c}`` and, at each ``q``,
``1/2 p^T Md^-1 p <= c - (Vd(q) - Vd*)``.  :func:`invariant_region` encloses it in a box, by proof:

1. **A box whose faces the level does not reach.**  Starting from the model's workspace domain (or, without one,
   a box around ``q*`` and the ``q0``), interval branch and bound proves ``Vd - Vd* > c`` on every face; a face
   where that fails (a point of it has ``Vd - Vd* <= c``, or the budget ran out) is pushed outward by the box's
   width in that coordinate, up to ``grow`` times.  The component holding ``q0`` is connected and meets no
   face, so it lies inside the box.
2. **Its q-extent.**  The range of each ``q_i`` over ``box ∩ {Vd - Vd* <= c}`` by branch and bound
   (:func:`idapbc.bounds.excursions`); the hull of those ranges is ``q_box``.
3. **Its p-extent.**  With ``K = c - inf (Vd - Vd*)`` over ``q_box`` (``>= c``; the thesis assumes ``inf = 0``),
   ``|p_j| <= sqrt(2 K sup Md_jj)`` (the extreme of ``p_j`` on the ellipsoid ``p^T Md^-1 p <= 2K``).

**Periodic angles.**  When ``M, V, G, Vd, Md`` (hence the law, and ``J2`` / ``Kv`` when they depend on ``q``) are
``2 pi``-periodic in a coordinate ``q_i`` -- checked symbolically: ``q_i`` occurs only in ``sin``/``cos`` of integer
multiples of itself plus terms free of it -- and the level reaches a face once the box is a period wide, the set is
taken modulo ``2 pi``: ``q_i``'s interval is one whole period ``[q*_i - pi, q*_i + pi]`` and its faces need no proof.
The closed loop's trajectory, reduced modulo ``2 pi`` in those coordinates, stays in the component of the reduced set
that holds ``x0``; the box's remaining faces (proved above the level over the whole period) enclose it, and every
function of the law takes the same values at a point and at its reduced representative, so an enclosure over the box
is an enclosure along the trajectory.  Then ``Md^-1`` must be bounded over the set: a singular ``Md`` inside it
(e.g. the gimbal lock of Euler angles) is refused with the point.

**Hypothesis of the theorem.**  ``Hd' <= 0`` needs the matching equations (2.16)-(2.17); a Proposition 6 design
(``Vd = Vdh``, closed loop (6.31)) leaves the unactuated gravity ``(I - G G^+) grad V`` uncompensated, so ``Hd`` can
increase and no sublevel set of it is invariant: :func:`invariant_region` refuses it (:func:`check_hd_decreases`).

Every number is an enclosure (outward rounded), never a sample maximum; the budget counts work, so the result is
the same on every machine.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from idapbc.bounds._structure import structured_Vd
from idapbc.bounds._theorem2 import _numeric, _up
from idapbc.design import Design
from idapbc.expr import (
    Budget,
    IntervalProgram,
    Progress,
    Region,
    RegionError,
    ScalarQuantity,
    TaylorProgram,
    cse_program,
    maximize,
    minimize,
)

__all__ = ["InvariantRegion", "check_hd_decreases", "hd_level", "invariant_region", "periodic_coordinates"]


@dataclass(frozen=True)
class InvariantRegion:
    """The result of :func:`invariant_region` (every bound guaranteed).

    ``level``: ``c`` (outward rounded); ``search_box``: the box whose faces were proved above the level;
    ``q_box``: the hull of the sublevel set's q-extent; ``kinetic``: ``K`` (``1/2 p^T Md^-1 p <= K``);
    ``p_box``: ``|p_j| <= sqrt(2 K sup Md_jj)``; ``region``: ``q_box`` ∩ ``{Vd - Vd* <= c}`` (q only);
    ``state_region``: ``(q_box x p_box)`` ∩ ``{Hd - Hd* <= c}`` (q and p); ``evaluations``: work spent;
    ``periodic``: the coordinates taken modulo ``2 pi`` (their interval is one whole period).
    """

    level: float
    starts: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    search_box: tuple[tuple[float, float], ...]
    grown: int
    q_box: tuple[tuple[float, float], ...]
    kinetic: float
    inf_Vd: float
    p_box: tuple[tuple[float, float], ...]
    region: Region
    state_region: Region
    evaluations: int
    notes: tuple[str, ...] = field(default=())
    periodic: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {"level": self.level, "starts": [{"q0": list(q), "p0": list(p)} for q, p in self.starts],
                "search_box": [list(b) for b in self.search_box], "grown": self.grown,
                "q_box": [list(b) for b in self.q_box], "kinetic_level": self.kinetic, "inf_Vd_minus_Vd_star": self.inf_Vd,
                "p_box": [list(b) for b in self.p_box], "evaluations": self.evaluations, "notes": list(self.notes),
                "periodic": list(self.periodic),
                "set": "Hd(q, p) - Hd(q*, 0) <= level (the closed loop never leaves it: Hd' <= 0)"}


def hd_level(design: Design, starts: Sequence[tuple[Sequence[float], Sequence[float]]]) -> float:
    """``max Hd(q0, p0) - Hd(q*, 0)`` over the initial states (30 digits, then outward rounded)."""
    sub, num = _numeric(design)
    model = design.model
    q, p = model.coordinates, model.momenta
    Hd = num(design.Hd)
    star = {**{s: sp.Float(v, 30) for s, v in zip(q, design.target, strict=True)}, **{s: 0 for s in p}}
    h_star = Hd.xreplace(star)
    levels = []
    for q0, p0 in starts:
        if len(q0) != model.n or len(p0) != model.n:
            raise RegionError(f"an initial state needs {model.n} entries in q0 and in p0 ({list(model.coordinate_names)}), "
                              f"got {len(q0)} and {len(p0)}")
        state = {**{s: sp.Float(float(v), 30) for s, v in zip(q, q0, strict=True)},
                 **{s: sp.Float(float(v), 30) for s, v in zip(p, p0, strict=True)}}
        h = complex(sp.N(Hd.xreplace(state) - h_star, 30))
        if h.imag != 0 or not np.isfinite(h.real):
            raise RegionError(f"Hd is undefined at the initial state q0 = {list(q0)}, p0 = {list(p0)}")
        if h.real < -1e-12:
            raise RegionError(f"Hd(q0, p0) - Hd(q*, 0) = {h.real:g} < 0 at q0 = {list(q0)}: q* is not the minimum of Hd")
        levels.append(max(h.real, 0.0))
    if not levels:
        raise RegionError("no initial state: give at least one (q0, p0)")
    c = max(levels)
    return _up(c) + 1e-12 * max(1.0, c)


def _above_on(prog: IntervalProgram, lo0: np.ndarray, hi0: np.ndarray, level: float, budget: int) -> tuple[bool | None, int]:
    """Whether ``f > level`` on the whole box ``[lo0, hi0]``: True (proved), False (a point has ``f <= level``), None
    (budget spent).  Points where ``f`` is undefined count as above (they are not in the sublevel set)."""
    lo, hi = lo0[None, :].copy(), hi0[None, :].copy()
    width0 = np.where(hi0 > lo0, hi0 - lo0, 1.0)
    spent = 0
    while lo.shape[0]:
        flo, _ = prog(lo, hi)
        flo = flo[:, 0]
        c = 0.5 * lo + 0.5 * hi
        fc_lo, fc_hi = prog(c, c)
        spent += 2 * lo.shape[0]
        if np.any(fc_hi[:, 0] <= level):
            return False, spent
        open_ = ~(flo > level) & ~np.isnan(flo)  # NaN: undefined on the whole box, so none of it is in the set
        lo, hi = lo[open_], hi[open_]
        if not lo.shape[0]:
            return True, spent
        if spent >= budget:
            return None, spent
        rel = (hi - lo) / width0
        k = np.argmax(rel, axis=1)
        rows = np.arange(lo.shape[0])
        mid = 0.5 * (lo[rows, k] + hi[rows, k])
        hi1, lo2 = hi.copy(), lo.copy()
        hi1[rows, k] = mid
        lo2[rows, k] = mid
        lo, hi = np.concatenate([lo, lo2]), np.concatenate([hi1, hi])
    return True, spent


def _periodic_in(expr: sp.Basic, s: sp.Symbol, memo: dict | None = None, *, free_ok: bool = False) -> bool:
    """Whether ``expr`` depends on ``s`` and is ``2 pi``-periodic in it by its structure: ``s`` occurs only in
    ``sin``/``cos`` arguments ``k s + (terms free of s)`` with a nonzero integer ``k`` (``free_ok``: an expression
    free of ``s`` counts as periodic).  Sufficient, not necessary: ``tan(s)`` fails though it is pi-periodic."""
    memo = {} if memo is None else memo
    expr = sp.sympify(expr)
    if not free_ok and s not in expr.free_symbols:
        return False

    def ok(e: sp.Basic) -> bool:
        if s not in e.free_symbols:
            return True
        if e in memo:
            return memo[e]
        if isinstance(e, (sp.sin, sp.cos)):
            k = sp.diff(e.args[0], s)
            r = bool(not k.free_symbols and k.is_number and float(k) != 0 and float(k) == round(float(k)))
        elif e == s:
            r = False
        else:
            r = all(ok(a) for a in e.args)
        memo[e] = r
        return r

    return ok(expr)


def periodic_coordinates(design: Design) -> tuple[int, ...]:
    """The coordinates in which the whole closed loop is ``2 pi``-periodic, checked symbolically on ``M, V, G``
    (the model), ``Vd, Md`` and, when they depend on ``q``, ``J2`` and ``Kv`` (:func:`_periodic_in`); the IDA-PBC
    law (2.15) and ``Hd`` are built from these alone, so they are periodic too."""
    model = design.model
    parts: list[sp.Basic] = [sp.Matrix(model.M), sp.sympify(model.V), sp.Matrix(model.G), sp.sympify(design.Vd),
                             sp.Matrix(design.Md)]
    if design.J2 is not None:
        parts.append(sp.Matrix(design.J2))
    if isinstance(design.Kv, sp.Basic):
        parts.append(design.Kv)
    out = []
    for i, s in enumerate(model.coordinates):
        memo: dict = {}
        exprs = [e for part in parts for e in (part if isinstance(part, sp.MatrixBase) else [part])]
        if all(_periodic_in(e, s, memo, free_ok=True) for e in exprs):
            out.append(i)
    return tuple(out)


def check_hd_decreases(design: Design, starts: Sequence[tuple[Sequence[float], Sequence[float]]] = ()) -> None:
    """Raise :class:`RegionError` (one line) when the design's closed loop is not (2.11), so ``Hd' <= 0`` fails.

    A Proposition 6 design (``structure["prop6"]``: ``Vd = Vdh`` solves ``G_perp Md M^-1 grad Vd = 0`` only) has
    the closed loop (6.31): ``Hd' = -p' Md^-1 G Kv G' Md^-1 p - p' M^-1 (I - G G^+) grad V``, of either sign where
    the unactuated gravity ``(I - G G^+) grad V`` is not zero.  Its size at the first start is the witness."""
    structure = design.structure if isinstance(design.structure, Mapping) else {}
    if not structure.get("prop6"):
        return
    model = design.model
    witness = ""
    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    q = list(model.coordinates)
    try:
        fG = sp.lambdify(q, sp.Matrix(model.G).xreplace(sub), modules="numpy")
        fV = sp.lambdify(q, [sp.diff(model.V, s).xreplace(sub) for s in q], modules="numpy")
        star = np.asarray(design.target, dtype=float)
        # deterministic points: the starts and q* +- 0.1 along each coordinate (the residual vanishes at q*)
        pts = [np.asarray(q0, dtype=float) for q0, _ in starts] + [star + d * e for e in np.eye(model.n) for d in (0.1, -0.1)]
        best = (0.0, None)
        for x in pts:
            G = np.asarray(fG(*x), dtype=float)
            gV = np.asarray(fV(*x), dtype=float).reshape(-1)
            r = float(np.linalg.norm(gV - G @ np.linalg.lstsq(G, gV, rcond=None)[0]))
            if np.isfinite(r) and r > best[0]:
                best = (r, x)
        if best[1] is not None:
            witness = f" (|(I - G G^+) grad V| = {best[0]:.4g} at q = {np.round(best[1], 4).tolist()})"
    except (TypeError, ValueError, ZeroDivisionError, np.linalg.LinAlgError):
        witness = ""
    raise RegionError(
        f"Theorem 2 needs Hd' <= 0 along the closed loop (the matching equations (2.16)-(2.17)); this Proposition 6 "
        f"design (Vd = Vdh, closed loop (6.31)) leaves the unactuated gravity (I - G G^+) grad V uncompensated{witness}, "
        "so Hd' = -p'Md^-1 G Kv G'Md^-1 p - p'M^-1 (I - G G^+) grad V can be positive and no sublevel set of Hd is "
        "invariant (Prop. 6's Lyapunov function (6.32) needs Vn integrable); bound a design that solves (2.17)")


def _start_box(design: Design, starts: Sequence[tuple[Sequence[float], Sequence[float]]],
               box: Sequence[Sequence[float]] | None) -> np.ndarray:
    model = design.model
    star = np.asarray(design.target, dtype=float)
    pts = np.array([star] + [np.asarray(q0, dtype=float) for q0, _ in starts])
    if box is not None:
        b = np.asarray(box, dtype=float)
    elif model.domain is not None:
        b = np.asarray(model.domain, dtype=float)
    else:
        half = np.maximum(2.0 * np.max(np.abs(pts - star), axis=0), 1.0)
        b = np.stack([star - half, star + half], axis=1)
    if b.shape != (model.n, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 0] > b[:, 1]):
        raise RegionError(f"the start box must be {model.n} finite (lo, hi) pairs ({list(model.coordinate_names)}), "
                          f"got {b.tolist()}")
    lo = np.minimum(b[:, 0], pts.min(axis=0))
    hi = np.maximum(b[:, 1], pts.max(axis=0))
    pad = 1e-3 * np.maximum(hi - lo, 1e-3)
    return np.stack([np.where(lo == pts.min(axis=0), lo - pad, lo), np.where(hi == pts.max(axis=0), hi + pad, hi)], axis=1)


def _inside_certified_region(design: Design, q_box: Sequence[tuple[float, float]], level: float,
                             notes: list[str]) -> None:
    """A region-certified design (numeric quadratures, :mod:`idapbc.design._region`) satisfies the matching
    equations only over its certified region: Theorem 2's set must lie inside it, else nothing makes it invariant.
    Inside, the matching holds up to the certificate's enclosed residual, which the notes state."""
    numeric = design.structure.get("numeric") if isinstance(design.structure, Mapping) else None
    if not numeric:
        return
    names = design.model.coordinate_names
    box = numeric["region"]
    out = [f"{names[i]} in [{lo:.6g}, {hi:.6g}] (certified [{a:g}, {b:g}])"
           for i, ((lo, hi), (a, b)) in enumerate(zip(q_box, box, strict=True)) if lo < a or hi > b]
    if out:
        raise RegionError(f"the sublevel set of Hd through the initial state (level {level:.6g}) leaves the region over "
                          f"which this region-certified design's matching equations are certified: {'; '.join(out)}; "
                          "outside it Hd need not decrease, so no input bound follows (start closer to q*, or certify "
                          "the design over a larger design.region)")
    notes.append("region-certified design: the set lies inside its certified region, where the matching equations hold "
                 "up to the certificate's enclosed residual (the bounds assume Hd does not increase there)")


def invariant_region(design: Design, starts: Sequence[tuple[Sequence[float], Sequence[float]]], *,
                     box: Sequence[Sequence[float]] | None = None, budget: Budget | None = None, grow: int = 8,
                     face_work: int = 20_000, progress: Progress | None = None) -> InvariantRegion:
    """The box enclosure of the sublevel set of ``Hd`` through ``starts`` (module docstring).

    Parameters
    ----------
    design : Design
    starts : ``[(q0, p0), ...]``, the initial states (the level is the largest ``Hd(x0) - Hd*``)
    box : the first box to try (default: the model's workspace domain, else a box around ``q*`` and the ``q0``); it
        is grown where the level reaches a face, so it need not contain the set
    budget : branch-and-bound limits of each extent and each ``sup Md_jj`` (work, not time)
    grow : how many times a face may be pushed outward
    face_work : box evaluations per face proof

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import benchmark_design
    >>> d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    >>> r = invariant_region(d, [([0.5, -0.1], [0.1, 0.0])])
    >>> round(r.level, 4), [round(a, 2) for a in r.q_box[1]]
    (0.2415, [-0.22, 0.22])
    """
    budget = budget or Budget()
    model = design.model
    n = model.n
    q, p = tuple(model.coordinates), tuple(model.momenta)
    starts = tuple((tuple(float(v) for v in q0), tuple(float(v) for v in p0)) for q0, p0 in starts)
    check_hd_decreases(design, starts)
    level = hd_level(design, starts)
    sub, num = _numeric(design)
    star = {s: sp.Float(v, 30) for s, v in zip(q, design.target, strict=True)}
    Vd = structured_Vd(design)[0]  # cable lengths as sums of squares (the same function)
    Vd_star = float(sp.N(Vd.xreplace(star), 30))
    shifted = Vd - sp.Float(Vd_star, 17)
    # Vd - Vd* by its natural extension intersected with its mean-value form (forward-mode derivatives): the
    # natural extension alone overestimates the sublevel set's extent by most of the search box on cable robots
    prog = TaylorProgram(cse_program([shifted], q))  # symengine CSE, exact completed squares (same function)
    b = _start_box(design, starts, box)
    spent = 0
    grown = 0
    notes: list[str] = []
    wrapped: list[int] = []  # coordinates taken modulo 2 pi (their interval is one whole period, no faces)
    periodic: tuple[int, ...] | None = None  # checked symbolically once a face fails
    for attempt in range(grow + 1):
        failing = []
        before = spent
        for i in range(n):
            if i in wrapped:
                continue
            for side in (0, 1):
                lo, hi = b[:, 0].copy(), b[:, 1].copy()
                (lo if side else hi)[i] = b[i, side]
                ok, w = _above_on(prog, lo, hi, level, face_work)
                spent += w
                if ok is not True:
                    failing.append((i, side, ok))
        faces = 2 * (n - len(wrapped))
        if progress is not None:
            progress({"label": f"Vd - Vd* > level on the faces (try {attempt + 1})", "sense": "proof", "round": attempt,
                      "boxes": faces - len(failing), "evaluations": spent - before, "bound": float(len(failing)),
                      "estimate": 0.0, "done": True})
        if not failing:
            break
        # a face reached in a coordinate in which the closed loop is 2 pi-periodic, once growing it would make the box
        # a period wide: take that coordinate modulo 2 pi (one whole period; module docstring)
        if periodic is None:
            periodic = periodic_coordinates(design)
        wrap = sorted({i for i, _, _ in failing if i in periodic and 2 * (b[i, 1] - b[i, 0]) >= 2 * np.pi})
        for i in wrap:
            t = float(design.target[i])
            b[i] = (t - np.pi - 1e-9 * max(1.0, abs(t)), t + np.pi + 1e-9 * max(1.0, abs(t)))
            wrapped.append(i)
        failing = [f for f in failing if f[0] not in wrapped]
        if wrap:
            names = ", ".join(model.coordinate_names[i] for i in wrap)
            notes.append(f"the set reaches a period's faces in {names}, in which M, V, G, Vd, Md and the law are 2 pi-periodic "
                         f"(checked symbolically): taken modulo 2 pi, {'each' if len(wrap) > 1 else 'its'} interval is one "
                         "whole period [q* - pi, q* + pi], which holds a representative of every point of the set")
            grown += 1
            if not failing:
                continue
        if attempt == grow:
            where = ", ".join(f"{model.coordinate_names[i]} = {b[i, s]:g} ({'reached' if ok is False else 'not proved'})"
                              for i, s, ok in failing)
            raise RegionError(f"the sublevel set of Hd through the initial state (level {level:.6g}) is not proved "
                              f"bounded: after growing the box {grow} times to {np.round(b, 6).tolist()} the level still "
                              f"meets the faces {where}; give a region with --box or a smaller initial energy")
        width = b[:, 1] - b[:, 0]
        for i, side, _ in failing:
            b[i, side] += (width[i] if side else -width[i])
        grown += 1
    else:  # the last try only wrapped coordinates: the faces of the new box were not proved again
        raise RegionError(f"the sublevel set of Hd through the initial state (level {level:.6g}) is not proved "
                          f"bounded: after growing the box {grow} times to {np.round(b, 6).tolist()} the faces were "
                          "not proved again; give a region with --box or a smaller initial energy")
    if grown:
        notes.append(f"the search box was grown {grown} times (the level reached the faces of the start box)")
    search = tuple((float(a), float(c)) for a, c in b)
    reg = Region(q, search, shifted, level, _prog=prog)
    paving = reg.paving(budget)
    qb = []
    for i, s in enumerate(q):
        coord = ScalarQuantity(s, q, f"extent of {s}")
        e_hi = maximize(coord, reg, budget, paving, progress=progress)
        e_lo = minimize(coord, reg, budget, paving, progress=progress)
        spent += e_hi.evaluations + e_lo.evaluations
        lo_i, hi_i = max(e_lo.bound, search[i][0]), min(e_hi.bound, search[i][1])
        lo_i, hi_i = lo_i - 1e-12 * max(1.0, abs(lo_i)), hi_i + 1e-12 * max(1.0, abs(hi_i))
        qb.append((float(lo_i), float(hi_i)))
    q_box = tuple(qb)
    _inside_certified_region(design, q_box, level, notes)
    region = Region(q, q_box, shifted, level, _prog=prog)
    well = minimize(ScalarQuantity(shifted, q, "Vd - Vd*"), region, budget, progress=progress)
    spent += well.evaluations
    if not np.isfinite(well.bound):
        raise RegionError("inf (Vd - Vd*) over the sublevel set is not proved finite: the kinetic energy has no bound")
    inf_vd = min(0.0, float(well.bound))
    kinetic = _up(level - inf_vd)
    if well.estimate < -1e-9 * max(1.0, level):
        notes.append(f"Vd dips below Vd(q*) in the sublevel set (by {-well.estimate:.4g}): the kinetic energy bound is "
                     f"{kinetic:.6g}, not the level {level:.6g}")
    if wrapped:
        spent += _md_inverse_bounded(design, num, region, budget)
    Md = num(design.Md)
    pb = []
    for j in range(n):
        enc = maximize(ScalarQuantity(Md[j, j], q, f"Md[{j},{j}]"), region, budget, progress=progress)
        spent += enc.evaluations
        if not (np.isfinite(enc.bound) and enc.bound > 0):
            raise RegionError(f"sup Md[{j},{j}] over the sublevel set is not proved finite and positive ({enc.bound:g})")
        r = _up(float(np.sqrt(2.0 * kinetic * enc.bound)))
        pb.append((-r, r))
    p_box = tuple(pb)
    Hd_shift = shifted + sp.Rational(1, 2) * (sp.Matrix(p).T * num(design.Md_inv) * sp.Matrix(p))[0, 0]
    state_region = Region(q + p, q_box + p_box, Hd_shift, level, _prog=TaylorProgram(cse_program([Hd_shift], q + p)))
    return InvariantRegion(level=level, starts=starts, search_box=search, grown=grown, q_box=q_box, kinetic=kinetic,
                           inf_Vd=inf_vd, p_box=p_box, region=region, state_region=state_region, evaluations=spent,
                           notes=tuple(notes), periodic=tuple(model.coordinate_names[i] for i in sorted(wrapped)))


def _md_inverse_bounded(design: Design, num: Any, region: Region, budget: Budget) -> int:
    """``sup Md^-1[j, j]`` over the set, proved finite; else one line with the point where ``Md`` is (nearly)
    singular.  A whole period of an angle may reach a singularity of ``Md`` the box around ``q*`` avoided (the gimbal
    lock of Euler angles at beta = +-pi/2).  Returns the work spent."""
    model = design.model
    q = tuple(model.coordinates)
    Minv = num(design.Md_inv)
    spent = 0
    for j in range(model.n):
        enc = maximize(ScalarQuantity(Minv[j, j], q, f"Md^-1[{j},{j}]"), region, budget)
        spent += enc.evaluations
        if not np.isfinite(enc.bound):
            where = ", ".join(f"{c} = {v:.4g}" for c, v in zip(model.coordinate_names, enc.argbest, strict=True)) \
                if getattr(enc, "argbest", None) is not None else "unknown"
            raise RegionError(f"the set, taken modulo 2 pi, reaches a singularity of Md (Md^-1[{j},{j}] is unbounded over it; "
                              f"largest value found {enc.estimate:.4g} at {where}), e.g. the gimbal lock of Euler angles: "
                              "the momentum and the law have no bound there (start with less energy, or use coordinates "
                              "without the singularity)")
    return spent
