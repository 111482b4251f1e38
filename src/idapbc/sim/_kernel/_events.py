"""Terminal events (cable slack, leaving the box) and the controller's mode switches: their margins, sign
changes, and where in a step they happen (bisection on the method's interpolant, on any field: :mod:`._fields`)."""

from __future__ import annotations

import numpy as np
from numba import njit
from numba import types as nt

from idapbc.numeric import W_LO
from idapbc.sim._kernel._fields import event_law, margins
from idapbc.sim._kernel._methods import interpolate
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _B, _F, _I
from idapbc.sim._options import SWITCH_PROBES

__all__ = ["crossings", "event_margin", "event_value", "locate_event", "locate_switch", "probe_switch"]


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


@_jit(_B(_A, _A, _I, _A), cache=True, error_model="numpy", **_LEAF)
def crossings(now, old, nsw, flags):
    """Flags (1.0) of the mode switches whose margin went from >= 0 (``old``) to < 0 (``now``); whether any did."""
    any_ = False
    for k in range(nsw):
        hit = now[k] < 0.0 <= old[k]
        flags[k] = 1.0 if hit else 0.0
        any_ = any_ or hit
    return any_


@njit(cache=True, error_model="numpy", **_LEAF)
def locate_event(fld, method, held, t, y, K, F, h, w, ytmp, scratch, nm, lo_slack, check_slack, box_lo, box_hi,
                 use_box):
    """The fraction of the step (from (t, y), length h) where a terminal event's margin goes negative: bisection on
    the method's interpolant, 60 halvings (the applied input at each point from :func:`._fields.event_law`)."""
    a_s = 0.0
    b_s = 1.0
    for _ in range(60):
        mid = 0.5 * (a_s + b_s)
        interpolate(method, y, K, F, h, mid, ytmp)
        event_law(fld, held, t + mid * h, ytmp, w, scratch)
        gm, wm = event_value(ytmp, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
        if gm < 0.0:
            b_s = mid
        else:
            a_s = mid
    return b_s


@njit(cache=True, error_model="numpy", **_LEAF)
def probe_switch(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_mid, sw_flags):
    """A mode switch's margin (:func:`._fields.margins`) that dips below 0 and back within the step: ``(found,
    fraction of the first probe point of SWITCH_PROBES where one is below)``, else ``(False, 1.0)``."""
    for j in range(1, SWITCH_PROBES):
        s_p = j / SWITCH_PROBES
        interpolate(method, y, K, F, h, s_p, ytmp)
        margins(fld, t + s_p * h, ytmp, w, sw_mid)
        if crossings(sw_mid, sw_old, nsw, sw_flags):
            return True, s_p
    return False, 1.0


@njit(cache=True, error_model="numpy", **_LEAF)
def locate_switch(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_mid, sw_flags, b_s):
    """The fraction of the step where the first mode switch fires, by bisection on [0, b_s] (a switch has crossed
    at b_s), 60 halvings."""
    a_s = 0.0
    for _ in range(60):
        mid = 0.5 * (a_s + b_s)
        interpolate(method, y, K, F, h, mid, ytmp)
        margins(fld, t + mid * h, ytmp, w, sw_mid)
        if crossings(sw_mid, sw_old, nsw, sw_flags):
            b_s = mid
        else:
            a_s = mid
    return b_s
