"""A whitelist parser for expressions written in user files.

Text is parsed with :func:`ast.parse` (a parser, nothing is executed) and the
syntax tree is translated node by node into SymPy: numbers, the declared
symbols, ``+ - * / **``, unary minus, parentheses and the named elementary
functions below.  Everything else (attribute access, calls of other names,
subscripts, comparisons, strings, lambdas, ...) is an :class:`ExpressionError`
that names the file, the key, the offending text and its position.
``eval`` and ``sympify`` are never applied to the raw text.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Iterable, Mapping

import sympy as sp

from idapbc.errors import IdapbcError

__all__ = ["FUNCTIONS", "ExpressionError", "parse_expression", "parse_matrix"]


class ExpressionError(IdapbcError):
    """A user expression is not a formula of the allowed form."""


FUNCTIONS: dict[str, object] = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
    "atan2": sp.atan2, "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh, "exp": sp.exp, "log": sp.log,
    "ln": sp.log, "sqrt": sp.sqrt, "abs": sp.Abs, "sign": sp.sign, "sec": sp.sec, "csc": sp.csc, "cot": sp.cot,
}
_CONSTANTS = {"pi": sp.pi, "E": sp.E}
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}


def _number(value: float | int) -> sp.Expr:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError
    if isinstance(value, int):
        return sp.Integer(value)
    if not math.isfinite(value):
        raise ValueError
    return sp.Float(value)


def parse_expression(text: str | float | int, symbols: Mapping[str, sp.Symbol] | Iterable[sp.Symbol], *,
                     where: str = "expression") -> sp.Expr:
    """Parse ``text`` into a SymPy expression over the declared ``symbols``.

    Parameters
    ----------
    text : str or number
    symbols : mapping name -> Symbol, or Symbols
        The only names allowed besides the functions in :data:`FUNCTIONS` and
        the constants ``pi`` and ``E``.
    where : str
        Location used in error messages, e.g. ``"robot.toml: M[0][1]"``.

    Examples
    --------
    >>> q, m = sp.symbols("q m", real=True)
    >>> parse_expression("m*9.81*(1 - cos(q))", [q, m])
    9.81*m*(1 - cos(q))
    """
    table = dict(symbols) if isinstance(symbols, Mapping) else {s.name: s for s in symbols}
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        try:
            return _number(text)
        except (TypeError, ValueError):
            raise ExpressionError(f"{where}: {text!r} is not a finite number") from None
    if not isinstance(text, str):
        raise ExpressionError(f"{where}: expected a formula (string) or a number, got {type(text).__name__} {text!r}")
    if not text.strip():
        raise ExpressionError(f"{where}: empty expression")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        col = (exc.offset or 1) - 1
        raise ExpressionError(f"{where}: {text!r} is not a formula: syntax error at position {col} ({exc.msg})") from None

    src = text.strip()

    def fail(node: ast.AST, why: str) -> ExpressionError:
        col = getattr(node, "col_offset", 0)
        end = getattr(node, "end_col_offset", col + 1) or col + 1
        return ExpressionError(f"{where}: {why}: {src[col:end]!r} at position {col} in {src!r}")

    def walk(node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant):
            try:
                return _number(node.value)
            except (TypeError, ValueError):
                raise fail(node, "only finite numbers are allowed as constants") from None
        if isinstance(node, ast.Name):
            if node.id in table:
                return table[node.id]
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            raise fail(node, f"unknown name (declared: {sorted(table)}; constants: pi, E)")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            val = walk(node.operand)
            return -val if isinstance(node.op, ast.USub) else val
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise fail(node, f"only the functions {sorted(FUNCTIONS)} may be called")
            if node.keywords or not node.args:
                raise fail(node, "functions take positional arguments only")
            return FUNCTIONS[node.func.id](*[walk(a) for a in node.args])  # type: ignore[operator]
        raise fail(node, f"{type(node).__name__} is not allowed in a formula (numbers, names, + - * / **, parentheses, functions)")

    return walk(tree)


def parse_matrix(rows: object, symbols: Mapping[str, sp.Symbol] | Iterable[sp.Symbol], *, where: str = "matrix") -> sp.Matrix:
    """Parse a list of lists (or a list, as a column) of formulas."""
    table = dict(symbols) if isinstance(symbols, Mapping) else {s.name: s for s in symbols}
    if not isinstance(rows, list) or not rows:
        raise ExpressionError(f"{where}: expected a non-empty list of rows, got {rows!r}")
    if all(isinstance(r, list) for r in rows):
        width = {len(r) for r in rows}  # type: ignore[arg-type]
        if len(width) != 1:
            raise ExpressionError(f"{where}: rows have different lengths {sorted(width)}")
        return sp.Matrix([[parse_expression(v, table, where=f"{where}[{i}][{j}]") for j, v in enumerate(r)]  # type: ignore[arg-type]
                          for i, r in enumerate(rows)])
    return sp.Matrix([parse_expression(v, table, where=f"{where}[{i}]") for i, v in enumerate(rows)])
