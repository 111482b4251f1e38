"""Tension distribution for redundantly actuated robots (more cables than degrees of freedom).

When ``m > n`` the IDA-PBC law (2.15) fixes only the generalized force
``f = G u`` (``G`` has full row rank ``n``); every ``u = G^+ f + N lambda``
with ``N`` a basis of ker G gives the same closed loop.  We take the
closed-form choice of Pott (2009), "An improved force distribution algorithm
for over-constrained cable-driven parallel robots": the ``u`` nearest (in the
2-norm) to a reference tension ``u_ref`` inside the bounds,

    u = u_ref + G^T (G G^T)^-1 (f - G u_ref),

and, while a tension leaves ``[lower, upper]``, the most violated one is fixed
at its bound and the rest are recomputed with it removed (at most ``m - n``
times: ``n`` cables must stay free).  ``u_ref`` is the middle of the bounds
when both are finite, ``lower + margin`` (or ``upper - margin``) when only one
is, and 0 when none is (the minimum-norm ``G^+ f``).

The result is continuous in ``(G, f)`` (a tension is fixed exactly when it
reaches its bound), needs only an ``n x n`` positive definite solve per
clamp, and is the same algorithm as the compiled closed loop's
(:func:`idapbc.sim._kernel.distribute`), so both integrators simulate the
same law.  When no clamp sequence meets the bounds the last solution is
returned and the saturation (5.47) clips it; where ``G`` loses rank the result
is NaN (a simulation then stops with ``non_finite``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["distribute_tensions", "reference_tensions"]

_PIVOT = 1e-12  # a pivot below this fraction of the largest diagonal entry means the free columns lost rank


def reference_tensions(lower: np.ndarray, upper: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """``u_ref`` of the module docstring: mid-range, one-sided ``bound +- margin``, or 0."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    flo, fhi = np.isfinite(lo), np.isfinite(hi)
    return np.where(flo & fhi, 0.5 * (np.where(flo, lo, 0.0) + np.where(fhi, hi, 0.0)),
                    np.where(flo, np.where(flo, lo, 0.0) + margin, np.where(fhi, np.where(fhi, hi, 0.0) - margin, 0.0)))


def _solve_free(G: np.ndarray, f: np.ndarray, u: np.ndarray, free: np.ndarray) -> np.ndarray | None:
    """``u`` with its free entries replaced by the nearest-to-``u`` solution of ``G u = f`` (None if rank lost)."""
    n = G.shape[0]
    r = f - G @ u
    A = G[:, free] @ G[:, free].T
    # unrolled L D L^T (no pivoting), the same arithmetic as the compiled kernel
    L = np.eye(n)
    D = np.zeros(n)
    scale = max(float(np.max(np.diag(A))), 1e-300)
    for j in range(n):
        D[j] = A[j, j] - np.sum(L[j, :j] ** 2 * D[:j])
        if not D[j] > _PIVOT * scale:
            return None
        for i in range(j + 1, n):
            L[i, j] = (A[i, j] - np.sum(L[i, :j] * L[j, :j] * D[:j])) / D[j]
    y = np.zeros(n)
    for i in range(n):
        y[i] = r[i] - np.dot(L[i, :i], y[:i])
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        x[i] = y[i] / D[i] - np.dot(L[i + 1:, i], x[i + 1:])
    out = u.copy()
    out[free] = u[free] + G[:, free].T @ x
    return out


def distribute_tensions(G: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                        margin: float = 1.0) -> np.ndarray:
    """``u`` with ``G u = f`` nearest to the reference tensions, clamped into the bounds (module docstring).

    Parameters
    ----------
    G : (n, m) array, m > n, full row rank
    f : (n,) array, the generalized force to produce
    lower, upper : (m,) arrays (infinite entries mean no bound)
    margin : float
        Distance of the reference tension from a one-sided bound.

    Examples
    --------
    >>> G = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    >>> u = distribute_tensions(G, np.array([0.0, 2.0]), np.zeros(3), np.full(3, np.inf))
    >>> bool(np.allclose(G @ u, [0.0, 2.0])), u.round(6).tolist()
    (True, [1.0, 1.0, 2.0])
    """
    G = np.asarray(G, dtype=float)
    f = np.asarray(f, dtype=float)
    n, m = G.shape
    if m <= n:
        return np.linalg.lstsq(G, f, rcond=None)[0]
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    base = reference_tensions(lo, hi, margin)  # reference for free entries, bound for fixed ones
    free = np.ones(m, dtype=bool)
    best = _solve_free(G, f, base, free)
    if best is None:  # G lost rank at this configuration: no tensions produce f
        return np.full(m, np.nan)
    for _ in range(m - n):
        viol = np.where(free, np.maximum(lo - best, best - hi), -np.inf)
        a = int(np.argmax(viol))
        if not viol[a] > 0.0:
            break
        base[a] = lo[a] if lo[a] - best[a] > best[a] - hi[a] else hi[a]
        free[a] = False
        nxt = _solve_free(G, f, base, free)
        if nxt is None:
            break
        best = nxt
    return best
