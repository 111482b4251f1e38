"""The generic, model-independent part of every native closed loop, compiled once per installation.

A generated closed-loop module (:mod:`idapbc.sim._native`) defines numba or llvmlite functions with fixed
signatures (:mod:`._types`), straight-line code for one model and design:

* ``rhs(t, x, w, dx, dist)``: the closed loop (2.18) with the law (2.15)/(2.19) (its inputs written into ``w``),
  or the held input;
* ``observe(x, w, dist) -> Hd``: the desired Hamiltonian (2.10);
* ``lengths(x, w, out)``: the cable lengths; ``switch``/``jump``: the controller's mode switches.

They take their arrays as ``double*`` and are passed to the integrators as first-class function values
(``numba.types.FunctionType`` of a C address: llvmlite's object code or a ``numba.cfunc``), so the kernel
is compiled (and cached by numba, ``cache=True``) once, whatever the model: a new model only compiles its own
functions.  ``dist`` is :func:`distribute_value` (the tension distribution for m > n), passed the same way so that a
model's functions never link its code.  Everything a run needs lives in one work vector ``w``
(:func:`idapbc.numeric.layout`): flags, bounds, the held input, the law's outputs, plant and controller
parameters, Kv and scratch space for the tension distribution.

The kernel is split by job, as diffrax splits its solvers; each module imports the ones whose functions it calls:

* :mod:`._registry`: declaring, compiling and handing out kernel functions (``_jit``, ``ready``, ``entry``);
* :mod:`._types`: the numba types of the arguments and of the generated functions;
* :mod:`idapbc.sim._tableaux`: the Butcher tableaux (data); :mod:`._dopri5` and :mod:`._dop853`: the stages,
  error norms and dense output of Dormand-Prince 5(4) (SciPy RK45) and 8(5,3) (SciPy DOP853);
  :mod:`._methods`: the methods by code;
* :mod:`._step_size`: SciPy's step-size control (initial step, safety factor, factor bounds);
* :mod:`._events`: terminal events (cable slack, box) and the controller's mode switches;
* :mod:`._metrics`: the run metrics accumulated along the accepted steps, and the sample metrics;
* :mod:`._loop`: calls of the generated functions (the law at a point, output samples, the zero-order hold);
* :mod:`._distribution`: the tension distribution, :func:`idapbc.model._distribution.distribute` compiled as a
  ``numba.cfunc``;
* :mod:`._fields`: what a vector field does where the fields differ (its stages, mode switches, samples, metrics);
* the drivers: :mod:`._driver` (the one loop of a single run, on any field: events, mode switches, hold,
  samples, metrics), :mod:`._scalar` (one run on the loop's own field, either method), :mod:`._filippov` (one
  run of an exact-sign law: Filippov's field with sliding modes), :mod:`._batch` (runs in parallel),
  :mod:`._lanes` (DOP853 batches in lanes, SIMD across runs).

Both integrators take the same steps and right-hand-side evaluations as ``solve_ivp`` with the same method.
Status codes: 0 reached t_final, 1 non-finite state, 2 cable slack, 3 left the box, 4 step size too small,
5 too many steps.
"""

from idapbc.numeric import layout
from idapbc.sim import _kernel_cache
from idapbc.sim._kernel._batch import BATCH_CHUNK, run_batch, start_run
from idapbc.sim._kernel._distribution import distribute, distribute_cfunc, distribute_footprint, distribute_value
from idapbc.sim._kernel._dop853 import D8_NF, D8_NS, D8_NSE, dense853, error853, prepare_dense853, stages853
from idapbc.sim._kernel._dopri5 import DP, RK_A, RK_B, RK_C, RK_E, attempt45, dense
from idapbc.sim._kernel._driver import drive
from idapbc.sim._kernel._events import crossings, event_margin, event_value, locate_event, locate_switch, probe_switch
from idapbc.sim._kernel._filippov import MAX_SIGNS, FilippovField, init_modes, run_filippov, run_filippov_f, settle
from idapbc.sim._kernel._lanes import lane_group, lanes_batch
from idapbc.sim._kernel._loop import law_at, observe_at, outputs_at, record, sample_input
from idapbc.sim._kernel._methods import METHODS, interpolate
from idapbc.sim._kernel._metrics import (
                                         A_COUNT,
                                         A_E0,
                                         A_EF,
                                         A_HD0,
                                         A_HDP,
                                         A_HINC,
                                         A_OUT,
                                         A_SETTLE,
                                         A_T,
                                         A_UABS,
                                         A_UMAX,
                                         A_UMIN,
                                         A_VIOL,
                                         NACC,
                                         accumulate,
                                         accumulate_at,
                                         accumulate_point,
                                         finish,
                                         sample_errors,
)
from idapbc.sim._kernel._registry import _DECLARED, _LEAF, FunctionValue, _jit, entry, ready, ready_all
from idapbc.sim._kernel._scalar import FUNCTIONS_T, Functions, Plain, make_functions, outputs_at_f, run_one, run_one_f
from idapbc.sim._kernel._step_size import MAX_FACTOR, MIN_FACTOR, SAFETY, initial_step
from idapbc.sim._kernel._types import (
                                         _A,
                                         _A2,
                                         _A3,
                                         _B,
                                         _F,
                                         _I,
                                         _IA,
                                         _P,
                                         DIST_SIG,
                                         DIST_T,
                                         LANE_OBS_SIG,
                                         LANE_OBS_T,
                                         LANE_SIG,
                                         LANE_T,
                                         LANES,
                                         LEN_SIG,
                                         LEN_T,
                                         OBS_SIG,
                                         OBS_T,
                                         RHS_SIG,
                                         RHS_T,
                                         SW_SIG,
                                         SW_T,
)

__all__ = ["A_COUNT", "A_E0", "A_EF", "A_HD0", "A_HDP", "A_HINC", "A_OUT", "A_SETTLE", "A_T", "A_UABS", "A_UMAX",
           "A_UMIN", "A_VIOL", "BATCH_CHUNK", "D8_NF", "D8_NS", "D8_NSE", "DIST_SIG", "DIST_T", "DP", "FUNCTIONS_T",
           "LANES", "LANE_OBS_SIG", "MAX_SIGNS", "LANE_OBS_T", "LANE_SIG", "LANE_T", "LEN_SIG", "LEN_T", "MAX_FACTOR", "METHODS",
           "MIN_FACTOR", "NACC", "OBS_SIG", "OBS_T", "RHS_SIG", "RHS_T", "RK_A", "RK_B", "RK_C", "RK_E", "SAFETY",
           "SW_SIG", "SW_T", "FunctionValue", "Functions", "_A", "_A2", "_A3", "_B", "_DECLARED", "_F", "_I", "_IA", "_P",
           "_LEAF", "_jit", "accumulate", "accumulate_at", "accumulate_point", "crossings", "dense", "dense853",
           "distribute", "distribute_cfunc", "distribute_footprint", "distribute_value", "entry", "error853", "event_margin", "event_value", "finish",
           "init_modes", "initial_step", "interpolate", "lane_group", "lanes_batch", "law_at", "layout", "locate_event",
           "locate_switch", "probe_switch", "attempt45", "drive", "FilippovField", "Plain",
           "make_functions", "observe_at", "outputs_at", "outputs_at_f", "prepare_dense853", "ready", "ready_all",
           "record", "run_batch", "run_filippov", "run_filippov_f", "run_one", "run_one_f", "settle", "sample_errors", "sample_input", "stages853", "start_run"]

# numba's cache of the kernel is keyed on each function's own file: dropped here, before any compile or load,
# when any source of the kernel changed since it was written (idapbc.sim._kernel_cache)
_kernel_cache.fresh(d for d, _ in _DECLARED.values())
