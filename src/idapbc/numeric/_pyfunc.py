"""A plain-Python numeric procedure read into the statement IR (:mod:`idapbc.numeric._ir`), so that one source
serves Python, numba and the C printer: the tension distribution (:func:`idapbc.model.distribute`) is run as
Python, compiled by numba for the kernel, and printed as C by the export from what this module reads.

:func:`function_ir` parses the function's own source (:func:`inspect.getsource`, then :mod:`ast`: the text is
never executed) and accepts only this subset, everything else raising :class:`Unsupported` with the line and the
construct:

* positional parameters, each a ``double`` array (the names in ``arrays``) or an integer;
* statements: ``name = e``, ``a[i] = e``, ``name op= e``, ``a[i] op= e`` (``op`` one of ``+ - * /``),
  ``if``/``elif``/``else``, ``for v in range(...)`` (one to three arguments, the step a non-zero integer literal,
  no ``else``), ``break``, ``return`` (no value), ``pass`` and a docstring;
* expressions: int, float and bool literals, names, ``a[i]`` of an array parameter, ``+ - * /``, unary ``-``,
  one comparison (``< <= > >= == !=``), ``and``/``or``/``not``, ``x if c else y``, ``min``/``max``/``abs``,
  ``math.isfinite``/``isnan``/``isinf``/``sqrt``/``copysign``, the constants ``math.nan``/``inf``/``pi``/``e``
  and module-level number constants (inlined by value: ``_PIVOT``, ``W_MARGIN``).

A loop variable is read only inside its loop and never assigned there, and the names its range reads are not
assigned in the loop, so C's ``for`` (which evaluates its bound every time, and leaves the variable one step past
the end) runs the iterations Python's ``range`` does.  ``x op= e`` is ``x = x op e`` (the same IEEE operation).
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap
import types
from collections.abc import Sequence
from typing import Any, NamedTuple

from idapbc.numeric._llvm import Unsupported

__all__ = ["Function", "function_ir"]

Tree = tuple[Any, ...]

_BINOP = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_CMPOP = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
_BUILTINS = ("min", "max", "abs")
_MATH_CALLS = ("isfinite", "isnan", "isinf", "sqrt", "copysign")
_MATH_CONSTANTS = {"nan": math.nan, "inf": math.inf, "pi": math.pi, "e": math.e}


class Function(NamedTuple):
    """A procedure in the statement IR: its name, its parameters ``(name, "array" | "int")`` and its body."""

    name: str
    params: tuple[tuple[str, str], ...]
    body: tuple[Tree, ...]


def function_ir(fn: types.FunctionType, arrays: Sequence[str]) -> Function:
    """The statement IR of ``fn`` (module docstring), its parameters named in ``arrays`` being ``double`` arrays
    and the others integers.  Raises :class:`Unsupported` naming the line and construct outside the subset."""
    return _Reader(fn, tuple(arrays)).read()


def _stored(nodes: Sequence[ast.stmt]) -> set[str]:
    """The names the statements assign (targets of assignments and loops)."""
    out: set[str] = set()
    for node in nodes:
        for sub in ast.walk(node):
            if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Store):
                out.add(sub.id)
    return out


class _Reader:
    def __init__(self, fn: types.FunctionType, arrays: tuple[str, ...]) -> None:
        if not isinstance(fn, types.FunctionType):
            raise Unsupported(f"{fn!r} is not a Python function")
        self.fn, self.arrays = fn, arrays
        self.where = f"{fn.__module__}.{fn.__qualname__}"
        try:
            source, self.first = inspect.getsourcelines(fn)
        except (OSError, TypeError) as exc:
            raise Unsupported(f"{self.where}: its source is not available ({exc})") from exc
        tree = ast.parse(textwrap.dedent("".join(source)))
        node = tree.body[0] if tree.body else None
        if not isinstance(node, ast.FunctionDef) or node.name != fn.__name__:
            raise Unsupported(f"{self.where}: its source is not one plain 'def' (a lambda or a decorated function?)")
        self.node = node
        self.loop_names: set[str] = set()
        self.active: list[str] = []

    def fail(self, node: ast.AST, what: str) -> Unsupported:
        line = self.first + getattr(node, "lineno", 1) - 1
        return Unsupported(
            f"{self.where}, line {line}: {what} is outside the subset printed as C "
            "(idapbc.numeric._pyfunc lists it); write it with the constructs listed there"
        )

    def read(self) -> Function:
        node = self.node
        a = node.args
        if node.decorator_list or a.vararg or a.kwarg or a.kwonlyargs or a.defaults or a.posonlyargs:
            raise self.fail(node, "a decorator, default, keyword-only, positional-only or variadic parameter")
        params = tuple((p.arg, "array" if p.arg in self.arrays else "int") for p in a.args)
        missing = set(self.arrays) - {p for p, _ in params}
        if missing:
            raise Unsupported(f"{self.where}: no parameter named {sorted(missing)}")
        self.params = {p for p, _ in params}
        self.locals = _stored(node.body) | self.params
        for sub in ast.walk(node):
            if isinstance(sub, ast.For) and isinstance(sub.target, ast.Name):
                self.loop_names.add(sub.target.id)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            body = body[1:]
        return Function(node.name, params, self.block(body))

    # ------------------------------------------------------------------ statements
    def block(self, nodes: Sequence[ast.stmt]) -> tuple[Tree, ...]:
        out: list[Tree] = []
        for st in nodes:
            out += self.statement(st)
        return tuple(out)

    def target(self, node: ast.expr, what: str) -> None:
        if isinstance(node, ast.Name):
            if node.id in self.loop_names:
                raise self.fail(node, f"assigning the loop variable {node.id!r} outside its 'for'")
            if node.id in self.arrays:
                raise self.fail(node, f"assigning the array parameter {node.id!r}")
        elif not (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id in self.arrays):
            raise self.fail(node, f"{what} to {ast.unparse(node)!r} (only a name or an element of an array parameter)")

    def statement(self, st: ast.stmt) -> list[Tree]:  # noqa: C901 - one dispatch over the statement kinds
        if isinstance(st, ast.Assign):
            if len(st.targets) != 1:
                raise self.fail(st, "a chained assignment")
            tgt = st.targets[0]
            self.target(tgt, "an assignment")
            value = self.expr(st.value)
            if isinstance(tgt, ast.Name):
                return [("=", tgt.id, value)]
            return [("sti", tgt.value.id, self.index(tgt), value)]  # type: ignore[attr-defined]
        if isinstance(st, ast.AugAssign):
            op = _BINOP.get(type(st.op))
            if op is None:
                raise self.fail(st, f"the augmented operator {type(st.op).__name__}")
            self.target(st.target, "an augmented assignment")
            value = self.expr(st.value)
            if isinstance(st.target, ast.Name):
                return [("=", st.target.id, ("b", op, self.name(st.target.id, st), value))]
            arr, idx = st.target.value.id, self.index(st.target)  # type: ignore[attr-defined]
            return [("sti", arr, idx, ("b", op, ("li", arr, idx), value))]
        if isinstance(st, ast.If):
            return [("if", self.expr(st.test), self.block(st.body), self.block(st.orelse))]
        if isinstance(st, ast.For):
            return [self.loop(st)]
        if isinstance(st, ast.Break):
            return [("break",)]
        if isinstance(st, ast.Return):
            if st.value is not None:
                raise self.fail(st, "a return with a value (the procedure writes its results into an array)")
            return [("ret", None)]
        if isinstance(st, ast.Pass):
            return []
        raise self.fail(st, f"the statement {type(st).__name__} ({ast.unparse(st).splitlines()[0]!r})")

    def loop(self, st: ast.For) -> Tree:
        if st.orelse:
            raise self.fail(st, "a 'for ... else'")
        it = st.iter
        if not (
            isinstance(st.target, ast.Name)
            and isinstance(it, ast.Call)
            and isinstance(it.func, ast.Name)
            and it.func.id == "range"
            and "range" not in self.locals
            and not it.keywords
            and 1 <= len(it.args) <= 3
        ):
            raise self.fail(st, f"the loop 'for {ast.unparse(st.target)} in {ast.unparse(it)}' (only over range(...))")
        var = st.target.id
        if var in self.active:
            raise self.fail(st, f"a loop over {var!r} inside a loop over {var!r}")
        if var in self.params or var in self.arrays:
            raise self.fail(st, f"the parameter {var!r} as a loop variable")
        args = [self.expr(a) for a in it.args]
        step = 1
        if len(args) == 3:
            if not (args[2][0] == "c" and type(args[2][1]) is int and args[2][1] != 0):
                raise self.fail(st, "a range step that is not a non-zero integer literal")
            step = args[2][1]
        start, stop = (("c", 0), args[0]) if len(args) == 1 else (args[0], args[1])
        read = {n.id for a in it.args[:2] for n in ast.walk(a) if isinstance(n, ast.Name)}
        clash = sorted(read & _stored(st.body))
        if clash:
            raise self.fail(st, f"a loop whose body assigns {clash}, which its range reads")
        self.active.append(var)
        try:
            body = self.block(st.body)
        finally:
            self.active.pop()
        return ("for", var, start, stop, step, body)

    # ------------------------------------------------------------------ expressions
    def index(self, node: ast.Subscript) -> Tree:
        if isinstance(node.slice, (ast.Slice, ast.Tuple)):
            raise self.fail(node, f"the subscript {ast.unparse(node)!r} (one integer index only)")
        return self.expr(node.slice)

    def name(self, name: str, node: ast.AST) -> Tree:
        if name in self.loop_names and name not in self.active:
            raise self.fail(node, f"reading the loop variable {name!r} outside its loop")
        if name in self.arrays:
            raise self.fail(node, f"the array {name!r} as a value (only its elements)")
        return ("n", name)

    def expr(self, node: ast.expr) -> Tree:  # noqa: C901 - one dispatch over the expression kinds
        if isinstance(node, ast.Constant):
            v = node.value
            if type(v) in (int, float, bool):
                return ("c", v)
            raise self.fail(node, f"the constant {v!r}")
        if isinstance(node, ast.Name):
            if node.id in self.locals:
                return self.name(node.id, node)
            value = self.fn.__globals__.get(node.id)
            if type(value) in (int, float):  # a module constant, by value (bool excluded)
                return ("c", value)
            raise self.fail(node, f"the global name {node.id!r} (only module-level number constants)")
        if isinstance(node, ast.Attribute):
            if self.is_math(node.value) and node.attr in _MATH_CONSTANTS:
                return ("c", _MATH_CONSTANTS[node.attr])
            raise self.fail(node, f"the attribute {ast.unparse(node)!r}")
        if isinstance(node, ast.Subscript):
            if isinstance(node.value, ast.Name) and node.value.id in self.arrays:
                return ("li", node.value.id, self.index(node))
            raise self.fail(node, f"the subscript {ast.unparse(node)!r} (only elements of an array parameter)")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                a = self.expr(node.operand)
                if a[0] == "c" and type(a[1]) in (int, float):  # Python folds -<literal> into a constant
                    return ("c", -a[1])
                return ("u", "-", a)
            if isinstance(node.op, ast.Not):
                return ("u", "not", self.expr(node.operand))
            raise self.fail(node, f"the unary operator {type(node.op).__name__}")
        if isinstance(node, ast.BinOp):
            op = _BINOP.get(type(node.op))
            if op is None:
                raise self.fail(node, f"the operator {type(node.op).__name__}")
            return ("b", op, self.expr(node.left), self.expr(node.right))
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1 or type(node.ops[0]) not in _CMPOP:
                raise self.fail(node, f"the comparison {ast.unparse(node)!r} (one of < <= > >= == !=, not chained)")
            return ("cmp", _CMPOP[type(node.ops[0])], self.expr(node.left), self.expr(node.comparators[0]))
        if isinstance(node, ast.BoolOp):
            return ("bool", "and" if isinstance(node.op, ast.And) else "or", tuple(self.expr(v) for v in node.values))
        if isinstance(node, ast.IfExp):
            return ("ifx", self.expr(node.test), self.expr(node.body), self.expr(node.orelse))
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(node, f"the expression {type(node).__name__} ({ast.unparse(node)!r})")

    def is_math(self, node: ast.expr) -> bool:
        return isinstance(node, ast.Name) and node.id not in self.locals and self.fn.__globals__.get(node.id) is math

    def call(self, node: ast.Call) -> Tree:
        f = node.func
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(node, "a call with keyword or starred arguments")
        args = tuple(self.expr(a) for a in node.args)
        if isinstance(f, ast.Name) and f.id in _BUILTINS and f.id not in self.locals and f.id not in self.fn.__globals__:
            if (f.id == "abs") != (len(args) < 2) or not args:
                raise self.fail(node, f"{f.id} with {len(args)} arguments")
            return ("call", f.id, args)
        if isinstance(f, ast.Attribute) and self.is_math(f.value) and f.attr in _MATH_CALLS:
            if len(args) != (2 if f.attr == "copysign" else 1):
                raise self.fail(node, f"math.{f.attr} with {len(args)} arguments")
            return ("call", f"math.{f.attr}", args)
        raise self.fail(node, f"the call {ast.unparse(node)!r}")
