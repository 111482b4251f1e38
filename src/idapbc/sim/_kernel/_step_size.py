"""Step-size control of both methods, SciPy's: the initial step (``select_initial_step``), the safety factor and the
bounds of the step-size factor."""

from __future__ import annotations

import numpy as np

from idapbc.sim._kernel._loop import _stage
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _F, _I, DIST_T, RHS_T

__all__ = ["MAX_FACTOR", "MIN_FACTOR", "SAFETY", "initial_step"]

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@_jit(_F(RHS_T, DIST_T, _F, _F, _A, _A, _A, _A2, _A, _F, _F, _I), cache=True, error_model="numpy", **_LEAF)
def initial_step(rhs, dist, t, t_bound, y, f, w, K, ytmp, rtol, atol, order):
    """SciPy ``select_initial_step`` for an error estimator of ``order`` (4 or 7): one evaluation, into K[1]."""
    NX = y.shape[0]
    d0 = 0.0
    d1 = 0.0
    for i in range(NX):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (f[i] / sc) ** 2
    d0 = np.sqrt(d0 / NX)
    d1 = np.sqrt(d1 / NX)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, t_bound - t)
    for i in range(NX):
        ytmp[i] = y[i] + h0 * f[i]
    _stage(rhs, dist, t + h0, ytmp, w, K, 1)
    d2 = 0.0
    for i in range(NX):
        sc = atol + abs(y[i]) * rtol
        d2 += ((K[1, i] - f[i]) / sc) ** 2
    d2 = np.sqrt(d2 / NX) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    return min(100.0 * h0, h1, t_bound - t)
