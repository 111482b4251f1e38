"""Dormand-Prince 5(4) (SciPy ``RK45``): its tableau (data, :mod:`idapbc.sim._tableaux`), one step attempt on any
field (:mod:`._fields`) and the quartic interpolant."""

from __future__ import annotations

import numpy as np
from numba import njit
from numba import types as nt

from idapbc.sim import _tableaux
from idapbc.sim._kernel._fields import stage
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _F

__all__ = ["DP", "RK_A", "RK_B", "RK_C", "RK_E", "attempt45", "dense"]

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


@njit(cache=True, error_model="numpy", **_LEAF)
def attempt45(fld, t, y, f, h, K, y_new, ytmp, w, rtol, atol):
    """One RK45 step attempt (SciPy ``rk_step``) on the field ``fld`` (:mod:`._fields`; compiled for each kind of
    field): stages into K[0:7] (K[6] = the field at (t + h, y_new)), y_new, and ``(RMS error norm, whether y_new
    and the last stage are finite)`` (the norm is not taken when they are not)."""
    NX = y.shape[0]
    for i in range(NX):
        K[0, i] = f[i]
    for s in range(1, 7):
        if s < 6:
            for i in range(NX):
                acc = 0.0
                for r in range(s):
                    acc += RK_A[s, r] * K[r, i]
                ytmp[i] = y[i] + h * acc
            stage(fld, t + RK_C[s] * h, ytmp, w, K, s)
        else:
            for i in range(NX):
                acc = 0.0
                for r in range(6):
                    acc += RK_B[r] * K[r, i]
                y_new[i] = y[i] + h * acc
            stage(fld, t + h, y_new, w, K, 6)
    finite = True
    err = 0.0
    for i in range(NX):
        acc = 0.0
        for r in range(7):
            acc += RK_E[r] * K[r, i]
        e = h * acc / (atol + max(abs(y[i]), abs(y_new[i])) * rtol)
        err += e * e
        if not (np.isfinite(y_new[i]) and np.isfinite(K[6, i])):
            finite = False
    if not finite:
        return err, False
    return np.sqrt(err / NX), True
