"""Deciding that a symbolic expression is identically zero.

The certificate of a design rests on residuals that must vanish identically.
:func:`prove_zero` tries, cheapest first:

1. ``expand`` (exact cancellation);
2. an algebraic reduction: every ``sin(u)``, ``cos(u)`` becomes a pair of
   symbols ``s, c`` with the relation ``s**2 + c**2 - 1``; every square root
   ``sqrt(b)`` becomes a symbol ``r`` with ``r**2 - b``; every other
   transcendental sub-expression (``tanh(...)``, ``exp(...)``, ...) becomes an
   opaque symbol.  The numerator is then reduced modulo these relations, which
   form a Groebner basis (their leading monomials are pairwise coprime in the
   chosen lex order).  A zero remainder proves the expression zero wherever it
   is defined; the relations are true identities, so the proof is sound;
3. ``sympy.simplify`` within the remaining time budget.

Only a proof is reported as ``"zero"``; anything else is ``"unknown"`` with
the reason, never ``"zero"`` by default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import sympy as sp

from idapbc.expr._timeout import BudgetExceeded, time_limit

__all__ = ["ZeroProof", "prove_zero"]


@dataclass(frozen=True)
class ZeroProof:
    """Outcome of :func:`prove_zero`.

    ``status`` is ``"zero"`` (proved) or ``"unknown"``; ``method`` names the
    step that proved it or why none did; ``budget_exceeded`` is true when the
    time budget cut the attempt short.
    """

    status: str
    method: str
    budget_exceeded: bool = False

    @property
    def proved(self) -> bool:
        return self.status == "zero"


def _algebraize(expr: sp.Expr) -> tuple[sp.Expr, list[sp.Expr], list[sp.Symbol]]:
    """Replace trig functions, square roots and other transcendental atoms.

    Returns the rational expression in new symbols, the polynomial relations
    and the generators in the lex order that makes the relations a Groebner
    basis (roots first, outermost first; then sines; then the rest).
    """
    counter = [0]

    def fresh(prefix: str) -> sp.Symbol:
        counter[0] += 1
        return sp.Dummy(f"{prefix}{counter[0]}")

    trig: dict[sp.Expr, tuple[sp.Symbol, sp.Symbol]] = {}
    roots: dict[sp.Expr, sp.Symbol] = {}
    opaque: dict[sp.Expr, sp.Symbol] = {}
    root_rel: list[tuple[sp.Symbol, sp.Expr]] = []

    def walk(e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        if isinstance(e, (sp.sin, sp.cos)):
            arg = walk(e.args[0])
            if arg not in trig:
                trig[arg] = (fresh("s"), fresh("c"))
            s, c = trig[arg]
            return s if isinstance(e, sp.sin) else c
        if isinstance(e, sp.Pow):
            base, ex = e.args
            if ex.is_Rational and not ex.is_Integer and ex.q == 2 and base.is_Rational and base > 0:
                # sqrt(p/q) = sqrt(p q)/q, and sqrt of an integer = product of sqrt(prime): one root per prime,
                # so that sqrt(55) = sqrt(5) sqrt(11) is known to the reduction
                n, out_ = base.p * base.q, sp.Rational(1, base.q)
                for prime, mult in sp.factorint(n).items():
                    out_ *= sp.Integer(prime) ** (mult // 2)
                    if mult % 2:
                        key = sp.Integer(prime)
                        if key not in roots:
                            r = fresh("r")
                            roots[key] = r
                            root_rel.append((r, key))
                        out_ *= roots[key]
                return out_**ex.p
            if ex.is_Rational and not ex.is_Integer and ex.q == 2:
                b = walk(base)
                if b not in roots:
                    r = fresh("r")
                    roots[b] = r
                    root_rel.append((r, b))
                return roots[b] ** ex.p
            if ex.is_Integer:
                return walk(base) ** ex
        if isinstance(e, (sp.Add, sp.Mul)):
            return e.func(*[walk(a) for a in e.args])
        if isinstance(e, sp.Pow):
            new = sp.Pow(walk(e.args[0]), walk(e.args[1]))
        else:
            new = e.func(*[walk(a) for a in e.args])
        if new not in opaque:
            opaque[new] = fresh("f")
        return opaque[new]

    out = walk(expr)
    relations: list[sp.Expr] = []
    gens: list[sp.Symbol] = []
    # Later roots may contain earlier ones only if they were created while
    # walking the outer base first; walk() creates inner roots first, so the
    # outermost roots come last: reverse to put them first in lex order.
    for r, b in reversed(root_rel):
        relations.append(r**2 - b)
        gens.append(r)
    for s, c in trig.values():
        relations.append(s**2 + c**2 - 1)
        gens.append(s)
    gens.extend(c for _, c in trig.values())
    gens.extend(opaque.values())
    others = sorted(out.free_symbols - set(gens), key=lambda x: x.name)
    for rel in relations:
        others_rel = sorted(rel.free_symbols - set(gens) - set(others), key=lambda x: x.name)
        others.extend(others_rel)
    gens.extend(others)
    return out, relations, gens


def prove_zero(expr: sp.Expr | sp.MatrixBase, budget: float | None = 10.0) -> ZeroProof:
    """Try to prove that ``expr`` (a scalar or a matrix) is identically zero.

    Parameters
    ----------
    expr : sympy expression or matrix
        The residual.
    budget : float or None
        Seconds of wall-clock time allowed for the whole attempt.

    Examples
    --------
    >>> import sympy as sp
    >>> t = sp.Symbol("t", real=True)
    >>> prove_zero(sp.sin(t)**2 + sp.cos(t)**2 - 1).status
    'zero'
    """
    start = time.perf_counter()
    entries = list(expr) if isinstance(expr, sp.MatrixBase) else [expr]
    methods: set[str] = set()
    for entry in entries:
        remaining = None if budget is None else budget - (time.perf_counter() - start)
        if remaining is not None and remaining <= 0:
            return ZeroProof("unknown", "time budget exhausted", budget_exceeded=True)
        proof = _prove_scalar(sp.sympify(entry), remaining)
        if not proof.proved:
            return proof
        methods.add(proof.method)
    order = ["identical", "expand", "algebraic reduction", "simplify"]
    used = [m for m in order if m in methods] or ["identical"]
    return ZeroProof("zero", " + ".join(used))


def _exact(e: sp.Expr) -> sp.Expr:
    """Replace every Float by the exact rational it stands for (binary value).

    Floating-point coefficients are then combined exactly, so a cancellation
    is not lost to rounding; the expression's value is unchanged.
    """
    floats = e.atoms(sp.Float)
    return e.xreplace({f: sp.Rational(f) for f in floats}) if floats else e


def _prove_scalar(e: sp.Expr, budget: float | None) -> ZeroProof:
    e = _exact(e)
    if e == 0:
        return ZeroProof("zero", "identical")
    try:
        with time_limit(budget):
            if sp.expand(e) == 0:
                return ZeroProof("zero", "expand")
            out, relations, gens = _algebraize(e)
            num = sp.expand(sp.numer(sp.together(out)))
            if num == 0:
                return ZeroProof("zero", "algebraic reduction")
            if relations:
                try:
                    _, rem = sp.reduced(num, relations, *gens, order="lex")
                except sp.PolynomialError:  # a generator also appears with a negative power: skip to simplify
                    rem = None
                if rem is not None and sp.expand(rem) == 0:
                    return ZeroProof("zero", "algebraic reduction")
            if sp.simplify(e) == 0:
                return ZeroProof("zero", "simplify")
    except BudgetExceeded:
        return ZeroProof("unknown", "time budget exhausted", budget_exceeded=True)
    return ZeroProof("unknown", "no simplification reduced it to 0")
