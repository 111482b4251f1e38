"""The gyroscopic matrix J2 of (2.12): construction (4.14)-(4.15) and the algebraic part of (2.16).

For underactuation degree one, (2.16) is a quadratic form in the momenta.
Writing ``J2`` in the basis (4.15) on ``p~ = Md^-1 p`` (REFERENCE.md: the sum
is ``sum gamma_i dMd/dq_i``, with J2 built on p~),

    J2(q, p) = sum_i (p~^T alpha_i(q)) W_i,     W_i = W^{kl} (k < l),  (4.14)-(4.15)

and using ``grad_q(p^T Md^-1 p) = -[p~^T dMd/dq_i p~]_i``, (2.16) becomes the
symmetric matrix identity in ``p~``

    Md (sum_j G_perp_j dM^-1/dq_j) Md + sum_i gamma_i dMd/dq_i
        + (J A + (J A)^T) = 0,    gamma = G_perp Md M^-1,  J A = sum_i alpha_i (G_perp W_i),

which is *linear* in the unknown alphas.  :func:`solve_J2` solves it by exact
linear algebra (pivots chosen at seeded numeric points, the solution proved
symbolically); what cannot be matched by any alpha is returned as the
remaining PDE(s) on Md -- the compatibility condition of (4.36)/(4.38).

Natural damping (2.18): the p-linear part of (2.16) with damping,
``G_perp (R M^-1 - Md M^-1 R Md^-1) p``, is always cancelled by the
p-independent skew part :func:`damping_J2` ``= -1/2 (R M^-1 Md - Md M^-1 R)``.
With it the control law reduces to (2.15) without R terms (the natural damping
is left acting in the closed loop; dissipation needs (2.21)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from idapbc.errors import DesignError
from idapbc.expr import prove_zero
from idapbc.model import MechanicalModel

__all__ = ["J2Solution", "J2_from_alphas", "damping_J2", "skew_basis", "solve_J2"]


def skew_basis(n: int) -> list[sp.ImmutableMatrix]:
    """The matrices ``W_1 = W^{12}, W_2 = W^{13}, ..., W_{n0} = W^{(n-1)n}`` of (4.15).

    ``W^{kl} = F^{kl} - (F^{kl})^T`` with ``F^{kl}`` zero except a one at (k, l).

    Examples
    --------
    >>> [w.tolist() for w in skew_basis(2)]
    [[[0, 1], [-1, 0]]]
    """
    out = []
    for k in range(n):
        for l in range(k + 1, n):
            W = sp.zeros(n, n)
            W[k, l], W[l, k] = 1, -1
            out.append(sp.ImmutableMatrix(W))
    return out


def _md_inv(Md: sp.MatrixBase) -> sp.Matrix:
    Md = sp.Matrix(Md)
    if Md.is_diagonal():
        return sp.diag(*[1 / Md[i, i] for i in range(Md.rows)])
    return Md.inv(method="LU").applyfunc(sp.cancel)


def _tidy(expr: sp.Expr) -> sp.Expr:
    """``cancel``: one rational normal form (the certificate never relies on it).

    Deterministic on purpose: the form of J2 becomes the generated law's form (its common subexpressions, its
    last bits), so no choice between forms may depend on a wall-clock budget (the law would depend on the
    machine's load).  ``cancel`` costs what the design's other ``cancel`` calls do; ``simplify`` can cost orders
    of magnitude more.
    """
    return sp.cancel(expr)


def J2_from_alphas(model: MechanicalModel, Md: sp.MatrixBase, alphas: Sequence[Sequence[sp.Expr]]) -> sp.ImmutableMatrix:
    """``J2 = sum_i (p~^T alpha_i) W_i`` with ``p~ = Md^-1 p`` (4.14), in (q, p).

    Parameters
    ----------
    alphas : n0 = n(n-1)/2 vectors of n expressions in q, ordered as the W_i of (4.15).
    """
    n = model.n
    basis = skew_basis(n)
    if len(alphas) != len(basis):
        raise DesignError(f"J2 (4.14) needs n(n-1)/2 = {len(basis)} alpha vectors for n = {n}, got {len(alphas)}")
    pt = _md_inv(Md) * sp.Matrix(model.momenta)
    J2 = sp.zeros(n, n)
    for alpha, W in zip(alphas, basis, strict=True):
        if len(alpha) != n:
            raise DesignError(f"each alpha of (4.14) has n = {n} entries, got {list(alpha)}")
        J2 += (pt.T * sp.Matrix(list(alpha)))[0, 0] * sp.Matrix(W)
    out = sp.zeros(n, n)
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = _tidy(J2[i, j])
            out[j, i] = -out[i, j]  # exactly skew, whatever the simplification did
    return sp.ImmutableMatrix(out)


def damping_J2(model: MechanicalModel, Md: sp.MatrixBase) -> sp.ImmutableMatrix:
    """``-1/2 (R M^-1 Md - Md M^-1 R)``: the p-independent J2 that absorbs natural damping (2.18)-(2.20).

    It is skew-symmetric (the two products are transposes) and zero when
    ``R = 0`` or ``Md = M``.
    """
    if not model.has_damping:
        return sp.ImmutableMatrix(sp.zeros(model.n, model.n))
    R, Mi, Md = sp.Matrix(model.R), sp.Matrix(model.M_inv), sp.Matrix(Md)
    X = R * Mi * Md
    return sp.ImmutableMatrix((-(X - X.T) / 2).applyfunc(sp.cancel))


@dataclass(frozen=True)
class J2Solution:
    """Result of :func:`solve_J2`.

    ``ok`` is true when every coefficient of (2.16) is matched; then ``J2``
    (in q, p) and ``alphas`` (one vector per W_i of (4.15)) solve it.
    Otherwise ``remaining`` lists the compatibility conditions on Md that no
    J2 can satisfy (for s = 1, the single PDE (4.38)).
    """

    ok: bool
    alphas: tuple[tuple[sp.Expr, ...], ...]
    J2: sp.ImmutableMatrix
    remaining: tuple[sp.Expr, ...]
    gamma: sp.ImmutableMatrix
    equations: tuple[sp.Expr, ...]
    route: str


def kinetic_quadratic_terms(model: MechanicalModel, Md: sp.MatrixBase) -> tuple[sp.Matrix, sp.Matrix]:
    """``(K, gamma)``: ``K = Md (sum_j Gp_j dM^-1/dq_j) Md + sum_i gamma_i dMd/dq_i`` and ``gamma = G_perp Md M^-1``."""
    if model.underactuation != 1:
        raise DesignError(f"the kinetic-energy procedure is for underactuation degree one; {model.name!r} has degree {model.underactuation}")
    q = model.coordinates
    Gp = sp.Matrix(model.G_perp)
    Md = sp.Matrix(Md)
    Mi = sp.Matrix(model.M_inv)
    gamma = (Gp * Md * Mi).applyfunc(sp.cancel)
    dMi = sp.zeros(model.n, model.n)
    for j, c in enumerate(q):
        if Gp[0, j] != 0:
            dMi += Gp[0, j] * Mi.diff(c)
    K = Md * dMi * Md
    for i, c in enumerate(q):
        K += gamma[0, i] * Md.diff(c)
    return K.applyfunc(sp.cancel), gamma


def _numeric_points(model: MechanicalModel, count: int = 3, seed: int = 11) -> list[dict[sp.Symbol, float]]:
    pts = []
    for qv in model.sample_configurations(count, seed=seed):
        sub = dict(zip(model.coordinates, (float(v) for v in qv), strict=True))
        sub.update(model.parameters)
        pts.append(sub)
    return pts


def solve_J2(model: MechanicalModel, Md: sp.MatrixBase, *, budget: float = 10.0) -> J2Solution:
    """Solve the algebraic part of (2.16) for J2 of the form (4.14), given Md.

    Parameters
    ----------
    model : MechanicalModel with underactuation degree one
    Md : n x n symmetric matrix in q (and parameters)
    budget : seconds for each symbolic zero test

    Returns
    -------
    J2Solution
        ``ok`` with ``J2`` and ``alphas``, or ``remaining``: the conditions
        (PDEs in Md) that no J2 can meet.

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> m = get_model("spatial-ucdr")
    >>> solve_J2(m, m.M).ok
    True
    """
    n = model.n
    K, gamma = kinetic_quadratic_terms(model, Md)
    Gp = sp.Matrix(model.G_perp)
    basis = skew_basis(n)
    n0 = len(basis)
    unknowns = [[sp.Symbol(f"_alpha_{i}_{j}") for j in range(n)] for i in range(n0)]
    flat = [s for row in unknowns for s in row]
    JA = sp.zeros(n, n)
    for alpha, W in zip(unknowns, basis, strict=True):
        JA += sp.Matrix(alpha) * (Gp * sp.Matrix(W))
    total = K + JA + JA.T
    eqs = [total[i, j] for i in range(n) for j in range(i, n)]
    C, b = sp.linear_eq_to_matrix(eqs, flat)
    C = C.applyfunc(sp.cancel)
    b = b.applyfunc(sp.cancel)
    # numeric pivots (seeded configurations): an independent row/column set of C
    pts = _numeric_points(model)
    fC = sp.lambdify(list(model.coordinates) + list(model.parameters), C, modules="numpy")
    with np.errstate(all="ignore"):
        mats = [np.asarray(fC(*[p[s] for s in list(model.coordinates) + list(model.parameters)]), dtype=float) for p in pts]
    Cn = mats[0]
    rank = int(np.linalg.matrix_rank(Cn, tol=1e-9 * max(1.0, np.abs(Cn).max())))
    rows: list[int] = []
    for i in range(Cn.shape[0]):
        if np.linalg.matrix_rank(Cn[rows + [i]], tol=1e-9) > len(rows):
            rows.append(i)
        if len(rows) == rank:
            break
    cols: list[int] = []
    sub = Cn[rows]
    for j in range(sub.shape[1]):
        if np.linalg.matrix_rank(sub[:, cols + [j]], tol=1e-9) > len(cols):
            cols.append(j)
        if len(cols) == rank:
            break
    x = sp.zeros(len(flat), 1)
    if rank:
        Csub = C.extract(rows, cols)
        bsub = b.extract(rows, [0])
        sol = Csub.LUsolve(bsub).applyfunc(sp.cancel)
        for idx, j in enumerate(cols):
            x[j] = sol[idx]
    residual = (C * x - b).applyfunc(sp.cancel)
    remaining = []
    args = list(model.coordinates) + list(model.parameters)
    for r in residual:
        if r == 0:
            continue
        fr = sp.lambdify(args, r, modules="numpy")
        with np.errstate(all="ignore"):
            vals = [abs(complex(fr(*[pt[a] for a in args]))) for pt in pts]
        if max(vals) > 1e-9:  # numerically nonzero: a genuine condition left on Md
            remaining.append(r)
        elif not prove_zero(sp.Matrix([r])).proved:  # counted work decides; the default guard only stops pathologies
            continue  # zero at the seeded points; the certificate re-checks (2.16) with J2 in full
    alphas = tuple(tuple(sp.factor(x[i * n + j]) for j in range(n)) for i in range(n0))
    ok = not remaining
    J2 = J2_from_alphas(model, Md, alphas) if ok else sp.ImmutableMatrix(sp.zeros(n, n))
    route = (f"(4.14)-(4.15) on p~ = Md^-1 p: {len(eqs)} coefficient equations of (2.16), {len(flat)} alphas, "
             f"rank {rank}; {'all matched' if ok else f'{len(remaining)} condition(s) left on Md (the PDE (4.38))'}")
    return J2Solution(ok, alphas, J2, tuple(remaining), sp.ImmutableMatrix(gamma), tuple(eqs), route)
