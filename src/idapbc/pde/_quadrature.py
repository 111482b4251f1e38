"""Quadratures of one variable with a certified error: ``P(s) = int_{s*}^{s} h`` as a polynomial, ``|P' - h| <= eps``.

Where an antiderivative of Sec. 4.3 ((4.40), or the particular solution and first integral of (2.17)) has no
closed form, :func:`certified_antiderivative` interpolates the integrand ``h`` at Chebyshev points of the interval
``[lo, hi]`` (the lowest degree whose interpolant is within a sixteenth of the required error at a dense sample:
the sample only *chooses* the degree), converts the interpolant to exact rational coefficients (short decimals)
and integrates it exactly, so ``P`` is a polynomial in ``s`` in Horner form (SymPy, C and LLVM print it).  The
error ``e = P' - h`` is then *enclosed*, not sampled: on each box ``[c - r, c + r]`` of a paving of the interval,

    |e(x)| <= sum_{j < m} |e^(j)(c)| r^j / j!  +  sup_X |e^(m)| r^m / m!      (Taylor's theorem, order m = 4),

with ``e^(j)(c)`` enclosed at the point ``c`` and ``sup_X |e^(m)|`` over the box by outward-rounded interval
arithmetic (:func:`symengine_interval_program`; the derivatives of ``h`` by symengine, those of ``P`` exact), boxes
bisected where the bound exceeds the required error.  A Taylor form of order 4 needs a few hundred boxes where
the first-order (mean-value) form needs ~10^5: the point terms carry the cancellation of ``P' - h`` and only the
remainder is enclosed over a box.  The interpolant is shifted so that ``P'(s*) = h(s*)`` exactly (with the exact
value of ``h`` at the exact ``s*``): the design is exact at the target, and only away from it does the enclosed
error enter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import PDEError

__all__ = ["CertifiedQuadrature", "certified_antiderivative", "symengine_interval_program"]


@dataclass(frozen=True)
class CertifiedQuadrature:
    """``P(s) = int_{s0}^{s} h`` (approximately): ``poly`` with ``|poly' - h| <= error`` for ``s`` in ``interval``.

    ``degree`` is the degree of the interpolant of ``h`` (``poly`` has one more); ``estimate`` is the largest
    ``|poly' - h|`` found at a point (so the true maximum lies between ``estimate`` and ``error``).
    """

    variable: sp.Symbol
    integrand: sp.Expr
    poly: sp.Expr
    interval: tuple[float, float]
    anchor: float
    degree: int
    error: float
    estimate: float

    def describe(self) -> str:
        return (f"int {sp.sstr(self.integrand)[:120]} d{self.variable}: polynomial of degree {self.degree + 1} on "
                f"[{self.interval[0]:g}, {self.interval[1]:g}], |P' - h| <= {self.error:.3g} (enclosed; "
                f"largest found {self.estimate:.3g})")


def _rational(v: float) -> sp.Rational:
    return sp.Rational(float(v))


def _decimal(v: float) -> sp.Rational:
    """The shortest decimal that rounds to the double ``v``, as an exact rational (shorter than its binary value)."""
    return sp.Rational(repr(float(v)))


ORDER = 4
"""The order ``m`` of the Taylor form that encloses the quadrature error (module docstring)."""


def certified_antiderivative(h: sp.Expr, s: sp.Symbol, lo: float, hi: float, anchor: float, *, target: float = 1e-8,
                             max_degree: int = 48, max_boxes: int = 20_000) -> CertifiedQuadrature:
    """A polynomial antiderivative of ``h(s)`` on ``[lo, hi]`` vanishing at ``anchor``, with an enclosed error.

    Parameters
    ----------
    h : expression in ``s`` only (numbers exact; no other symbols)
    s : the variable
    lo, hi : the interval (``lo < anchor < hi`` or at an end)
    anchor : ``s*``, where ``P = 0`` and ``P' = h`` exactly
    target : the required error: the degree is the lowest (even) one whose interpolant is within ``target / 16``
        at a dense sample, and boxes are bisected until their enclosure is below ``target`` (the bound returned
        may be larger when ``max_boxes`` stops the refinement; it is a bound either way)
    max_degree : largest interpolation degree tried
    max_boxes : the largest paving of the enclosure

    Raises
    ------
    PDEError
        ``h`` has other symbols, is not finite on the interval, or its error cannot be enclosed.

    Examples
    --------
    >>> s = sp.Symbol("s")
    >>> q = certified_antiderivative(1 / (2 + sp.cos(s)), s, -1.0, 1.0, 0.0)
    >>> q.error < 1e-8
    True
    """
    h = sp.sympify(h)
    extra = h.free_symbols - {s}
    if extra:
        raise PDEError(f"the integrand has symbols {sorted(map(str, extra))} besides {s}: substitute the parameter values")
    if not (lo < hi and lo <= anchor <= hi):
        raise PDEError(f"the quadrature interval [{lo:g}, {hi:g}] must contain the anchor {anchor:g}")
    f = _vector_function(h, s)
    xs = np.linspace(lo, hi, 2001)
    with np.errstate(all="ignore"):
        fx = f(xs)
    if not np.all(np.isfinite(fx)):
        raise PDEError(f"the integrand {sp.sstr(h)[:120]} is not finite on [{lo:g}, {hi:g}]: shrink the region")
    cheb = None
    for deg in range(4, max_degree + 1, 2):
        with np.errstate(all="ignore"):
            c = np.polynomial.Chebyshev.interpolate(f, deg, domain=[lo, hi])
        if not np.all(np.isfinite(c.coef)):
            raise PDEError(f"the integrand {sp.sstr(h)[:120]} is not finite on [{lo:g}, {hi:g}]: shrink the region")
        cheb = c
        if float(np.max(np.abs(c(xs) - fx))) <= target / 16:
            break
    assert cheb is not None
    # the interpolant in powers of s, short decimal coefficients; P'(s*) = h(s*) exactly
    power = cheb.convert(kind=np.polynomial.Polynomial, domain=[lo, hi], window=[lo, hi])
    q = sp.Poly([_decimal(v) for v in power.coef[::-1]], s, domain="QQ")
    s0 = _rational(anchor)
    h0 = h.xreplace({s: s0})
    q = q - q.eval(s0)
    h0_rational = h0.is_Rational
    if h0_rational:
        q = q + h0
    Q = q.integrate()
    Q = Q - Q.eval(s0)  # int_{s0}^{s} q
    P = sp.horner(Q.as_expr(), s) if Q.degree() > 0 else Q.as_expr()
    if not h0_rational:
        P = P + h0 * (s - s0)
    bound, estimate = _enclose_taylor(q, h, h0, h0_rational, s, float(lo), float(hi), target, max_boxes)
    if not math.isfinite(bound):
        raise PDEError(f"the error of the quadrature of {sp.sstr(h)[:120]} on [{lo:g}, {hi:g}] could not be enclosed "
                       "(the integrand is singular there?): shrink the region")
    return CertifiedQuadrature(s, h, P, (float(lo), float(hi)), float(anchor), cheb.degree(), float(bound),
                               float(estimate))


def _vector_function(h: sp.Expr, s: sp.Symbol) -> Any:
    """``f(xs)`` evaluating ``h`` at an array of points: symengine's ``Lambdify`` (built in milliseconds), SymPy's
    ``lambdify`` where symengine does not represent ``h``."""
    try:
        import symengine as se

        from idapbc.expr import to_symengine

        (he, se_s), _ = to_symengine([h, s])
        fn = se.Lambdify([se_s], [he], backend="lambda", cse=True)
        return lambda x: np.asarray(fn(np.asarray(x, dtype=float)[:, None]), dtype=float).reshape(-1)
    except (ImportError, TypeError, ValueError, RuntimeError, NotImplementedError, AttributeError):
        g = sp.lambdify([s], h, modules="numpy", cse=True)
        return lambda x: np.asarray(g(x), dtype=float) * np.ones_like(x)


def symengine_interval_program(exprs: Any, symbols: Any, names: dict[str, sp.Symbol]) -> Any:
    """An :class:`idapbc.expr.IntervalProgram` of symengine expressions: common subexpressions found by symengine
    and converted to SymPy piece by piece (a large symengine expression never becomes one SymPy tree); ``names``
    maps symengine symbol names to the SymPy symbols (:func:`idapbc.expr.to_symengine`)."""
    import symengine as se

    from idapbc.expr import IntervalProgram, from_symengine

    reps, reduced = se.cse(list(exprs))
    dummies = {str(a): sp.Dummy(f"cse{i}") for i, (a, _) in enumerate(reps)}
    allnames = {**names, **dummies}
    memo: dict = {}
    back = [(dummies[str(a)], from_symengine(b, allnames, memo)) for a, b in reps]
    return IntervalProgram([], tuple(symbols), cse=(back, [from_symengine(e, allnames, memo) for e in reduced]))


def _programs(q: sp.Poly, h: sp.Expr, h0: sp.Expr, h0_rational: bool, s: sp.Symbol, m: int) -> tuple[Any, Any]:
    """Interval programs of ``e, ..., e^(m-1)`` (for points) and of ``e^(m)`` (for boxes), ``e = P' - h``
    (``P' = q`` or ``q + h0``): the derivatives of ``h`` and the common subexpressions by symengine (the large
    derivatives never become SymPy trees), SymPy's where symengine does not represent ``h``."""
    from idapbc.expr import IntervalProgram

    polys = [q]
    for _ in range(m):
        polys.append(polys[-1].diff(s))
    pe = [sp.horner(pj.as_expr(), s) if pj.degree() > 0 else pj.as_expr() for pj in polys]
    if not h0_rational:
        pe[0] = pe[0] + h0
    try:
        from idapbc.expr import to_symengine

        (he, se_s, *pse), own = to_symengine([h, s, *pe])
        hd = [he]
        for _ in range(m):
            hd.append(hd[-1].diff(se_s))
        errs = [a - b for a, b in zip(pse, hd, strict=True)]
        return symengine_interval_program(errs[:m], (s,), own), symengine_interval_program(errs[m:], (s,), own)
    except (ImportError, TypeError, ValueError, RuntimeError, NotImplementedError, AttributeError):
        hs = [h]
        for _ in range(m):
            hs.append(sp.diff(hs[-1], s))
        errs = [a - b for a, b in zip(pe, hs, strict=True)]
        return IntervalProgram(errs[:m], (s,)), IntervalProgram(errs[m:], (s,))


def _enclose_taylor(q: sp.Poly, h: sp.Expr, h0: sp.Expr, h0_rational: bool, s: sp.Symbol, lo: float, hi: float,
                    target: float, max_boxes: int, m: int = ORDER, start: int = 32) -> tuple[float, float]:
    """A guaranteed bound of ``sup |P' - h|`` on ``[lo, hi]`` by the Taylor form of order ``m`` (module docstring),
    and the largest point value ``|e(c)|`` found (at box centres).

    The paving starts with ``start`` equal boxes; a box whose bound exceeds ``target`` is bisected while the paving
    has at most ``max_boxes`` boxes.  The bound is the largest over the final paving, which covers ``[lo, hi]``.
    Every term is an outward-rounded enclosure; the sum of the ``m + 1`` nonnegative terms is rounded up.
    """
    point, remainder = _programs(q, h, h0, h0_rational, s, m)
    fact = [float(math.factorial(j)) for j in range(m + 1)]
    edges = np.linspace(lo, hi, start + 1)
    blo, bhi = edges[:-1].copy(), edges[1:].copy()
    blo[0], bhi[-1] = lo, hi
    done: list[np.ndarray] = []
    estimate = 0.0
    while True:
        c = 0.5 * (blo + bhi)
        r = np.nextafter(np.maximum(c - blo, bhi - c), np.inf)
        plo, phi = point(c[:, None], c[:, None])
        rlo, rhi = remainder(blo[:, None], bhi[:, None])
        mags = np.maximum(np.abs(plo), np.abs(phi))
        mags = np.where(np.isnan(mags), np.inf, mags)
        rem = np.maximum(np.abs(rlo[:, 0]), np.abs(rhi[:, 0]))
        rem = np.where(np.isnan(rem), np.inf, rem)
        with np.errstate(over="ignore", invalid="ignore"):
            total = sum(mags[:, j] * r**j / fact[j] for j in range(m)) + rem * r**m / fact[m]
        total = np.where(np.isnan(total), np.inf, total * (1 + 1e-12))  # the float sum of m + 1 terms, rounded up
        total = np.nextafter(total, np.inf)
        centre = np.minimum(np.abs(plo[:, 0]), np.abs(phi[:, 0]))
        estimate = max(estimate, float(np.nan_to_num(centre, nan=0.0).max(initial=0.0)))
        split = total > target
        done.append(total[~split])
        kept = sum(len(d) for d in done)
        if not split.any() or kept + 2 * int(split.sum()) > max_boxes or float(np.min(r[split])) < 1e-12 * (hi - lo):
            done.append(total[split])
            break
        blo, bhi = blo[split], bhi[split]
        mid = 0.5 * (blo + bhi)
        blo, bhi = np.concatenate([blo, mid]), np.concatenate([mid, bhi])
    return float(np.concatenate(done).max()), estimate
