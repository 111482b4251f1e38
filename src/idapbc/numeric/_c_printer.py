"""The C99 printer of the statement IR (:mod:`idapbc.numeric._ir`): the third printer next to Python and LLVM.

:func:`c_expr` prints one expression tree as C that evaluates the operations of the tree in the tree's order, with
Python's semantics where C's differ, so the C export computes the numbers the Python route computes:

* ``a ** b`` is ``pow(a, b)`` (CPython's float power is libm's ``pow``), ``a % b`` is Python's float modulo
  (``fmod`` moved to the sign of ``b``), ``min``/``max`` keep Python's order (a later argument replaces the current
  one only when it compares less / greater, so a NaN argument propagates as it does in Python);
* ``and``/``or`` of comparisons are ``&&``/``||``; of other values they return an operand, as in Python;
* constants are printed with 17 significant digits (a C double literal that reads back to the same double).

The helpers the printed text calls (``idapbc_min``, ``idapbc_max``, ``idapbc_pymod``) are static functions the
caller puts before the code: :meth:`CExpr.helpers` lists the ones used.

:func:`c_lines` prints a law's straight-line statements (every name a ``double``); :func:`c_function` prints a
procedure read from Python source (:mod:`idapbc.numeric._pyfunc`: loops, integer indices, bools) as a ``static
void`` function, each name given the one C type of the values Python assigns to it (refused when it holds two).

Not expressible bit-for-bit with libm: ``math.hypot``, ``math.gamma`` and ``math.lgamma`` are CPython's own
implementations, not libm's, so C's ``hypot``/``tgamma``/``lgamma`` (printed for them, as the LLVM printer calls
them) may differ in the last bits; ``math.factorial`` has no C counterpart (:class:`Unsupported`).  Where Python
raises (division by zero, ``math.log`` of a negative number, an overflowing power) C returns an IEEE value.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

from idapbc.numeric._llvm import Unsupported

__all__ = ["CExpr", "c_double", "c_function", "c_lines", "c_literal"]

Tree = tuple[Any, ...]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RESERVED = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)

# math.<f> of the IR -> the libm function (C99 <math.h>)
_LIBM = {
    "acos": "acos",
    "acosh": "acosh",
    "asin": "asin",
    "asinh": "asinh",
    "atan": "atan",
    "atan2": "atan2",
    "atanh": "atanh",
    "ceil": "ceil",
    "cos": "cos",
    "cosh": "cosh",
    "erf": "erf",
    "erfc": "erfc",
    "exp": "exp",
    "expm1": "expm1",
    "floor": "floor",
    "gamma": "tgamma",
    "hypot": "hypot",
    "lgamma": "lgamma",
    "log": "log",
    "log10": "log10",
    "log1p": "log1p",
    "log2": "log2",
    "sin": "sin",
    "sinh": "sinh",
    "tan": "tan",
    "tanh": "tanh",
    "sqrt": "sqrt",
    "copysign": "copysign",
    "fmod": "fmod",
    "pow": "pow",
    "fabs": "fabs",
    "cbrt": "cbrt",
}
_ARITY2 = ("atan2", "hypot", "copysign", "fmod", "pow")
_TESTS = {"isnan": "isnan", "isinf": "isinf", "isfinite": "isfinite"}  # int-valued macros, printed as 0/1

HELPERS = {
    "idapbc_min": "static double idapbc_min(double a, double b)\n{\n    return (b < a) ? b : a;\n}",
    "idapbc_max": "static double idapbc_max(double a, double b)\n{\n    return (b > a) ? b : a;\n}",
    "idapbc_pymod": (
        "/* Python's float a % b: C's fmod moved to the sign of b (a zero takes the sign of b) */\n"
        "static double idapbc_pymod(double a, double b)\n{\n    double r = fmod(a, b);\n"
        "    if (r != 0.0) {\n        if ((r < 0.0) != (b < 0.0))\n            r += b;\n"
        "    } else {\n        r = copysign(0.0, b);\n    }\n    return r;\n}"
    ),
}

# C precedence levels (higher binds tighter); comparisons are one level here and never chained unparenthesized
_P_ATOM, _P_UNARY, _P_MUL, _P_ADD, _P_CMP, _P_AND, _P_OR, _P_COND = 10, 9, 8, 7, 6, 4, 3, 2
_LEVEL = {"+": _P_ADD, "-": _P_ADD, "*": _P_MUL, "/": _P_MUL}


def c_literal(value: float) -> str:
    """A C double literal that reads back to exactly ``value`` (the shortest repr; negative ones unparenthesised,
    for initialiser lists)."""
    v = float(value)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    text = repr(v)
    return text if any(c in text for c in ".en") else text + ".0"


def c_double(value: float) -> str:
    """:func:`c_literal`, parenthesised when negative (an operand inside an expression)."""
    text = c_literal(value)
    return f"({text})" if text.startswith("-") else text


def _is_boolean(t: Tree, names: frozenset[str] = frozenset()) -> bool:
    """Whether the tree's Python value is a bool (so C's 0/1 int is the same number); ``names`` hold bools."""
    kind = t[0]
    if kind == "c":
        return type(t[1]) is bool
    if kind == "n":
        return t[1] in names
    if kind == "cmp" or (kind == "u" and t[1] == "not"):
        return True
    if kind == "bool":
        return all(_is_boolean(a, names) for a in t[2])
    if kind == "ifx":
        return _is_boolean(t[2], names) and _is_boolean(t[3], names)
    if kind == "call":
        return t[1] in (f"math.{f}" for f in _TESTS)
    return False


class CExpr:
    """Prints IR expressions as C99, recording the helper functions the text calls."""

    def __init__(self) -> None:
        self.used: set[str] = set()
        self.booleans: frozenset[str] = frozenset()  # names holding a bool (the typed names of c_function)

    def helpers(self) -> list[str]:
        """The definitions of the helpers the printed text calls (in a fixed order)."""
        return [HELPERS[k] for k in HELPERS if k in self.used]

    def __call__(self, t: Tree) -> str:
        return self._c(t)[0]

    def test(self, t: Tree) -> str:
        """``t`` as a C condition with Python's truth value (a number is true when it is not zero; NaN is true)."""
        return self(t) if _is_boolean(t, self.booleans) else f"({self(t)}) != 0"

    def _paren(self, t: Tree, level: int) -> str:
        text, p = self._c(t)
        return text if p > level else f"({text})"

    def _c(self, t: Tree) -> tuple[str, int]:  # noqa: C901 - one dispatch over the node kinds
        kind = t[0]
        if kind == "c":
            v = t[1]
            if type(v) is bool:
                return ("1" if v else "0"), _P_ATOM
            if type(v) is int:
                if abs(v) > 2**53:  # Python's int arithmetic is exact; a double is not
                    raise Unsupported(f"the integer constant {v} has no exact C double")
                return c_double(float(v)), _P_ATOM
            if type(v) is float:
                return c_double(v), _P_ATOM
            raise Unsupported(f"no C for the constant {v!r}")
        if kind == "n":
            name = t[1]
            if not _IDENT.match(name) or name in _RESERVED:
                raise Unsupported(f"the name {name!r} is not a C identifier")
            return name, _P_ATOM
        if kind == "l":
            return f"{t[1]}[{int(t[2])}]", _P_ATOM
        if kind == "li":
            return f"{t[1]}[{self(t[2])}]", _P_ATOM
        if kind == "ci":  # an int literal of c_function's integer arithmetic
            return (str(t[1]) if t[1] >= 0 else f"({t[1]})"), _P_ATOM
        if kind == "u":
            if t[1] == "-":
                a, p = self._c(t[2])
                return "-" + (a if p > _P_UNARY and not a.startswith("-") else f"({a})"), _P_UNARY
            if t[1] == "not":
                if _is_boolean(t[2], self.booleans):
                    return "!" + self._paren(t[2], _P_UNARY), _P_UNARY
                return f"({self(t[2])}) == 0", _P_CMP
            raise Unsupported(f"no C for the unary {t[1]}")
        if kind == "b":
            op = t[1]
            if op in _LEVEL:  # left-associative in Python and in C: the right operand of one level is parenthesized
                level = _LEVEL[op]
                a, pa = self._c(t[2])
                b, pb = self._c(t[3])
                a = a if pa >= level else f"({a})"
                b = b if pb > level else f"({b})"
                return (f"{a}{op}{b}" if level == _P_MUL else f"{a} {op} {b}"), level
            if op == "**":
                return f"pow({self(t[2])}, {self(t[3])})", _P_ATOM
            if op == "%":
                self.used.add("idapbc_pymod")
                return f"idapbc_pymod({self(t[2])}, {self(t[3])})", _P_ATOM
            raise Unsupported(f"no C for the operator {op}")
        if kind == "cmp":
            if t[1] not in ("<", "<=", ">", ">=", "==", "!="):
                raise Unsupported(f"no C for the comparison {t[1]}")
            return f"{self._paren(t[2], _P_CMP)} {t[1]} {self._paren(t[3], _P_CMP)}", _P_CMP
        if kind == "bool":
            op = t[1]
            if op not in ("and", "or"):
                raise Unsupported(f"no C for the operator {op}")
            args = list(t[2])
            if all(_is_boolean(a, self.booleans) for a in args):
                level = _P_AND if op == "and" else _P_OR
                sym = " && " if op == "and" else " || "
                return sym.join(self._paren(a, level) for a in args), level
            # Python's value: `a and b` is a if a is false else b; `a or b` is a if a is true else b
            out = self(args[-1])
            for a in reversed(args[:-1]):
                x, test = self(a), self.test(a)
                out = f"({test}) ? ({out}) : ({x})" if op == "and" else f"({test}) ? ({x}) : ({out})"
            return out, _P_COND
        if kind == "ifx":
            return f"({self.test(t[1])}) ? ({self(t[2])}) : ({self(t[3])})", _P_COND
        if kind == "call":
            return self._call(t[1], t[2]), _P_ATOM
        raise Unsupported(f"no C for the expression {kind}")

    def _call(self, f: str, args: Sequence[Tree]) -> str:
        texts = [self(a) for a in args]
        if f in ("min", "max") and len(texts) >= 2:
            helper = f"idapbc_{f}"
            self.used.add(helper)
            out = texts[0]
            for x in texts[1:]:  # Python's min/max: left to right, a later argument replaces only when less/greater
                out = f"{helper}({out}, {x})"
            return out
        if f == "abs" and len(texts) == 1:
            return f"fabs({texts[0]})"
        if f == "float" and len(texts) == 1:
            return f"((double)({texts[0]}))"
        if f.startswith("math."):
            name = f[5:]
            if name in _TESTS and len(texts) == 1:
                return f"({_TESTS[name]}({texts[0]}) != 0)"
            if name in _LIBM and len(texts) == (2 if name in _ARITY2 else 1):
                return f"{_LIBM[name]}({', '.join(texts)})"
        raise Unsupported(f"no C (libm) counterpart of {f}")


def c_lines(body: Sequence[Tree], expr: CExpr, depth: int = 1) -> list[str]:
    """The C lines of a function body of IR statements (``=``, ``st``, ``if``, ``ret``), indented ``depth`` levels.

    A name assigned once, at the top level, is a ``const double``; one assigned again or inside an ``if`` is a
    ``double`` declared before its first assignment (Python's names live in the whole function, C's in a block)."""
    count: dict[str, int] = {}

    def visit(sts: Sequence[Tree], top: bool) -> None:
        for st in sts:
            if st[0] == "=":
                count[st[1]] = count.get(st[1], 0) + (1 if top else 2)
            elif st[0] == "if":
                visit(st[2], False)
                visit(st[3], False)

    visit(body, True)
    declared: set[str] = set()
    return _lines(body, expr, depth, count, declared)


def _assigned(sts: Sequence[Tree]) -> list[str]:
    out: list[str] = []
    for st in sts:
        if st[0] == "=":
            out.append(st[1])
        elif st[0] == "if":
            out += _assigned(st[2]) + _assigned(st[3])
    return out


def _lines(body: Sequence[Tree], expr: CExpr, depth: int, count: dict[str, int], declared: set[str]) -> list[str]:
    pad = "    " * depth
    out: list[str] = []
    for st in body:
        kind = st[0]
        if kind == "=":
            name = expr(("n", st[1]))
            value = expr(st[2])
            if name in declared:
                out.append(f"{pad}{name} = {value};")
            else:
                declared.add(name)
                out.append(f"{pad}{'const ' if count.get(name) == 1 else ''}double {name} = {value};")
        elif kind == "st":
            out.append(f"{pad}{st[1]}[{int(st[2])}] = {expr(st[3])};")
        elif kind == "if":
            for name in dict.fromkeys(_assigned(st[2]) + _assigned(st[3])):
                if name not in declared:
                    declared.add(expr(("n", name)))
                    out.append(f"{pad}double {name};")
            out.append(f"{pad}if ({expr.test(st[1])}) {{")
            out += _lines(st[2], expr, depth + 1, count, declared)
            if st[3]:
                out.append(f"{pad}}} else {{")
                out += _lines(st[3], expr, depth + 1, count, declared)
            out.append(f"{pad}}}")
        elif kind == "ret":
            out.append(f"{pad}return" + ("" if st[1] is None else f" {expr(st[1])}") + ";")
        else:
            raise Unsupported(f"no C for the statement {kind}")
    return out


# ---------------------------------------------------------------------------- procedures (loops, integers)
_NOT_A_LOCAL = frozenset({*_LIBM.values(), *_TESTS.values(), *HELPERS, "NAN", "INFINITY", "main"})
_ZERO = {"int": "0", "bool": "0", "double": "0.0"}


class _Types:
    """The C type of every name of a :class:`~idapbc.numeric._pyfunc.Function`: its parameters' (``double *`` or
    ``int``), ``int`` for a loop variable, and for every other name the one type of all the values assigned to it
    (``int``, ``double`` or ``bool``; a name that holds two kinds of value is refused, since C's variable has one)."""

    def __init__(self, fn: Any) -> None:
        self.where = fn.name
        self.kinds: dict[str, str | None] = dict(fn.params)
        self.values: dict[str, list[Tree]] = {}
        self.order: list[str] = []  # the locals, by first assignment
        self._collect(fn.body)
        for _ in range(len(self.values) + 1):  # each pass types at least one more name, or none is left
            changed = False
            for name, trees in self.values.items():
                if self.kinds.get(name) is None:
                    kinds = {k for k in (self.kind(t, strict=False) for t in trees) if k is not None}
                    if len(kinds) > 1:
                        raise Unsupported(f"{self.where}: {name!r} holds values of the types {sorted(kinds)} "
                                          "(a C variable has one type)")
                    if kinds:
                        self.kinds[name] = kinds.pop()
                        changed = True
            if not changed:
                break
        untyped = sorted(n for n in self.values if self.kinds.get(n) is None)
        if untyped:
            raise Unsupported(f"{self.where}: no type for {untyped} (each is only ever assigned from itself)")
        self._check(fn.body)

    def _local(self, name: str) -> None:
        if name not in self.values and name not in self.kinds:
            self.values[name] = []
            self.order.append(name)

    def _collect(self, body: Sequence[Tree]) -> None:
        for st in body:
            kind = st[0]
            if kind == "=":
                self._local(st[1])
                if st[1] in self.values:
                    self.values[st[1]].append(st[2])
            elif kind == "if":
                self._collect(st[2])
                self._collect(st[3])
            elif kind == "for":
                if st[1] in self.values and self.values[st[1]]:
                    raise Unsupported(f"{self.where}: the loop variable {st[1]!r} is also assigned")
                if st[1] not in self.kinds:
                    self.kinds[st[1]] = "int"
                    self.order.append(st[1])
                self._collect(st[5])

    def kind(self, t: Tree, strict: bool = True) -> str | None:  # noqa: C901 - one dispatch over the node kinds
        """``"int"``, ``"double"`` or ``"bool"``: the type of the value of ``t`` (None: not known yet)."""
        k = t[0]
        if k == "c":
            v = t[1]
            if type(v) is bool:
                return "bool"
            if type(v) is int:
                if abs(v) >= 2**31:
                    raise Unsupported(f"{self.where}: the integer {v} does not fit a C int")
                return "int"
            return "double"
        if k == "n":
            out = self.kinds.get(t[1])
            if out == "array":
                raise Unsupported(f"{self.where}: the array {t[1]!r} used as a number")
            if out is None and strict:
                raise Unsupported(f"{self.where}: {t[1]!r} is read but never assigned")
            return out
        if k in ("l", "li"):
            if k == "li" and self.kinds.get(t[1]) != "array":
                raise Unsupported(f"{self.where}: {t[1]!r} is not an array parameter")
            if k == "li" and strict and self.kind(t[2]) != "int":
                raise Unsupported(f"{self.where}: the index of {t[1]!r} is not an integer")
            return "double"
        if k == "u":
            a = self.kind(t[2], strict)
            if t[1] == "not":
                return "bool"
            if a == "bool":
                raise Unsupported(f"{self.where}: arithmetic on a bool")
            return a
        if k == "b":
            a, b = self.kind(t[2], strict), self.kind(t[3], strict)
            if "bool" in (a, b):
                raise Unsupported(f"{self.where}: arithmetic on a bool")
            if t[1] == "/":
                if a == b == "int":
                    raise Unsupported(f"{self.where}: a division of two integers (C truncates, Python does not)")
                return "double"
            if t[1] not in ("+", "-", "*"):
                raise Unsupported(f"{self.where}: the operator {t[1]} on integers or in a procedure")
            if "double" in (a, b):
                return "double"
            return None if None in (a, b) else "int"
        if k == "cmp":
            if "bool" in (self.kind(t[2], strict), self.kind(t[3], strict)):
                raise Unsupported(f"{self.where}: a comparison of a bool")
            return "bool"
        if k == "bool":
            kinds = {self.kind(a, strict) for a in t[2]} - {None}
            if kinds - {"bool"}:
                raise Unsupported(f"{self.where}: 'and'/'or' of numbers (Python returns an operand, not a bool)")
            return "bool"
        if k == "ifx":
            self.kind(t[1], strict)
            kinds = {self.kind(t[2], strict), self.kind(t[3], strict)} - {None}
            if len(kinds) > 1:
                raise Unsupported(f"{self.where}: 'x if c else y' with values of the types {sorted(kinds)}")
            return kinds.pop() if kinds else None
        if k == "call":
            kinds = {self.kind(a, strict) for a in t[2]}
            if t[1] in ("math.isfinite", "math.isnan", "math.isinf"):
                return "bool"
            if kinds - {"double", None}:
                raise Unsupported(f"{self.where}: {t[1]} of a value that is not a float")
            return "double"
        raise Unsupported(f"{self.where}: no C for the expression {k}")

    def _check(self, body: Sequence[Tree]) -> None:
        for st in body:
            kind = st[0]
            if kind == "=":
                if self.kind(st[2]) != self.kinds.get(st[1]):
                    raise Unsupported(f"{self.where}: {st[1]!r} ({self.kinds.get(st[1])}) is assigned a "
                                      f"{self.kind(st[2])}")
            elif kind == "sti":
                if self.kinds.get(st[1]) != "array":
                    raise Unsupported(f"{self.where}: {st[1]!r} is not an array parameter")
                if self.kind(st[2]) != "int":
                    raise Unsupported(f"{self.where}: the index of {st[1]!r} is not an integer")
                if self.kind(st[3]) == "bool":
                    raise Unsupported(f"{self.where}: a bool stored in the array {st[1]!r}")
            elif kind == "if":
                self.kind(st[1])
                self._check(st[2])
                self._check(st[3])
            elif kind == "for":
                if self.kind(st[2]) != "int" or self.kind(st[3]) != "int":
                    raise Unsupported(f"{self.where}: a range over values that are not integers")
                self._check(st[5])
            elif kind not in ("break", "ret"):
                raise Unsupported(f"{self.where}: no C for the statement {kind}")


def _int_literals(t: Any) -> Any:
    """``t`` with its int constants as C int literals (``("ci", v)``): a procedure's integer arithmetic."""
    if not isinstance(t, tuple) or not t:
        return t
    if t[0] == "c":
        return ("ci", t[1]) if type(t[1]) is int else t
    if t[0] in ("bool", "call"):
        return (t[0], t[1], tuple(_int_literals(a) for a in t[2]))
    return tuple(_int_literals(a) for a in t)


def c_function(fn: Any, expr: CExpr, name: str | None = None) -> list[str]:
    """The C99 lines of a procedure of :mod:`idapbc.numeric._pyfunc` (a ``static void`` function named ``name``,
    default the procedure's), printed with ``expr``.

    Every local is declared at the top with its type (:class:`_Types`; a bool is an ``int`` 0/1, each local starts
    at zero, which Python's code never reads: it assigns a name before reading it), the integers are C ints, and
    the statements are those of the IR: ``=``, ``sti``, ``if`` (an ``else`` holding one ``if`` is an ``else if``),
    ``for`` (``for (v = start; v < stop; ++v)``, ``>`` for a negative step), ``break`` and ``return``."""
    types = _Types(fn)
    params = []
    for p, k in fn.params:
        params.append(f"double *{expr(('n', p))}" if k == "array" else f"int {expr(('n', p))}")
    for n in [p for p, _ in fn.params] + types.order:
        if n in _NOT_A_LOCAL or n.startswith("idapbc_"):
            raise Unsupported(f"{fn.name}: the name {n!r} would hide a C function or macro; rename it")
    expr.booleans = frozenset(n for n, k in types.kinds.items() if k == "bool")
    try:
        out = [f"static void {name or fn.name}({', '.join(params)})", "{"]
        for n in types.order:
            k = types.kinds[n]
            assert k is not None
            out.append(f"    {'double' if k == 'double' else 'int'} {expr(('n', n))} = {_ZERO[k]};")
        out += _proc_lines(_int_literals(fn.body), expr, 1)
        out.append("}")
    finally:
        expr.booleans = frozenset()
    return out


def _proc_lines(body: Sequence[Tree], expr: CExpr, depth: int) -> list[str]:
    pad = "    " * depth
    out: list[str] = []
    for st in body:
        kind = st[0]
        if kind == "=":
            out.append(f"{pad}{st[1]} = {expr(st[2])};")
        elif kind == "sti":
            out.append(f"{pad}{st[1]}[{expr(st[2])}] = {expr(st[3])};")
        elif kind == "if":
            out.append(f"{pad}if ({expr.test(st[1])}) {{")
            out += _proc_lines(st[2], expr, depth + 1)
            other = st[3]
            while len(other) == 1 and other[0][0] == "if":
                out.append(f"{pad}}} else if ({expr.test(other[0][1])}) {{")
                out += _proc_lines(other[0][2], expr, depth + 1)
                other = other[0][3]
            if other:
                out.append(f"{pad}}} else {{")
                out += _proc_lines(other, expr, depth + 1)
            out.append(f"{pad}}}")
        elif kind == "for":
            var, start, stop, step, inner = st[1:]
            bound = expr._paren(stop, _P_CMP)
            test = f"{var} < {bound}" if step > 0 else f"{var} > {bound}"
            inc = {1: f"++{var}", -1: f"--{var}"}.get(step, f"{var} += {step}" if step > 0 else f"{var} -= {-step}")
            out.append(f"{pad}for ({var} = {expr(start)}; {test}; {inc}) {{")
            out += _proc_lines(inner, expr, depth + 1)
            out.append(f"{pad}}}")
        elif kind == "break":
            out.append(f"{pad}break;")
        elif kind == "ret":
            if st[1] is not None:
                raise Unsupported("a procedure returns no value")
            out.append(f"{pad}return;")
        else:
            raise Unsupported(f"no C for the statement {kind}")
    return out
