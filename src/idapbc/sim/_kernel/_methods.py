"""The integration methods by code (``method`` 0 and 1 of the drivers) and their dense output."""

from __future__ import annotations

from numba import types as nt

from idapbc.sim._kernel._dop853 import dense853
from idapbc.sim._kernel._dopri5 import dense
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _A2, _F, _I

__all__ = ["METHODS", "interpolate"]

METHODS = ("dopri5", "dop853")  # the ``method`` codes 0 and 1 of run_one and run_batch


@_jit(nt.void(_I, _A, _A2, _A2, _F, _F, _A), cache=True, error_model="numpy", **_LEAF)
def interpolate(method, y_old, K, F, h, s, out):
    """The method's dense output at fraction s of the step: RK45's quartic (K) or DOP853's 7th-order one (F)."""
    if method == 0:
        dense(y_old, K, h, s, out)
    else:
        dense853(y_old, F, s, out)
