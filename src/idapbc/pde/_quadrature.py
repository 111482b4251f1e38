"""Quadratures of one variable with a certified error: ``P(s) = int_{s*}^{s} h`` as a polynomial, ``|P' - h| <= eps``.

Where an antiderivative of Sec. 4.3 ((4.40), or the particular solution and first integral of (2.17)) has no
closed form, :func:`certified_antiderivative` interpolates the integrand ``h`` at Chebyshev points of the interval
``[lo, hi]``, converts the interpolant to exact rational coefficients and integrates it exactly, so ``P`` is a
polynomial in ``s`` (SymPy, C and LLVM print it).  The error ``e = P' - h`` is then *enclosed*, not sampled: a
guaranteed upper bound of ``|e|`` over the whole interval by interval branch and bound with the mean-value form
(:func:`idapbc.expr.maximize`, outward rounding).  The interpolant is shifted so that ``P'(s*) = h(s*)`` exactly
(with the exact value of ``h`` at the exact ``s*``): the design is exact at the target, and only away from it does
the enclosed error enter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from idapbc.errors import PDEError
from idapbc.expr import MeanValueProgram

__all__ = ["CertifiedQuadrature", "certified_antiderivative"]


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


def certified_antiderivative(h: sp.Expr, s: sp.Symbol, lo: float, hi: float, anchor: float, *, tol: float = 1e-11,
                             max_degree: int = 40, target: float = 1e-8) -> CertifiedQuadrature:
    """A polynomial antiderivative of ``h(s)`` on ``[lo, hi]`` vanishing at ``anchor``, with an enclosed error.

    Parameters
    ----------
    h : expression in ``s`` only (numbers exact; no other symbols)
    s : the variable
    lo, hi : the interval (``lo < anchor < hi`` or at an end)
    anchor : ``s*``, where ``P = 0`` and ``P' = h`` exactly
    tol : relative size of the last Chebyshev coefficients at which the degree stops growing
    max_degree : largest interpolation degree tried
    target : the error bound at which the enclosure stops refining its boxes (the bound found may be larger)

    Raises
    ------
    PDEError
        ``h`` has other symbols, is not finite on the interval, or its error cannot be enclosed.

    Examples
    --------
    >>> s = sp.Symbol("s")
    >>> q = certified_antiderivative(1 / (2 + sp.cos(s)), s, -1.0, 1.0, 0.0)
    >>> q.error < 1e-9
    True
    """
    h = sp.sympify(h)
    extra = h.free_symbols - {s}
    if extra:
        raise PDEError(f"the integrand has symbols {sorted(map(str, extra))} besides {s}: substitute the parameter values")
    if not (lo < hi and lo <= anchor <= hi):
        raise PDEError(f"the quadrature interval [{lo:g}, {hi:g}] must contain the anchor {anchor:g}")
    f = sp.lambdify([s], h, modules="numpy")
    cheb = None
    scale = 1.0
    for deg in range(8, max_degree + 1, 4):
        with np.errstate(all="ignore"):
            c = np.polynomial.Chebyshev.interpolate(lambda x: np.asarray(f(x), dtype=float) * np.ones_like(x), deg,
                                                    domain=[lo, hi])
        if not np.all(np.isfinite(c.coef)):
            raise PDEError(f"the integrand {sp.sstr(h)[:120]} is not finite on [{lo:g}, {hi:g}]: shrink the region")
        scale = max(float(np.max(np.abs(c.coef))), 1e-300)
        cheb = c
        if np.max(np.abs(c.coef[-2:])) <= tol * scale:
            break
    assert cheb is not None
    # the interpolant in t = (s - mid)/half (|t| <= 1), exact rational coefficients, Horner form
    mid, half = _rational(0.5 * (lo + hi)), _rational(0.5 * (hi - lo))
    power = np.polynomial.Chebyshev(cheb.coef).convert(kind=np.polynomial.Polynomial)
    t = sp.Symbol("_t_quadrature")
    p_t = sum(_rational(cf) * t**j for j, cf in enumerate(power.coef))
    s0 = _rational(anchor)
    exact_h0 = sp.nsimplify(h.subs(s, s0)) if h.subs(s, s0).is_Rational else h.subs(s, s0)
    p_s = sp.expand(p_t.subs(t, (s - mid) / half))
    p_s = p_s - p_s.subs(s, s0) + exact_h0  # P'(s*) = h(s*) exactly
    P = sp.integrate(sp.Poly(sp.expand(p_s - exact_h0), s).as_expr(), (s, s0, s)) + exact_h0 * (s - s0)
    P = sp.horner(sp.expand(P - exact_h0 * (s - s0)), s) + exact_h0 * (s - s0)
    dP = sp.diff(P, s)
    err = dP - h
    bound, estimate = _enclose_abs(err, s, float(lo), float(hi), target)
    if not math.isfinite(bound):
        raise PDEError(f"the error of the quadrature of {sp.sstr(h)[:120]} on [{lo:g}, {hi:g}] could not be enclosed "
                       "(the integrand is singular there?): shrink the region")
    return CertifiedQuadrature(s, h, P, (float(lo), float(hi)), float(anchor), cheb.degree(), float(bound),
                               float(estimate))


def _enclose_abs(err: sp.Expr, s: sp.Symbol, lo: float, hi: float, target: float, rounds: int = 6,
                 max_boxes: int = 200_000) -> tuple[float, float]:
    """A guaranteed bound of ``sup |err|`` on ``[lo, hi]`` (and the largest value at a box centre).

    A paving of the interval is enclosed with the mean-value form (:class:`idapbc.expr.MeanValueProgram`,
    outward rounding); boxes whose enclosure exceeds ``target`` (or four times the largest point value, if
    larger) are bisected, at most ``rounds`` times.  The bound is the largest enclosure over the final paving,
    which covers the whole interval.
    """
    prog = MeanValueProgram([err], (s,))
    edges = np.linspace(lo, hi, 2049)
    blo, bhi = edges[:-1].copy(), edges[1:].copy()
    blo[0], bhi[-1] = lo, hi
    done: list[float] = []
    estimate = 0.0
    for _ in range(rounds + 1):
        a, b = prog(blo[:, None], bhi[:, None])
        mag = np.maximum(np.abs(a[:, 0]), np.abs(b[:, 0]))
        mag = np.where(np.isnan(mag), np.inf, mag)
        c = 0.5 * (blo + bhi)
        ca, cb = prog(c[:, None], c[:, None])
        point = np.nan_to_num(np.minimum(np.abs(ca[:, 0]), np.abs(cb[:, 0])), nan=0.0)
        estimate = max(estimate, float(point.max(initial=0.0)))
        level = max(target, 4.0 * estimate)
        split = mag > level
        done.extend(mag[~split].tolist())
        if not split.any() or 2 * int(split.sum()) > max_boxes:
            done.extend(mag[split].tolist())
            break
        blo, bhi = blo[split], bhi[split]
        mid = 0.5 * (blo + bhi)
        blo, bhi = np.concatenate([blo, mid]), np.concatenate([mid, bhi])
    else:
        a, b = prog(blo[:, None], bhi[:, None])
        mag = np.maximum(np.abs(a[:, 0]), np.abs(b[:, 0]))
        done.extend(np.where(np.isnan(mag), np.inf, mag).tolist())
    return float(max(done)), estimate
