"""Left annihilators of input matrices: G_perp(q) G(q) = 0, full row rank n - m."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import sympy as sp

from idapbc.errors import ModelError

__all__ = ["left_annihilator", "clear_row_denominators"]


def _generalized_cross(G: sp.MatrixBase) -> sp.Matrix:
    """Row vector of signed maximal minors: the cross product for n = 3, m = 2."""
    n, _ = G.shape
    return sp.Matrix(
        [[(-1) ** i * G[[r for r in range(n) if r != i], :].det(method="berkowitz") for i in range(n)]]
    )


def clear_row_denominators(Gp: sp.MatrixBase, symbols_positive: bool = True) -> sp.Matrix:
    """Multiply each row of ``Gp`` by the common denominator of its entries.

    Scaling a row of a left annihilator by a nonzero function keeps it a left
    annihilator of the same rank where the function does not vanish; the
    common denominators of cable robots are products of cable lengths.
    """
    rows = []
    for i in range(Gp.rows):
        entries = [sp.together(sp.sympify(e)) for e in Gp.row(i)]
        dens = [sp.denom(e) for e in entries]
        common: sp.Expr = sp.Integer(1)
        for d in dens:
            common = sp.cancel(common * d / sp.gcd(common, d))
        rows.append([sp.expand(sp.cancel(e * common)) for e in entries])
    return sp.Matrix(rows)


def left_annihilator(
    G: sp.MatrixBase,
    *,
    sample: Callable[[sp.Expr], list[float]] | None = None,
    clear_denominators: bool = True,
) -> sp.ImmutableMatrix:
    """A symbolic left annihilator of ``G`` with full row rank ``n - m``.

    For ``n - m = 1`` this is the vector of signed maximal minors of ``G``
    (for a 3 x 2 matrix, the cross product of its columns, as in (3.13)).  For
    larger ``n - m``, choose ``m`` rows ``a`` of ``G`` whose square block
    ``G_a`` is invertible and return ``[-G_u adj(G_a), det(G_a) I]`` arranged
    by rows, so that ``G_perp G = -G_u adj(G_a) G_a + det(G_a) G_u = 0``.

    Parameters
    ----------
    G : sympy Matrix, shape (n, m), m < n
    sample : callable, optional
        ``sample(expr) -> list[float]``: values of a scalar expression at a few
        sample configurations, used to pick the block ``G_a`` whose
        determinant does not vanish there (prefer a nonzero constant).
    clear_denominators : bool
        Multiply each row by its common denominator (a nonzero factor).

    Examples
    --------
    >>> import sympy as sp
    >>> left_annihilator(sp.Matrix([[0], [1]]))
    Matrix([[1, 0]])
    """
    G = sp.Matrix(G)
    n, m = G.shape
    if m >= n:
        raise ModelError(f"G has shape {n}x{m}: a left annihilator needs fewer inputs than coordinates")
    if m == 0:
        return sp.ImmutableMatrix(sp.eye(n))

    def score(rows: tuple[int, ...]) -> tuple[int, float, int] | None:
        det = sp.expand(G[list(rows), :].det(method="berkowitz"))
        if det == 0:
            return None
        if det.free_symbols == set():
            return (0, 0.0, 0)
        if sample is not None:
            vals = np.abs(np.asarray(sample(det), dtype=float))
            if not np.all(np.isfinite(vals)) or np.min(vals) < 1e-12:
                return (2, 0.0, sp.count_ops(det))
            return (1, -float(np.min(vals)), sp.count_ops(det))
        return (1, 0.0, sp.count_ops(det))

    if n - m == 1:
        Gp = _generalized_cross(G)
        if all(sp.expand(e) == 0 for e in Gp):
            raise ModelError("G does not have full column rank: all its maximal minors vanish")
    else:
        best: tuple[tuple[int, float, int], tuple[int, ...]] | None = None
        for count, rows in enumerate(itertools.combinations(range(n), m)):
            if count > 200:
                break
            s = score(rows)
            if s is not None and (best is None or s < best[0]):
                best = (s, rows)
            if best is not None and best[0][0] == 0:
                break
        if best is None:
            raise ModelError("G does not have full column rank: every m x m block is singular")
        rows_a = list(best[1])
        rows_u = [r for r in range(n) if r not in rows_a]
        Ga = G[rows_a, :]
        adj = Ga.adjugate(method="berkowitz")
        det = Ga.det(method="berkowitz")
        Gp = sp.zeros(n - m, n)
        block = -G[rows_u, :] * adj
        for i in range(n - m):
            for j, r in enumerate(rows_a):
                Gp[i, r] = block[i, j]
            Gp[i, rows_u[i]] = det
    if clear_denominators:
        Gp = clear_row_denominators(Gp)
    else:
        Gp = Gp.applyfunc(sp.cancel)
    return sp.ImmutableMatrix(Gp)
