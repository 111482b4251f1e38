"""Fast derivatives and numeric functions of SymPy expressions, through symengine.

SymPy's ``diff``, ``hessian`` and ``lambdify`` dominate the cost of building
large models and designs (the spidercam's Hessians of the four cable lengths
and their ``lambdify``); symengine does both far faster.  These
helpers take and return SymPy objects (or NumPy callables) and fall back to
SymPy for an expression symengine does not represent, so callers need not
know which library did the work.  Numbers are the same to rounding (the
operations are evaluated in another order), never different formulas.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sympy as sp

__all__ = ["fast_gradient", "fingerprint", "fast_hessian", "fast_jacobian", "from_symengine", "numpy_function", "rebuild_unevaluated", "rename_unevaluated",
           "to_symengine"]

# what symengine raises on an expression it cannot take (an unknown function, a Derivative, ...)
_FAILURES = (ImportError, TypeError, ValueError, RuntimeError, NotImplementedError, AttributeError, SyntaxError)


def rename_unevaluated(expr: Any, sub: Any) -> Any:
    """``expr.xreplace(sub)`` with the rebuilt nodes not re-evaluated (``evaluate=False`` passed to each
    constructor).

    SymPy's re-evaluation of every function node (assumption queries on ``cosh``, ``exp``, ...) is most of the
    cost of renaming a large expression.  The global ``with sympy.evaluate(False)`` context avoids it too, but
    SymPy clears its whole cache on entering and on leaving that context (``global_parameters.__setattr__``):
    code generation entered it ~500 times per model, and every assumption SymPy had derived was derived again.
    """
    expr = sp.sympify(expr)
    memo: dict[Any, Any] = {}

    def walk(e: Any) -> Any:
        done = memo.get(e)
        if done is not None:
            return done
        if e in sub:
            out = sub[e]
        elif not e.args:
            out = e
        else:
            args = tuple(walk(a) for a in e.args)
            out = e if all(a is b for a, b in zip(args, e.args, strict=True)) else rebuild_unevaluated(e, args)
        memo[e] = out
        return out

    return walk(expr)


def rebuild_unevaluated(node: Any, args: Sequence[Any]) -> Any:
    """``node.func(*args)`` not re-evaluated: ``evaluate=False`` where the class takes the keyword (a class without
    it, ExprCondPair, Tuple, ..., does not evaluate)."""
    try:
        return node.func(*args, evaluate=False)
    except TypeError:
        return node.func(*args)


_SE_FUNCTIONS = ("sin", "cos", "tan", "cot", "sec", "csc", "asin", "acos", "atan", "acot", "sinh", "cosh", "tanh",
                 "coth", "asinh", "acosh", "atanh", "log", "atan2", "sign", "floor", "ceiling", "erf", "erfc", "gamma",
                 "Abs", "Max", "Min")


def from_symengine(e: Any, names: Any, memo: dict[Any, Any] | None = None) -> sp.Expr:
    """A symengine expression as SymPy, its symbols named through ``names`` (name -> SymPy symbol; others get a
    plain SymPy symbol), numbers and sums, products, powers evaluated as ``e._sympy_()`` makes them, function
    nodes (``exp``, ``log``, ``cosh``, ...) not re-evaluated.

    ``_sympy_()`` evaluates every function node again, and SymPy's ``exp``/``log`` evaluation asks assumption
    questions of its argument (``Mod`` of the imaginary coefficient, ``is_nonnegative`` of ``cosh``), costly on a
    large model and needless: symengine's result is already canonical.  ``memo`` keeps the shared sub-expressions
    shared across calls.
    """
    memo = {} if memo is None else memo

    def walk(x: Any) -> Any:
        done = memo.get(x)
        if done is not None:
            return done
        kind = type(x).__name__
        if x.is_Symbol:
            out = names.get(x.name) or sp.Symbol(x.name)
        elif x.is_Integer:
            out = sp.Integer(int(x))
        elif x.is_Rational:
            num, den = x.get_num_den()
            out = sp.Rational(int(num), int(den))
        elif kind == "RealDouble":
            out = sp.Float(float(x))
        elif kind == "Add":
            out = sp.Add(*(walk(a) for a in x.args))
        elif kind == "Mul":
            out = sp.Mul(*(walk(a) for a in x.args))
        elif kind == "Pow":
            base, ex = x.args
            out = sp.exp(walk(ex), evaluate=False) if type(base).__name__ == "Exp1" else sp.Pow(walk(base), walk(ex))
        elif kind in _SE_FUNCTIONS and x.args:
            args = [walk(a) for a in x.args]
            # SymPy moves a minus sign out of an even or odd function's argument (cosh(-a) -> cosh(a)); the same
            # form as _sympy_() gives, so generated code does not change with the route
            evaluate = len(args) == 1 and args[0].could_extract_minus_sign()
            out = getattr(sp, kind)(*args, evaluate=evaluate)
        else:  # anything else (constants, Piecewise, ...): symengine's own conversion, renamed
            y = x._sympy_()
            out = rename_unevaluated(y, {s: names[s.name] for s in y.free_symbols if s.name in names})
        memo[x] = out
        return out

    return walk(e)


def to_symengine(exprs: Sequence[Any]) -> tuple[list[Any], dict[str, sp.Symbol]]:
    """``(symengine expressions, name -> SymPy symbol)``; ``TypeError`` when two symbols share a name (symengine
    keys symbols by name only, and drops their assumptions)."""
    import symengine as se

    own: dict[str, sp.Symbol] = {}
    out = []
    for e in exprs:
        e = sp.sympify(e)
        dummies = {}
        for s in e.free_symbols:
            if own.setdefault(s.name, s) != s:
                raise TypeError(f"two symbols named {s.name!r}")
            if isinstance(s, sp.Dummy):
                dummies[s] = sp.Symbol(s.name)
        # a Dummy would become a symengine Dummy hashed by its index, and SymPy draws the indices' base at random
        # per process: sums' term order, the common subexpressions and so the rounding of every program built on
        # them would change between processes and between two builds in one process (issue 25).  By name instead
        # (unique among these expressions: checked above; from_symengine maps the name back to the Dummy).
        out.append(se.sympify(rename_unevaluated(e, dummies) if dummies else e))
    return out, own


def _back(exprs: Sequence[Any], own: dict[str, sp.Symbol]) -> list[sp.Expr]:
    """symengine -> SymPy, with the caller's symbols (and their assumptions) restored."""
    out = []
    for e in exprs:
        x = e._sympy_()
        if x.has(sp.Derivative, sp.Subs):  # an unevaluated derivative: not symengine's business
            raise TypeError("unevaluated derivative")
        # renaming leaves the (evaluated) result evaluated
        out.append(rename_unevaluated(x, {s: own[s.name] for s in x.free_symbols if s.name in own}))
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
    matrix's shape.  symengine's ``Lambdify`` (no code printing: much faster to build than SymPy's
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


def fingerprint(obj: Any) -> str:
    """A stable digest of a SymPy object (or tuple, list, dict, NumPy array, None, number, function by its name):
    its tree, with symbols by name and given assumptions and numbers exactly, hashed node by node (shared subtrees
    once): much faster than ``srepr`` on large
    models, and independent of the process's history (a pickle is not: a symbol pickles its cache of derived
    assumptions)."""
    memo: dict[int, tuple[Any, bytes]] = {}  # by id, the object kept alive (a freed temporary's id is reused)

    def digest(e: Any) -> bytes:
        key = id(e)
        if key in memo:
            return memo[key][1]
        if e is None or isinstance(e, (bool, int, str)):
            text = repr(e).encode()
        elif isinstance(e, float):
            text = float.hex(e).encode()
        elif isinstance(e, (tuple, list)):
            text = b"(" + b",".join(digest(a) for a in e) + b")"
        elif isinstance(e, dict):
            text = b"{" + b",".join(digest(k) + b":" + digest(v) for k, v in sorted(e.items(), key=lambda kv: str(kv[0]))) + b"}"
        elif isinstance(e, np.ndarray):
            text = f"Z{e.dtype}{e.shape}".encode() + np.ascontiguousarray(e).tobytes()
        elif isinstance(e, functools.partial):
            text = b"P" + digest(e.func) + digest(e.args) + digest(dict(e.keywords))
        elif isinstance(e, sp.MatrixBase):
            text = f"M{e.shape}".encode() + b"".join(digest(a) for a in e)
        elif isinstance(e, sp.Symbol):
            text = f"S{type(e).__name__}:{e.name}:{sorted(e.assumptions0.items())}".encode()
        elif isinstance(e, sp.Float):
            text = f"F{e._mpf_}".encode()
        elif isinstance(e, sp.Rational):
            text = f"Q{e.p}/{e.q}".encode()
        elif isinstance(e, sp.Basic) and not e.args:
            text = f"A{type(e).__name__}:{sp.srepr(e)}".encode()
        elif isinstance(e, sp.Basic):
            text = f"N{type(e).__name__}(".encode() + b",".join(digest(a) for a in e.args) + b")"
        elif dataclasses.is_dataclass(e) and not isinstance(e, type):
            text = f"D{type(e).__module__}.{type(e).__qualname__}".encode() + b",".join(
                digest(f.name) + b"=" + digest(getattr(e, f.name)) for f in dataclasses.fields(e))
        elif callable(e) and hasattr(e, "__qualname__"):
            text = f"C{getattr(e, '__module__', '')}.{e.__qualname__}".encode()  # by name: its source is keyed by the caller
        else:
            text = f"O{type(e).__name__}:{e!r}".encode()
        out = hashlib.sha256(text).digest()
        memo[key] = (e, out)
        return out

    return digest(obj).hex()
