"""Fast derivatives and numeric functions of SymPy expressions, through symengine.

SymPy's ``diff``, ``hessian`` and ``lambdify`` dominate the cost of building
large models and designs (spidercam: the Hessians of the four cable lengths
and their ``lambdify`` took 1.2 s; symengine does both in 15 ms).  These
helpers take and return SymPy objects (or NumPy callables) and fall back to
SymPy for an expression symengine does not represent, so callers need not
know which library did the work.  Numbers are the same to rounding (the
operations are evaluated in another order), never different formulas.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sympy as sp

__all__ = ["fast_gradient", "fast_hessian", "fast_jacobian", "numpy_function", "to_symengine"]

# what symengine raises on an expression it cannot take (an unknown function, a Derivative, ...)
_FAILURES = (ImportError, TypeError, ValueError, RuntimeError, NotImplementedError, AttributeError, SyntaxError)


def to_symengine(exprs: Sequence[Any]) -> tuple[list[Any], dict[str, sp.Symbol]]:
    """``(symengine expressions, name -> SymPy symbol)``; ``TypeError`` when two symbols share a name (symengine
    keys symbols by name only, and drops their assumptions)."""
    import symengine as se

    own: dict[str, sp.Symbol] = {}
    out = []
    for e in exprs:
        e = sp.sympify(e)
        for s in e.free_symbols:
            if own.setdefault(s.name, s) != s:
                raise TypeError(f"two symbols named {s.name!r}")
        out.append(se.sympify(e))
    return out, own


def _back(exprs: Sequence[Any], own: dict[str, sp.Symbol]) -> list[sp.Expr]:
    """symengine -> SymPy, with the caller's symbols (and their assumptions) restored."""
    out = []
    for e in exprs:
        x = e._sympy_()
        if x.has(sp.Derivative, sp.Subs):  # an unevaluated derivative: not symengine's business
            raise TypeError("unevaluated derivative")
        with sp.evaluate(False):  # renaming leaves the (evaluated) result evaluated
            out.append(x.xreplace({s: own[s.name] for s in x.free_symbols if s.name in own}))
    return out


def fast_gradient(expr: Any, variables: Sequence[sp.Symbol]) -> list[sp.Expr]:
    """``[d expr / d v for v in variables]`` as SymPy expressions (symengine's derivative; SymPy's when symengine
    does not represent the expression)."""
    try:
        (e, *vs), own = to_symengine([expr, *variables])
        return _back([e.diff(v) for v in vs], own)
    except _FAILURES:
        return [sp.diff(expr, v) for v in variables]


def fast_jacobian(exprs: Sequence[Any], variables: Sequence[sp.Symbol]) -> sp.ImmutableMatrix:
    """``d exprs_i / d v_j`` (SymPy matrix)."""
    exprs = list(exprs)
    try:
        conv, own = to_symengine([*exprs, *variables])
        es, vs = conv[:len(exprs)], conv[len(exprs):]
        flat = _back([e.diff(v) for e in es for v in vs], own)
        return sp.ImmutableMatrix(len(es), len(vs), flat)
    except _FAILURES:
        return sp.ImmutableMatrix(sp.Matrix(exprs).jacobian(sp.Matrix(list(variables))))


def fast_hessian(expr: Any, variables: Sequence[sp.Symbol]) -> sp.ImmutableMatrix:
    """The Hessian of ``expr`` (SymPy matrix)."""
    try:
        (e, *vs), own = to_symengine([expr, *variables])
        n = len(vs)
        first = [e.diff(v) for v in vs]
        flat = [first[i].diff(vs[j]) if j >= i else None for i in range(n) for j in range(n)]
        for i in range(n):
            for j in range(i):
                flat[i * n + j] = flat[j * n + i]
        return sp.ImmutableMatrix(n, n, _back(flat, own))
    except _FAILURES:
        return sp.ImmutableMatrix(sp.hessian(expr, list(variables)))


def numpy_function(args: Sequence[sp.Symbol], expr: Any, *, hessian_of: Sequence[sp.Symbol] | None = None,
                   jacobian_of: Sequence[sp.Symbol] | None = None) -> Callable[..., Any]:
    """``f(*values)`` evaluating ``expr`` (a scalar or a matrix) in double precision: a float, or an array of the
    matrix's shape.  symengine's ``Lambdify`` (no code printing, about 100 times faster to build than SymPy's
    ``lambdify`` on a large model); SymPy's ``lambdify`` for an expression symengine does not represent.

    ``hessian_of``: evaluate the Hessian of the scalar ``expr`` in these variables instead; ``jacobian_of``: the
    Jacobian of the entries of ``expr`` (rows) in these variables (differentiated by symengine, never converted
    back to SymPy).
    """
    scalar = not isinstance(expr, (sp.MatrixBase, list, tuple)) and hessian_of is None
    try:
        import symengine as se

        if hessian_of is not None:
            (e, *vs), own = to_symengine([expr, *hessian_of])
            n = len(vs)
            first = [e.diff(v) for v in vs]
            target: Any = se.DenseMatrix(n, n, [first[i].diff(vs[j]) for i in range(n) for j in range(n)])
        elif jacobian_of is not None:
            entries = list(sp.Matrix(expr)) if isinstance(expr, sp.MatrixBase) else list(expr)
            conv, own = to_symengine([*entries, *jacobian_of])
            es, vs = conv[:len(entries)], conv[len(entries):]
            target = se.DenseMatrix(len(es), len(vs), [e.diff(v) for e in es for v in vs])
        elif scalar:
            (target,), own = to_symengine([expr])
        else:
            mat = sp.Matrix(expr)
            conv, own = to_symengine(list(mat))
            target = se.DenseMatrix(mat.rows, mat.cols, conv)
        sargs, own_args = to_symengine(list(args))
        for name, s in own_args.items():
            if own.setdefault(name, s) != s:
                raise TypeError(f"two symbols named {name!r}")
        fn = se.Lambdify(sargs, [target] if scalar else target, backend="lambda", cse=True)
    except _FAILURES:
        if hessian_of is not None:
            expr = sp.hessian(expr, list(hessian_of))
        elif jacobian_of is not None:
            expr = sp.Matrix(list(expr)).jacobian(sp.Matrix(list(jacobian_of)))
        fn = sp.lambdify(list(args), expr, modules="numpy", cse=True)
        if scalar:
            return lambda *values: float(fn(*values))
        return lambda *values: np.asarray(fn(*values), dtype=float)
    if scalar:
        return lambda *values: float(fn(*values)[0])
    return lambda *values: np.asarray(fn(*values), dtype=float)
