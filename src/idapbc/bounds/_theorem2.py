"""Theorem 2 and Remark 5: guaranteed bounds of ||p||, ||Md^-1 p|| and of each input over a region.

The region is the part of a box of configurations where ``Vd(q) - Vd(q*) <= Hd(t0)``
(``Hd(t0)`` measured from ``min Hd = Hd(q*, 0)``): the projection on q of the
sublevel set of ``Hd`` through the initial state, which the closed loop never
leaves (``Hd' <= 0``).  Every supremum/infimum below is an interval
branch-and-bound enclosure (:mod:`idapbc.expr` (interval branch and bound)), beside the best value
found at a point of the region.

The input bound follows the law as implemented (``control/_idapbc.py``):

    u = G^+ (grad V + grad K - Lambda (grad Vd + grad Kd) + J2 p~ + 1/2 R M^-1 p - 1/2 Lambda R p~) - Kv G^T p~

with ``Lambda = Md M^-1``, ``p~ = Md^-1 p``, ``G^+ = (G^T G)^-1 G^T`` (the R terms only when ``Md != M``), so
for input i (``g_i`` the i-th row of ``G^+``):

    |u_i| <= c_Vi + c_Li c_Vd + (c_Mi + c_Li c_Md) c_p^2 + |g_i| c_J c_p~^2 + c_J0i c_p~ + c_R1i c_p + c_R2i c_p~ + c_Ki c_p~

(``(5.9)`` for constant ``G = P [I, 0]^T``, where ``|g_i| = 1`` and ``c_Ki = lambda_max(Kv)`` at most; the row-wise
form of ``(5.15)`` otherwise) and ``u_i >= sigma_i - (the same velocity terms)`` (5.16), with
``sigma_i = inf (G^+ (grad V - Lambda grad Vd))_i``.  ``c_J0i`` bounds the p-independent part of J2 (the
natural-damping absorption ``-1/2 (R M^-1 Md - Md M^-1 R)`` of the package's designs), ``c_R1i, c_R2i`` the
natural-damping terms of the law: the thesis's (5.9) has neither.

Constants (Assumptions 2-3, (5.6)):
``c_Vi = sup |g_i grad V|``, ``c_Vd = sup ||grad Vd||``, ``c_Li = sup ||g_i Lambda||``,
``c_Mi = sup rho(1/2 sum_k g_ik dM^-1/dq_k)`` (so ``|g_i grad K| <= c_Mi ||p||^2``),
``c_Md = sqrt(sum_k sup rho(1/2 dMd^-1/dq_k)^2)`` (``||grad Kd|| <= c_Md ||p||^2``),
``c_J = sup ||[vec A_1 ... vec A_n]||_2`` with ``J2(q, p) - J2(q, 0) = sum_j p~_j A_j(q)`` (``||J2|| <= c_J ||p~||``).

Theorem 2 a) (5.7, REFERENCE.md's factor 2): ``c_p1 = sqrt(2 K / inf lambda_min(Md^-1))``,
``c_p~1 = sqrt(2 K / inf lambda_min(Md))`` with the kinetic-energy level ``K = Hd0 - min(0, inf (Vd - Vd*))``
over the region: along the closed loop ``1/2 p^T Md^-1 p = Hd(t) - Vd(q) <= Hd0 - (Vd(q) - Vd*)``.  The thesis
takes ``K = Hd0``, which assumes ``Vd >= Vd(q*)`` on the region; the infimum is enclosed by branch and bound
(a lower bound of it is used), so a region holding a deeper well of ``Vd`` gets the larger, correct level
(and a note), never a bound its own simulation exceeds.  b) (5.8) when ``inf lambda_min(R2) > 0``, with the
corrections of CHAPTERS-5-7 section 4 (the cross term of (5.11) is ``-(grad Vd)^T M^-1 p`` since
``q' = M^-1 p``):

    c_p2  = sqrt(lmax(Md^-1)/lmin(Md^-1)) c_Vd lmax(M^-1) / (lmin(Md^-1)^2 lmin(R2) - mu)
    c_p~2 = sqrt(lmax(Md)/lmin(Md)) c_Vd sup||M^-1 Md|| / (lmin(R2) - mu)

(the printed forms have ``lmax(Md^-1)`` and no ``||M^-1 Md||``; they coincide when ``Md = M``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design import Design
from idapbc.expr import Budget, EigenQuantity, Enclosure, Progress, Quantity, Region, RegionError, ScalarQuantity, maximize, minimize

__all__ = ["Theorem2Bounds", "excursions", "theorem2_bounds"]

_EPS = np.finfo(float).eps


def _up(x: float) -> float:
    return float(x * (1 + 16 * _EPS) + 1e-300) if x >= 0 else float(x * (1 - 16 * _EPS) + 1e-300)


def _down(x: float) -> float:
    return -_up(-x)


def _norm(row: Sequence[sp.Expr]) -> sp.Expr:
    return sp.sqrt(sp.Add(*[e**2 for e in row]))


@dataclass(frozen=True)
class Theorem2Bounds:
    """The result of :func:`theorem2_bounds` (all numbers guaranteed unless named ``*_estimate``)."""

    Hd0: float
    region: Mapping[str, Any]
    constants: Mapping[str, Enclosure]
    c_p1: float
    c_p_tilde1: float
    c_p2: float | None
    c_p_tilde2: float | None
    c_p: float
    c_p_tilde: float
    input_upper: tuple[float, ...]
    input_lower: tuple[float, ...]
    estimates: Mapping[str, Any]
    method: str
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    input_names: tuple[str, ...] = field(default=())

    def __repr__(self) -> str:  # one line: the bounds, not the enclosures
        from idapbc._display import short_numbers

        return (f"Theorem2Bounds(proved={self.proved}, c_p={self.c_p:.4g}, c_p_tilde={self.c_p_tilde:.4g}, "
                f"inputs in [{short_numbers(self.input_lower, limit=4)}, {short_numbers(self.input_upper, limit=4)}], "
                f"method={self.method!r})")

    def _repr_html_(self) -> str:
        from idapbc._display import html_table, short_numbers

        names = ", ".join(self.input_names) if self.input_names else f"{len(self.input_upper)} inputs"
        rows = [("proved", str(self.proved)), ("method", self.method), ("Hd(t0) - min Hd", f"{self.Hd0:.6g}"),
                ("c_p", f"{self.c_p:.6g}"), ("c_p~", f"{self.c_p_tilde:.6g}"), ("inputs", names),
                ("input lower bounds", short_numbers(self.input_lower, 6, limit=12)),
                ("input upper bounds", short_numbers(self.input_upper, 6, limit=12)), ("seconds", f"{self.seconds:.2f}")]
        rows += [(f"note {i + 1}", note) for i, note in enumerate(self.notes[:5])]
        return html_table("Theorem 2 bounds", rows)

    @property
    def proved(self) -> bool:
        """Every enclosure finite and every reported bound (c_p, c_p~, inputs) finite."""
        finite = [self.c_p, self.c_p_tilde, *self.input_upper, *self.input_lower]
        return all(e.proved for e in self.constants.values()) and all(np.isfinite(v) for v in finite)

    def to_dict(self) -> dict[str, Any]:
        def num(x: float | None) -> float | None:
            return None if x is None or not np.isfinite(x) else float(x)

        return {
            "Hd0": self.Hd0, "c_p": num(self.c_p), "c_p_tilde": num(self.c_p_tilde), "c_p1": num(self.c_p1),
            "c_p_tilde1": num(self.c_p_tilde1), "c_p2": num(self.c_p2), "c_p_tilde2": num(self.c_p_tilde2),
            "constants": {k: v.to_dict() for k, v in self.constants.items()},
            "input_upper": [num(v) for v in self.input_upper], "input_lower": [num(v) for v in self.input_lower],
            "inputs": list(self.input_names), "estimates": dict(self.estimates), "method": self.method,
            "region": dict(self.region), "proved": self.proved, "notes": list(self.notes), "seconds": self.seconds,
        }


def _numeric(design: Design) -> tuple[dict[sp.Symbol, sp.Float], Any]:
    model = design.model
    sub = {s: sp.Float(v, 17) for s, v in zip(model.parameter_symbols, model.param_values(), strict=True)}
    return sub, (lambda e: sp.Matrix(e).xreplace(sub) if isinstance(e, sp.MatrixBase) else sp.sympify(e).xreplace(sub))


def design_region(design: Design, q0: Sequence[float], p0: Sequence[float], box: Sequence[tuple[float, float]] | None = None) -> tuple[Region, float]:
    """The region of Theorem 2 and ``Hd(t0) - min Hd`` (computed at 30 digits)."""
    model = design.model
    n = model.n
    sub, num = _numeric(design)
    q, p = model.coordinates, model.momenta
    q0 = [float(v) for v in q0]
    p0 = [float(v) for v in p0]
    problems = []
    if len(q0) != n or len(p0) != n:
        problems.append(f"q0 and p0 need {n} entries ({list(model.coordinate_names)}), got {len(q0)} and {len(p0)}")
    if box is None:
        if model.domain is None:
            problems.append(f"model {model.name!r} has no workspace domain: give a box (--box COORD=LO:HI or [bounds] region)")
        else:
            box = [tuple(b) for b in model.domain]
    if problems:
        raise RegionError(problems)
    box = [(float(a), float(b)) for a, b in box]
    if len(box) != n:
        raise RegionError(f"the box has {len(box)} intervals, expected {n} ({list(model.coordinate_names)})")
    bad = [f"{c} in [{a:g}, {b:g}]" for c, (a, b) in zip(model.coordinate_names, box, strict=True) if a > b]
    if bad:
        raise RegionError(f"box intervals with lo > hi: {bad}")
    star = dict(zip(q, design.target, strict=True))
    outside = [f"{c}* = {star[s]:g} not in [{a:g}, {b:g}]" for c, s, (a, b) in zip(model.coordinate_names, q, box, strict=True)
               if not a <= star[s] <= b]
    outside += [f"{c}(0) = {v:g} not in [{a:g}, {b:g}]" for c, v, (a, b) in zip(model.coordinate_names, q0, box, strict=True)
                if not a <= v <= b]
    if outside:
        raise RegionError(outside, header="the region must contain the target q* and the initial configuration q0 "
                                          "(give a box that does: --box COORD=LO:HI or [bounds] region)")
    Hd = num(design.Hd)
    state = {**{s: sp.Float(v, 30) for s, v in zip(q, q0, strict=True)}, **{s: sp.Float(v, 30) for s, v in zip(p, p0, strict=True)}}
    hstar = {**{s: sp.Float(v, 30) for s, v in star.items()}, **{s: 0 for s in p}}
    h0 = float(sp.N(Hd.xreplace(state) - Hd.xreplace(hstar), 30))
    if not np.isfinite(h0) or h0 < -1e-12:
        raise RegionError(f"Hd(q0, p0) - Hd(q*, 0) = {h0:g}: q* is not the minimum of Hd (or Hd is undefined at q0)")
    h0 = max(h0, 0.0)
    Vd_star = float(sp.N(num(design.Vd).xreplace({s: sp.Float(v, 30) for s, v in star.items()}), 30))
    region = Region(tuple(q), box, num(design.Vd) - sp.Float(Vd_star, 17), _up(h0) + 1e-12 * max(1.0, h0))
    return region, h0


def excursions(region: Region, target: Sequence[float], budget: Budget | None = None,
               paving: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, dict[str, Any]]:
    """Rigorous range of each coordinate over the region (Remark 6: the sublevel set, not only the axis lines).

    ``inside`` is True when the range is proved to lie strictly inside the box, so the sublevel set (which the
    closed loop never leaves) is contained in the box.
    """
    budget = budget or Budget()
    paving = paving if paving is not None else region.paving(budget)
    out = {}
    for i, s in enumerate(region.symbols):
        quantity = ScalarQuantity(s, region.symbols, label=str(s))
        hi = maximize(quantity, region, budget, paving)
        lo = minimize(quantity, region, budget, paving)
        a, b = region.box[i]
        out[str(s)] = {"min": lo.bound, "max": hi.bound, "min_estimate": lo.estimate, "max_estimate": hi.estimate,
                       "box": [a, b], "inside": bool(lo.bound > a and hi.bound < b),
                       "max_abs_deviation": float(max(hi.bound - target[i], target[i] - lo.bound))}
    return out


def theorem2_bounds(design: Design, q0: Sequence[float], p0: Sequence[float], box: Sequence[tuple[float, float]] | None = None, *,
                    mu: float = 0.0, budget: Budget | None = None, progress: Progress | None = None,
                    extent: bool = True) -> Theorem2Bounds:
    """Guaranteed Theorem 2 / Remark 5 bounds over ``box ∩ {Vd - Vd* <= Hd(t0)}``.

    Parameters
    ----------
    design : Design (its model's parameter values are the controller's)
    q0, p0 : the initial state
    box : ``(lo, hi)`` per coordinate; default the model's workspace domain
    mu : the small positive constant of (5.8) (``0``: the limit mu -> 0+, the infimum of the bounds over mu > 0)
    budget : branch-and-bound limits per constant
    progress : called once per branch-and-bound round (:data:`idapbc.expr.Progress`); never changes the result
    extent : also enclose each coordinate's range over the region (Remark 6; ``region["extent"]``)

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import benchmark_design
    >>> d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    >>> b = theorem2_bounds(d, [0.5, -0.1], [0.1, 0.0], [(-0.9, 0.9), (-0.6, 0.6)])
    >>> round(b.Hd0, 4), round(b.c_p, 2)
    (0.2415, 2.83)
    """
    start = time.perf_counter()
    budget = budget or Budget()
    model = design.model
    n, m = model.n, model.m
    if m > n:
        raise RegionError(f"{model.name}: {m} inputs for {n} coordinates; the tension distribution of redundant robots is not "
                          "the least-squares law (2.15) that Theorem 2 bounds")
    region, h0 = design_region(design, q0, p0, box)
    paving = region.paving(budget)
    sub, num = _numeric(design)
    q, p = model.coordinates, model.momenta
    M, Mi, Md, Mdi = num(model.M), num(model.M_inv), num(design.Md), num(design.Md_inv)
    G, R, J2 = num(model.G), num(model.R), num(design.J2)
    gradV, gradVd = num(model.grad_V), num(design.grad_Vd)
    Kv = np.asarray(design.Kv, dtype=float)
    GtG = G.T * G
    Gp = (GtG.inv() if not (GtG.free_symbols & set(q)) else GtG.adjugate() / GtG.det()) * G.T
    Lam = Md * Mi
    qs = tuple(q)
    notes: list[str] = []
    consts: dict[str, Enclosure] = {}

    def sup(name: str, quantity: Quantity) -> Enclosure:
        consts[name] = maximize(quantity, region, budget, paving, progress=progress)
        return consts[name]

    def inf(name: str, quantity: Quantity) -> Enclosure:
        consts[name] = minimize(quantity, region, budget, paving, progress=progress)
        return consts[name]

    def scalar(expr: sp.Expr, label: str) -> ScalarQuantity:
        return ScalarQuantity(expr, qs, label, budget.mean_value)

    def eig(mat: sp.MatrixBase, which: str, label: str) -> EigenQuantity:
        return EigenQuantity(mat, qs, which, label, budget.mean_value)

    # the kinetic-energy level: Hd0 - inf (Vd - Vd*) over the region (the thesis assumes the infimum is 0)
    well = inf("inf_Vd_minus_Vd_star", scalar(region.constraint, "Vd - Vd(q*)"))
    kinetic = _up(region.level - min(0.0, well.bound)) if np.isfinite(well.bound) else np.inf
    deeper = well.estimate < -1e-9 * max(1.0, h0)
    if deeper or -well.bound > 1e-6 * max(h0, 1e-300):  # worth a note: the level moved beyond rounding
        where = ", ".join(f"{s} = {v:.6g}" for s, v in zip(qs, well.argbest or (), strict=False))
        notes.append((f"the region holds a deeper well of Vd: Vd - Vd* = {well.estimate:.6g} at ({where})"
                      if deeper else f"inf (Vd - Vd*) over the region is enclosed only down to {well.bound:.3g}")
                     + f": the kinetic energy is bounded by Hd0 - inf (Vd - Vd*) <= {kinetic:.6g}, not by Hd0 = {h0:.6g} "
                       "(the thesis's (5.7) assumes Vd >= Vd(q*) on the region)")
    lmax_Md = sup("lambda_max_Md", eig(Md, "max", "lambda_max(Md)"))
    lmin_Md = inf("lambda_min_Md", eig(Md, "min", "lambda_min(Md)"))
    c_Vd = sup("c_Vd", scalar(_norm(list(gradVd)), "||grad Vd||"))
    M_const = not (M.free_symbols & set(q))
    Md_const = not (Md.free_symbols & set(q))
    dMdi = [Mdi.diff(s) / 2 for s in q]
    if Md_const:
        c_Md = 0.0
    else:
        radii = [sup(f"rho_dMd_inv_{s}", eig(dMdi[k], "radius", f"rho(1/2 dMd^-1/d{s})")).bound for k, s in enumerate(q)]
        c_Md = _up(float(np.sqrt(np.sum(np.square(radii)))))
    J2_0 = J2.xreplace({s: 0 for s in p})
    J2_p = (J2 - J2_0).applyfunc(sp.expand)
    if any(sp.diff(e, a, b) != 0 for e in J2_p for a in p for b in p):
        raise RegionError("J2 is not affine in p: Assumption 3 (||J2|| <= c_J ||p~||) does not apply")
    if all(e == 0 for e in J2_p):
        c_J = 0.0
    else:
        A = [sum((J2_p.diff(p[l]) * Md[l, j] for l in range(n)), sp.zeros(n, n)) for j in range(n)]
        W = sp.Matrix([[A[j][r, c] for j in range(n)] for r in range(n) for c in range(n)])
        c_J = sup("c_J", eig(W.T * W, "sqrt_max", "c_J = ||[vec A_j]||")).bound
    J2_0_zero = all(sp.simplify(e) == 0 for e in J2_0)
    damping_terms = model.has_damping and not design.Md_equals_M
    KvGt = sp.Matrix(Kv) * G.T
    rows_velocity: list[dict[str, float]] = []
    upper, lower, upper_est, lower_est = [], [], [], []
    for i in range(m):
        gi = Gp[i, :]
        tag = model.input_names[i] if model.input_names else f"u{i + 1}"
        c_Vi = sup(f"c_V[{tag}]", scalar(sp.Abs((gi * gradV)[0, 0]), f"|(G^+ grad V)_{tag}|"))
        uv = (gi * (gradV - Lam * gradVd))[0, 0]
        sig_lo = inf(f"sigma[{tag}]", scalar(uv, f"(G^+(grad V - Md M^-1 grad Vd))_{tag}"))
        sig_hi = sup(f"sigma_max[{tag}]", scalar(uv, f"(G^+(grad V - Md M^-1 grad Vd))_{tag}"))
        c_Li = sup(f"c_Lambda[{tag}]", scalar(_norm(list(gi * Lam)), f"||(G^+ Md M^-1)_{tag}||"))
        g_norm = sup(f"|G^+_{tag}|", scalar(_norm(list(gi)), f"||(G^+)_{tag}||")).bound
        if M_const:
            c_Mi = 0.0
        else:
            Ki = sum((gi[k] * Mi.diff(s) / 2 for k, s in enumerate(q)), sp.zeros(n, n))
            c_Mi = sup(f"c_M[{tag}]", eig(Ki, "radius", f"rho(1/2 sum_k G^+_{tag}k dM^-1/dq_k)")).bound
        c_J0 = 0.0 if J2_0_zero else sup(f"c_J0[{tag}]", scalar(_norm(list(gi * J2_0)), f"||(G^+ J2(q,0))_{tag}||")).bound
        c_R1 = c_R2 = 0.0
        if damping_terms:
            c_R1 = sup(f"c_R1[{tag}]", scalar(_norm(list(gi * R * Mi)) / 2, f"1/2 ||(G^+ R M^-1)_{tag}||")).bound
            c_R2 = sup(f"c_R2[{tag}]", scalar(_norm(list(gi * Lam * R)) / 2, f"1/2 ||(G^+ Md M^-1 R)_{tag}||")).bound
        c_Ki = sup(f"c_Kv[{tag}]", scalar(_norm(list(KvGt[i, :])), f"||(Kv G^T)_{tag}||")).bound
        rows_velocity.append({"c_V": c_Vi.bound, "sigma": sig_lo.bound, "sigma_max": sig_hi.bound, "c_Lambda": c_Li.bound,
                              "c_M": c_Mi, "G_plus_row": g_norm, "c_J0": c_J0, "c_R1": c_R1, "c_R2": c_R2, "c_Kv": c_Ki})
    # Theorem 2 a): (5.7) with the factor 2
    lmin_Mdi = 1.0 / lmax_Md.bound if lmax_Md.proved and lmax_Md.bound > 0 else 0.0
    lmax_Mdi = 1.0 / lmin_Md.bound if lmin_Md.bound > 0 else np.inf
    c_p1 = _up(float(np.sqrt(2 * kinetic / lmin_Mdi))) if lmin_Mdi > 0 else np.inf
    c_pt1 = _up(float(np.sqrt(2 * kinetic / lmin_Md.bound))) if lmin_Md.bound > 0 else np.inf
    k_est = h0 - min(0.0, well.estimate)
    est = {"c_p1": float(np.sqrt(2 * k_est * lmax_Md.estimate)), "c_p_tilde1": float(np.sqrt(2 * k_est / lmin_Md.estimate)),
           "lambda_min_Md_inv": 1.0 / lmax_Md.estimate, "lambda_max_Md_inv": 1.0 / lmin_Md.estimate,
           "kinetic_level": float(k_est)}
    if lmin_Md.bound <= 0:  # Hd is not proved positive definite in p on the region: Theorem 2 a) has no basis
        c_p1 = c_pt1 = np.inf
        notes.append(f"Md > 0 is not proved on the region (lambda_min(Md) enclosure {lmin_Md.bound:.3g} <= 0, attained "
                     f"minimum {lmin_Md.estimate:.3g}): c_p, c_p~ and the input bounds are unproved")
    # Theorem 2 b): (5.8) (corrected), when R2 > 0 on the region
    c_p2 = c_pt2 = None
    if model.has_damping:
        R2 = (R * Mi * Md + Md * Mi * R) / 2 + G * sp.Matrix(Kv) * G.T
        lR2 = inf("lambda_min_R2", eig(R2, "min", "lambda_min(R2)"))
        if n > m:
            Gperp = num(model.G_perp)
            inf("condition_2_21", eig(Gperp * (R * Mi * Md + Md * Mi * R) * Gperp.T, "min", "(2.21)"))
        lmin_M = inf("lambda_min_M", eig(M, "min", "lambda_min(M)"))
        MiMd = Mi * Md
        nMiMd = sup("norm_Minv_Md", eig(MiMd.T * MiMd, "sqrt_max", "||M^-1 Md||"))
        den_p = lmin_Mdi**2 * lR2.bound - mu
        den_pt = lR2.bound - mu
        if lR2.bound > 0 and den_p > 0 and den_pt > 0 and lmin_M.bound > 0:
            c_p2 = _up(float(np.sqrt(lmax_Mdi / lmin_Mdi) * c_Vd.bound * (1.0 / lmin_M.bound) / den_p))
            c_pt2 = _up(float(np.sqrt(lmax_Md.bound / lmin_Md.bound) * c_Vd.bound * nMiMd.bound / den_pt))
            est["c_p2_printed_5_8a"] = float(np.sqrt(lmax_Mdi / lmin_Mdi) * c_Vd.bound * lmax_Mdi / den_p)
            est["c_p_tilde2_printed_5_8b"] = float(np.sqrt(lmax_Md.bound / lmin_Md.bound) * c_Vd.bound / den_pt)
        else:
            notes.append(f"Theorem 2 b) not applicable: inf lambda_min(R2) >= {lR2.bound:.4g} is not proved positive")
    else:
        notes.append("no natural damping: Theorem 2 b) (5.8) does not apply (Remark 4)")
    q0v = np.asarray(q0, float)
    p0v = np.asarray(p0, float)
    Md0 = np.array(Md.xreplace(dict(zip(q, q0v, strict=True))).evalf(), dtype=float)
    pt0 = float(np.linalg.norm(np.linalg.solve(Md0, p0v)))
    if c_p2 is not None and c_pt2 is not None and np.linalg.norm(p0v) <= c_p2 and pt0 <= c_pt2:
        c_p, c_pt = min(c_p1, c_p2), min(c_pt1, c_pt2)
    else:
        c_p, c_pt = c_p1, c_pt1
    # Remark 5 constants (reported)
    sup("G_M", eig(Gp * Gp.T, "sqrt_max", "||G^+||"))
    sup("G_m", eig(G.T * G, "sqrt_max", "||G||"))
    sup("c_V", scalar(_norm(list(gradV)), "||grad V||"))
    for row in rows_velocity:
        vel = ((row["c_M"] + row["c_Lambda"] * c_Md) * c_p**2 + row["G_plus_row"] * c_J * c_pt**2 + row["c_J0"] * c_pt
               + row["c_R1"] * c_p + row["c_R2"] * c_pt + row["c_Kv"] * c_pt)
        upper.append(_up(row["c_V"] + row["c_Lambda"] * c_Vd.bound + vel))
        lower.append(_down(row["sigma"] - vel))
        row["velocity_terms"] = _up(vel)
        upper_est.append(row["c_V"])
        lower_est.append(row["sigma"])
    region_info = {"box": [list(b) for b in region.box], "coordinates": [str(s) for s in qs], "level": region.level,
                   "sublevel": "Vd(q) - Vd(q*) <= Hd(t0) - Hd(q*, 0)", "paving_boxes": int(paving[0].shape[0]),
                   "kinetic_level": float(kinetic), "inf_Vd_minus_Vd_star": float(well.bound),
                   "kinetic": "1/2 p^T Md^-1 p <= Hd(t0) - Hd(q*, 0) - min(0, inf (Vd - Vd*))"}
    if extent:
        region_info["extent"] = excursions(region, design.target, budget, paving)
        region_info["invariant"] = all(v["inside"] for v in region_info["extent"].values())
    else:
        region_info["invariant"] = None
    if region_info["invariant"] is False:
        notes.append("the sublevel set of Hd(t0) reaches the box boundary: the bounds hold while q stays in the box "
                     "(not guaranteed by Hd' <= 0 alone)")
    converged = all(e.converged for e in consts.values())
    timed = sorted(k for k, e in consts.items() if e.stopped_by == "seconds")
    if timed:
        notes.append(f"the wall-clock guard (Budget.seconds = {budget.seconds:g}) stopped {timed}: time, not the method, "
                     "stopped them, so these (still valid, looser) bounds depend on the machine's speed and load; drop the "
                     "guard (seconds=None) to get the work budget's result on every machine")
    method = ("interval branch and bound with outward rounding (eigenvalues: Weyl enclosures), budgeted in work "
              f"({budget.max_evaluations} box evaluations, {budget.max_rounds} rounds per enclosure); "
              + ("every enclosure converged to its relative tolerance" if converged else
                 "some enclosures stopped at the budget (still valid upper/lower bounds, looser)"))
    constants_scalar = {"c_Vd": c_Vd.bound, "c_Md": c_Md, "c_J": c_J, "lambda_min_Md_inv": lmin_Mdi,
                        "lambda_max_Md_inv": lmax_Mdi, "inputs": rows_velocity}
    est["derived"] = constants_scalar
    return Theorem2Bounds(Hd0=h0, region=region_info, constants=consts, c_p1=c_p1, c_p_tilde1=c_pt1, c_p2=c_p2, c_p_tilde2=c_pt2,
                          c_p=c_p, c_p_tilde=c_pt, input_upper=tuple(upper), input_lower=tuple(lower), estimates=est,
                          method=method, notes=tuple(notes), seconds=time.perf_counter() - start,
                          input_names=tuple(model.input_names or [f"u{i + 1}" for i in range(m)]))
