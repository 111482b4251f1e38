"""Dormand-Prince 5(4) (SciPy ``RK45``): its tableau (data, :mod:`idapbc.sim._tableaux`) and quartic interpolant."""

from __future__ import annotations

import numpy as np
from numba import types as nt

from idapbc.sim import _tableaux
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _F

__all__ = ["DP", "RK_A", "RK_B", "RK_C", "RK_E", "dense"]

RK_A = np.ascontiguousarray(_tableaux.RK45_A, dtype=float)
RK_B = np.ascontiguousarray(_tableaux.RK45_B, dtype=float)
RK_C = np.ascontiguousarray(_tableaux.RK45_C, dtype=float)
RK_E = np.ascontiguousarray(_tableaux.RK45_E, dtype=float)
DP = np.ascontiguousarray(_tableaux.RK45_P, dtype=float)


@_jit(nt.void(_A, _A2, _F, _F, _A), cache=True, error_model="numpy", **_LEAF)
def dense(y_old, K, h, s, out):
    """SciPy RK45's quartic interpolant at fraction s of the step."""
    for i in range(y_old.shape[0]):
        acc = 0.0
        xp = 1.0
        for j in range(4):
            xp *= s
            c = 0.0
            for k in range(7):
                c += K[k, i] * DP[k, j]
            acc += c * xp
        out[i] = y_old[i] + h * acc
