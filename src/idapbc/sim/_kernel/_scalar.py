"""One closed loop on its own field (``run_one``: :func:`._driver.drive` with :class:`Plain`, either method, events,
mode switches, zero-order hold and metrics), and its entry points that take a loop's functions as one value."""

from __future__ import annotations

from collections import namedtuple

from numba import types as nt
from numba.experimental import structref

from idapbc.sim._kernel._driver import drive
from idapbc.sim._kernel._events import crossings
from idapbc.sim._kernel._fields import (
    accepted,
    crossing,
    event_law,
    field,
    implements,
    jump,
    margins,
    metrics_at,
    metrics_point,
    prepare,
    prepare_row,
    stage,
    start,
)
from idapbc.sim._kernel._loop import _stage, law_at, outputs_at
from idapbc.sim._kernel._methods import interpolate
from idapbc.sim._kernel._metrics import accumulate, accumulate_point
from idapbc.sim._kernel._registry import _jit
from idapbc.sim._kernel._types import _A, _A2, _B, _F, _I, DIST_T, LEN_T, OBS_T, RHS_T, SW_T

__all__ = ["FUNCTIONS_T", "Functions", "Plain", "make_functions", "outputs_at_f", "run_one", "run_one_f"]

Plain = namedtuple("Plain", ["rhs", "dist", "switch", "jump"])
Plain.__doc__ = """The loop's own field (:mod:`._fields`): its right-hand side, the controller's mode switches and jumps."""


@implements(stage, Plain)
def _stage_plain(fld, t, x, w, K, s):
    _stage(fld.rhs, fld.dist, t, x, w, K, s)


@implements(field, Plain)
def _field_plain(fld, t, x, w, out):
    fld.rhs(t, x.ctypes, w.ctypes, out.ctypes, fld.dist)


@implements(start, Plain)
def _start_plain(fld, t, y, w):
    pass


@implements(margins, Plain)
def _margins_plain(fld, t, x, w, out):
    fld.switch(t, x.ctypes, w.ctypes, out.ctypes)


@implements(event_law, Plain)
def _event_law_plain(fld, held, t, x, w, scratch):
    if not held:  # a held input is the one of the step's start
        law_at(fld.rhs, fld.dist, x, w, scratch)


@implements(accepted, Plain)
def _accepted_plain(fld):
    pass


@implements(crossing, Plain)
def _crossing_plain(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_new, sw_mid, sw_flags, b_s, t_stop, t_new,
                    y_new):
    if t + b_s * h < t_stop:
        interpolate(method, y, K, F, h, b_s, ytmp)
        fld.switch(t + b_s * h, ytmp.ctypes, w.ctypes, sw_mid.ctypes)
        crossings(sw_mid, sw_old, nsw, sw_flags)  # which switches fire (the flags for jump)
        return True
    return False


@implements(prepare, Plain)
def _prepare_plain(fld, t, x, w):
    pass


@implements(prepare_row, Plain)
def _prepare_row_plain(fld, t, Y, k, w):
    pass


@implements(metrics_at, Plain)
def _metrics_at_plain(fld, held, t, x, w, scratch, observe, nm, macc, target, band):
    if held:
        law_at(fld.rhs, fld.dist, x, w, scratch)  # the law at the true state, for the unsaturated-input metric
    accumulate(macc, t, x, w, nm, target, band, observe(x.ctypes, w.ctypes, fld.dist))


@implements(metrics_point, Plain)
def _metrics_point_plain(fld, t, x, w, scratch, observe, nm, macc, target, band):
    accumulate_point(fld.rhs, observe, fld.dist, nm, t, x, w, scratch, macc, target, band)


@implements(jump, Plain)
def _jump_plain(fld, stream, t, x, y, w, flags, scratch, observe, nm, macc, target, band):
    if stream:  # the metrics at the switch, before the controller's state jumps
        accumulate_point(fld.rhs, observe, fld.dist, nm, t, x, w, scratch, macc, target, band)
    for i in range(y.shape[0]):
        y[i] = x[i]
    fld.jump(t, y.ctypes, w.ctypes, flags.ctypes)


_RUN_SIG = nt.UniTuple(_I, 4)(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _A, _A, _A, _B, _A, _A, _B, _F, _A2, _A, _F, _F, _I,
                              _B, _A, _A, _F,
                              _A, _A2, _A2, _A2, _A, _A2)


@_jit(_RUN_SIG, cache=True, error_model="numpy")
def run_one(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, x0, w, lo_slack, check_slack, box_lo, box_hi,
            use_box, period, noise, t_eval, rtol, atol, max_steps, stream, macc, target, band, T, Y, U, UU, HD, L):
    """:func:`._driver.drive` on the loop's own field (:class:`Plain`): ``nsw`` mode switches of the controller
    (``switch`` writes their margins, ``jump`` sets the new controller state where one fires)."""
    return drive(method, Plain(rhs, dist, switch, jump), observe, lengths, nsw, nm, x0, w, lo_slack, check_slack,
                 box_lo, box_hi, use_box, period, noise, t_eval, rtol, atol, max_steps, stream, macc, target, band, T, Y,
                 U, UU, HD, L)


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
