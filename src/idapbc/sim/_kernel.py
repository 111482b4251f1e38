"""The generic, model-independent part of every native closed loop, compiled once per installation.

A generated closed-loop module (:mod:`idapbc.sim._native`) defines three
numba functions with fixed signatures, straight-line code for one model and
design:

* ``rhs(t, x, w, dx, dist)``: the closed loop (2.18) with the law (2.15)/(2.19)
  (its inputs written into ``w``), or the held input;
* ``observe(x, w, dist) -> Hd``: the desired Hamiltonian (2.10);
* ``lengths(x, w, out)``: the cable lengths.

They are passed to the integrators below as first-class function values
(``numba.types.FunctionType``), so this module is compiled (and cached by
numba, ``cache=True``) once, whatever the model: a new model only compiles its
three functions, and the law is compiled once, inside ``rhs`` (the kernel
gets the law at a point from ``rhs`` with the hold switched off).  ``dist`` is :func:`distribute` (the tension distribution for
m > n), passed the same way so that a model's functions never link its code.
Everything a run needs lives in one work vector ``w``
(:func:`layout`): flags, bounds, the held input, the law's outputs, plant and
controller parameters, Kv and scratch space for the tension distribution.

Two integrators share one driver (:func:`run_one`, ``method`` 0 or 1):
Dormand-Prince 5(4) with SciPy RK45's step control (same initial step, safety
0.9, factor bounds 0.2 and 10, RMS error norm) and its quartic dense output,
and Dormand-Prince 8(5,3) with SciPy DOP853's (the tableau of
``scipy.integrate._ivp.dop853_coefficients``, the blended 5th/3rd-order error
norm, exponent -1/8, initial step for error order 7) and its 7th-order dense
output, whose three extra stages are computed only for steps that hold an
output sample or an event (as SciPy computes them lazily).  Both take the same
steps and right-hand-side evaluations as ``solve_ivp`` with the same method.
The driver does event location by bisection on the interpolant, zero-order
hold and seeded measurement noise.  Status codes: 0 reached t_final, 1
non-finite state, 2 cable slack, 3 left the box, 4 step size too small, 5 too
many steps.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np
from numba import types as nt
from numba.experimental import structref

from idapbc.numeric import W_HELD, W_LO, W_MARGIN, W_SAME, layout
from idapbc.sim import _tableaux as _dop853  # SciPy's tableaux, copied (no scipy.integrate import at load)
from idapbc.sim._options import SWITCH_PROBES

try:
    from numba.core.options import DefaultOptions as _NumbaOptions

    _LEAF = {"_nrt": False} if hasattr(_NumbaOptions, "_nrt") else {}  # see _stage
except ImportError:  # pragma: no cover - another numba
    _LEAF = {}

__all__ = ["DIST_T", "LEN_T", "SW_SIG", "SW_T", "METHODS", "FunctionValue", "entry", "function_value", "OBS_T", "RHS_T", "distribute", "layout", "observe_at", "outputs_at", "run_batch", "run_one", "sample_errors",
           "Functions", "FUNCTIONS_T", "make_functions", "run_one_f", "outputs_at_f", "ready", "ready_all"]

_F = nt.float64
_I = nt.int64
_B = nt.boolean
_A = nt.float64[::1]
_A2 = nt.float64[:, ::1]
_A3 = nt.float64[:, :, ::1]
_IA = nt.int64[::1]
DIST_SIG = nt.void(_A, _I, _I, _I, _I, _I, _I, _I, _I)
DIST_T = nt.FunctionType(DIST_SIG)
RHS_SIG = nt.void(_F, _A, _A, _A, DIST_T)
OBS_SIG = _F(_A, _A, DIST_T)
LEN_SIG = nt.void(_A, _A, _A)
SW_SIG = nt.void(_F, _A, _A, _A)  # switch(t, x, w, out): margins of the mode switches; jump(t, x, w, flags)
SW_T = nt.FunctionType(SW_SIG)
RHS_T = nt.FunctionType(RHS_SIG)
OBS_T = nt.FunctionType(OBS_SIG)
LEN_T = nt.FunctionType(LEN_SIG)



_READY_LOCK = threading.RLock()
_DECLARED: dict[int, tuple[Any, Any]] = {}  # id(dispatcher) -> (dispatcher, signature), in definition order


def _jit(sig: Any, **options: Any) -> Any:
    """``numba.njit(sig, **options)`` compiled (or loaded from numba's cache) at first use, not at import.

    Loading all 26 compiled functions from the cache took about 0.75 s of every process that simulates; a single
    run needs a few of them (a caller loaded from the cache carries its callees' code), a batch others.
    :func:`ready` compiles one with its declared signature and then disables further compilation, so it behaves
    like an eagerly declared function (arguments converted to the signature, never a second specialization).
    """

    def wrap(fn: Any) -> Any:
        dispatcher = nb.njit(**options)(fn)
        _DECLARED[id(dispatcher)] = (dispatcher, sig)
        return dispatcher

    return wrap


def ready(dispatcher: Any) -> Any:
    """``dispatcher`` compiled with its declared signature (loaded from numba's cache after the first time)."""
    declared = _DECLARED.get(id(dispatcher))
    if declared is not None and not dispatcher.overloads:
        with _READY_LOCK:
            if not dispatcher.overloads:
                dispatcher.compile(declared[1])
                dispatcher.disable_compile()
    return dispatcher


def ready_all(progress: Callable[[str | None], None] | None = None) -> int:
    """Compile (or load) every kernel function, callees first (``idapbc warmup``); returns how many.

    ``progress(name)`` is called before each function, ``progress(None)`` after it."""
    for dispatcher, _ in list(_DECLARED.values()):
        if progress is not None:
            progress(dispatcher.py_func.__name__)
        ready(dispatcher)
        if progress is not None:
            progress(None)
    return len(_DECLARED)


class FunctionValue(nt.WrapperAddressProtocol):
    """A compiled function passed to the kernel as a first-class function value, its address looked up once.

    Numba resolves a dispatcher given for a ``FunctionType`` argument at every call from Python (about 30 us
    each, 120 us for the four functions of a run); this object hands numba the address directly.
    """

    def __init__(self, dispatcher: object, sig: object) -> None:
        from numba.experimental.function_type import _get_wrapper_address  # see function_value for the fallback

        ready(dispatcher)
        self.dispatcher = dispatcher  # keeps the compiled code alive
        self._sig = sig
        self._addr = _get_wrapper_address(dispatcher, sig)

    def __wrapper_address__(self) -> int:
        return self._addr

    def signature(self) -> object:
        return self._sig

    def __reduce__(self) -> tuple[object, tuple[object, object]]:  # an address never leaves its process
        return FunctionValue, (self.dispatcher, self._sig)


def function_value(dispatcher: object, sig: object) -> object:
    """:class:`FunctionValue` of ``dispatcher``, or the dispatcher itself (slower per call from Python, same
    results) where this numba does not have the private helper it relies on."""
    try:
        return FunctionValue(dispatcher, sig)
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - another numba
        return dispatcher


def entry(dispatcher: object) -> object:
    """The compiled entry point of a kernel function with one explicit signature: a call skips numba's type
    resolution of the arguments (the caller passes exactly the declared types), else the dispatcher itself."""
    ready(dispatcher)
    try:
        return dispatcher.overloads[dispatcher.signatures[0]].entry_point  # type: ignore[attr-defined]
    except (AttributeError, IndexError, KeyError):  # pragma: no cover - another numba
        return dispatcher


# the work vector's header and blocks are laid out by idapbc.numeric.layout (the generated code's contract)


# ------------------------------------------------------------------ tension distribution (control/_redundant.py)
_PIVOT = 1e-12


@_jit(_B(_A, _I, _I, _I, _I, _I, _I), cache=True, error_model="numpy", **_LEAF)
def _solve_free(w, n, m, oG, of, ob, os_):
    """u = base + G_F^T (G_F G_F^T)^-1 (f - G base) on the free entries (flags at os_ + n*n + 2n + m); False if rank lost."""
    oA = os_
    oy = os_ + n * n
    ox = oy + n
    ofree = ox + n
    ou = ofree + m
    for i in range(n):
        acc = w[of + i]
        for a in range(m):
            acc -= w[oG + i * m + a] * w[ob + a]
        w[oy + i] = acc
    scale = 0.0
    for i in range(n):
        for j in range(i + 1):
            acc = 0.0
            for a in range(m):
                if w[ofree + a] != 0.0:
                    acc += w[oG + i * m + a] * w[oG + j * m + a]
            w[oA + i * n + j] = acc
        scale = max(scale, w[oA + i * n + i])
    scale = max(scale, 1e-300)
    # L D L^T in place (L strictly below the diagonal, D on it)
    for j in range(n):
        d = w[oA + j * n + j]
        for k in range(j):
            d -= w[oA + j * n + k] ** 2 * w[oA + k * n + k]
        if not d > _PIVOT * scale:
            return False
        w[oA + j * n + j] = d
        for i in range(j + 1, n):
            acc = w[oA + i * n + j]
            for k in range(j):
                acc -= w[oA + i * n + k] * w[oA + j * n + k] * w[oA + k * n + k]
            w[oA + i * n + j] = acc / d
    for i in range(n):
        acc = w[oy + i]
        for k in range(i):
            acc -= w[oA + i * n + k] * w[oy + k]
        w[oy + i] = acc
    for i in range(n - 1, -1, -1):
        acc = w[oy + i] / w[oA + i * n + i]
        for k in range(i + 1, n):
            acc -= w[oA + k * n + i] * w[ox + k]
        w[ox + i] = acc
    for a in range(m):
        v = w[ob + a]
        if w[ofree + a] != 0.0:
            for i in range(n):
                v += w[oG + i * m + a] * w[ox + i]
        w[ou + a] = v
    return True


def distribute_footprint(n: int, m: int, oG: int, of: int, olo: int, ohi: int, ouu: int,
                         os_: int) -> tuple[list[int], list[int]]:
    """The entries of ``w`` that :func:`distribute` (and ``_solve_free``) may read, and those they may write: the
    lane code copies only these between a lane's entries and the scalar array it calls the function on
    (tests/test_lanes.py checks both sets against the function)."""
    scratch = range(os_, os_ + n * n + 2 * n + 2 * m)  # L D L^T, y, x, the free flags, the last solution
    reads = {W_MARGIN, *range(olo, olo + m), *range(ohi, ohi + m), *range(oG, oG + n * m), *range(of, of + n),
             *range(ouu, ouu + m), *scratch}
    return sorted(reads), sorted({*range(ouu, ouu + m), *scratch})


@_jit(DIST_SIG, cache=True, error_model="numpy", **_LEAF)
def distribute(w, n, m, oG, of, olo, ohi, ouu, os_):
    """Tensions with ``G u = f`` nearest the reference, clamped (the algorithm of control/_redundant.py) into w[ouu:].

    ``G`` is row-major at ``w[oG:]``, ``f`` at ``w[of:]``, scratch at ``w[os_:]`` (n*n + 2n + 2m entries);
    ``w[ouu:]`` holds the base vector (reference, or the bound of a fixed entry) during the iteration.
    A failed solve leaves the last solution in place (``_solve_free`` writes only on success).
    """
    ofree = os_ + n * n + 2 * n
    ou = ofree + m
    margin = w[W_MARGIN]
    for a in range(m):
        lo = w[olo + a]
        hi = w[ohi + a]
        flo = np.isfinite(lo)
        fhi = np.isfinite(hi)
        if flo and fhi:
            ref = 0.5 * (lo + hi)
        elif flo:
            ref = lo + margin
        elif fhi:
            ref = hi - margin
        else:
            ref = 0.0
        w[ouu + a] = ref
        w[ofree + a] = 1.0
    if not _solve_free(w, n, m, oG, of, ouu, os_):
        for a in range(m):  # G lost rank at this configuration: no tensions produce f (the run stops non-finite)
            w[ouu + a] = np.nan
        return
    for _ in range(m - n):
        worst = 0.0
        which = -1
        for a in range(m):
            if w[ofree + a] != 0.0:
                v = max(w[olo + a] - w[ou + a], w[ou + a] - w[ohi + a])
                if v > worst:
                    worst = v
                    which = a
        if which < 0:
            break
        if w[olo + which] - w[ou + which] > w[ou + which] - w[ohi + which]:
            w[ouu + which] = w[olo + which]
        else:
            w[ouu + which] = w[ohi + which]
        w[ofree + which] = 0.0
        if not _solve_free(w, n, m, oG, of, ouu, os_):
            break
    for a in range(m):
        w[ouu + a] = w[ou + a]


# The helpers below allocate nothing, so they are compiled without numba's reference counting (``_nrt=False``):
# with it, every array argument of a call and every row view ``K[s]`` costs an atomic increment and decrement of
# the array's reference count (``lock inc/dec``), measured at 13 % of a DOP853 batch run's time.  The option is
# numba's (``DefaultOptions._nrt``); a numba without it compiles them with reference counting (slower, same results).


@_jit(nt.void(RHS_T, DIST_T, _F, _A, _A, _A2, _I), cache=True, error_model="numpy", **_LEAF)
def _stage(rhs, dist, t, x, w, K, s):
    """``K[s] = rhs(t, x)`` (the row view made without reference counting)."""
    rhs(t, x, w, K[s], dist)


# ------------------------------------------------------------------ Dormand-Prince 5(4), SciPy RK45's step control
RK_A = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],
                 [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
                 [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
                 [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
                 [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
                 [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0]])
RK_B = np.array([35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0])
RK_C = np.array([0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0])
RK_E = np.array([-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0])
DP = np.ascontiguousarray(_dop853.RK45_P, dtype=float)
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0

METHODS = ("dopri5", "dop853")  # the ``method`` codes 0 and 1 of run_one and run_batch

# ------------------------------------------------------------------ Dormand-Prince 8(5,3), SciPy DOP853's step control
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
    rhs(t + _C8[1] * h, ytmp, w, K[1], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[2, 0] * K[0, i] + _A8[2, 1] * K[1, i]) * h
    rhs(t + _C8[2] * h, ytmp, w, K[2], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[3, 0] * K[0, i] + _A8[3, 2] * K[2, i]) * h
    rhs(t + _C8[3] * h, ytmp, w, K[3], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[4, 0] * K[0, i] + _A8[4, 2] * K[2, i] + _A8[4, 3] * K[3, i]) * h
    rhs(t + _C8[4] * h, ytmp, w, K[4], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[5, 0] * K[0, i] + _A8[5, 3] * K[3, i] + _A8[5, 4] * K[4, i]) * h
    rhs(t + _C8[5] * h, ytmp, w, K[5], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[6, 0] * K[0, i] + _A8[6, 3] * K[3, i] + _A8[6, 4] * K[4, i] + _A8[6, 5] * K[5, i]) * h
    rhs(t + _C8[6] * h, ytmp, w, K[6], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[7, 0] * K[0, i] + _A8[7, 3] * K[3, i] + _A8[7, 4] * K[4, i] + _A8[7, 5] * K[5, i] +
                          _A8[7, 6] * K[6, i]) * h
    rhs(t + _C8[7] * h, ytmp, w, K[7], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[8, 0] * K[0, i] + _A8[8, 3] * K[3, i] + _A8[8, 4] * K[4, i] + _A8[8, 5] * K[5, i] +
                          _A8[8, 6] * K[6, i] + _A8[8, 7] * K[7, i]) * h
    rhs(t + _C8[8] * h, ytmp, w, K[8], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[9, 0] * K[0, i] + _A8[9, 3] * K[3, i] + _A8[9, 4] * K[4, i] + _A8[9, 5] * K[5, i] +
                          _A8[9, 6] * K[6, i] + _A8[9, 7] * K[7, i] + _A8[9, 8] * K[8, i]) * h
    rhs(t + _C8[9] * h, ytmp, w, K[9], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[10, 0] * K[0, i] + _A8[10, 3] * K[3, i] + _A8[10, 4] * K[4, i] + _A8[10, 5] * K[5, i] +
                          _A8[10, 6] * K[6, i] + _A8[10, 7] * K[7, i] + _A8[10, 8] * K[8, i] +
                          _A8[10, 9] * K[9, i]) * h
    rhs(t + _C8[10] * h, ytmp, w, K[10], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[11, 0] * K[0, i] + _A8[11, 3] * K[3, i] + _A8[11, 4] * K[4, i] + _A8[11, 5] * K[5, i] +
                          _A8[11, 6] * K[6, i] + _A8[11, 7] * K[7, i] + _A8[11, 8] * K[8, i] + _A8[11, 9] * K[9, i] +
                          _A8[11, 10] * K[10, i]) * h
    rhs(t + _C8[11] * h, ytmp, w, K[11], dist)
    for i in range(NX):
        y_new[i] = y[i] + h * (_B8[0] * K[0, i] + _B8[5] * K[5, i] + _B8[6] * K[6, i] + _B8[7] * K[7, i] +
                               _B8[8] * K[8, i] + _B8[9] * K[9, i] + _B8[10] * K[10, i] + _B8[11] * K[11, i])
    rhs(t + h, y_new, w, K[12], dist)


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
    rhs(t + _C8[13] * h, ytmp, w, K[13], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[14, 0] * K[0, i] + _A8[14, 5] * K[5, i] + _A8[14, 6] * K[6, i] + _A8[14, 7] * K[7, i] +
                          _A8[14, 10] * K[10, i] + _A8[14, 11] * K[11, i] + _A8[14, 12] * K[12, i] +
                          _A8[14, 13] * K[13, i]) * h
    rhs(t + _C8[14] * h, ytmp, w, K[14], dist)
    for i in range(NX):
        ytmp[i] = y[i] + (_A8[15, 0] * K[0, i] + _A8[15, 5] * K[5, i] + _A8[15, 6] * K[6, i] + _A8[15, 7] * K[7, i] +
                          _A8[15, 8] * K[8, i] + _A8[15, 12] * K[12, i] + _A8[15, 13] * K[13, i] +
                          _A8[15, 14] * K[14, i]) * h
    rhs(t + _C8[15] * h, ytmp, w, K[15], dist)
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


@_jit(nt.Tuple((_F, _I))(_A, _A, _I, _I, _I, _A, _B, _A, _A, _B), cache=True, error_model="numpy", **_LEAF)
def event_margin(x, w, stride, lane, nm, lo_slack, check_slack, box_lo, box_hi, use_box):
    """Smallest margin of the slack and box events (negative when one fired) and which (2 or 3), of the state and
    work vector whose entry k is at ``k * stride + lane`` (one run: 1, 0; lanes: LANES, the lane)."""
    g = np.inf
    which = 0
    ou = W_LO + 3 * nm
    if check_slack:
        for a in range(nm):
            m = w[(ou + a) * stride + lane] - lo_slack[a]
            if m < g:
                g = m
                which = 2
    if use_box:
        for i in range(box_lo.shape[0]):
            xi = x[i * stride + lane]
            m = min(xi - box_lo[i], box_hi[i] - xi)
            if m < g:
                g = m
                which = 3
    return g, which


@_jit(nt.Tuple((_F, _I))(_A, _A, _I, _A, _B, _A, _A, _B), cache=True, error_model="numpy", **_LEAF)
def event_value(x, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box):
    """:func:`event_margin` of one run."""
    return event_margin(x, w, 1, 0, nm, lo_slack, check_slack, box_lo, box_hi, use_box)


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


@_jit(nt.void(RHS_T, DIST_T, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def law_at(rhs, dist, x, w, scratch):
    """The law (not the held input) at ``x`` into ``w``: ``rhs`` with the hold switched off (dx into scratch)."""
    held = w[W_HELD]
    w[W_HELD] = 0.0
    rhs(0.0, x, w, scratch, dist)
    w[W_HELD] = held


@_jit(_F(OBS_T, DIST_T, _A, _A), cache=True, error_model="numpy", **_LEAF)
def observe_at(observe, dist, x, w):
    """Hd at ``x`` (``observe`` called from compiled code, whatever compiled it)."""
    return observe(x, w, dist)


@_jit(nt.void(RHS_T, OBS_T, LEN_T, DIST_T, _I, _I, _F, _A, _A, _A, _A, _A2, _A2, _A2, _A, _A2), cache=True,
         error_model="numpy", **_LEAF)
def record(rhs, observe, lengths, dist, nm, k, tk, x, w, scratch, T, Y, U, UU, HD, L):
    """Store one output sample: state, and unless ``U`` has no rows (outputs computed later, :func:`outputs_at`)
    the inputs (held or not), unsaturated law, Hd, lengths; with no rows of ``U``, Hd still when ``HD`` has rows."""
    T[k] = tk
    for i in range(x.shape[0]):
        Y[k, i] = x[i]
    if U.shape[0] == 0:
        if HD.shape[0] > 0:
            HD[k] = observe(x, w, dist)
        return
    law_at(rhs, dist, x, w, scratch)
    HD[k] = observe(x, w, dist)
    held = w[W_HELD] != 0.0
    ouh = W_LO + 2 * nm
    ou = ouh + nm
    for a in range(nm):
        UU[k, a] = w[ou + nm + a]
        U[k, a] = w[ouh + a] if held else w[ou + a]
    lengths(x, w, L[k])


@_jit(nt.void(RHS_T, DIST_T, _I, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def sample_input(rhs, dist, nm, xm, w, scratch):
    """Zero-order hold: the law at the measured state, stored as the held input."""
    law_at(rhs, dist, xm, w, scratch)
    ouh = W_LO + 2 * nm
    for a in range(nm):
        w[ouh + a] = w[ouh + nm + a]


@_jit(nt.void(_I, _A, _A2, _A2, _F, _F, _A), cache=True, error_model="numpy", **_LEAF)
def interpolate(method, y_old, K, F, h, s, out):
    """The method's dense output at fraction s of the step: RK45's quartic (K) or DOP853's 7th-order one (F)."""
    if method == 0:
        dense(y_old, K, h, s, out)
    else:
        dense853(y_old, F, s, out)



# metrics accumulated along the accepted steps (batches and single runs): no dense output is needed for them; an
# accumulator of NACC + 2 m entries also keeps the minimum and maximum of each input (entries NACC.., NACC + m..)
A_E0, A_OUT, A_SETTLE, A_EF, A_UMIN, A_UMAX, A_UABS, A_VIOL, A_HD0, A_HDP, A_HINC, A_COUNT, A_T = range(13)
NACC = 13


@_jit(nt.void(_A, _F, _A, _A, _I, _I, _I, _A, _F, _F), cache=True, error_model="numpy", **_LEAF)
def accumulate_at(acc, t, x, w, stride, lane, nm, target, band, hd):
    """Add the point (t, x) to the running metrics (the law at x is in ``w``; the held input when held); entry k of
    x and w at ``k * stride + lane`` (one run: 1, 0; lanes: LANES, the lane)."""
    e = 0.0
    for i in range(target.shape[0]):
        e += (x[i * stride + lane] - target[i]) ** 2
    e = np.sqrt(e)
    first = acc[A_COUNT] == 0.0
    if first:
        acc[A_E0] = e
        acc[A_SETTLE] = t
        acc[A_HD0] = hd
        acc[A_UMIN] = np.inf
        acc[A_UMAX] = -np.inf
    else:
        acc[A_HINC] = max(acc[A_HINC], hd - acc[A_HDP])
    if e > band * acc[A_E0]:
        acc[A_OUT] = 1.0  # settling pending: the next point inside the band
    elif acc[A_OUT] != 0.0:
        acc[A_OUT] = 0.0
        acc[A_SETTLE] = t
    held = w[W_HELD * stride + lane] != 0.0
    ouh = W_LO + 2 * nm
    per_input = acc.shape[0] >= NACC + 2 * nm  # the extremes of each input too (single runs)
    for a in range(nm):
        u = w[(ouh + a) * stride + lane] if held else w[(ouh + nm + a) * stride + lane]
        uu = w[(ouh + 2 * nm + a) * stride + lane]
        acc[A_UMIN] = min(acc[A_UMIN], u)
        acc[A_UMAX] = max(acc[A_UMAX], u)
        acc[A_UABS] = max(acc[A_UABS], abs(u))
        acc[A_VIOL] = max(acc[A_VIOL], w[(W_LO + a) * stride + lane] - uu, uu - w[(W_LO + nm + a) * stride + lane])
        if per_input:
            if first:
                acc[NACC + a] = u
                acc[NACC + nm + a] = u
            else:
                acc[NACC + a] = min(acc[NACC + a], u)
                acc[NACC + nm + a] = max(acc[NACC + nm + a], u)
    acc[A_HDP] = hd
    acc[A_EF] = e
    acc[A_T] = t
    acc[A_COUNT] += 1.0


@_jit(nt.void(_A, _F, _A, _A, _I, _A, _F, _F), cache=True, error_model="numpy", **_LEAF)
def accumulate(acc, t, x, w, nm, target, band, hd):
    """:func:`accumulate_at` of one run."""
    accumulate_at(acc, t, x, w, 1, 0, nm, target, band, hd)


@_jit(nt.void(_A, _I, _I, _A), cache=True, error_model="numpy", **_LEAF)
def finish(acc, status, nfev, met):
    """The accumulated metrics into the columns of METRICS (_native.py)."""
    if acc[A_E0] == 0.0:
        st = 0.0
    elif acc[A_OUT] != 0.0:
        st = np.nan
    else:
        st = acc[A_SETTLE]
    met[0] = status
    met[1] = acc[A_T]
    met[2] = acc[A_EF]
    met[3] = st
    met[4] = acc[A_UMIN]
    met[5] = acc[A_UMAX]
    met[6] = acc[A_UABS]
    met[7] = acc[A_HD0]
    met[8] = acc[A_HDP]
    met[9] = acc[A_HINC]
    met[10] = acc[A_VIOL]
    met[11] = nfev
    met[12] = acc[A_COUNT]


@_jit(nt.void(RHS_T, OBS_T, DIST_T, _I, _F, _A, _A, _A, _A, _A, _F), cache=True, error_model="numpy", **_LEAF)
def accumulate_point(rhs, observe, dist, nm, t, x, w, scratch, acc, target, band):
    """The law (not the held input) and Hd at a point that is not a stage end, then :func:`accumulate`."""
    law_at(rhs, dist, x, w, scratch)
    accumulate(acc, t, x, w, nm, target, band, observe(x, w, dist))


@_jit(_B(_A, _A, _I, _A), cache=True, error_model="numpy", **_LEAF)
def crossings(now, old, nsw, flags):
    """Flags (1.0) of the mode switches whose margin went from >= 0 (``old``) to < 0 (``now``); whether any did."""
    any_ = False
    for k in range(nsw):
        hit = now[k] < 0.0 <= old[k]
        flags[k] = 1.0 if hit else 0.0
        any_ = any_ or hit
    return any_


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


_RUN_SIG = nt.UniTuple(_I, 4)(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _A, _A, _A, _B, _A, _A, _B, _F, _A2, _A, _F, _F, _I,
                              _B, _A, _A, _F,
                              _A, _A2, _A2, _A2, _A, _A2)


@_jit(_RUN_SIG, cache=True, error_model="numpy")
def run_one(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, x0, w, lo_slack, check_slack, box_lo, box_hi,
            use_box, period, noise, t_eval, rtol, atol, max_steps, stream, macc, target, band, T, Y, U, UU, HD, L):
    """Integrate one closed loop; fill outputs at t_eval (plus the stop point); return (status, n_out, nfev, nsteps).

    ``method`` 0 is Dormand-Prince 5(4) with SciPy RK45's step control, 1 is Dormand-Prince 8(5,3) with SciPy
    DOP853's (error exponent -1/8, the blended 5th/3rd-order error norm, initial step for error order 7); the
    three extra stages of DOP853's dense output are computed only for steps that hold an output sample or an
    event, as SciPy does.  ``nsw`` mode switches of the controller (``switch`` writes their margins): a margin that
    goes from >= 0 to < 0 over a step is located by bisection on the interpolant, the step is cut there, ``jump``
    sets the new controller state and the integration restarts from it (not terminal).
    ``w`` is the run's work vector (modified: held input, law outputs).  With ``stream``
    the metrics are accumulated into ``macc`` at the start, at every accepted step and at a stop point
    (:func:`accumulate`), so only the ``t_eval`` samples themselves need the dense output.
    """
    NX = x0.shape[0]
    dop853 = method == 1
    K = np.zeros((D8_NSE if dop853 else 7, NX))
    F = np.zeros((D8_NF if dop853 else 1, NX))
    Q = np.zeros((4, NX))  # RK45's interpolant of a step (states-only samples)
    order = 7 if dop853 else 4  # of the error estimator
    expo = -1.0 / (order + 1)
    y = x0.copy()
    y_new = np.zeros(NX)
    ytmp = np.zeros(NX)
    xm = np.zeros(NX)
    f = np.zeros(NX)
    dxs = np.zeros(NX)
    nsa = max(nsw, 1)
    sw_old = np.zeros(nsa)
    sw_new = np.zeros(nsa)
    sw_mid = np.zeros(nsa)
    sw_flags = np.zeros(nsa)
    t_final = t_eval[t_eval.shape[0] - 1]
    t = t_eval[0]
    held = period > 0.0
    w[W_HELD] = 1.0 if held else 0.0
    k_sample = 0
    nfev = 0
    nsteps = 0
    n_out = 0
    status = 0
    next_sample = np.inf
    if held:
        for i in range(NX):
            xm[i] = y[i] + noise[0, i]
        sample_input(rhs, dist, nm, xm, w, dxs)
        next_sample = t + period
    rhs(t, y, w, f, dist)
    nfev += 1
    for i in range(NX):
        if not (np.isfinite(f[i]) and np.isfinite(y[i])):
            status = 1
    g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
    if status == 0 and g_old < 0.0:
        status = which
    if nsw > 0:
        switch(t, y, w, sw_old)
    if stream:
        if held:
            law_at(rhs, dist, y, w, dxs)  # the law at the true state, for the unsaturated-input metric
        accumulate(macc, t, y, w, nm, target, band, observe(y, w, dist))
    j_eval = 0
    while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t:
        record(rhs, observe, lengths, dist, nm, n_out, t_eval[j_eval], y, w, dxs, T, Y, U, UU, HD, L)
        n_out += 1
        j_eval += 1
    if status != 0:
        return status, n_out, nfev, nsteps
    t_bound = min(t_final, next_sample)
    h_abs = initial_step(rhs, dist, t, t_bound, y, f, w, K, ytmp, rtol, atol, order)
    nfev += 1
    while t < t_final:
        if nsteps >= max_steps:
            status = 5
            break
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not accepted:
            if h_abs < min_step:
                status = 4
                break
            t_new = t + h_abs
            if t_new - t_bound > 0.0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            if dop853:
                stages853(rhs, dist, t, y, f, h, K, y_new, ytmp, w)
                nfev += D8_NS
                err, finite = error853(K, y, y_new, h, rtol, atol)
                if not finite:
                    status = 1
                    break
            else:
                for i in range(NX):
                    K[0, i] = f[i]
                for s in range(1, 7):
                    if s < 6:
                        for i in range(NX):
                            acc = 0.0
                            for r in range(s):
                                acc += RK_A[s, r] * K[r, i]
                            ytmp[i] = y[i] + h * acc
                        _stage(rhs, dist, t + RK_C[s] * h, ytmp, w, K, s)
                    else:
                        for i in range(NX):
                            acc = 0.0
                            for r in range(6):
                                acc += RK_B[r] * K[r, i]
                            y_new[i] = y[i] + h * acc
                        _stage(rhs, dist, t + h, y_new, w, K, 6)
                nfev += 6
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
                    status = 1
                    break
                err = np.sqrt(err / NX)
            if err < 1.0:
                if err == 0.0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * err ** expo)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * err ** expo)
                rejected = True
        if status != 0:
            break
        nsteps += 1
        have_dense = not dop853  # DOP853: the extra stages only when the step is interpolated
        # events: sign change of the margin over the step, located by bisection on the interpolant
        g_new, which = event_value(y_new, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
        t_stop = t_new
        if g_new < 0.0 <= g_old:
            if not have_dense:
                prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                nfev += D8_NSE - D8_NS - 1
                have_dense = True
            a_s = 0.0
            b_s = 1.0
            for _ in range(60):
                mid = 0.5 * (a_s + b_s)
                interpolate(method, y, K, F, h, mid, ytmp)
                if not held:
                    law_at(rhs, dist, ytmp, w, dxs)
                gm, wm = event_value(ytmp, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
                if gm < 0.0:
                    b_s = mid
                else:
                    a_s = mid
            t_stop = t + b_s * h
            status = which
        # mode switches of the controller: located like the events; the first one cuts the step
        switched = False
        s_sw = 1.0
        if nsw > 0:
            switch(t_new, y_new, w, sw_new)
            hit = crossings(sw_new, sw_old, nsw, sw_flags)
            b_s = 1.0
            armed = False
            for k in range(nsw):
                armed = armed or sw_old[k] >= 0.0
            if not hit and armed:  # a dip below 0 that begins and ends inside the step: probe the interpolant
                if not have_dense:
                    prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                    nfev += D8_NSE - D8_NS - 1
                    have_dense = True
                for j in range(1, SWITCH_PROBES):
                    s_p = j / SWITCH_PROBES
                    interpolate(method, y, K, F, h, s_p, ytmp)
                    switch(t + s_p * h, ytmp, w, sw_mid)
                    if crossings(sw_mid, sw_old, nsw, sw_flags):
                        hit = True
                        b_s = s_p
                        break
            if hit:
                if not have_dense:
                    prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                    nfev += D8_NSE - D8_NS - 1
                    have_dense = True
                a_s = 0.0
                for _ in range(60):
                    mid = 0.5 * (a_s + b_s)
                    interpolate(method, y, K, F, h, mid, ytmp)
                    switch(t + mid * h, ytmp, w, sw_mid)
                    if crossings(sw_mid, sw_old, nsw, sw_flags):
                        b_s = mid
                    else:
                        a_s = mid
                if t + b_s * h < t_stop:  # before any terminal event (which is found again after the jump)
                    switched = True
                    s_sw = b_s
                    t_stop = t + b_s * h
                    status = 0
                    interpolate(method, y, K, F, h, b_s, ytmp)
                    switch(t_stop, ytmp, w, sw_mid)
                    crossings(sw_mid, sw_old, nsw, sw_flags)  # which switches fire (the flags for jump)
        if stream and switched:
            interpolate(method, y, K, F, h, s_sw, ytmp)
            accumulate_point(rhs, observe, dist, nm, t_stop, ytmp, w, dxs, macc, target, band)
        if stream and status == 0 and not switched:  # the last stage was at (t_new, y_new): the law there is in w
            if held:
                law_at(rhs, dist, y_new, w, dxs)
            accumulate(macc, t_new, y_new, w, nm, target, band, observe(y_new, w, dist))
        if not have_dense and j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
            prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
            nfev += D8_NSE - D8_NS - 1
            have_dense = True
        if U.shape[0] == 0 and dop853:  # the states only (the outputs later): DOP853's interpolant in place
            while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
                T[n_out] = t_eval[j_eval]
                dense853(y, F, (t_eval[j_eval] - t) / h, Y[n_out])
                if HD.shape[0] > 0:
                    HD[n_out] = observe(Y[n_out], w, dist)
                n_out += 1
                j_eval += 1
        elif U.shape[0] == 0 and j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:  # RK45's quartic in place
            for i in range(NX):  # its coefficients once per step (dense computes them at every sample)
                for j in range(4):
                    c = 0.0
                    for r in range(7):
                        c += K[r, i] * DP[r, j]
                    Q[j, i] = c
            while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
                tk = t_eval[j_eval]
                T[n_out] = tk
                s = (tk - t) / h
                for i in range(NX):
                    acc = 0.0
                    xp = 1.0
                    for j in range(4):
                        xp *= s
                        acc += Q[j, i] * xp
                    Y[n_out, i] = y[i] + h * acc
                if HD.shape[0] > 0:
                    HD[n_out] = observe(Y[n_out], w, dist)
                n_out += 1
                j_eval += 1
        while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
            interpolate(method, y, K, F, h, (t_eval[j_eval] - t) / h, ytmp)
            record(rhs, observe, lengths, dist, nm, n_out, t_eval[j_eval], ytmp, w, dxs, T, Y, U, UU, HD, L)
            n_out += 1
            j_eval += 1
        if status != 0:
            if n_out == 0 or T[n_out - 1] < t_stop:
                interpolate(method, y, K, F, h, (t_stop - t) / h, ytmp)
                record(rhs, observe, lengths, dist, nm, n_out, t_stop, ytmp, w, dxs, T, Y, U, UU, HD, L)
                n_out += 1
            if stream:
                interpolate(method, y, K, F, h, (t_stop - t) / h, ytmp)
                accumulate_point(rhs, observe, dist, nm, t_stop, ytmp, w, dxs, macc, target, band)
            break
        if switched:  # the state at the switch, the controller's jump, and a restart of the stages there
            interpolate(method, y, K, F, h, s_sw, ytmp)
            for i in range(NX):
                y[i] = ytmp[i]
            jump(t_stop, y, w, sw_flags)
            t = t_stop
            rhs(t, y, w, f, dist)
            nfev += 1
            g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_old < 0.0:
                status = which
                break
            switch(t, y, w, sw_old)
            t_bound = min(t_final, next_sample)
            continue
        g_old = g_new
        t = t_new
        for i in range(NX):
            y[i] = y_new[i]
            f[i] = K[D8_NS if dop853 else 6, i]
        if nsw > 0:
            for k in range(nsw):
                sw_old[k] = sw_new[k]
        if held and t >= next_sample:
            # zero-order hold: a new (noisy) measurement and a new input; the stages restart
            k_sample += 1
            for i in range(NX):
                xm[i] = y[i] + noise[min(k_sample, noise.shape[0] - 1), i]
            sample_input(rhs, dist, nm, xm, w, dxs)
            next_sample = t_eval[0] + (k_sample + 1) * period
            rhs(t, y, w, f, dist)
            nfev += 1
            g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_old < 0.0:
                status = which
                break
        t_bound = min(t_final, next_sample)
    if (status == 1 or status == 4 or status == 5) and (n_out == 0 or T[n_out - 1] < t):
        # stopped inside a step (non-finite stage, step size below the float spacing, too many steps): the stop
        # point is the last accepted state, as in the SciPy route
        record(rhs, observe, lengths, dist, nm, n_out, t, y, w, dxs, T, Y, U, UU, HD, L)
        n_out += 1
    return status, n_out, nfev, nsteps


BATCH_CHUNK = 16  # runs per chunk of run_batch (one set of buffers; small enough to balance the threads)


@_jit(nt.void(_A, _A, _A2, _I, _I, _A), cache=True, error_model="numpy", **_LEAF)
def start_run(w, w0, THP, othp, b, acc):
    """Run ``b`` of a batch: its work vector (``w0`` with the plant parameters ``THP[b]`` at ``othp``, and whether
    they are the controller's) and a cleared metrics accumulator."""
    for j in range(w0.shape[0]):
        w[j] = w0[j]
    same = 1.0
    for j in range(THP.shape[1]):
        w[othp + j] = THP[b, j]
        if THP[b, j] != w[othp + THP.shape[1] + j]:  # the controller's parameters follow the plant's
            same = 0.0
    w[W_SAME] = same
    for j in range(NACC):
        acc[j] = 0.0


@_jit(nt.void(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _F, _A3, _A, _F, _F, _I,
                 _A, _F, _IA, _A3, _A2, _I, _A, _A, _A, _A2, _A2, _A2, _A, _A2), cache=True, error_model="numpy")
def _batch_run(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0, THP, w0, othp, lo_slack, check_slack,
               box_lo, box_hi, use_box, period, NOISE, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, b, w,
               acc, T, Y, U, UU, HD, L):
    """Run ``b`` of :func:`run_batch` on the chunk's buffers (``w``, ``acc`` reset here; the outputs are
    overwritten before they are read)."""
    NX = X0.shape[1]
    start_run(w, w0, THP, othp, b, acc)
    noise = NOISE[b] if NOISE.shape[0] > 1 else NOISE[0]
    status, n_out, nfev, nsteps = run_one(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0[b], w, lo_slack,
                                          check_slack, box_lo, box_hi, use_box, period, noise, t_eval, rtol, atol,
                                          max_steps, True, acc, target, band, T, Y, U, UU, HD, L)
    finish(acc, status, nfev, MET[b])
    for j in range(keep.shape[0]):
        k = min(keep[j], n_out - 1)
        for i in range(NX):
            TRAJ[b, j, i] = Y[k, i]


@_jit(nt.void(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _F, _A3, _A, _F, _F, _I,
                 _A, _F, _IA, _A3, _A2), cache=True, parallel=True, error_model="numpy")
def run_batch(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, nl, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi, use_box, period,
              NOISE, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET):
    """Runs with ``method`` (0 DOPRI5, 1 DOP853) in parallel (prange over chunks of the batch), each on its own copy of the
    work vector ``w0`` with the plant parameters ``THP[b]`` at ``othp``; metrics (accumulated over the accepted
    steps) into MET, the samples at ``t_eval`` (the kept ones) into TRAJ."""
    B = X0.shape[0]
    NX = X0.shape[1]
    S = t_eval.shape[0] + 1
    # chunks of BATCH_CHUNK runs, each with its buffers allocated once (a run overwrites what it reads)
    nchunk = (B + BATCH_CHUNK - 1) // BATCH_CHUNK
    for c in nb.prange(nchunk):
        w = np.empty_like(w0)
        T = np.zeros(S)
        Y = np.zeros((S, NX))
        U = np.zeros((S, nm))
        UU = np.zeros((S, nm))
        HD = np.zeros(S)
        L = np.zeros((S, max(nl, 1)))
        acc = np.zeros(NACC)
        for b in range(c * BATCH_CHUNK, min(B, (c + 1) * BATCH_CHUNK)):
            _batch_run(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0, THP, w0, othp, lo_slack,
                       check_slack, box_lo, box_hi, use_box, period, NOISE, t_eval, rtol, atol, max_steps, target,
                       band, keep, TRAJ, MET, b, w, acc, T, Y, U, UU, HD, L)


@_jit(nt.void(RHS_T, OBS_T, LEN_T, DIST_T, _I, _A2, _A, _A2, _A2, _A, _A2), cache=True, error_model="numpy")
def outputs_at(rhs, observe, lengths, dist, nm, Y, w, U, UU, HD, L):
    """The law's outputs at the states ``Y`` (rows) of a run without a held input: applied and unsaturated inputs,
    the storage function and the lengths (what :func:`record` stores at a sample), computed when first asked for."""
    scratch = np.zeros(Y.shape[1])
    x = np.zeros(Y.shape[1])
    ou = W_LO + 3 * nm
    for k in range(Y.shape[0]):
        for i in range(Y.shape[1]):
            x[i] = Y[k, i]
        law_at(rhs, dist, x, w, scratch)
        HD[k] = observe(x, w, dist)
        for a in range(nm):
            UU[k, a] = w[ou + nm + a]
            U[k, a] = w[ou + a]
        lengths(x, w, L[k])


@_jit(nt.Tuple((_F, _F, _F))(_A, _A2, _A, _I, _I, _A, _F), cache=True, error_model="numpy")
def sample_errors(T, Y, HD, n_out, n, target, band):
    """(final error |q - q*| at the last sample, settling time over the samples: the first time after which the
    error stays within ``band`` of its initial value, NaN when it leaves the band again before the end, largest
    increase of Hd between consecutive samples (0 if none, or if ``HD`` holds no samples))."""
    inc = 0.0
    if HD.shape[0] >= n_out:
        for k in range(1, n_out):
            inc = max(inc, HD[k] - HD[k - 1])
    e0 = 0.0
    for i in range(n):
        e0 += (Y[0, i] - target[i]) ** 2
    e0 = np.sqrt(e0)
    last_out = -1
    e = e0
    for k in range(n_out):
        e = 0.0
        for i in range(n):
            e += (Y[k, i] - target[i]) ** 2
        e = np.sqrt(e)
        if e > band * e0:
            last_out = k
    if e0 == 0.0:
        return e, 0.0, inc
    if last_out < 0:
        return e, T[0], inc
    if last_out == n_out - 1:
        return e, np.nan, inc
    return e, T[last_out + 1], inc


# ------------------------------------------------------------------ a loop's functions in one value
@structref.register
class FunctionsType(nt.StructRef):
    """The numba type of :class:`Functions`."""

    def preprocess_fields(self, fields):  # noqa: ANN001, ANN201
        return tuple((name, nt.unliteral(typ)) for name, typ in fields)


class Functions(structref.StructRefProxy):
    """A loop's compiled functions (rhs, observe, lengths, dist, switch, jump) as one value, made once per loop.

    Passing six first-class function values from Python costs their unboxing at every call (numba resolves
    each signature, ~10 us apiece: a tenth of a millisecond per run); this value unboxes as one pointer.
    """


structref.define_proxy(Functions, FunctionsType, ["rhs", "observe", "lengths", "dist", "switch", "jump"])
FUNCTIONS_T = FunctionsType([("rhs", RHS_T), ("observe", OBS_T), ("lengths", LEN_T), ("dist", DIST_T),
                             ("switch", SW_T), ("jump", SW_T)])


@_jit(FUNCTIONS_T(RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T), cache=True)
def make_functions(rhs, observe, lengths, dist, switch, jump):
    """:class:`Functions` of six function values (compiled and cached once, like the rest of the kernel)."""
    fns = structref.new(FUNCTIONS_T)
    fns.rhs = rhs
    fns.observe = observe
    fns.lengths = lengths
    fns.dist = dist
    fns.switch = switch
    fns.jump = jump
    return fns


_RUN_F_SIG = nt.UniTuple(_I, 4)(_I, FUNCTIONS_T, _I, _I, _A, _A, _A, _B, _A, _A, _B, _F, _A2, _A, _F, _F, _I, _B, _A, _A,
                                _F, _A, _A2, _A2, _A2, _A, _A2)


@_jit(_RUN_F_SIG, cache=True, error_model="numpy")
def run_one_f(method, fns, nsw, nm, x0, w, lo_slack, check_slack, box_lo, box_hi, use_box, period, noise, t_eval, rtol,
              atol, max_steps, stream, macc, target, band, T, Y, U, UU, HD, L):
    """:func:`run_one` with the functions as one :class:`Functions` value."""
    return run_one(method, fns.rhs, fns.observe, fns.lengths, fns.dist, fns.switch, fns.jump, nsw, nm, x0, w, lo_slack,
                   check_slack, box_lo, box_hi, use_box, period, noise, t_eval, rtol, atol, max_steps, stream, macc,
                   target, band, T, Y, U, UU, HD, L)


@_jit(nt.void(FUNCTIONS_T, _I, _A2, _A, _A2, _A2, _A, _A2), cache=True, error_model="numpy")
def outputs_at_f(fns, nm, Y, w, U, UU, HD, L):
    """:func:`outputs_at` with the functions as one :class:`Functions` value."""
    outputs_at(fns.rhs, fns.observe, fns.lengths, fns.dist, nm, Y, w, U, UU, HD, L)


# ------------------------------------------------------------------ batches in lanes: DOP853 in lockstep, SIMD across runs
# A lane right-hand side (``idapbc.sim._llvm`` with ``lanes``) evaluates LANES closed loops in one call: entry k of
# lane l of each array at k * LANES + l, the stage times an array of LANES.  Each lane runs its own DOP853 (its own
# step size, accepted or rejected on its own): the stages of all lanes are computed together, the step control,
# the metrics and the dense output of the kept samples lane by lane with the scalar functions above.  A lane's
# arithmetic is the scalar driver's, operation for operation, so a run gives the same numbers in a lane as in
# run_one.  A run that meets anything but accepted steps to t_final (an event, a non-finite state, the step
# size or step count limits) is run again from its start by the scalar driver (_batch_run).
LANES = 8
LANE_SIG = nt.void(_A, _A, _A, _A, DIST_T)  # rhs(T, X, W, DX, dist)
LANE_T = nt.FunctionType(LANE_SIG)
LANE_OBS_SIG = nt.void(_A, _A, _A, DIST_T)  # observe(X, W, HD, dist): lane l's Hd into HD[l]
LANE_OBS_T = nt.FunctionType(LANE_OBS_SIG)


@_jit(nt.void(LANE_T, DIST_T, _A, _A, _A, _A, _A2, _A, _A, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def lane_stages(rhsv, dist, TS, Y, F0, H, K, YNEW, YTMP, W, TV, HJ):
    """:func:`stages853` for every lane (its own t and h; HJ scratch: the step of each entry's lane).  Flat loops
    over entry and lane: 30-45 % faster than nested ones (measured), the same operations."""
    L = LANES
    NXL = Y.shape[0]
    for j in range(NXL):
        K[0, j] = F0[j]
        HJ[j] = H[j % L]
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[1, 0] * K[0, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[1] * H[lane]
    rhsv(TV, YTMP, W, K[1], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[2, 0] * K[0, j] + _A8[2, 1] * K[1, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[2] * H[lane]
    rhsv(TV, YTMP, W, K[2], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[3, 0] * K[0, j] + _A8[3, 2] * K[2, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[3] * H[lane]
    rhsv(TV, YTMP, W, K[3], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[4, 0] * K[0, j] + _A8[4, 2] * K[2, j] + _A8[4, 3] * K[3, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[4] * H[lane]
    rhsv(TV, YTMP, W, K[4], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[5, 0] * K[0, j] + _A8[5, 3] * K[3, j] + _A8[5, 4] * K[4, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[5] * H[lane]
    rhsv(TV, YTMP, W, K[5], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[6, 0] * K[0, j] + _A8[6, 3] * K[3, j] + _A8[6, 4] * K[4, j] +
                _A8[6, 5] * K[5, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[6] * H[lane]
    rhsv(TV, YTMP, W, K[6], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[7, 0] * K[0, j] + _A8[7, 3] * K[3, j] + _A8[7, 4] * K[4, j] +
                _A8[7, 5] * K[5, j] + _A8[7, 6] * K[6, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[7] * H[lane]
    rhsv(TV, YTMP, W, K[7], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[8, 0] * K[0, j] + _A8[8, 3] * K[3, j] + _A8[8, 4] * K[4, j] +
                _A8[8, 5] * K[5, j] + _A8[8, 6] * K[6, j] + _A8[8, 7] * K[7, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[8] * H[lane]
    rhsv(TV, YTMP, W, K[8], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[9, 0] * K[0, j] + _A8[9, 3] * K[3, j] + _A8[9, 4] * K[4, j] +
                _A8[9, 5] * K[5, j] + _A8[9, 6] * K[6, j] + _A8[9, 7] * K[7, j] + _A8[9, 8] * K[8, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[9] * H[lane]
    rhsv(TV, YTMP, W, K[9], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[10, 0] * K[0, j] + _A8[10, 3] * K[3, j] + _A8[10, 4] * K[4, j] +
                _A8[10, 5] * K[5, j] + _A8[10, 6] * K[6, j] + _A8[10, 7] * K[7, j] + _A8[10, 8] * K[8, j] +
                        _A8[10, 9] * K[9, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[10] * H[lane]
    rhsv(TV, YTMP, W, K[10], dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[11, 0] * K[0, j] + _A8[11, 3] * K[3, j] + _A8[11, 4] * K[4, j] +
                _A8[11, 5] * K[5, j] + _A8[11, 6] * K[6, j] + _A8[11, 7] * K[7, j] + _A8[11, 8] * K[8, j] +
                        _A8[11, 9] * K[9, j] + _A8[11, 10] * K[10, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[11] * H[lane]
    rhsv(TV, YTMP, W, K[11], dist)
    for j in range(NXL):
        YNEW[j] = Y[j] + HJ[j] * (_B8[0] * K[0, j] + _B8[5] * K[5, j] + _B8[6] * K[6, j] + _B8[7] * K[7, j] +
                _B8[8] * K[8, j] + _B8[9] * K[9, j] + _B8[10] * K[10, j] + _B8[11] * K[11, j])
    for lane in range(L):
        TV[lane] = TS[lane] + H[lane]
    rhsv(TV, YNEW, W, K[12], dist)


@_jit(nt.void(_A2, _A, _A, _A, _F, _F, _A, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def lane_errors(K, Y, YNEW, H, rtol, atol, ERR, FIN, E5, E3):
    """:func:`error853` of every lane (FIN 1.0 where y_new and f_new are finite); E5, E3 scratch of LANES."""
    L = LANES
    NX = Y.shape[0] // L
    for lane in range(L):
        E5[lane] = 0.0
        E3[lane] = 0.0
        FIN[lane] = 1.0
    for i in range(NX):
        for lane in range(L):
            j = i * L + lane
            sc = atol + max(abs(Y[j]), abs(YNEW[j])) * rtol
            a5, a3 = error_terms(K, j)
            e5 = a5 / sc
            e3 = a3 / sc
            E5[lane] += e5 * e5
            E3[lane] += e3 * e3
            if not (np.isfinite(YNEW[j]) and np.isfinite(K[12, j])):
                FIN[lane] = 0.0
    for lane in range(L):
        e5n = E5[lane]
        e3n = E3[lane]
        if e5n == 0.0 and e3n == 0.0:
            ERR[lane] = 0.0
        else:
            ERR[lane] = abs(H[lane]) * e5n / np.sqrt((e5n + 0.01 * e3n) * NX)


@_jit(nt.void(_A, _I, _A), cache=True, error_model="numpy", **_LEAF)
def lane_get(V, lane, v):
    """Lane ``lane`` of the interleaved V into v."""
    L = LANES
    for k in range(v.shape[0]):
        v[k] = V[k * L + lane]


@_jit(nt.void(_A, _A, _I), cache=True, error_model="numpy", **_LEAF)
def lane_put(v, V, lane):
    """v into lane ``lane`` of the interleaved V."""
    L = LANES
    for k in range(v.shape[0]):
        V[k * L + lane] = v[k]


@_jit(nt.Tuple((_B, _F, _F, _I))(RHS_T, OBS_T, DIST_T, _I, _A, _A2, _I, _I, _A, _A, _B, _A, _A, _B, _A, _F, _F,
                                _A, _F, _A, _A, _A, _A, _A, _A2, _A3, _I),
      cache=True, error_model="numpy", **_LEAF)
def lane_start(rhs, observe, dist, nm, w0, THP, othp, b, x0, lo_slack, check_slack, box_lo, box_hi, use_box, t_eval,
               rtol, atol, acc, band, target, w, y, f, ytmp, K1, YS, lane):
    """The start of run ``b`` (what _batch_run and run_one do before the first step, without a held input) on the
    scalar buffers: ``(ok, g_old, h_abs, samples recorded)``; not ok: the scalar driver runs it."""
    NX = y.shape[0]
    start_run(w, w0, THP, othp, b, acc)
    for i in range(NX):
        y[i] = x0[i]
    t = t_eval[0]
    w[W_HELD] = 0.0
    rhs(t, y, w, f, dist)
    for i in range(NX):
        if not (np.isfinite(f[i]) and np.isfinite(y[i])):
            return False, 0.0, 0.0, 0
    g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
    if g_old < 0.0:
        return False, 0.0, 0.0, 0
    accumulate(acc, t, y, w, nm, target, band, observe(y, w, dist))
    n_out = 0
    while n_out < t_eval.shape[0] and t_eval[n_out] <= t:
        for i in range(NX):
            YS[lane, n_out, i] = y[i]
        n_out += 1
    h_abs = initial_step(rhs, dist, t, t_eval[t_eval.shape[0] - 1], y, f, w, K1, ytmp, rtol, atol, 7)
    return True, g_old, h_abs, n_out


@_jit(_I(LANE_T, LANE_OBS_T, RHS_T, OBS_T, DIST_T, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _A, _F, _F, _I, _A, _F, _IA,
         _A3, _A2, _IA, _IA), cache=True, error_model="numpy")
def lane_group(rhsv, obsv, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi, use_box, t_eval,
               rtol, atol, max_steps, target, band, keep, TRAJ, MET, runs, redo):
    """The runs ``runs`` (DOP853, no held input, no mode switches) in LANES lanes; metrics into MET, the kept samples
    into TRAJ.  Returns how many runs it left to the scalar driver (their indices in ``redo``)."""
    L = LANES
    NX = X0.shape[1]
    NW = w0.shape[0]
    S = t_eval.shape[0]
    t_final = t_eval[S - 1]
    expo = -1.0 / 8.0
    Y = np.zeros(NX * L)
    F0 = np.zeros(NX * L)
    YNEW = np.zeros(NX * L)
    YTMP = np.zeros(NX * L)
    K = np.zeros((D8_NS + 1, NX * L))
    W = np.zeros(NW * L)
    TS = np.zeros(L)
    TNEW = np.zeros(L)
    TV = np.zeros(L)
    H = np.zeros(L)
    ERR = np.zeros(L)
    FIN = np.zeros(L)
    E5 = np.zeros(L)
    E3 = np.zeros(L)
    HDV = np.zeros(L)
    HJ = np.zeros(NX * L)
    run = np.full(L, -1, dtype=np.int64)
    hab = np.zeros(L)
    nst = np.zeros(L, dtype=np.int64)
    nfe = np.zeros(L, dtype=np.int64)
    fresh = np.ones(L, dtype=np.bool_)  # the next attempt begins a step (not a retry after a rejection)
    rej = np.zeros(L, dtype=np.bool_)
    mins = np.zeros(L)
    jev = np.zeros(L, dtype=np.int64)
    gold = np.zeros(L)
    ACC = np.zeros((L, NACC))
    YS = np.zeros((L, S, NX))
    w1 = np.zeros(NW)
    y1 = np.zeros(NX)
    f1 = np.zeros(NX)
    yn1 = np.zeros(NX)
    t1 = np.zeros(NX)
    K1 = np.zeros((D8_NSE, NX))
    F1 = np.zeros((D8_NF, NX))
    nxt = 0
    nr = 0
    while True:
        busy = 0
        for lane in range(L):  # an idle lane takes the next run
            while run[lane] < 0 and nxt < runs.shape[0]:
                b = runs[nxt]
                nxt += 1
                ok, g0, h_abs, n0 = lane_start(rhs, observe, dist, nm, w0, THP, othp, b, X0[b], lo_slack, check_slack,
                                               box_lo, box_hi, use_box, t_eval, rtol, atol, ACC[lane], band, target,
                                               w1, y1, f1, t1, K1, YS, lane)
                if not ok:
                    redo[nr] = b
                    nr += 1
                    continue
                run[lane] = b
                lane_put(w1, W, lane)
                lane_put(y1, Y, lane)
                lane_put(f1, F0, lane)
                TS[lane] = t_eval[0]
                hab[lane] = h_abs
                nst[lane] = 0
                nfe[lane] = 2
                fresh[lane] = True
                rej[lane] = False
                jev[lane] = n0
                gold[lane] = g0
            if run[lane] >= 0:
                busy += 1
        if busy == 0:
            break
        for lane in range(L):  # the attempt's step size (run_one's step loop, up to the stages)
            H[lane] = 0.0
            if run[lane] < 0:
                continue
            t = TS[lane]
            if fresh[lane]:
                if nst[lane] >= max_steps:
                    redo[nr] = run[lane]
                    nr += 1
                    run[lane] = -1
                    continue
                mins[lane] = 10.0 * abs(np.nextafter(t, np.inf) - t)
                if hab[lane] < mins[lane]:
                    hab[lane] = mins[lane]
                rej[lane] = False
            if hab[lane] < mins[lane]:
                redo[nr] = run[lane]
                nr += 1
                run[lane] = -1
                continue
            t_new = t + hab[lane]
            if t_new - t_final > 0.0:
                t_new = t_final
            H[lane] = t_new - t
            hab[lane] = abs(H[lane])
            TNEW[lane] = t_new
        lane_stages(rhsv, dist, TS, Y, F0, H, K, YNEW, YTMP, W, TV, HJ)
        lane_errors(K, Y, YNEW, H, rtol, atol, ERR, FIN, E5, E3)
        obsv(YNEW, W, HDV, dist)  # Hd at every lane's y_new (used where the step is accepted)
        for lane in range(L):
            b = run[lane]
            if b < 0:
                continue
            nfe[lane] += D8_NS
            if FIN[lane] == 0.0:
                redo[nr] = b
                nr += 1
                run[lane] = -1
                continue
            err = ERR[lane]
            if err < 1.0:
                if err == 0.0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * err ** expo)
                if rej[lane]:
                    factor = min(1.0, factor)
                hab[lane] *= factor
            else:
                hab[lane] *= max(MIN_FACTOR, SAFETY * err ** expo)
                rej[lane] = True
                fresh[lane] = False
                continue
            fresh[lane] = True
            nst[lane] += 1
            t = TS[lane]
            t_new = TNEW[lane]
            h = H[lane]
            g_new, which = event_margin(YNEW, W, L, lane, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_new < 0.0 <= gold[lane]:  # an event: located by the scalar driver
                redo[nr] = b
                nr += 1
                run[lane] = -1
                continue
            accumulate_at(ACC[lane], t_new, YNEW, W, L, lane, nm, target, band, HDV[lane])
            if jev[lane] < S and t_eval[jev[lane]] <= t_new:  # kept samples in the step: DOP853's dense output
                lane_get(W, lane, w1)
                lane_get(YNEW, lane, yn1)
                lane_get(Y, lane, y1)
                for s in range(D8_NS + 1):
                    for i in range(NX):
                        K1[s, i] = K[s, i * L + lane]
                prepare_dense853(rhs, dist, t, y1, yn1, h, K1, F1, t1, w1)
                nfe[lane] += D8_NSE - D8_NS - 1
                while jev[lane] < S and t_eval[jev[lane]] <= t_new:
                    dense853(y1, F1, (t_eval[jev[lane]] - t) / h, YS[lane, jev[lane]])
                    jev[lane] += 1
            gold[lane] = g_new
            TS[lane] = t_new
            for i in range(NX):
                Y[i * L + lane] = YNEW[i * L + lane]
                F0[i * L + lane] = K[D8_NS, i * L + lane]
            if t_new >= t_final:  # done: run_one's status 0
                finish(ACC[lane], 0, nfe[lane], MET[b])
                n_out = jev[lane]
                for j in range(keep.shape[0]):
                    k = min(keep[j], n_out - 1)
                    for i in range(NX):
                        TRAJ[b, j, i] = YS[lane, k, i]
                run[lane] = -1
    return nr


@_jit(nt.void(LANE_T, LANE_OBS_T, _I, RHS_T, OBS_T, DIST_T, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _A, _F, _F, _I, _A,
                 _F, _IA, _A3, _A2, _IA), cache=True, parallel=True, error_model="numpy")
def lanes_batch(rhsv, obsv, groups, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi,
                use_box, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, REDO):
    """:func:`run_batch`'s runs (DOP853, no held input, no mode switches: the caller checks) with the lane right-hand
    side ``rhsv``, dealt round-robin to ``groups`` groups of LANES lanes (one per thread, :func:`lane_group`).
    ``REDO[b]`` is set to 1 for the runs a group handed back: the caller runs those with :func:`run_batch` (which
    keeps the scalar driver out of this function's machine code)."""
    B = X0.shape[0]
    G = max(1, min(groups, (B + LANES - 1) // LANES))
    for g in nb.prange(G):
        runs = np.arange(g, B, G)
        redo = np.zeros(runs.shape[0], dtype=np.int64)
        nr = lane_group(rhsv, obsv, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi,
                        use_box, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, runs, redo)
        for r in range(nr):
            REDO[redo[r]] = 1
