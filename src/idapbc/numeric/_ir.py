"""The statement IR of the generated closed loop, and its Python printer.

A generated function is a list of straight-line statements over scalar
values; every backend prints the same list:

* the Python printer (:func:`python_lines`): the module the SciPy route and
  ``Controller.evaluate`` execute;
* the LLVM printer (:mod:`idapbc.numeric._llvm`): machine code for the kernel,
  scalar and in lanes;
* the C printer (:mod:`idapbc.numeric._c_printer`): the law of the C export
  (``idapbc export --lang c``, and the FMU's).

Statements and expressions are plain tuples (so a module's IR is written next to
its Python text with :mod:`marshal` and read back without SymPy)::

    ("=", name, e)              name = e
    ("st", array, k, e)         array[k] = e
    ("if", e, body, orelse)     if e: body else: orelse  (tuples of statements)
    ("dist", array, ints)       dist(array, *ints): the tension distribution, in place
    ("ret", e or None)          return e

and, in procedures read from Python source (:mod:`idapbc.numeric._pyfunc`, the tension
distribution :func:`idapbc.model.distribute`; printed by the Python and C printers, not the
LLVM one: the kernel's distribution is numba's)::

    ("sti", array, i, e)        array[i] = e, the index i an (integer) expression
    ("for", v, start, stop, step, body)
                                for v in range(start, stop, step): body  (step a non-zero int)
    ("break",)                  break (out of the innermost for)

    ("c", value)                a constant (int, float or bool)
    ("n", name)                 a bound name or argument
    ("l", array, k)             array[k]
    ("li", array, i)            array[i], the index i an (integer) expression
    ("u", op, a)                -a, not a
    ("b", op, a, b)             a op b for op in + - * / ** %
    ("cmp", op, a, b)           a op b for op in < <= > >= == !=
    ("bool", op, (a, b, ...))   a and b ..., a or b ...
    ("ifx", test, a, b)         a if test else b
    ("call", f, (a, ...))       min, max, abs, float or math.<f>

A SymPy expression enters the IR through :func:`lower`, which builds the tree
Python itself parses from SymPy's Python printer's text (the printer of
:class:`~idapbc.numeric._program.Printer`): the order of every operation is the
order the Python route evaluates, so every backend computes the same numbers.
Constant subexpressions are folded as Python folds them (``1/2`` is ``0.5``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import sympy as sp
from sympy.printing.precedence import PRECEDENCE, precedence

from idapbc.numeric._llvm import Unsupported, fold_power

__all__ = ["Unsupported", "fold_power", "lower", "python_expr", "python_lines"]

Tree = tuple[Any, ...]


_FOLD = {"+": lambda x, y: x + y, "-": lambda x, y: x - y, "*": lambda x, y: x * y, "/": lambda x, y: x / y}
_MULTIPLICATIVE = ("*", "/")
_ADDITIVE = ("+", "-")


def _num(t: Tree) -> float | None:
    """The value of a numeric (not boolean) constant, else None."""
    if t[0] == "c" and type(t[1]) is not bool:
        return float(t[1])
    return None


def _bare(t: Tree) -> Tree:
    return t[1] if t[0] == "p" else t


def binop(op: str, a: Tree, b: Tree) -> Tree:
    """``a op b``, folded when both are numeric constants (as the old translator and Python's own evaluation of a
    constant subexpression do)."""
    x, y = _num(_bare(a)), _num(_bare(b))
    if x is not None and y is not None:
        try:
            if op in _FOLD:
                return ("c", _FOLD[op](x, y))
            if op == "**":
                return ("c", fold_power(x, y))
        except (ArithmeticError, ValueError):
            pass
    return ("b", op, a, b)


def neg(a: Tree) -> Tree:
    x = _num(_bare(a))
    if x is not None:
        return ("c", -x)
    return ("u", "-", a)


def _prefix_minus(t: Tree) -> Tree:
    """The tree Python parses from ``"-" + text(t)``: unary minus binds tighter than ``*`` and ``/`` (it goes to
    the leftmost operand of an unparenthesized product) and looser than ``**``."""
    if t[0] == "b" and t[1] in (*_MULTIPLICATIVE, *_ADDITIVE):
        return binop(t[1], _prefix_minus(t[2]), t[3])
    return neg(t)


def _join(left: Tree, op: str, right: Tree) -> Tree:
    """The tree of ``text(left) op text(right)``: an unparenthesized right operand of the same precedence
    re-associates to the left (Python's operators of one level are left-associative)."""
    group = _MULTIPLICATIVE if op in _MULTIPLICATIVE else _ADDITIVE
    if right[0] == "b" and right[1] in group:
        return binop(right[1], _join(left, op, right[2]), right[3])
    return binop(op, left, right)


def _chain(items: Sequence[Tree], op: str) -> Tree:
    out = items[0]
    for t in items[1:]:
        out = _join(out, op, t)
    return out


def _strip(t: Any) -> Any:
    """The tree without its parenthesis markers."""
    if not isinstance(t, tuple):
        return t
    if t and t[0] == "p":
        return _strip(t[1])
    if t and t[0] in ("bool", "call"):
        return (t[0], t[1], tuple(_strip(a) for a in t[2]))
    return tuple(_strip(a) if isinstance(a, tuple) else a for a in t)


_MATH = {"acos": "acos", "acosh": "acosh", "asin": "asin", "asinh": "asinh", "atan": "atan", "atan2": "atan2",
         "atanh": "atanh", "ceiling": "ceil", "cos": "cos", "cosh": "cosh", "erf": "erf", "erfc": "erfc", "exp": "exp",
         "expm1": "expm1", "floor": "floor", "gamma": "gamma", "hypot": "hypot", "loggamma": "lgamma", "log": "log",
         "log10": "log10", "log1p": "log1p", "log2": "log2", "sin": "sin", "sinh": "sinh", "tan": "tan"}
_BUILTIN = {"Abs": "abs", "Min": "min", "Max": "max"}
_CONSTANTS = {"Pi": math.pi, "Exp1": math.e}
_REL = {"==": "==", "!=": "!=", "<": "<", "<=": "<=", ">": ">", ">=": ">="}


# functions the printer prints through a rewrite to others (SymPy's CodePrinter: the rewrite's target, then the
# functions it also needs); a rewrite is taken when the printer prints all of them
_REWRITES: dict[str, tuple[str, tuple[str, ...]]] = {
    "cot": ("tan", ()), "csc": ("sin", ()), "sec": ("cos", ()), "acot": ("atan", ()), "acsc": ("asin", ()),
    "asec": ("acos", ()), "coth": ("exp", ()), "csch": ("exp", ()), "sech": ("exp", ()), "acoth": ("log", ()),
    "acsch": ("log", ()), "asech": ("log", ()), "catalan": ("gamma", ()), "fibonacci": ("sqrt", ()),
    "lucas": ("sqrt", ()), "beta": ("gamma", ()), "sinc": ("sin", ("Piecewise",)), "Mod": ("floor", ()),
    "factorial": ("gamma", ()), "factorial2": ("gamma", ("Piecewise",)), "subfactorial": ("uppergamma", ()),
    "RisingFactorial": ("gamma", ("Piecewise",)), "FallingFactorial": ("gamma", ("Piecewise",)),
    "binomial": ("gamma", ()), "frac": ("floor", ()), "Max": ("Piecewise", ()), "Min": ("Piecewise", ()),
    "Heaviside": ("Piecewise", ()), "erf2": ("erf", ()), "erfc": ("erf", ()), "Li": ("li", ()), "Ei": ("li", ()),
    "dirichlet_eta": ("zeta", ()), "riemann_xi": ("zeta", ("gamma",)), "SingularityFunction": ("Piecewise", ()),
}


def _positive(coeff: sp.Number, rest: sp.Expr) -> sp.Expr:
    """``coeff*rest`` for a positive number ``coeff`` and the factors ``rest`` of ``e.as_coeff_Mul()``, built as
    SymPy's printer builds it (``-e`` without its sign): not distributed over a sum, the number first."""
    if rest is sp.S.One:
        return coeff
    if coeff is sp.S.One:
        return rest
    if rest.is_Add:
        return sp.Mul(coeff, rest, evaluate=False)
    if rest.is_Mul:
        factors = list(rest.args)
        if factors[0].is_Number:
            factors[0] *= coeff
            if factors[0] == 1:
                factors.pop(0)
        else:
            factors.insert(0, coeff)
        return sp.Mul(*factors, evaluate=False)
    m = coeff * rest
    return sp.Mul(coeff, rest, evaluate=False) if m.is_Number and not rest.is_Number else m


class _Lowering:
    """SymPy -> IR tree, following :class:`~idapbc.numeric._program.Printer` construct by construct (the
    parenthesization rules of SymPy's ``StrPrinter``/``CodePrinter``/``PythonCodePrinter``)."""

    def __init__(self) -> None:
        from idapbc.numeric._program import Printer

        self.printer = Printer()
        self.memo: dict[sp.Basic, tuple[bool, Tree]] = {}

    def tree(self, e: sp.Basic) -> Tree:
        minus, body = self.signed(e)
        return _prefix_minus(body) if minus else body

    def paren(self, e: sp.Basic, level: float, strict: bool = False) -> Tree:
        """``printer.parenthesize(e, level, strict)``."""
        p = precedence(e)
        t = self.tree(e)
        return ("p", t) if (p < level or (not strict and p <= level)) else t

    def signed(self, e: sp.Basic) -> tuple[bool, Tree]:
        """``(text starts with '-', tree of the text after that sign)``."""
        done = self.memo.get(e)
        if done is None:
            done = self.memo[e] = self._signed(e)
        return done

    def _signed(self, e: Any) -> tuple[bool, Tree]:  # noqa: C901 - one dispatch over SymPy's node kinds
        if isinstance(e, bool):
            return False, ("c", e)
        if e is sp.true or e is sp.false:
            return False, ("c", bool(e))
        if e.is_Symbol:
            return False, ("n", e.name)
        if e.is_Integer:
            v = int(e)
            return v < 0, ("c", abs(v))
        if e.is_Float:
            v = float(e)
            return str(repr(v)).startswith("-"), ("c", abs(v) if not math.isnan(v) else v)
        if e.is_Rational:
            return e.p < 0, binop("/", ("c", abs(int(e.p))), ("c", int(e.q)))
        name = type(e).__name__
        if name in _CONSTANTS:
            return False, ("c", _CONSTANTS[name])
        if e.is_Add:
            return self.add(e)
        if e.is_Mul:
            return self.mul(e)
        if e.is_Pow:
            return False, self.power(e)
        if name == "tanh":
            arg = self.tree(e.args[0])
            if not self.printer.fast_tanh:
                return False, ("call", "math.tanh", (arg,))
            inner = ("call", "min", (binop("*", ("c", 2.0), ("p", arg)), ("c", 700.0)))
            den = ("p", binop("+", ("call", "math.exp", (inner,)), ("c", 1.0)))
            return False, ("p", binop("-", ("c", 1.0), binop("/", ("c", 2.0), den)))
        if name in _MATH:
            return False, ("call", f"math.{_MATH[name]}", tuple(self.tree(a) for a in e.args))
        if name in _BUILTIN:
            return False, ("call", _BUILTIN[name], tuple(self.tree(a) for a in e.args))
        if name == "sign":
            a = self.tree(e.args[0])
            return False, ("p", ("ifx", ("cmp", "==", a, ("c", 0)), ("c", 0.0),
                                 ("call", "math.copysign", (("c", 1), a))))
        if name == "Piecewise":
            return False, self.piecewise(e)
        if e.is_Relational and e.rel_op in _REL:
            return False, ("p", ("cmp", e.rel_op, self.tree(e.lhs), self.tree(e.rhs)))
        if name in ("And", "Or"):
            level = precedence(e)
            args = sorted(e.args, key=sp.default_sort_key)
            return False, ("bool", name.lower(), tuple(self.paren(a, level) for a in args))
        if name == "Not":
            return False, ("u", "not", self.paren(e.args[0], precedence(e)))
        if name == "Mod":
            level = precedence(e)
            return False, binop("%", *(self.paren(a, level) for a in e.args))
        if name == "ITE":
            return self.signed(e.rewrite(sp.Piecewise))
        if e.is_Function and getattr(self.printer, f"_print_{name}", None) is None:  # as the printer's _print_Function:
            pr = self.printer  # its table of known functions, else a rewrite to those
            known = pr.known_functions.get(name)
            if isinstance(known, str):
                return False, ("call", known, tuple(self.tree(a) for a in e.args))
            rewrite = _REWRITES.get(name)
            if rewrite is not None and all(self.can_print(f) for f in (rewrite[0], *rewrite[1])):
                return False, ("p", self.tree(e.rewrite(rewrite[0])))
        raise Unsupported(f"no IR for {name} ({e})")

    def can_print(self, name: str) -> bool:
        """The printer prints function ``name``: a known function or its own ``_print_<name>`` method."""
        return name in self.printer.known_functions or getattr(self.printer, f"_print_{name}", None) is not None

    def add(self, e: sp.Add) -> tuple[bool, Tree]:
        order = self.printer.order
        if order == "old":
            raise Unsupported("the printer's order 'old' (lower() follows the default order)")
        terms = list(e.args) if order == "none" else e.as_ordered_terms(order=order)
        level = precedence(e)
        parts: list[tuple[bool, Tree]] = []
        for term in terms:
            minus, body = self.signed(term)
            if term.is_Add:
                minus, body = False, self.tree(term)
            if precedence(term) < level or term.is_Add:
                body = ("p", body)
            parts.append((minus, body))
        first_minus, out = parts[0]
        for minus, body in parts[1:]:
            out = _join(out, "-" if minus else "+", body)
        return first_minus, out

    def mul(self, e: sp.Mul) -> tuple[bool, Tree]:
        level = precedence(e)
        c, rest = e.as_coeff_Mul()
        minus = bool(c < 0)
        if minus:
            e = _positive(-c, rest)
        args = e.as_ordered_factors() if self.printer.order not in ("old", "none") else sp.Mul.make_args(e)
        num: list[sp.Basic] = []
        den: list[sp.Basic] = []
        grouped: list[sp.Basic] = []
        for item in args:
            if item.is_commutative and item.is_Pow and item.exp.is_Rational and item.exp.is_negative:
                if item.exp != -1:
                    den.append(sp.Pow(item.base, -item.exp, evaluate=False))
                else:
                    if len(item.args[0].args) != 1 and isinstance(item.base, sp.Mul):
                        grouped.append(item)
                    den.append(sp.Pow(item.base, -item.exp))
            else:
                num.append(item)
        num = num or [sp.S.One]
        if len(num) == 1 and minus:
            top = [self.paren(num[0], 0.5 * (PRECEDENCE["Pow"] + PRECEDENCE["Mul"]))]
        else:
            top = [self.paren(x, level) for x in num]
        bottom = [self.paren(x, level) for x in den]
        for item in grouped:
            if item.base in den:
                k = den.index(item.base)
                bottom[k] = ("p", bottom[k])
        out = _chain(top, "*")
        if len(bottom) == 1:
            out = _join(out, "/", bottom[0])
        elif bottom:
            out = _join(out, "/", ("p", _chain(bottom, "*")))
        return minus, out

    def power(self, e: sp.Pow) -> Tree:
        base, ex = e.base, e.exp
        if ex == 2:  # Printer: (x*x)
            b = self.paren(base, PRECEDENCE["Mul"])
            return ("p", binop("*", b, b))
        level = precedence(e)
        if ex is sp.S.Half:
            return ("call", "math.sqrt", (self.tree(base),))
        if e.is_commutative:
            if -ex is sp.S.Half:
                return binop("/", ("c", 1), ("call", "math.sqrt", (self.tree(base),)))
            if ex is sp.S.NegativeOne:
                return binop("/", ("c", 1), self.paren(base, level, strict=False))
        b = self.paren(base, level, strict=False)
        x = self.paren(ex, level, strict=False)
        return binop("**", b, x)

    def piecewise(self, e: sp.Piecewise) -> Tree:
        pieces = [(self.tree(a.expr), a.cond) for a in e.args]
        if pieces[-1][1] is not sp.true:
            raise Unsupported("a Piecewise without a default (Python prints None)")
        out = ("p", pieces[-1][0])
        for value, cond in reversed(pieces[:-1]):
            out = ("ifx", ("p", self.tree(cond)), ("p", value), out)
        return ("p", out)


def lower(exprs: Iterable[Any]) -> list[Tree]:
    """The IR trees of SymPy expressions (one lowering: shared subexpressions are lowered once)."""
    low = _Lowering()
    return [_strip(low.tree(sp.sympify(e))) for e in exprs]


class Lowerer:
    """:func:`lower` one expression at a time, sharing the memo of subexpressions."""

    def __init__(self) -> None:
        self._low = _Lowering()

    def __call__(self, e: Any) -> Tree:
        return _strip(self._low.tree(sp.sympify(e)))


# ---------------------------------------------------------------------------- the Python printer
_PREC = {"or": 1, "and": 2, "not": 3, "cmp": 4, "+": 5, "-": 5, "*": 6, "/": 6, "%": 6, "neg": 7, "**": 8}


def _repr_const(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return repr(v)


def python_expr(t: Tree) -> str:
    """Python text that parses back to exactly ``t`` (parentheses where the precedence or associativity needs)."""
    return _py(t)[0]


def _py(t: Tree) -> tuple[str, int]:  # noqa: C901 - one dispatch over the node kinds
    kind = t[0]
    if kind == "c":
        v = t[1]
        text = _repr_const(v)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and (text.startswith("-") or v != v or v in (
                math.inf, -math.inf)):
            if v != v:
                return "math.nan", 9
            if v in (math.inf, -math.inf):
                return ("math.inf" if v > 0 else "(-math.inf)"), 9
            return f"({text})", 9
        return text, 9
    if kind == "n":
        return t[1], 9
    if kind == "l":
        return f"{t[1]}[{t[2]}]", 9
    if kind == "li":
        return f"{t[1]}[{python_expr(t[2])}]", 9
    if kind == "u":
        if t[1] == "-":
            a, p = _py(t[2])
            return "-" + (a if p > _PREC["neg"] else f"({a})"), _PREC["neg"]
        a, p = _py(t[2])
        return "not " + (a if p > _PREC["not"] else f"({a})"), _PREC["not"]
    if kind == "b":
        op, level = t[1], _PREC[t[1]]
        a, pa = _py(t[2])
        b, pb = _py(t[3])
        if op == "**":  # right-associative, and binds tighter than a unary minus on its left
            a = a if pa > level else f"({a})"
            b = b if pb >= _PREC["neg"] else f"({b})"
        else:
            a = a if pa >= level else f"({a})"
            b = b if pb > level else f"({b})"
        return f"{a}{op}{b}" if op in ("*", "/", "**") else f"{a} {op} {b}", level
    if kind == "cmp":
        a, pa = _py(t[2])
        b, pb = _py(t[3])
        level = _PREC["cmp"]
        return f"{a if pa > level else f'({a})'} {t[1]} {b if pb > level else f'({b})'}", level
    if kind == "bool":
        level = _PREC[t[1]]
        parts = []
        for v in t[2]:
            a, p = _py(v)
            parts.append(a if p > level else f"({a})")
        return f" {t[1]} ".join(parts), level
    if kind == "ifx":
        test, body, other = _py(t[1])[0], _py(t[2])[0], _py(t[3])[0]
        return f"(({body}) if ({test}) else ({other}))", 9
    if kind == "call":
        return f"{t[1]}({', '.join(_py(a)[0] for a in t[2])})", 9
    raise Unsupported(f"no Python for {kind}")


def python_lines(body: Sequence[Tree], depth: int = 1) -> list[str]:
    """The Python lines of a function body (indented ``depth`` levels)."""
    pad = "    " * depth
    out: list[str] = []
    for st in body:
        kind = st[0]
        if kind == "=":
            out.append(f"{pad}{st[1]} = {python_expr(st[2])}")
        elif kind == "st":
            out.append(f"{pad}{st[1]}[{st[2]}] = {python_expr(st[3])}")
        elif kind == "sti":
            out.append(f"{pad}{st[1]}[{python_expr(st[2])}] = {python_expr(st[3])}")
        elif kind == "for":
            bounds = ", ".join(python_expr(e) for e in st[2:4]) + ("" if st[4] == 1 else f", {st[4]}")
            out.append(f"{pad}for {st[1]} in range({bounds}):")
            out += python_lines(st[5], depth + 1) or [f"{pad}    pass"]
        elif kind == "break":
            out.append(f"{pad}break")
        elif kind == "if":
            out.append(f"{pad}if {python_expr(st[1])}:")
            out += python_lines(st[2], depth + 1) or [f"{pad}    pass"]
            if st[3]:
                out.append(f"{pad}else:")
                out += python_lines(st[3], depth + 1)
        elif kind == "dist":
            out.append(f"{pad}dist({st[1]}, {', '.join(str(k) for k in st[2])})")
        elif kind == "ret":
            out.append(f"{pad}return" + ("" if st[1] is None else f" {python_expr(st[1])}"))
        else:
            raise Unsupported(f"no Python for statement {kind}")
    return out
