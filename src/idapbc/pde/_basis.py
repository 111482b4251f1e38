"""Default candidate bases for the ansatz route."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import sympy as sp

__all__ = ["default_basis", "trig_variables"]


def trig_variables(exprs: Iterable[sp.Expr], variables: Sequence[sp.Symbol]) -> list[sp.Symbol]:
    """The variables that appear inside a ``sin``/``cos``/``tan`` of any of ``exprs``."""
    found: set[sp.Symbol] = set()
    for e in exprs:
        for f in sp.sympify(e).atoms(sp.sin, sp.cos, sp.tan):
            found |= f.args[0].free_symbols
    return [v for v in variables if v in found]


def default_basis(exprs: Iterable[sp.Expr], variables: Sequence[sp.Symbol], degree: int = 2) -> list[sp.Expr]:
    """Monomials in ``variables`` up to total ``degree`` times products of ``{1, sin v, cos v}``.

    ``v`` runs over every variable that appears inside a trigonometric function
    of ``exprs`` (the field and right-hand side).  Constants are excluded (they
    solve every homogeneous equation trivially).

    Examples
    --------
    >>> x, t = sp.symbols("x t", real=True)
    >>> len(default_basis([sp.sin(t)], [x, t], degree=1))
    8
    """
    exprs = list(exprs)
    if degree < 0:
        raise ValueError(f"degree must be >= 0, got {degree}")
    monos = sorted(sp.itermonomials(list(variables), degree), key=sp.default_sort_key)
    tv = trig_variables(exprs, variables)
    factors = [[sp.Integer(1), sp.sin(v), sp.cos(v)] for v in tv]
    trig = [sp.Mul(*c) for c in itertools.product(*factors)] if factors else [sp.Integer(1)]
    out = []
    for t in trig:
        for m in monos:
            f = sp.expand(m * t)
            if f.free_symbols:
                out.append(f)
    return list(dict.fromkeys(out))
