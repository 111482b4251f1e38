"""Theorem 3 (the infinity-norm optimal J_u, (5.28)-(5.41)) and Theorem 4's k-bar scaling ((5.45)-(5.46)).

Sec. 5.2 adds ``J_n = G J_u G^T`` (``J_u = -J_u^T``) to the target dynamics; it is
workless and vanishes from the matching equations, and adds ``u_J = J_u y_d``,
``y_d = G^T grad_p Hd = G^T Md^-1 p``, to the law.  With
``b = -u_I + (u_m + u_M)/2`` the bounds become ``||u_J - b||_inf <= rho`` (5.28),
and Theorem 3 minimises ``||Y J - b||_inf`` over ``J`` (5.35), ``Y J = J_u y_d`` (5.31).
The range of ``Y`` is ``y_d^perp`` (Lemma 2), so the optimum is the infinity-norm
distance from ``b`` to that hyperplane (the dual norm of the infinity norm is the 1-norm):

    y_d = 0:   sigma* = ||b||_inf, u_J = 0 (every J_u is optimal)
    else:      sigma* = |y_d^T b| / ||y_d||_1,   v* = -sgn(y_d^T b) sgn(y_d),   u_J* = b + sigma* v*,
               J_u* = (u_J* y_d^T - y_d u_J*^T) / ||y_d||_2^2   (skew, J_u* y_d = u_J* since y_d^T u_J* = 0)
    y_d^T b = 0:  sigma* = 0, u_J* = b (REFERENCE.md: the optimum is 0; (5.36) needs ">= 0").

(CHAPTERS-5-7 section 3.1; REFERENCE.md: sigma* = |y_d^T b| / ||y_d||_1.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import BoundsError

__all__ = ["KBar", "OptimalJu", "kbar_expressions", "kbar_scaling", "optimal_ju", "optimal_ju_expressions", "script_Y", "skew_from_vector"]


def _vec(x: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise BoundsError(f"{name} must be a non-empty vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise BoundsError(f"{name} has non-finite entries: {arr.tolist()}")
    return arr


def script_Y(y_d: Sequence[float] | np.ndarray) -> np.ndarray:
    """The matrix ``Y`` of (5.31): ``J_u y_d = Y J`` with ``J = [J_12, ..., J_1m, J_23, ..., J_(m-1)m]``.

    Column of ``J_u(j, k)`` (k > j): ``Y[j] = y_dk``, ``Y[k] = -y_dj``.

    Examples
    --------
    >>> script_Y([1.0, 2.0, 3.0]).tolist()      # (5.32), m = 3
    [[2.0, 3.0, 0.0], [-1.0, 0.0, 3.0], [0.0, -1.0, -2.0]]
    """
    y = _vec(y_d, "y_d")
    m = y.size
    pairs = [(j, k) for j in range(m) for k in range(j + 1, m)]
    Y = np.zeros((m, len(pairs)))
    for col, (j, k) in enumerate(pairs):
        Y[j, col] = y[k]
        Y[k, col] = -y[j]
    return Y


def skew_from_vector(J: Sequence[float] | np.ndarray, m: int) -> np.ndarray:
    """``J_u`` from its strictly upper entries ``J = [J_12, ..., J_(m-1)m]`` (row-major)."""
    vec = np.asarray(J, dtype=float)
    if vec.shape != (m * (m - 1) // 2,):
        raise BoundsError(f"J has {vec.size} entries, expected m (m - 1)/2 = {m * (m - 1) // 2} for m = {m}")
    Ju = np.zeros((m, m))
    Ju[np.triu_indices(m, 1)] = vec
    return Ju - Ju.T


@dataclass(frozen=True)
class OptimalJu:
    """Theorem 3's optimum: ``sigma = min ||J_u y_d - b||_inf``, the skew ``J_u`` and ``u_J = J_u y_d``.

    ``v`` is ``v*`` of (5.37) (``(u_J - b) = sigma v``); ``J`` the vector of (5.31).
    """

    sigma: float
    J_u: np.ndarray
    u_J: np.ndarray
    v: np.ndarray
    J: np.ndarray
    case: str


def optimal_ju(y_d: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> OptimalJu:
    """The closed-form Theorem 3 optimum (5.36)-(5.40) for one state.

    Parameters
    ----------
    y_d : ``G^T Md^-1 p`` (m entries)
    b : ``-u_I + (u_m + u_M)/2`` (5.29) (m entries)

    Examples
    --------
    >>> r = optimal_ju([2.0, 1.0], [1.0, 3.0])     # REFERENCE.md: sigma* = 5/3, J* = -2/3
    >>> round(r.sigma, 12), r.u_J.round(12).tolist(), float(r.J_u[0, 1].round(12))
    (1.666666666667, [-0.666666666667, 1.333333333333], -0.666666666667)
    """
    y = _vec(y_d, "y_d")
    bb = _vec(b, "b")
    if y.shape != bb.shape:
        raise BoundsError(f"y_d has {y.size} entries but b has {bb.size}: both need one per input")
    m = y.size
    l1 = float(np.sum(np.abs(y)))
    if l1 == 0.0:
        Ju = np.zeros((m, m))
        return OptimalJu(float(np.max(np.abs(bb))), Ju, np.zeros(m), -np.sign(bb) * (np.abs(bb) == np.max(np.abs(bb))),
                         np.zeros(m * (m - 1) // 2), "y_d = 0: sigma* = ||b||_inf, every J_u is optimal (J_u = 0 returned)")
    scale = float(np.max(np.abs(y)))
    yh = y / scale  # sigma, v, u_J depend on the direction of y_d only; J_u scales with 1/|y_d|
    s = float(y @ bb)
    sigma = min(abs(s) / l1, float(np.max(np.abs(bb))))
    v = -np.sign(s) * np.sign(yh)
    u_J = bb + sigma * v
    u_J = u_J - yh * (float(yh @ u_J) / float(yh @ yh))  # remove the rounding residue along y_d: u_J in y_d^perp
    with np.errstate(over="ignore"):
        Ju = (np.outer(u_J, yh) - np.outer(yh, u_J)) / float(yh @ yh) / scale
    case = "y_d^T b = 0: sigma* = 0, u_J = b" if s == 0.0 else "sigma* = |y_d^T b| / ||y_d||_1"
    return OptimalJu(sigma, Ju, u_J, v, Ju[np.triu_indices(m, 1)].copy(), case)


@dataclass(frozen=True)
class KBar:
    """Theorem 4 at one state: ``kbar`` (5.45), ``rho'`` (5.46), Theorem 3's ``sigma`` with ``b = -u_B(1)``.

    ``u`` is the applied input ``u_A + kbar (u_B + u_J*) = u_A + kbar sigma v``; ``u_J`` and ``J_u`` are the applied
    (scaled) ``kbar u_J*`` and ``kbar J_u*``.  ``feasible`` is False when ``rho' <= 0`` (Assumption 2 fails:
    ``u_A`` alone leaves the bounds); then ``kbar = 0``.
    """

    kbar: float
    sigma: float
    rho: float
    rho_prime: float
    u: np.ndarray
    u_J: np.ndarray
    J_u: np.ndarray
    feasible: bool


def kbar_scaling(u_A: Sequence[float] | np.ndarray, u_B: Sequence[float] | np.ndarray, y_d: Sequence[float] | np.ndarray,
                 lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray) -> KBar:
    """Theorem 4's k-bar (5.45)-(5.46) with Theorem 3's J_u, at one state.

    Parameters
    ----------
    u_A : array_like
        The unscaled part, ``G^-1 grad V`` (5.43) or ``G^+ (grad V - Md M^-1 grad Vdn)`` (5.44).
    u_B : array_like
        The scaled part at ``kbar = 1``: ``-G^-1 (grad Vd + G Kv G^T grad_p Hd)`` (5.43) or
        ``-G^+ (Md M^-1 grad Vdh + G Kv G^T grad_p Hd)`` (5.44).
    y_d : array_like
        ``G^T grad_p Hd``.
    lower, upper : array_like
        ``u_m``, ``u_M`` (finite).

    Notes
    -----
    ``rho = min_i (u_Mi - u_mi)/2``, ``rho' = rho - ||u_A - (u_m + u_M)/2||_inf`` (5.46),
    ``sigma`` = Theorem 3 with ``b = -u_B``, ``kbar = 1`` if ``sigma <= rho'`` else ``rho'/sigma`` (5.45).

    Examples
    --------
    >>> k = kbar_scaling([30.0, 30.0], [-100.0, 50.0], [0.0, 0.0], [0.5, 0.5], [60.0, 60.0])
    >>> round(k.kbar, 6), k.u.round(6).tolist()      # y_d = 0: u_B scaled to fit
    (0.295, [0.5, 44.75])
    """
    uA, uB, y = _vec(u_A, "u_A"), _vec(u_B, "u_B"), _vec(y_d, "y_d")
    lo, hi = _vec(lower, "lower"), _vec(upper, "upper")
    if not (uA.shape == uB.shape == y.shape == lo.shape == hi.shape):
        raise BoundsError(f"u_A, u_B, y_d, lower, upper need one entry per input, got sizes "
                          f"{[a.size for a in (uA, uB, y, lo, hi)]}")
    if np.any(lo > hi):
        raise BoundsError(f"lower bound exceeds upper bound: lower = {lo.tolist()}, upper = {hi.tolist()}")
    mid = 0.5 * (lo + hi)
    rho = float(np.min(0.5 * (hi - lo)))
    rho_p = rho - float(np.max(np.abs(uA - mid)))
    opt = optimal_ju(y, -uB)
    if rho_p <= 0:
        k = 0.0
    elif opt.sigma <= rho_p:
        k = 1.0
    else:
        k = rho_p / opt.sigma
    u = uA + k * (uB + opt.u_J)
    return KBar(k, opt.sigma, rho, rho_p, u, k * opt.u_J, k * opt.J_u, rho_p > 0)


def optimal_ju_expressions(y_d: Sequence[sp.Expr], b: Sequence[sp.Expr]) -> dict[str, Any]:
    """Theorem 3's closed form as SymPy expressions (for symbolic controller programs).

    Returns ``{"sigma": expr, "u_J": [m exprs], "v": [m exprs]}`` with ``Piecewise`` for ``y_d = 0``
    (``sigma = max |b_i|``, ``u_J = 0``); ``sign(0) = 0`` handles zero entries and ``y_d^T b = 0``.
    Equal to :func:`optimal_ju` at every point (tests/test_bounds_theorem3.py).
    """
    y = [sp.sympify(e) for e in y_d]
    bb = [sp.sympify(e) for e in b]
    if len(y) != len(bb) or not y:
        raise BoundsError(f"y_d and b need the same number (>= 1) of entries, got {len(y)} and {len(bb)}")
    l1 = sp.Add(*[sp.Abs(e) for e in y])
    s = sp.Add(*[a * c for a, c in zip(y, bb, strict=True)])
    zero = sp.Eq(l1, 0)
    sigma = sp.Piecewise((sp.Max(*[sp.Abs(e) for e in bb]), zero), (sp.Abs(s) / sp.Piecewise((1, zero), (l1, True)), True))
    v = [-sp.sign(s) * sp.sign(e) for e in y]
    u_J = [sp.Piecewise((0, zero), (c + sigma * vk, True)) for c, vk in zip(bb, v, strict=True)]
    return {"sigma": sigma, "u_J": u_J, "v": v}


def kbar_expressions(u_A: Sequence[sp.Expr], u_B: Sequence[sp.Expr], y_d: Sequence[sp.Expr], lower: Sequence[float],
                     upper: Sequence[float]) -> dict[str, Any]:
    """Theorem 4 (5.45)-(5.46) as SymPy expressions: ``kbar``, ``sigma``, ``rho_prime`` and the applied ``u``.

    Same meaning and arguments as :func:`kbar_scaling` (``lower``, ``upper`` numbers); ``kbar = 0`` where
    ``rho' <= 0``.  ``u = u_A + kbar (u_B + u_J*)`` with Theorem 3's ``u_J*`` for ``b = -u_B``.
    """
    uA, uB = [sp.sympify(e) for e in u_A], [sp.sympify(e) for e in u_B]
    lo, hi = [float(v) for v in lower], [float(v) for v in upper]
    if not (len(uA) == len(uB) == len(y_d) == len(lo) == len(hi)):
        raise BoundsError("u_A, u_B, y_d, lower, upper need one entry per input")
    if any(a > c for a, c in zip(lo, hi, strict=True)):
        raise BoundsError(f"lower bound exceeds upper bound: lower = {lo}, upper = {hi}")
    mid = [sp.Float(0.5 * (a + c)) for a, c in zip(lo, hi, strict=True)]
    rho = sp.Float(min(0.5 * (c - a) for a, c in zip(lo, hi, strict=True)))
    rho_p = rho - sp.Max(*[sp.Abs(a - c) for a, c in zip(uA, mid, strict=True)])
    opt = optimal_ju_expressions(y_d, [-e for e in uB])
    sigma = opt["sigma"]
    kbar = sp.Piecewise((0, rho_p <= 0), (1, sigma <= rho_p), (rho_p / sigma, True))
    u = [a + kbar * (c + j) for a, c, j in zip(uA, uB, opt["u_J"], strict=True)]
    return {"kbar": kbar, "sigma": sigma, "rho": rho, "rho_prime": rho_p, "u": u, "u_J": [kbar * j for j in opt["u_J"]]}
