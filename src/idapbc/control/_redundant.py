"""Tension distribution for redundantly actuated robots (more cables than degrees of freedom).

When ``m > n`` the IDA-PBC law (2.15) fixes only the generalized force
``f = G u`` (``G`` has full row rank); every ``u = G^+ f + N lambda`` with
``N`` a basis of ker G gives the same closed loop.  Among them we take the
one that keeps every tension as far above its lower bound as possible:

    maximise t   subject to   G u = f,   u >= u_min + t,   u <= u_max,   t <= t_cap,

a small linear program (HiGHS).  If the bounds cannot be met, the
minimum-norm ``G^+ f`` is returned (and the saturation of (5.47) applies).
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

__all__ = ["distribute_tensions"]


def distribute_tensions(G: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray, t_cap: float = 1.0) -> np.ndarray:
    """``u`` with ``G u = f`` and the largest common margin above ``lower`` (see the module docstring).

    Examples
    --------
    >>> G = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    >>> u = distribute_tensions(G, np.array([0.0, 2.0]), np.zeros(3), np.full(3, np.inf))
    >>> bool(np.allclose(G @ u, [0.0, 2.0]) and np.all(u >= 1.0 - 1e-9))
    True
    """
    n, m = G.shape
    u0 = np.linalg.lstsq(G, f, rcond=None)[0]
    if m <= n:
        return u0
    lo = np.where(np.isfinite(lower), lower, -1e12)
    hi = np.where(np.isfinite(upper), upper, 1e12)
    # variables (u, t): maximise t
    c = np.zeros(m + 1)
    c[-1] = -1.0
    A_eq = np.hstack([G, np.zeros((n, 1))])
    A_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # -u + t <= -lo
    bounds = [(None, float(h)) for h in hi] + [(None, float(t_cap))]
    res = optimize.linprog(c, A_ub=A_ub, b_ub=-lo, A_eq=A_eq, b_eq=f, bounds=bounds, method="highs")
    if res.status != 0 or res.x[-1] < 0:
        return u0
    return np.asarray(res.x[:m])
