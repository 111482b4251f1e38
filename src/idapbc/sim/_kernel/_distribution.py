"""The tension distribution of redundantly actuated robots (m > n inputs) as the kernel's function value ``dist``,
which the generated right-hand sides call: :func:`idapbc.model.distribute` (the one implementation) compiled by
numba as a C-callable function of the ``double*`` work vector (:func:`distribute_cfunc`, a ``numba.cfunc``: the
function only indexes ``w``), and the entries of ``w`` it touches (which the lane code copies).  The work vector's
margin entry of the model's algorithm and of the generated code's layout (``idapbc.numeric.W_MARGIN``) are the
same entry: ``tests/test_distribution_agree.py`` checks it."""

from __future__ import annotations

import ctypes
from functools import cache
from typing import Any

import numba as nb

from idapbc.model import distribute as _model_distribute
from idapbc.model import distribute_footprint
from idapbc.sim._kernel._registry import _LEAF, FunctionValue
from idapbc.sim._kernel._types import DIST_SIG

__all__ = ["distribute", "distribute_cfunc", "distribute_footprint", "distribute_value"]


@cache
def distribute_cfunc() -> Any:
    """The model's function compiled by numba on the ``double*`` ``w`` (``numba.cfunc``, cached by numba next to
    the model's source, keyed on that file: compiled once per installation, at its first use or by
    ``idapbc warmup``)."""
    return nb.cfunc(DIST_SIG, cache=True, error_model="numpy", **_LEAF)(_model_distribute)


@cache
def distribute_value() -> FunctionValue:
    """The kernel's ``dist``: :func:`distribute_cfunc` as a function value of ``DIST_SIG``."""
    return FunctionValue(distribute_cfunc, (), DIST_SIG)


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def distribute(w: Any, n: int, m: int, oG: int, of: int, olo: int, ohi: int, ouu: int, os_: int) -> None:
    """:func:`distribute_cfunc` called from Python on a C-contiguous float64 array ``w`` (in place): the machine
    code the kernel calls, for the Python route's tests and checks."""
    if not (w.dtype == float and w.flags.c_contiguous and w.flags.writeable):
        raise TypeError("distribute needs a writeable C-contiguous float64 array")
    distribute_cfunc().ctypes(w.ctypes.data_as(_DOUBLE_P), n, m, oG, of, olo, ohi, ouu, os_)
