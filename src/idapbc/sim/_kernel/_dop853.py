"""Dormand-Prince 8(5,3) (SciPy ``DOP853``): its stages, blended error norm and 7th-order dense output, their sums
written out from the tableau (data, :mod:`idapbc.sim._tableaux`) over its nonzero entries when they are compiled."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import types as nt
from numba.extending import overload

from idapbc.sim import _tableaux as _dop853  # SciPy's tableaux, copied (no scipy.integrate import at load)
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _B, _F, _I, DIST_T, LANES, RHS_T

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
_A8, _B8, _C8, _E3, _E5, _D8 = D8_A, D8_B, D8_C, D8_E3, D8_E5, D8_D


# The stage sums are written out from the tableau when the caller is compiled (:func:`_written`): a term for each
# nonzero entry (exact zeros left out, which leaves every sum unchanged), the coefficients as exact float literals,
# so each sum compiles to straight-line code (numba does not unroll a loop over a row's entries).
def _terms(row: np.ndarray, n: int, j: str) -> str:
    """``c_0 * K[0, j] + ...`` over the nonzero entries of ``row[:n]``, in order (the sum's order of operations)."""
    return " + ".join(f"{float(row[r])!r} * K[{r}, {j}]" for r in range(n) if row[r] != 0.0)


def _stages_source(lanes: bool) -> str:
    """The body of :func:`stages853` (one run) or of ``_lanes.lane_stages`` (LANES runs, entry j of lane j % LANES,
    its own t and h)."""
    if lanes:
        out = ["def impl(rhsv, dist, TS, Y, F0, H, K, YNEW, YTMP, W, TV, HJ):", "    L = LANES", "    NXL = Y.shape[0]",
               "    for j in range(NXL):", "        K[0, j] = F0[j]", "        HJ[j] = H[j % L]"]
        for s in range(1, D8_NS):
            out += ["    for j in range(NXL):", f"        YTMP[j] = Y[j] + ({_terms(D8_A[s], s, 'j')}) * HJ[j]",
                    "    for lane in range(L):", f"        TV[lane] = TS[lane] + {float(D8_C[s])!r} * H[lane]",
                    f"    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[{s}].ctypes, dist)"]
        out += ["    for j in range(NXL):", f"        YNEW[j] = Y[j] + HJ[j] * ({_terms(D8_B, D8_NS, 'j')})",
                "    for lane in range(L):", "        TV[lane] = TS[lane] + H[lane]",
                f"    rhsv(TV.ctypes, YNEW.ctypes, W.ctypes, K[{D8_NS}].ctypes, dist)"]
        return "\n".join(out)
    out = ["def impl(rhs, dist, t, y, f, h, K, y_new, ytmp, w):", "    NX = y.shape[0]", "    for i in range(NX):",
           "        K[0, i] = f[i]"]
    for s in range(1, D8_NS):
        out += ["    for i in range(NX):", f"        ytmp[i] = y[i] + ({_terms(D8_A[s], s, 'i')}) * h",
                f"    rhs(t + {float(D8_C[s])!r} * h, ytmp.ctypes, w.ctypes, K[{s}].ctypes, dist)"]
    out += ["    for i in range(NX):", f"        y_new[i] = y[i] + h * ({_terms(D8_B, D8_NS, 'i')})",
            f"    rhs(t + h, y_new.ctypes, w.ctypes, K[{D8_NS}].ctypes, dist)"]
    return "\n".join(out)


def _dense_source() -> str:
    """The body of :func:`prepare_dense853`: the three extra stages and the rows F[3:7] from D."""
    out = ["def impl(rhs, dist, t, y, y_new, h, K, F, ytmp, w):", "    NX = y.shape[0]"]
    for s in range(D8_NS + 1, D8_NSE):
        out += ["    for i in range(NX):", f"        ytmp[i] = y[i] + ({_terms(D8_A[s], s, 'i')}) * h",
                f"    rhs(t + {float(D8_C[s])!r} * h, ytmp.ctypes, w.ctypes, K[{s}].ctypes, dist)"]
    out += ["    for i in range(NX):", "        dy = y_new[i] - y[i]", "        F[0, i] = dy", "        F[1, i] = h * K[0, i] - dy",
            f"        F[2, i] = 2.0 * dy - h * (K[{D8_NS}, i] + K[0, i])"]
    out += [f"        F[{3 + r}, i] = h * ({_terms(D8_D[r], D8_NSE, 'i')})" for r in range(D8_D.shape[0])]
    return "\n".join(out)


def _error_source() -> str:
    """The body of :func:`error_terms`: the 5th- and 3rd-order error combinations of the stages at entry i."""
    return "\n".join(["def impl(K, i):", f"    a5 = {_terms(D8_E5, D8_NS, 'i')}", f"    a3 = {_terms(D8_E3, D8_NS, 'i')}",
                      "    return a5, a3"])


def _written(source: Callable[[], str]) -> Callable[..., Any]:
    """A stand-in whose code, compiled into (inlined in) its caller, is ``source()`` (made when the caller is
    typed, so numba caches it with the caller)."""

    def stub(*args: Any) -> Any:
        raise NotImplementedError  # only ever compiled

    def typer(*args: Any) -> Callable[..., Any]:
        namespace: dict[str, Any] = {"np": np, "LANES": LANES}
        exec(compile(source(), f"<idapbc DOP853 {source.__name__}>", "exec"), namespace)  # noqa: S102 - generated from the tableau
        return namespace["impl"]

    namespace: dict[str, Any] = {}
    exec(compile(source(), "<signature>", "exec"), namespace)  # noqa: S102 - the same code: its signature
    typer.__signature__ = inspect.signature(namespace["impl"])  # type: ignore[attr-defined]
    overload(stub, inline="always")(typer)
    return stub


_stages_one = _written(lambda: _stages_source(False))
_stages_lanes = _written(lambda: _stages_source(True))
_extra_stages = _written(_dense_source)
_error_combinations = _written(_error_source)


@_jit(nt.void(RHS_T, DIST_T, _F, _A, _A, _F, _A2, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def stages853(rhs, dist, t, y, f, h, K, y_new, ytmp, w):
    """One DOP853 step (SciPy ``rk_step`` with DOP853's tableau): stages into K[0:12], y_new, f(t + h, y_new) into
    K[12] (:func:`_stages_source`)."""
    _stages_one(rhs, dist, t, y, f, h, K, y_new, ytmp, w)


@_jit(nt.UniTuple(_F, 2)(_A2, _I), cache=True, error_model="numpy", **_LEAF)
def error_terms(K, i):
    """DOP853's 5th- and 3rd-order error combinations of the stages at entry i (before the step and the scale)."""
    return _error_combinations(K, i)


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
    """SciPy ``DOP853._dense_output_impl``: the three extra stages (K[13:16], three evaluations) and the 7 rows F
    (:func:`_dense_source`)."""
    _extra_stages(rhs, dist, t, y, y_new, h, K, F, ytmp, w)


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
