"""Exact linear algebra on a basis of candidate functions (the ansatz route).

For linear first-order PDEs ``P_k(x) . grad z = R_k(x)`` (k = 1..r, one row per
equation) and a basis ``b_1..b_N``, the residual of ``z = sum_j c_j b_j`` is
``sum_j c_j (P_k . grad b_j) - R_k``.  Each ``P_k . grad b_j`` is brought to an
algebraic normal form: trigonometric functions are expanded (``expand_trig``)
and replaced by symbols ``s, c`` with the relation ``s**2 + c**2 = 1``, square
roots and other transcendental atoms by symbols (as :mod:`idapbc.expr._zero`
does); every row is put over one common denominator and its numerator is
reduced modulo the relations, which form a Groebner basis.  The normal form is
linear in ``c``, so "the residual vanishes identically" becomes the linear
system "every coefficient of every monomial of the reduced numerators is 0",
with entries in the field of rational functions of the parameters.  Its null
space (computed exactly with :class:`~sympy.polys.matrices.DomainMatrix`) is
the set of all solutions in the span of the basis, provided distinct opaque
atoms are algebraically independent; a solution found this way is always a
true solution (the relations are identities), and each one is certified again
by :func:`idapbc.expr.prove_zero` and at seeded points before it is returned.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp
from sympy.polys.matrices import DomainMatrix

from idapbc.expr import algebraize as _algebraize
from idapbc.expr import exact as _exact

__all__ = ["coefficient_matrix", "nullspace", "span_solutions"]


def coefficient_matrix(columns: Sequence[Sequence[sp.Expr]], variables: Sequence[sp.Symbol]) -> sp.Matrix:
    """The linear system ``A c = 0`` equivalent to ``sum_j c_j columns[j][k] == 0`` for every row k.

    ``columns[j][k]`` is the contribution of unknown ``j`` to equation row
    ``k`` (an expression in ``variables`` and parameters).  Parameters (free
    symbols that are not ``variables``) stay in the coefficient field.
    """
    nvars = len(columns)
    rows_out: list[list[sp.Expr]] = []
    nrows = len(columns[0]) if columns else 0
    for k in range(nrows):
        tags = sp.symbols(f"_t0:{nvars}", cls=sp.Dummy)
        combined = sum((t * sp.expand_trig(_exact(sp.sympify(col[k]))) for t, col in zip(tags, columns, strict=True)),
                       sp.Integer(0))
        out, relations, gens = _algebraize(combined)
        alg = [g for g in gens if isinstance(g, sp.Dummy) and g not in tags]
        gens_all = alg + [v for v in variables if v not in alg]
        parts = [sp.together(sp.diff(out, t)) for t in tags]
        nums = [sp.numer(p) for p in parts]
        dens = [sp.denom(p) for p in parts]
        common: sp.Expr = sp.Integer(1)
        for d in dens:
            if d != 1:
                common = sp.lcm(common, d)
        polys = []
        for num, den in zip(nums, dens, strict=True):
            scaled = sp.expand(num * sp.cancel(common / den))
            if relations:
                _, scaled = sp.reduced(scaled, relations, *gens_all, order="lex")
            polys.append(sp.Poly(sp.expand(scaled), *gens_all))
        monoms = sorted({mono for p in polys for mono in p.as_dict()})
        for mono in monoms:
            rows_out.append([p.as_dict().get(mono, sp.Integer(0)) for p in polys])
    if not rows_out:
        return sp.zeros(0, nvars)
    return sp.Matrix(rows_out)


def nullspace(A: sp.Matrix) -> list[sp.Matrix]:
    """Exact null space of ``A`` over the field of its entries (rational functions of parameters)."""
    if A.rows == 0:
        return [sp.eye(A.cols).col(j) for j in range(A.cols)]
    dm = DomainMatrix.from_Matrix(A).to_field()
    ns = dm.nullspace()
    mat = ns.to_Matrix()
    return [sp.Matrix(mat.row(i)).T.applyfunc(sp.cancel) for i in range(mat.rows)]


def span_solutions(
    fields: Sequence[Sequence[sp.Expr]],
    rhs: Sequence[sp.Expr] | None,
    variables: Sequence[sp.Symbol],
    basis: Sequence[sp.Expr],
) -> tuple[list[sp.Expr], sp.Expr | None]:
    """All homogeneous solutions in ``span(basis)`` and one particular solution (or ``None``).

    Returns a basis of the homogeneous solution space (as combinations of the
    basis functions) and, when ``rhs`` is given, a particular solution of
    ``P_k . grad z = rhs_k`` in the span, or ``None`` when there is none.
    """
    columns = [[sum((Pk[i] * sp.diff(b, v) for i, v in enumerate(variables)), sp.Integer(0)) for Pk in fields]
               for b in basis]
    if rhs is not None:
        columns.append([-sp.sympify(r) for r in rhs])
    A = coefficient_matrix(columns, variables)
    vecs = nullspace(A)
    nb = len(basis)
    homogeneous: list[sp.Expr] = []
    particular: sp.Expr | None = None
    hom_vecs = []
    for v in vecs:
        last = v[nb] if rhs is not None else sp.Integer(0)
        if rhs is not None and sp.cancel(last) != 0:
            if particular is None:
                coeffs = [sp.cancel(v[j] / last) for j in range(nb)]
                particular = sp.expand(sum((c * b for c, b in zip(coeffs, basis, strict=True)), sp.Integer(0)))
            continue
        hom_vecs.append(v)
    # Homogeneous vectors: those with zero last entry, plus differences of particular ones.
    if rhs is not None:
        parts = [v for v in vecs if sp.cancel(v[nb]) != 0]
        for v in parts[1:]:
            w = (v / v[nb] - parts[0] / parts[0][nb]).applyfunc(sp.cancel)
            hom_vecs.append(w)
    if hom_vecs:
        stacked = sp.Matrix.hstack(*hom_vecs).T[:, :nb]
        red = DomainMatrix.from_Matrix(stacked).to_field().rref()[0].to_Matrix()
        hom_vecs = [sp.Matrix(red.row(i)).T for i in range(red.rows) if any(e != 0 for e in red.row(i))]
    for v in hom_vecs:
        f = _primitive(sum((sp.cancel(v[j]) * b for j, b in enumerate(basis)), sp.Integer(0)), basis, v)
        if f != 0:
            homogeneous.append(f)
    if particular is not None:
        particular = sp.expand(particular)
    return homogeneous, particular


def _primitive(f: sp.Expr, basis: Sequence[sp.Expr], v: sp.Matrix) -> sp.Expr:
    """``f`` scaled to polynomial parameter coefficients without a common factor (a nicer first integral)."""
    coeffs = [sp.cancel(sp.together(v[j])) for j in range(len(basis)) if v[j] != 0]
    if not coeffs:
        return sp.Integer(0)
    den = sp.Integer(1)
    for c in coeffs:
        den = sp.lcm(den, sp.denom(c))
    nums = [sp.cancel(c * den) for c in coeffs]
    g = nums[0]
    for c in nums[1:]:
        g = sp.gcd(g, c)
    scale = sp.cancel(den / g) if g != 0 else den
    return sp.expand(sp.cancel(f * scale))
