"""Dormand-Prince 8(5,3) (SciPy ``DOP853``): its stages, blended error norm and 7th-order dense output, written out
over the nonzero entries of the tableau (data, :mod:`idapbc.sim._tableaux`, whose pattern is checked here)."""

from __future__ import annotations

import numpy as np
from numba import types as nt

from idapbc.sim import _tableaux as _dop853  # SciPy's tableaux, copied (no scipy.integrate import at load)
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _B, _F, _I, DIST_T, RHS_T

__all__ = ["D8_NF", "D8_NS", "D8_NSE", "dense853", "error853", "error_terms", "prepare_dense853", "stages853"]

D8_NS = int(_dop853.N_STAGES)  # 12 stages; stage 13 is f(t + h, y_new)
D8_NSE = int(_dop853.N_STAGES_EXTENDED)  # 16: three more stages for the dense output
D8_A = np.ascontiguousarray(_dop853.A, dtype=float)
D8_B = np.ascontiguousarray(_dop853.B, dtype=float)
D8_C = np.ascontiguousarray(_dop853.C, dtype=float)
D8_E3 = np.ascontiguousarray(_dop853.E3, dtype=float)
D8_E5 = np.ascontiguousarray(_dop853.E5, dtype=float)
D8_D = np.ascontiguousarray(_dop853.D, dtype=float)
D8_NF = int(_dop853.INTERPOLATOR_POWER)  # 7 rows of the dense-output coefficients
if D8_NS != 12 or D8_NSE != 16 or D8_NF != 7 or D8_D.shape != (4, 16):  # pragma: no cover - SciPy changed its tableau
    raise ImportError("scipy.integrate._ivp.dop853_coefficients has an unexpected shape; idapbc's DOP853 needs updating")
# The stages below are written out, exact zeros of the tableau left out (which leaves every sum unchanged): the
# sums then compile to straight-line code.  They assume this pattern of nonzero entries.
_NONZERO = {"A": [(), (0,), (0, 1), (0, 2), (0, 2, 3), (0, 3, 4), (0, 3, 4, 5), (0, 3, 4, 5, 6), (0, 3, 4, 5, 6, 7),
                  (0, 3, 4, 5, 6, 7, 8), (0, 3, 4, 5, 6, 7, 8, 9), (0, 3, 4, 5, 6, 7, 8, 9, 10),
                  (0, 5, 6, 7, 8, 9, 10, 11), (0, 6, 7, 8, 9, 10, 11, 12), (0, 5, 6, 7, 10, 11, 12, 13),
                  (0, 5, 6, 7, 8, 12, 13, 14)],
            "B": (0, 5, 6, 7, 8, 9, 10, 11), "E3": (0, 5, 6, 7, 8, 9, 10, 11), "E5": (0, 5, 6, 7, 8, 9, 10, 11),
            "D": (0, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)}


def _nonzero(v: np.ndarray) -> tuple[int, ...]:
    return tuple(int(k) for k in np.flatnonzero(v))


if ([_nonzero(row) for row in D8_A] != [tuple(r) for r in _NONZERO["A"]]
        or any(_nonzero(v) != _NONZERO[k] for k, v in (("B", D8_B), ("E3", D8_E3), ("E5", D8_E5)))
        or any(_nonzero(row) != _NONZERO["D"] for row in D8_D)):  # pragma: no cover - SciPy changed its tableau
    raise ImportError("scipy.integrate._ivp.dop853_coefficients has new nonzero entries; idapbc's DOP853 needs updating")
_A8, _B8, _C8, _E3, _E5, _D8 = D8_A, D8_B, D8_C, D8_E3, D8_E5, D8_D


@_jit(nt.void(RHS_T, DIST_T, _F, _A, _A, _F, _A2, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def stages853(rhs, dist, t, y, f, h, K, y_new, ytmp, w):
    """One DOP853 step (SciPy ``rk_step`` with DOP853's tableau): stages into K[0:12], y_new, f(t + h, y_new) into K[12]."""
    NX = y.shape[0]
    for i in range(NX):
        K[0, i] = f[i]
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[1, 0] * K[0, i]) * h
    rhs(t + _C8[1] * h, ytmp.ctypes, w.ctypes, K[1].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[2, 0] * K[0, i] + _A8[2, 1] * K[1, i]) * h
    rhs(t + _C8[2] * h, ytmp.ctypes, w.ctypes, K[2].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[3, 0] * K[0, i] + _A8[3, 2] * K[2, i]) * h
    rhs(t + _C8[3] * h, ytmp.ctypes, w.ctypes, K[3].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[4, 0] * K[0, i] + _A8[4, 2] * K[2, i] + _A8[4, 3] * K[3, i]) * h
    rhs(t + _C8[4] * h, ytmp.ctypes, w.ctypes, K[4].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[5, 0] * K[0, i] + _A8[5, 3] * K[3, i] + _A8[5, 4] * K[4, i]) * h
    rhs(t + _C8[5] * h, ytmp.ctypes, w.ctypes, K[5].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[6, 0] * K[0, i] + _A8[6, 3] * K[3, i] + _A8[6, 4] * K[4, i] + _A8[6, 5] * K[5, i]) * h
    rhs(t + _C8[6] * h, ytmp.ctypes, w.ctypes, K[6].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[7, 0] * K[0, i] + _A8[7, 3] * K[3, i] + _A8[7, 4] * K[4, i] + _A8[7, 5] * K[5, i] +
                          _A8[7, 6] * K[6, i]) * h
    rhs(t + _C8[7] * h, ytmp.ctypes, w.ctypes, K[7].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[8, 0] * K[0, i] + _A8[8, 3] * K[3, i] + _A8[8, 4] * K[4, i] + _A8[8, 5] * K[5, i] +
                          _A8[8, 6] * K[6, i] + _A8[8, 7] * K[7, i]) * h
    rhs(t + _C8[8] * h, ytmp.ctypes, w.ctypes, K[8].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[9, 0] * K[0, i] + _A8[9, 3] * K[3, i] + _A8[9, 4] * K[4, i] + _A8[9, 5] * K[5, i] +
                          _A8[9, 6] * K[6, i] + _A8[9, 7] * K[7, i] + _A8[9, 8] * K[8, i]) * h
    rhs(t + _C8[9] * h, ytmp.ctypes, w.ctypes, K[9].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[10, 0] * K[0, i] + _A8[10, 3] * K[3, i] + _A8[10, 4] * K[4, i] + _A8[10, 5] * K[5, i] +
                          _A8[10, 6] * K[6, i] + _A8[10, 7] * K[7, i] + _A8[10, 8] * K[8, i] +
                          _A8[10, 9] * K[9, i]) * h
    rhs(t + _C8[10] * h, ytmp.ctypes, w.ctypes, K[10].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[11, 0] * K[0, i] + _A8[11, 3] * K[3, i] + _A8[11, 4] * K[4, i] + _A8[11, 5] * K[5, i] +
                          _A8[11, 6] * K[6, i] + _A8[11, 7] * K[7, i] + _A8[11, 8] * K[8, i] + _A8[11, 9] * K[9, i] +
                          _A8[11, 10] * K[10, i]) * h
    rhs(t + _C8[11] * h, ytmp.ctypes, w.ctypes, K[11].ctypes, dist)
    for i in range(NX):
        y_new[i] = y[i] + h * (_B8[0] * K[0, i] + _B8[5] * K[5, i] + _B8[6] * K[6, i] + _B8[7] * K[7, i] +
                               _B8[8] * K[8, i] + _B8[9] * K[9, i] + _B8[10] * K[10, i] + _B8[11] * K[11, i])
    rhs(t + h, y_new.ctypes, w.ctypes, K[12].ctypes, dist)


@_jit(nt.UniTuple(_F, 2)(_A2, _I), cache=True, error_model="numpy", **_LEAF)
def error_terms(K, i):
    """DOP853's 5th- and 3rd-order error combinations of the stages at entry i (before the step and the scale)."""
    a5 = (_E5[0] * K[0, i] + _E5[5] * K[5, i] + _E5[6] * K[6, i] + _E5[7] * K[7, i] + _E5[8] * K[8, i] +
          _E5[9] * K[9, i] + _E5[10] * K[10, i] + _E5[11] * K[11, i])
    a3 = (_E3[0] * K[0, i] + _E3[5] * K[5, i] + _E3[6] * K[6, i] + _E3[7] * K[7, i] + _E3[8] * K[8, i] +
          _E3[9] * K[9, i] + _E3[10] * K[10, i] + _E3[11] * K[11, i])
    return a5, a3


@_jit(nt.Tuple((_F, _B))(_A2, _A, _A, _F, _F, _F), cache=True, error_model="numpy", **_LEAF)
def error853(K, y, y_new, h, rtol, atol):
    """SciPy ``DOP853._estimate_error_norm`` (the 5th- and 3rd-order estimates blended) and whether y_new, f_new are finite."""
    NX = y.shape[0]
    e5n = 0.0
    e3n = 0.0
    finite = True
    for i in range(NX):
        sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
        a5, a3 = error_terms(K, i)
        e5 = a5 / sc
        e3 = a3 / sc
        e5n += e5 * e5
        e3n += e3 * e3
        if not (np.isfinite(y_new[i]) and np.isfinite(K[12, i])):
            finite = False
    if e5n == 0.0 and e3n == 0.0:
        return 0.0, finite
    return abs(h) * e5n / np.sqrt((e5n + 0.01 * e3n) * NX), finite


@_jit(nt.void(RHS_T, DIST_T, _F, _A, _A, _F, _A2, _A2, _A, _A), cache=True, error_model="numpy", **_LEAF)
def prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w):
    """SciPy ``DOP853._dense_output_impl``: the three extra stages (K[13:16], three evaluations) and the 7 rows F."""
    NX = y.shape[0]
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[13, 0] * K[0, i] + _A8[13, 6] * K[6, i] + _A8[13, 7] * K[7, i] + _A8[13, 8] * K[8, i] +
                          _A8[13, 9] * K[9, i] + _A8[13, 10] * K[10, i] + _A8[13, 11] * K[11, i] +
                          _A8[13, 12] * K[12, i]) * h
    rhs(t + _C8[13] * h, ytmp.ctypes, w.ctypes, K[13].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[14, 0] * K[0, i] + _A8[14, 5] * K[5, i] + _A8[14, 6] * K[6, i] + _A8[14, 7] * K[7, i] +
                          _A8[14, 10] * K[10, i] + _A8[14, 11] * K[11, i] + _A8[14, 12] * K[12, i] +
                          _A8[14, 13] * K[13, i]) * h
    rhs(t + _C8[14] * h, ytmp.ctypes, w.ctypes, K[14].ctypes, dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[15, 0] * K[0, i] + _A8[15, 5] * K[5, i] + _A8[15, 6] * K[6, i] + _A8[15, 7] * K[7, i] +
                          _A8[15, 8] * K[8, i] + _A8[15, 12] * K[12, i] + _A8[15, 13] * K[13, i] +
                          _A8[15, 14] * K[14, i]) * h
    rhs(t + _C8[15] * h, ytmp.ctypes, w.ctypes, K[15].ctypes, dist)
    for i in range(NX):
        dy = y_new[i] - y[i]
        F[0, i] = dy
        F[1, i] = h * K[0, i] - dy
        F[2, i] = 2.0 * dy - h * (K[12, i] + K[0, i])
        F[3, i] = h * (_D8[0, 0] * K[0, i] + _D8[0, 5] * K[5, i] + _D8[0, 6] * K[6, i] + _D8[0, 7] * K[7, i] +
                       _D8[0, 8] * K[8, i] + _D8[0, 9] * K[9, i] + _D8[0, 10] * K[10, i] + _D8[0, 11] * K[11, i] +
                       _D8[0, 12] * K[12, i] + _D8[0, 13] * K[13, i] + _D8[0, 14] * K[14, i] + _D8[0, 15] * K[15, i])
        F[4, i] = h * (_D8[1, 0] * K[0, i] + _D8[1, 5] * K[5, i] + _D8[1, 6] * K[6, i] + _D8[1, 7] * K[7, i] +
                       _D8[1, 8] * K[8, i] + _D8[1, 9] * K[9, i] + _D8[1, 10] * K[10, i] + _D8[1, 11] * K[11, i] +
                       _D8[1, 12] * K[12, i] + _D8[1, 13] * K[13, i] + _D8[1, 14] * K[14, i] + _D8[1, 15] * K[15, i])
        F[5, i] = h * (_D8[2, 0] * K[0, i] + _D8[2, 5] * K[5, i] + _D8[2, 6] * K[6, i] + _D8[2, 7] * K[7, i] +
                       _D8[2, 8] * K[8, i] + _D8[2, 9] * K[9, i] + _D8[2, 10] * K[10, i] + _D8[2, 11] * K[11, i] +
                       _D8[2, 12] * K[12, i] + _D8[2, 13] * K[13, i] + _D8[2, 14] * K[14, i] + _D8[2, 15] * K[15, i])
        F[6, i] = h * (_D8[3, 0] * K[0, i] + _D8[3, 5] * K[5, i] + _D8[3, 6] * K[6, i] + _D8[3, 7] * K[7, i] +
                       _D8[3, 8] * K[8, i] + _D8[3, 9] * K[9, i] + _D8[3, 10] * K[10, i] + _D8[3, 11] * K[11, i] +
                       _D8[3, 12] * K[12, i] + _D8[3, 13] * K[13, i] + _D8[3, 14] * K[14, i] + _D8[3, 15] * K[15, i])


@_jit(nt.void(_A, _A2, _F, _A), cache=True, error_model="numpy", **_LEAF)
def dense853(y_old, F, s, out):
    """SciPy ``Dop853DenseOutput`` (7th order) at fraction s of the step: its loop over the 7 rows of F (s and
    1 - s alternating), unrolled (D8_NF = 7 is checked at import)."""
    r = 1.0 - s
    for i in range(y_old.shape[0]):
        acc = F[6, i] * s
        acc = (acc + F[5, i]) * r
        acc = (acc + F[4, i]) * s
        acc = (acc + F[3, i]) * r
        acc = (acc + F[2, i]) * s
        acc = (acc + F[1, i]) * r
        acc = (acc + F[0, i]) * s
        out[i] = y_old[i] + acc
