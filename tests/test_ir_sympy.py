"""numeric/_ir.py builds its trees with public SymPy API only; here, against SymPy's own printer internals as the
oracle (skipped where this SymPy has none), the replacements give the same expressions: the sign taken off a
product (``_keep_coeff``), the order of a sum's terms (``_as_ordered_terms``) and the rewrites of functions the
printer does not know (``_rewriteable_functions``, ``_can_print``)."""

from __future__ import annotations

import random

import pytest
import sympy as sp

from idapbc.numeric import _ir
from idapbc.numeric._program import Printer


def _products(count: int, seed: int) -> list[sp.Expr]:
    rng = random.Random(seed)
    x, y, z = sp.symbols("x y z")
    atoms = [
        x,
        y,
        z,
        x + y,
        y - 2 * z,
        sp.sqrt(2),
        sp.cos(x),
        x**2,
        1 / (y + 1),
        sp.Rational(3, 7),
        sp.pi,
        sp.Float(0.25),
        z**-3,
        sp.exp(x - y),
    ]
    coeffs = [sp.Integer(-1), sp.Integer(-3), sp.Rational(-5, 2), sp.Float(-1.5), sp.Integer(2), sp.Rational(1, 3)]
    out = []
    for _ in range(count):
        factors = rng.sample(atoms, rng.randint(1, 3))
        out.append(sp.Mul(rng.choice(coeffs), *factors))
        out.append(sp.Mul(rng.choice(coeffs), sp.Add(*factors), evaluate=False))
    return out


def test_the_positive_part_of_a_product_is_the_printers():
    mul = pytest.importorskip("sympy.core.mul")
    keep = getattr(mul, "_keep_coeff", None)
    if keep is None:  # pragma: no cover - another SymPy
        pytest.skip("this SymPy has no _keep_coeff to compare with")
    checked = 0
    for e in _products(150, seed=11):
        c, rest = e.as_coeff_Mul()
        if c < 0:
            ours, theirs = _ir._positive(-c, rest), keep(-c, rest)
            assert ours == theirs and sp.srepr(ours) == sp.srepr(theirs), e
            checked += 1
    assert checked > 100


def test_the_terms_of_a_sum_come_in_the_printers_order():
    pr = Printer()
    if not hasattr(pr, "_as_ordered_terms"):  # pragma: no cover - another SymPy
        pytest.skip("this SymPy's printer has no _as_ordered_terms")
    for e in _products(60, seed=5):
        s = sp.expand(e) + sp.Symbol("w") - 3
        if s.is_Add:
            assert list(s.as_ordered_terms(order=pr.order)) == list(pr._as_ordered_terms(s))


def test_the_rewrites_are_the_printers_table():
    pr = Printer()
    table = getattr(pr, "_rewriteable_functions", None)
    if table is None:  # pragma: no cover - another SymPy
        pytest.skip("this SymPy's printer has no _rewriteable_functions")
    assert _ir._REWRITES == {k: (v[0], tuple(v[1])) for k, v in table.items()}
    low = _ir._Lowering()
    for name in ("tan", "sin", "exp", "log", "Piecewise", "gamma", "floor", "zeta", "li", "uppergamma", "erf"):
        assert low.can_print(name) == bool(pr._can_print(name)), name
    x = sp.Symbol("x")
    assert _ir.lower([sp.sech(x)]) == _ir.lower([sp.sech(x).rewrite("exp")])
