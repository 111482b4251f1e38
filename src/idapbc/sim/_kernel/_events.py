"""Terminal events (cable slack, leaving the box) and the controller's mode switches: margins and sign changes
(located by the drivers by bisection on the interpolant)."""

from __future__ import annotations

import numpy as np
from numba import types as nt

from idapbc.numeric import W_LO
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _B, _F, _I

__all__ = ["crossings", "event_margin", "event_value"]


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
