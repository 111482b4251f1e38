"""The input itself enclosed over the invariant set: ``u(q, p)`` for ``(q, p)`` in ``{Hd - Hd* <= c}``.

Theorem 2 and Remark 5 bound the input through a chain of constants ((5.9), (5.15), (5.16)), each a supremum over
the q-region, multiplied and added: every link is sound, and the chain is loose where the suprema are attained at
different points.  Here the law itself is the quantity of one branch and bound over ``(q, p)``, with the
constraint ``Hd(q, p) - Hd(q*, 0) <= c`` and the box of :func:`~idapbc.bounds.invariant_region` (``p`` bounded by
the set, not by a norm bound of it).  The law is the IDA-PBC law (2.15) with damping injection as the control
layer implements it (``control/_laws.py``, ``ida_pbc_law``), with ``w = Md^-1 p``:

    r = grad_q H - grad_q Hd + J2 w                                           (Md = M, w = M^-1 p)
    r = grad_q H + 1/2 R M^-1 p - Md M^-1 (grad_q Hd + 1/2 R w) + J2 w        (otherwise)
    u = (G^T G)^-1 G^T r - Kv G^T w                                           (m <= n)

For ``m > n`` (more cables than degrees of freedom) the law gives the generalized force ``f = r - G Kv G^T w`` and
the tension distribution (``model/_distribution.py``: the tensions nearest to ``u_ref`` with ``G u = f``, the most
violated one clamped at its bound, at most ``m - n`` times) is piecewise smooth: on the piece with the clamped set
``S`` (tensions ``b_S`` at their bounds, ``F`` the free ones)

    u_F = u_ref,F + G_F^T (G_F G_F^T)^-1 (f - G_S b_S - G_F u_ref,F),     u_S = b_S.

When the unclamped piece is proved to stay inside the bounds, no clamp ever happens and it alone is the
distribution.  Otherwise one search bounds the distribution itself: on each box the hull of the pieces that can be
its value there (:class:`_Distribution`: reached by the algorithm's clamps, and inside the bounds where it stops
early), the values at box centres the algorithm's own choice of piece.
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from idapbc.bounds._invariant import InvariantRegion
from idapbc.bounds._pointmass import pointmass_applies, pointmass_pseudo_inverse
from idapbc.bounds._solve import SolvedLaw, _float_function
from idapbc.bounds._structure import structured_Vd
from idapbc.bounds._theorem2 import _numeric, _up
from idapbc.design import Design
from idapbc.expr import (
    Budget,
    Enclosure,
    Progress,
    Region,
    TaylorProgram,
    UnsupportedExpression,
    VectorQuantity,
    bound_all,
    cse_program,
    fast_gradient,
)
from idapbc.model import KINDS, distribute_tensions, reference_tensions, rotation_matrix

__all__ = ["InputEnclosure", "enclose_inputs", "law_expressions", "sample_inputs"]


def _down(x: float) -> float:
    return -_up(-x)


def structured_G(design: Design) -> sp.Matrix:
    """The input matrix with model parameters substituted, for a cable robot in its geometric form.

    The builder stores ``l_i = sqrt(expanded |P - A_i + R B_i|^2)`` and ``G = -(dl/dq)^T`` expanded; its natural
    interval extension loses the sum-of-squares structure (``x^2 - 2 a x cos(theta) + ...`` is far wider than
    ``(x - a cos(theta))^2``).  Here ``c_i = P - A_i + R(angles) B_i`` and column ``i`` of ``G`` is
    ``-(dc_i/dq)^T c_i / sqrt(c_i^T c_i)``: the same function (``R^T R = I``), checked at points of the workspace
    (a model whose ``G`` is not its geometry's keeps its own).  Other models: ``G`` as stored.
    """
    model = design.model
    _, num = _numeric(design)
    G0 = num(model.G)
    geo = getattr(model, "geometry", None) or {}
    if not {"kind", "anchors", "attachments"} <= set(geo) or geo["kind"] not in KINDS:
        return G0
    dim, names = KINDS[geo["kind"]]
    q = list(model.coordinates)
    if [s.name for s in q] != list(names) or len(geo["anchors"]) != model.m:
        return G0
    P, Rm = sp.Matrix(q[:dim]), rotation_matrix(geo["kind"], q[dim:])
    cols = []
    for A, B in zip(geo["anchors"], geo["attachments"], strict=True):
        c = P - num(sp.Matrix([sp.sympify(a) for a in A])) + Rm * num(sp.Matrix([sp.sympify(b) for b in B]))
        cols.append(-(c.jacobian(q).T * c) / sp.sqrt((c.T * c)[0, 0]))
    G = sp.Matrix.hstack(*cols)
    box = np.asarray(model.domain if model.domain is not None else [(-1.0, 1.0)] * model.n, dtype=float)
    f0, f1 = sp.lambdify(q, G0, "numpy"), sp.lambdify(q, G, "numpy")
    for x in np.random.default_rng(0).uniform(box[:, 0], box[:, 1], (8, model.n)):
        a, b = np.asarray(f0(*x), dtype=float), np.asarray(f1(*x), dtype=float)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(a))))):
            return G0
    return G


_LAWS: weakref.WeakKeyDictionary[Design, dict[tuple[Any, ...], tuple[list[Any], str]]] = weakref.WeakKeyDictionary()
"""Per design, :func:`law_expressions`' results by ``(Kv, parts)``: one ``idapbc bounds`` run asks for the same law
in the enclosure, the sample and the law check, and its symbolic ``(G^T G)^-1`` takes seconds for a cable robot."""


def law_expressions(design: Design, Kv: Any = None, *, parts: bool = False) -> tuple[list[Any], str]:
    """The IDA-PBC law as SymPy expressions of ``(q, p)`` (module docstring), model parameters substituted.

    Returns ``(exprs, kind)``: ``kind = "u"`` (``m`` inputs, ``m <= n``) or ``"force"`` (the ``n`` entries of the
    generalized force ``f`` that the tension distribution turns into ``m > n`` tensions).  ``G`` is
    :func:`structured_G` (cable robots in their geometric form).  ``parts`` (``m <= n``): ``[G, r, damp]`` with
    ``u = (G^T G)^-1 G^T r - damp`` instead (kind ``"parts"``).  It is the law of ``control/_laws.py``
    (``ida_pbc_law``) term for term, ``w = Md^-1 p`` included (``M^-1 p`` when ``Md = M``):
    ``tests/test_bounds_law.py`` compares it with ``controller.evaluate`` at seeded states.  Computed once per
    design, ``Kv`` and ``parts`` (the returned expressions are shared: do not mutate them).
    """
    Kv = np.asarray(design.Kv if Kv is None else Kv, dtype=float)
    key = (Kv.shape, tuple(Kv.ravel().tolist()), bool(parts))
    per = _LAWS.setdefault(design, {})
    if key not in per:
        per[key] = _law_expressions(design, Kv, parts)
    exprs, kind = per[key]
    return list(exprs), kind


def _law_expressions(design: Design, Kv: np.ndarray, parts: bool) -> tuple[list[Any], str]:
    model = design.model
    n, m = model.n, model.m
    _, num = _numeric(design)
    q, p = list(model.coordinates), sp.Matrix(model.momenta)
    Mi, Md, Mdi = num(model.M_inv), num(design.Md), num(design.Md_inv)
    G, R, J2 = structured_G(design), num(model.R), num(design.J2)
    if Kv.ndim == 0:
        Kv = float(Kv) * np.eye(m)
    elif Kv.ndim == 1:
        Kv = np.diag(Kv)
    Kvm = sp.Matrix(Kv.tolist())
    v = Mi * p
    w = v if design.Md_equals_M else Mdi * p  # w = Md^-1 p = grad_p Hd (= M^-1 p when Md = M, not p)
    H = num(model.V) + (p.T * Mi * p)[0, 0] / 2
    gH = sp.Matrix([sp.diff(H, s) for s in q])
    gVd = sp.Matrix(structured_Vd(design)[1])
    gHd = sp.Matrix([gVd[k] + (p.T * sp.diff(Mdi, s) * p)[0, 0] / 2 for k, s in enumerate(q)])
    if design.Md_equals_M:  # grad K = grad Kd exactly: no quadratic term in p
        r = num(model.grad_V) - gVd + J2 * w
    else:
        r = gH + R * v / 2 - Md * Mi * (gHd + R * w / 2) + J2 * w
    damp = Kvm * G.T * w
    if m > n:
        return list(r - G * damp), "force"
    if parts:  # before the symbolic inverse, which the structured route does not use
        return [G, r, damp], "parts"
    GtG = G.T * G
    if not (GtG.free_symbols & set(q)):
        return list(GtG.inv() * G.T * r - damp), "u"
    pm = pointmass_pseudo_inverse(design, r, num)  # point-mass cable robots: minors affine in P (bounds/_pointmass.py)
    if pm is not None:
        return [a - b for a, b in zip(pm, damp, strict=True)], "u"
    return _least_squares(G, r, damp), "u"


def _least_squares(G: sp.Matrix, r: sp.Matrix, damp: sp.Matrix) -> list[sp.Expr]:
    """``(G^T G)^-1 G^T r - damp`` with the algebra in symengine (Cramer's rule on the normal equations: SymPy's
    ``adjugate() / det()`` of a 3 x 3 cable robot's ``G^T G`` takes minutes); SymPy's when symengine cannot."""
    try:
        import symengine as se

        from idapbc.expr import from_symengine, to_symengine

        n, m = G.shape
        conv, own = to_symengine([*list(G), *list(r), *list(damp)])
        Gs = se.DenseMatrix(n, m, conv[: n * m])
        rs = se.DenseMatrix(n, 1, conv[n * m: n * m + n])
        A, b = Gs.T * Gs, Gs.T * rs
        D = A.det()
        memo: dict[Any, Any] = {}
        out = []
        for i in range(m):
            Ai = se.DenseMatrix(m, m, [b[rr, 0] if c == i else A[rr, c] for rr in range(m) for c in range(m)])
            out.append(from_symengine(Ai.det() / D - conv[n * m + n + i], own, memo))
        return out
    except (ImportError, TypeError, ValueError, RuntimeError, AttributeError, NotImplementedError):
        GtG = G.T * G
        return list(GtG.adjugate() / GtG.det() * G.T * r - damp)


def _pieces(G: sp.Matrix, f: sp.Matrix, lower: np.ndarray, upper: np.ndarray, margin: float
            ) -> list[tuple[str, list[sp.Expr], tuple[tuple[int, float], ...]]]:
    """Every smooth piece of the tension distribution with at most ``m - n`` clamps (module docstring):
    ``(label, tensions, clamps)``, ``clamps`` the ``(cable, bound)`` pairs held at a bound.

    The linear algebra runs in symengine (``x`` by Cramer's rule: ``x_i = det(A_i) / det(A)``, ``A = G_F G_F^T``);
    SymPy's matrix division of a cable robot's ``G`` takes minutes per piece."""
    import symengine as se

    from idapbc.expr import from_symengine, to_symengine

    n, m = G.shape
    conv, own = to_symengine([*list(G), *list(f)])
    Gs = se.DenseMatrix(n, m, conv[: n * m])
    fs = se.DenseMatrix(n, 1, conv[n * m:])
    memo: dict[Any, Any] = {}
    ref = reference_tensions(lower, upper, margin)
    out: list[tuple[str, list[sp.Expr], tuple[tuple[int, float], ...]]] = []
    for k in range(0, m - n + 1):
        for S in itertools.combinations(range(m), k):
            choices = [[(a, float(b)) for b in (lower[a], upper[a]) if np.isfinite(b)] for a in S]
            for fixed in itertools.product(*choices):
                base = [float(x) for x in ref]
                for a, b in fixed:
                    base[a] = b
                F = [j for j in range(m) if j not in S]
                GF = se.DenseMatrix(n, len(F), [Gs[i, j] for i in range(n) for j in F])
                A = GF * GF.T
                res = fs - Gs * se.DenseMatrix(m, 1, [se.RealDouble(v) for v in base])
                D = A.det()
                x = []
                for i in range(n):
                    Ai = se.DenseMatrix(n, n, [res[r, 0] if c == i else A[r, c] for r in range(n) for c in range(n)])
                    x.append(Ai.det() / D)
                corr = GF.T * se.DenseMatrix(n, 1, x)
                u: list[sp.Expr] = [sp.Float(v, 17) for v in base]
                for idx, j in enumerate(F):
                    u[j] = from_symengine(se.RealDouble(base[j]) + corr[idx, 0], own, memo)
                label = "free" if not fixed else ", ".join(f"u{a + 1} = {b:g}" for a, b in fixed)
                out.append((label, u, tuple(fixed)))
    return out


class _Distribution:
    """Which pieces of the tension distribution can be its value on a box, and the distribution at points.

    The algorithm (``model/_distribution.py``) computes the unclamped piece, then, while a free tension leaves its
    bounds, clamps the most violated one (at most ``m - n`` times).  So a piece with clamp set ``S`` is *reached* on
    a box only if, for some cable ``a`` of ``S``, the piece ``S - {a}`` is reached there and its tension ``a`` can
    pass the bound ``a`` is clamped at by at least the least violation of every other free tension there (the
    algorithm clamps the most violated one); it is the *result* only if, besides, it is the
    last clamp (``|S| = m - n``) or its free tensions can all be inside their bounds (where the result is that
    piece, its tensions are inside them: the enclosure is intersected with the bounds).  On each box the
    distribution is in the hull of the results' enclosures; pieces that cannot be the result there are left out
    (enclosing every piece over the whole set, as a superset of where it is active, was 12-14x the sampled range on
    planar-point-3).
    """

    def __init__(self, pieces: list[tuple[str, list[sp.Expr], tuple[tuple[int, float], ...]]], n: int, m: int,
                 lower: np.ndarray, upper: np.ndarray) -> None:
        self.n, self.m, self.P = n, m, len(pieces)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        keys = {frozenset(fx): k for k, (_, _, fx) in enumerate(pieces)}
        self.depth = np.array([len(fx) for _, _, fx in pieces])
        self.clamped = np.zeros((self.P, m), bool)
        self.bound = np.zeros((self.P, m))
        self.child = np.full((self.P, m, 2), -1, dtype=int)
        self.parents: list[list[tuple[int, int, int]]] = [[] for _ in pieces]
        for k, (_, _, fx) in enumerate(pieces):
            for a, b in fx:
                self.clamped[k, a], self.bound[k, a] = True, b
                side = 0 if b == self.lower[a] else 1
                par = keys[frozenset(x for x in fx if x[0] != a)]
                self.parents[k].append((par, a, side))
                self.child[par, a, side] = k

    def hull(self, Rlo: np.ndarray, Rhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Rlo``, ``Rhi`` (N, P, m): every piece's tensions enclosed on N boxes -> the distribution's (N, m)."""
        N, m = Rlo.shape[0], self.m
        Rlo, Rhi = np.where(np.isnan(Rlo), -np.inf, Rlo), np.where(np.isnan(Rhi), np.inf, Rhi)
        reach = np.zeros((N, self.P), bool)
        reach[:, 0] = True
        out_lo, out_hi = np.full((N, m), np.inf), np.full((N, m), -np.inf)
        with np.errstate(invalid="ignore"):
            # each piece's violations of the bounds: their largest (vmax) and least (vmin) values on the box
            vmax = np.stack([self.lower - Rlo, Rhi - self.upper])  # (2, N, P, m): below lower / above upper
            vmax = np.where(np.isnan(vmax), np.inf, vmax)
            vmin = np.maximum(self.lower - Rhi, Rlo - self.upper)
            vmin = np.where(np.isnan(vmin), -np.inf, vmin)
        for k in np.argsort(self.depth, kind="stable"):
            for par, a, side in self.parents[k]:
                # a is clamped at that bound only where it is violated, and the most of the parent's free tensions
                passes = vmax[side, :, par, a] > 0.0
                for b in np.flatnonzero(~self.clamped[par]):
                    if b != a:
                        passes &= vmax[side, :, par, a] >= vmin[:, par, b]
                reach[:, k] |= reach[:, par] & passes
            lo_k, hi_k = Rlo[:, k], Rhi[:, k]
            if self.depth[k] < self.m - self.n:  # the result here only where its tensions are inside the bounds
                lo_k, hi_k = np.maximum(lo_k, self.lower), np.minimum(hi_k, self.upper)
                ok = reach[:, k] & np.all(lo_k <= hi_k, axis=1)
            else:
                ok = reach[:, k]
            out_lo = np.where(ok[:, None], np.minimum(out_lo, lo_k), out_lo)
            out_hi = np.where(ok[:, None], np.maximum(out_hi, hi_k), out_hi)
        return out_lo, out_hi

    def select(self, U: np.ndarray) -> np.ndarray:
        """``U`` (N, P, m): every piece's tensions at N points -> the distribution there (the algorithm's choices)."""
        N = U.shape[0]
        rows = np.arange(N)
        cur = np.zeros(N, dtype=int)
        with np.errstate(invalid="ignore"):
            for _ in range(self.m - self.n):
                u = U[rows, cur]
                viol = np.where(self.clamped[cur], -np.inf, np.maximum(self.lower - u, u - self.upper))
                which = np.argmax(viol, axis=1)
                go = viol[rows, which] > 0.0
                uw = u[rows, which]
                side = np.where(self.lower[which] - uw > uw - self.upper[which], 0, 1)
                nxt = self.child[cur, which, side]
                cur = np.where(go & (nxt >= 0), nxt, cur)
        return U[rows, cur]


@dataclass(frozen=True)
class InputEnclosure:
    """Per input: the guaranteed range of the law over the invariant set (every bound an enclosure).

    ``lower``/``upper``: the range; ``enclosures``: the branch-and-bound results behind it (``inf``/``sup`` per
    input and piece); ``route``: ``"direct"`` (the law over the set) ; ``pieces``: the distribution pieces used
    (``["law"]`` when ``m <= n``); ``evaluations``: box evaluations spent; ``converged``: every search closed its
    gap to the budget's tolerance.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    enclosures: dict[str, Enclosure]
    pieces: tuple[str, ...]
    evaluations: int
    converged: bool
    notes: tuple[str, ...] = field(default=())

    @property
    def proved(self) -> bool:
        return all(np.isfinite(v) for v in (*self.lower, *self.upper))

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {"inputs": list(self.names), "lower": [num(v) for v in self.lower], "upper": [num(v) for v in self.upper],
                "pieces": list(self.pieces), "evaluations": self.evaluations, "converged": self.converged,
                "proved": self.proved, "notes": list(self.notes),
                "enclosures": {k: e.to_dict() for k, e in self.enclosures.items()}}


def _bounds_vec(x: Any, m: int, fill: float) -> np.ndarray:
    if x is None:
        return np.full(m, fill)
    return np.broadcast_to(np.asarray(x, dtype=float), (m,)).copy()


TAYLOR_WIDTH = 0.25
"""Boxes whose widest side is at most this fraction of the set's box get the mean-value form as well (wider ones:
the natural extension alone, which is as tight there and ``d + 1`` times cheaper)."""


def _program(exprs: list[sp.Expr], symbols: tuple[sp.Symbol, ...], box: Any, mean_value: bool) -> TaylorProgram:
    """One symengine-CSE'd program of ``exprs``, intersected with its mean-value form on small boxes (forward-mode
    interval derivatives, :class:`~idapbc.expr.TaylorProgram`; on every box when ``mean_value``)."""
    widths = np.array([b - a for a, b in box], dtype=float)
    return TaylorProgram(cse_program(exprs, symbols), None if mean_value else TAYLOR_WIDTH, widths)


class _LawQuantity(VectorQuantity):
    """Every column of the enclosed law on a stack of boxes, one evaluation for all of them (:func:`bound_all`).

    ``columns``: the whole expressions (one program: the natural extension intersected with the mean-value form);
    with ``solved`` (a :class:`~idapbc.bounds._solve.SolvedLaw` whose columns are these, ``u_i = G^+ r`` by Krawczyk
    plus the damping term or the momentum spread, enclosed jointly) the whole expressions only on the boxes where
    Krawczyk's test fails."""

    def __init__(self, columns: list[sp.Expr], symbols: tuple[sp.Symbol, ...], labels: list[str], box: Any,
                 mean_value: bool, solved: SolvedLaw | None = None) -> None:
        self.whole = _program(columns, symbols, box, mean_value)
        self.solved = solved
        self.k = len(columns)
        # values at centres: the columns in floating point, or (structured) the normal equations solved at the point
        # plus each column's explicit term; the interval routes below when symengine cannot convert
        self._float = _float_function(columns, symbols) if solved is None else solved.float_parts()
        super().__init__(self._enclose, self._value, symbols, labels)

    def _enclose(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.solved is None:
            return self.whole(lo, hi)
        a, b, ok = self.solved(lo, hi)
        if not ok.all():
            flo, fhi = self.whole(lo[~ok], hi[~ok])
            a[~ok], b[~ok] = flo, fhi
        return a, b

    def _value(self, x: np.ndarray) -> np.ndarray:
        if self._float is not None:
            return self._float(x)
        # at a point Krawczyk's enclosure is a few ulps wide: far cheaper than the expanded expression
        if self.solved is not None:
            a, b, ok = self.solved(x, x)
            if not ok.all():
                wa, wb = self.whole.program(x[~ok], x[~ok])
                a[~ok], b[~ok] = wa, wb
        else:
            a, b = self.whole.program(x, x)
        return 0.5 * a + 0.5 * b


def enclose_inputs(design: Design, region: InvariantRegion, *, Kv: Any = None, lower: Any = None, upper: Any = None,
                   margin: float = 1.0, budget: Budget | None = None, mean_value: bool = True,
                   progress: Progress | None = None, structured: bool = True, lift: bool = False) -> InputEnclosure:
    """Guaranteed range of each input of the IDA-PBC law over ``region.state_region`` (module docstring).

    ``lower``/``upper``/``margin`` are the tension distribution's (only used when ``m > n``; default: tensions
    ``>= 0`` for cable robots, none otherwise); ``mean_value``: intersect the natural interval extension with the
    mean-value form on every box (otherwise on boxes at most ``TAYLOR_WIDTH`` of the set wide); ``lift`` (affine-in-p
    laws): search over ``(q, t)`` with ``t = sqrt(2 K(q))`` a coordinate (smooth, one dimension more) instead of
    over ``q`` with ``sqrt(2 K(q))`` in the law (infinite slope on the set's boundary; on planar-ucdr the q-search is
    tighter for the same work).  Every input (and,
    for ``m > n``, every piece of the distribution) is bounded in one branch and bound with one shared pool of
    boxes (:func:`~idapbc.expr.bound_all`); ``budget`` is that search's work.
    """
    budget = budget or Budget()
    model = design.model
    n, m = model.n, model.m
    names = tuple(model.input_names or [f"u{i + 1}" for i in range(m)])
    exprs, kind = law_expressions(design, Kv)
    encs: dict[str, Enclosure] = {}
    notes: list[str] = []
    spent = 0

    q, p = tuple(model.coordinates), tuple(model.momenta)
    sym = q + p
    _, num_ = _numeric(design)
    Md = num_(design.Md)
    # affine in p (checked on the law itself: Md = M, or Md and M constant, with J2 free of p): a search over q
    linear = all(not (sp.sympify(g).free_symbols & set(p)) for e in exprs for g in fast_gradient(e, p))
    zero_p = {s: 0 for s in p}

    # the affine-in-p route: u = u0(q) + a(q)^T p is extreme over {1/2 p^T Md^-1 p <= K(q)} at u0 +- t |a|_Md with
    # t = sqrt(2 K(q)); t is a coordinate of the search, t in [0, sqrt(2 K_max)] with t^2 / 2 + Vd - Vd* <= c (the
    # same values: t |a| grows with t, so each extreme is on the constraint's boundary), smooth where
    # sqrt(2 K(q)) is not (its slope is infinite on the set's boundary, which defeats every first-order enclosure)
    t = sp.Symbol("t_momentum_", nonnegative=True)
    t_max = _up(float(np.sqrt(2.0 * region.kinetic)))
    shifted = region.region.constraint
    lifted = shifted + t**2 / 2
    lifted_region = Region(q + (t,), region.q_box + ((0.0, t_max),), lifted, region.level,
                           _prog=TaylorProgram(cse_program([lifted], q + (t,))))
    # the q-set with its constraint in the same (completed-square) form as K(q) inside the law: a box the
    # constraint keeps then has K >= 0 somewhere, so sqrt(2 K ...) is defined on it
    q_region = Region(q, region.q_box, shifted, region.level, _prog=TaylorProgram(cse_program([shifted], q)))

    K_of_q = sp.Float(region.level, 17) - shifted

    def split(expr: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
        """``u = u0(q) + a(q)^T p``: ``(u0, t sqrt(a^T Md a))`` (``lift``) or ``(u0, sqrt(2 K(q) a^T Md a))``, the
        extremes over the set being ``u0 -+ spread``."""
        a = sp.Matrix(fast_gradient(expr, p))  # symengine's derivative: SymPy's takes minutes on the pieces
        if a.free_symbols & set(p):
            raise UnsupportedExpression("the law is not affine in p")
        if lift:
            return expr.xreplace(zero_p), t * sp.sqrt((a.T * Md * a)[0, 0])
        return expr.xreplace(zero_p), sp.sqrt(2 * K_of_q * (a.T * Md * a)[0, 0])

    def search(entries: list[tuple[str, sp.Expr, int | None]], solved: tuple[sp.Matrix, sp.Matrix] | None
               ) -> list[tuple[float, float]]:
        """``(inf, sup)`` of every entry ``(label, expression, index into G^+ r or None)``, one shared search."""
        nonlocal spent
        out: list[tuple[float, float]] = [(np.nan, np.nan)] * len(entries)
        cols: list[sp.Expr] = []
        hs: list[sp.Expr] = []
        idx: list[int] = []
        labels: list[str] = []
        objectives: list[tuple[int, str]] = []
        owner: list[tuple[int, int]] = []  # (entry, 0 = inf / 1 = sup) of each objective
        for k, (label, expr, index) in enumerate(entries):
            expr = sp.sympify(expr)
            if not (expr.free_symbols & set(sym)):
                val = float(expr)
                out[k] = (val, val)
                continue
            use_solved = solved is not None and index is not None
            if linear:
                u0, spread = split(expr)
                parts = [(u0 - spread, -spread, "inf"), (u0 + spread, spread, "sup")]
            else:
                parts = [(expr, None, "inf"), (expr, None, "sup")]
            for side, (whole, h, sense) in enumerate(parts):
                if not linear and side == 1:  # the same column serves both senses
                    objectives.append((len(cols) - 1, sense))
                    owner.append((k, side))
                    continue
                cols.append(whole)
                labels.append(label)
                if use_solved:
                    hs.append(h if linear else -damp[index])
                    idx.append(index)
                objectives.append((len(cols) - 1, sense))
                owner.append((k, side))
        if not objectives:
            return out
        if linear:
            symbols, box, where = (q + (t,), lifted_region.box, lifted_region) if lift else (q, region.q_box, q_region)
        else:
            symbols, box, where = sym, region.q_box + region.p_box, region.state_region
        law = None
        if solved is not None and hs and len(hs) == len(cols):
            G, r = solved
            widths = np.array([b - a for a, b in box], dtype=float)
            law = SolvedLaw(G, r, symbols, widths, None if mean_value else TAYLOR_WIDTH, list(zip(idx, hs, strict=True)))
        quantity = _LawQuantity(cols, symbols, labels, box, mean_value, law)
        encl = bound_all(quantity, objectives, where, budget, progress=progress, label=f"{len(entries)} inputs")
        spent += encl[0].evaluations
        for (k, side), e in zip(owner, encl, strict=True):
            encs[f"{'sup' if side else 'inf'} {entries[k][0]}"] = e
            a, b = out[k]
            out[k] = (e.bound, b) if side == 0 else (a, e.bound)
        return out

    def search_distribution(all_pieces: list[tuple[str, list[sp.Expr], tuple[tuple[int, float], ...]]],
                            lo_b: np.ndarray, hi_b: np.ndarray) -> list[tuple[float, float]]:
        """``(inf, sup)`` of each tension of the distribution itself (:class:`_Distribution`), one shared search."""
        nonlocal spent
        dist = _Distribution(all_pieces, n, m, lo_b, hi_b)
        cols: list[sp.Expr] = []
        where_lo = np.full((dist.P, m), -1, dtype=int)
        where_hi = np.full((dist.P, m), -1, dtype=int)
        u0s: list[sp.Expr] = []
        grads: list[list[sp.Expr]] = []
        for k, (_, u, fx) in enumerate(all_pieces):
            fixed = {a for a, _ in fx}
            for j, e in enumerate(u):
                if j in fixed:
                    continue
                e = sp.sympify(e)
                if linear:  # u = u0(q) + a(q)^T p: over the set's p at q, u0 +- sqrt(2 K(q) a^T Md a) (no lift here)
                    a_ = sp.Matrix(fast_gradient(e, p))
                    if a_.free_symbols & set(p):
                        raise UnsupportedExpression("the law is not affine in p")
                    u0, spread = e.xreplace(zero_p), sp.sqrt(2 * K_of_q * (a_.T * Md * a_)[0, 0])
                    where_lo[k, j], where_hi[k, j] = len(cols), len(cols) + 1
                    cols += [u0 - spread, u0 + spread]
                    u0s.append(u0)
                    grads.append(list(a_))
                else:
                    where_lo[k, j] = where_hi[k, j] = len(cols)
                    cols.append(e)
        free_at = np.argwhere(where_lo >= 0)  # (piece, tension) of each free entry, in column order
        if linear:
            symbols, box, where_ = (q, region.q_box, q_region)
        else:
            symbols, box, where_ = sym, region.q_box + region.p_box, region.state_region
        law = _LawQuantity(cols, symbols, [str(c) for c in range(len(cols))], box, mean_value, None)
        base = np.where(dist.clamped, dist.bound, 0.0)

        def enclose(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            flo, fhi = law.interval(lo, hi)
            N = lo.shape[0]
            Rlo, Rhi = np.broadcast_to(base, (N, dist.P, m)).copy(), np.broadcast_to(base, (N, dist.P, m)).copy()
            Rlo[:, free_at[:, 0], free_at[:, 1]] = flo[:, where_lo[free_at[:, 0], free_at[:, 1]]]
            Rhi[:, free_at[:, 0], free_at[:, 1]] = fhi[:, where_hi[free_at[:, 0], free_at[:, 1]]]
            a, b = dist.hull(Rlo, Rhi)
            return np.repeat(a, 2, axis=1), np.repeat(b, 2, axis=1)

        def pieces_at(E: np.ndarray) -> np.ndarray:
            """(N, entries) values of the free entries -> (N, P, m) every piece's tensions."""
            U = np.broadcast_to(base, (E.shape[0], dist.P, m)).copy()
            U[:, free_at[:, 0], free_at[:, 1]] = E
            return U

        if linear:
            # values at points (q, p) of the set: at each centre q, p = 0 and p in the extreme directions of the
            # unclamped tensions (+-t Md a / |a|_Md, t = sqrt(2 K(q))), the distribution evaluated there (every
            # piece is affine in the same force, so these directions span the ones that matter; estimates only)
            E = len(u0s)
            ffl = _float_function([*u0s, *[g for row in grads for g in row], K_of_q, *list(Md)], q)
            lead = np.flatnonzero(free_at[:, 0] == 0)  # the unclamped piece's entries

            def value(x: np.ndarray) -> np.ndarray:
                N = x.shape[0]
                if ffl is None or N == 0:
                    return np.full((N, 2 * m), np.nan)
                v = ffl(x)
                u0, A = v[:, :E], v[:, E:E + E * n].reshape(N, E, n)
                t = np.sqrt(np.maximum(2.0 * v[:, E + E * n], 0.0))
                Mdm = v[:, E + E * n + 1:].reshape(N, n, n)
                with np.errstate(all="ignore"):
                    MA = np.einsum("nij,nej->nei", Mdm, A[:, lead])
                    nrm = np.sqrt(np.maximum(np.einsum("nei,nei->ne", A[:, lead], MA), 0.0))
                    dirn = np.where((nrm > 0)[:, :, None], MA / np.where(nrm > 0, nrm, 1.0)[:, :, None], 0.0)
                    P = np.concatenate([dirn, -dirn, np.zeros((N, 1, n))], axis=1) * t[:, None, None]
                    Ue = u0[:, None, :] + np.einsum("nei,nci->nce", A, P)  # (N, C, E): entries at each candidate p
                C = P.shape[1]
                D = dist.select(pieces_at(Ue.reshape(N * C, E))).reshape(N, C, m)
                with np.errstate(all="ignore"):
                    D = np.where(np.isfinite(D), D, np.nan)
                    out = np.empty((N, 2 * m))
                    out[:, 0::2], out[:, 1::2] = np.nanmin(D, axis=1), np.nanmax(D, axis=1)
                return out
        else:
            def value(x: np.ndarray) -> np.ndarray:
                vals = law.point(x)
                D = dist.select(pieces_at(vals[:, where_lo[free_at[:, 0], free_at[:, 1]]]))
                return np.repeat(D, 2, axis=1)

        labels = [f"{names[j]} ({s})" for j in range(m) for s in ("inf", "sup")]
        quantity = VectorQuantity(enclose, value, symbols, labels)
        objectives = [(2 * j + side, sense) for j in range(m) for side, sense in ((0, "inf"), (1, "sup"))]
        encl = bound_all(quantity, objectives, where_, budget, progress=progress, label=f"distribution of {m} tensions")
        spent += encl[0].evaluations
        out = []
        for j in range(m):
            e_lo, e_hi = encl[2 * j], encl[2 * j + 1]
            encs[f"inf {names[j]} (distribution)"], encs[f"sup {names[j]} (distribution)"] = e_lo, e_hi
            out.append((e_lo.bound, e_hi.bound))
        return out

    solved = None
    damp: Any = None
    structured = structured and not pointmass_applies(design)  # its law's own form is tighter (_pointmass.py)
    if kind == "u" and structured:
        (G, r, damp), _ = law_expressions(design, Kv, parts=True)
        # a constant G^T G (cart-pole, acrobot, ...): the law's (G^T G)^-1 is a number matrix already, and Krawczyk's
        # step would only repeat it on every box
        structured = bool((G.T * G).free_symbols & set(q))
    if kind == "u" and structured:
        # u = G^+ r - damp through its structure (idapbc.bounds._solve): G^+ r by Krawczyk on each box, with the
        # damping term (or the momentum spread) in the same program
        solved = (G, r.xreplace(zero_p) if linear else r)
        notes.append("G^+ r enclosed through its structure on each box (Krawczyk on the normal equations, the first-order "
                     "term Y s + h as one program with its mean-value form), not by the expanded symbolic inverse")
    try:
        if kind == "u":
            rng = search([(names[i], e, i) for i, e in enumerate(exprs)], solved)
            pieces = ("law",)
        else:
            lo_b = _bounds_vec(lower, m, 0.0 if model.input_kind == "tension" else -np.inf)
            hi_b = _bounds_vec(upper, m, np.inf)
            all_pieces = _pieces(structured_G(design), sp.Matrix(exprs), lo_b, hi_b, margin)
            free = all_pieces[0][1]
            rng = search([(f"{names[i]} (no clamp)", e, None) for i, e in enumerate(free)], None)
            inside = all(a >= lo_b[i] and b <= hi_b[i] for i, (a, b) in enumerate(rng))
            if inside:
                pieces = ("free",)
                notes.append("the unclamped distribution is proved inside the tension bounds on the whole set: no clamp "
                             "is ever active, so it is the distribution")
            else:
                pieces = tuple(lab for lab, _, _ in all_pieces)
                rng = search_distribution(all_pieces, lo_b, hi_b)
                notes.append(f"the unclamped distribution may leave the tension bounds: on each box the range is the "
                             f"hull of the pieces (of {len(all_pieces)}, every clamp set of at most m - n = {m - n} "
                             f"cables) that can be the distribution's value there")
    except UnsupportedExpression as exc:
        notes.append(f"not enclosed: {exc}")
        rng = [(-np.inf, np.inf)] * m
        pieces = ("law",) if kind == "u" else ("free",)
    lower_out = tuple(_down(a) if np.isfinite(a) else -np.inf for a, _ in rng)
    upper_out = tuple(_up(b) if np.isfinite(b) else np.inf for _, b in rng)
    if linear:
        notes.append("the law is affine in p (checked on its expressions): each extreme over the set is "
                     "u0(q) +- t sqrt(a(q)^T Md a(q)) with t^2 / 2 + Vd - Vd* <= c (t = sqrt(2 K(q)) at the extreme), "
                     "enclosed over (q, t)")
    converged = all(e.converged for e in encs.values())
    return InputEnclosure(names, lower_out, upper_out, encs, pieces, spent, converged, tuple(notes))


def _law_function(design: Design, Kv: Any) -> tuple[Callable[..., np.ndarray], str]:
    exprs, kind = law_expressions(design, Kv)
    model = design.model
    f = sp.lambdify([*model.coordinates, *model.momenta], exprs, modules="numpy")
    return f, kind


def sample_inputs(design: Design, region: InvariantRegion, *, Kv: Any = None, lower: Any = None, upper: Any = None,
                  margin: float = 1.0, samples: int = 20_000, seed: int = 0,
                  law: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None, directed: int = 4000) -> dict[str, Any]:
    """The law at a dense seeded sample of the invariant set: ``q`` uniform in ``q_box`` (kept where
    ``Vd - Vd* <= c``), ``p`` on the ellipsoid ``1/2 p^T Md^-1 p = c - (Vd - Vd*)`` for half of them (the boundary,
    where a law affine or quadratic in ``p`` is extreme) and uniform inside it for the rest; at the first
    ``directed`` of those ``q`` (an eighth of them for the tension distribution, which is evaluated point by point),
    ``p`` also on the ellipsoid in each input's extreme direction (``+-Md a_i``, ``a_i`` the law's gradient in ``p``
    at ``p = 0`` by central differences: the exact extreme of a law affine in ``p``, where a random direction falls
    short of it).

    ``law(q, p) -> u`` (optional) evaluates the input at one state (e.g. a controller's unsaturated law); the
    default is :func:`law_expressions` with the tension distribution of ``model/_distribution.py``.  Returns
    ``{"lower", "upper", "points", "argmin", "argmax"}``: values at points of the set (inner bounds of the range,
    never guarantees).
    """
    model = design.model
    n, m = model.n, model.m
    rng = np.random.default_rng(seed)
    _, num = _numeric(design)
    q_syms = list(model.coordinates)
    star = dict(zip(q_syms, design.target, strict=True))
    Vd = num(design.Vd)
    vstar = float(Vd.xreplace(star))
    fV = sp.lambdify(q_syms, Vd - vstar, modules="numpy")
    fMd = sp.lambdify(q_syms, list(num(design.Md)), modules="numpy")
    qb = np.asarray(region.q_box)
    kept: list[np.ndarray] = []
    total = 0
    while sum(k.shape[0] for k in kept) < samples and total < 200 * samples:
        Q = qb[:, 0] + (qb[:, 1] - qb[:, 0]) * rng.random((samples, n))
        total += samples
        with np.errstate(all="ignore"):
            vals = np.asarray(fV(*Q.T), dtype=float) * np.ones(samples)
        ok = np.isfinite(vals) & (vals <= region.level)
        kept.append(Q[ok])
    Q = np.concatenate(kept)[:samples] if kept else np.zeros((0, n))
    if Q.shape[0] == 0:
        return {"lower": [np.nan] * m, "upper": [np.nan] * m, "points": 0, "argmin": [], "argmax": []}
    with np.errstate(all="ignore"):
        vals = np.asarray(fV(*Q.T), dtype=float) * np.ones(Q.shape[0])
    N = Q.shape[0]
    with np.errstate(all="ignore"):
        Mds = np.stack([np.broadcast_to(np.asarray(e, dtype=float), (N,)) for e in fMd(*Q.T)], axis=1).reshape(N, n, n)
    L = np.linalg.cholesky(0.5 * (Mds + np.swapaxes(Mds, 1, 2)))
    d = rng.standard_normal((N, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    radius = np.where(np.arange(N) % 2 == 0, 1.0, rng.random(N) ** (1.0 / n))
    scale = radius * np.sqrt(np.maximum(2.0 * (region.level - vals), 0.0))
    P = np.einsum("kij,kj->ki", L, d * scale[:, None])
    if law is None:
        f, kind = _law_function(design, Kv)
        if kind == "u":
            def evaluate(Qs: np.ndarray, Ps: np.ndarray) -> np.ndarray:
                with np.errstate(all="ignore"):
                    return np.column_stack([np.broadcast_to(np.asarray(c, dtype=float), (Qs.shape[0],))
                                            for c in f(*Qs.T, *Ps.T)])
        else:
            lo_b = _bounds_vec(lower, m, 0.0 if model.input_kind == "tension" else -np.inf)
            hi_b = _bounds_vec(upper, m, np.inf)
            fG = sp.lambdify(q_syms, num(model.G), modules="numpy")

            def evaluate(Qs: np.ndarray, Ps: np.ndarray) -> np.ndarray:
                with np.errstate(all="ignore"):
                    return np.array([distribute_tensions(np.array(fG(*qk), dtype=float),
                                                         np.array(f(*qk, *pk), dtype=float).reshape(-1), lo_b, hi_b, margin)
                                     for qk, pk in zip(Qs, Ps, strict=True)]).reshape(-1, m)
    else:
        def evaluate(Qs: np.ndarray, Ps: np.ndarray) -> np.ndarray:
            return np.array([np.asarray(law(qk, pk), dtype=float).reshape(m) for qk, pk in zip(Qs, Ps, strict=True)]).reshape(-1, m)
    U = evaluate(Q, P)
    if directed:
        # each input's extreme direction of p at a sampled q: the law's gradient in p at p = 0 (central differences)
        # a_i, then p = +-sqrt(2 K(q)) Md a_i / sqrt(a_i^T Md a_i), the extreme of a_i^T p on the ellipsoid (exact
        # for a law affine in p); points of the set like the others, never a bound
        Nd = min(N, directed if law is None and kind == "u" else max(1, directed // 8))
        Qd, Kd, Md_d = Q[:Nd], np.maximum(region.level - vals[:Nd], 0.0), 0.5 * (Mds[:Nd] + np.swapaxes(Mds[:Nd], 1, 2))
        h = 1e-6 * max(1.0, float(np.max(np.abs(np.asarray(region.p_box)))))
        grads = np.zeros((Nd, m, n))
        for k in range(n):
            e = np.zeros((Nd, n))
            e[:, k] = h
            grads[:, :, k] = (evaluate(Qd, e) - evaluate(Qd, -e)) / (2 * h)
        Qs, Ps = [], []
        for i in range(m):
            a = grads[:, i, :]
            Ma = np.einsum("kij,kj->ki", Md_d, a)
            norm = np.sqrt(np.maximum(np.einsum("ki,ki->k", a, Ma), 0.0))
            ok = np.isfinite(norm) & (norm > 0)
            dirn = np.where(ok[:, None], Ma / np.where(ok, norm, 1.0)[:, None], 0.0) * np.sqrt(2.0 * Kd)[:, None]
            for sgn in (1.0, -1.0):
                Qs.append(Qd[ok])
                Ps.append(sgn * dirn[ok])
        if Qs:
            Qx, Px = np.concatenate(Qs), np.concatenate(Ps)
            Q, P, U = np.concatenate([Q, Qx]), np.concatenate([P, Px]), np.concatenate([U, evaluate(Qx, Px)])
    good = np.all(np.isfinite(U), axis=1)
    U, Q, P = U[good], Q[good], P[good]
    imin, imax = np.argmin(U, axis=0), np.argmax(U, axis=0)
    return {"lower": [float(U[imin[i], i]) for i in range(m)], "upper": [float(U[imax[i], i]) for i in range(m)],
            "points": int(U.shape[0]), "seed": seed,
            "argmin": [[*map(float, Q[j]), *map(float, P[j])] for j in imin],
            "argmax": [[*map(float, Q[j]), *map(float, P[j])] for j in imax]}
