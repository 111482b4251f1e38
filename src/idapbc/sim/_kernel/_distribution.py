"""The tension distribution of redundantly actuated robots (m > n inputs) as the kernel's function value ``dist``,
which the generated right-hand sides call: :func:`idapbc.model.distribute` (the one implementation) compiled by
numba, and the entries of ``w`` it touches (which the lane code copies).  The work vector's margin entry of the
model's algorithm and of the generated code's layout (``idapbc.numeric.W_MARGIN``) are the same entry:
``tests/test_distribution_agree.py`` checks it."""

from __future__ import annotations

import types

from idapbc.model import distribute as _model_distribute
from idapbc.model import distribute_footprint
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import DIST_SIG

__all__ = ["distribute", "distribute_footprint"]


def _here(fn: types.FunctionType) -> types.FunctionType:
    """``fn`` (its code and globals) as a function of this module: the kernel function is then found here by its
    name (``idapbc warmup`` compiles each kernel function by ``module:name``), its code stays the model's."""
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__module__ = __name__
    copy.__qualname__ = fn.__qualname__
    copy.__doc__ = fn.__doc__
    return copy


distribute = _jit(DIST_SIG, cache=True, error_model="numpy", **_LEAF)(_here(_model_distribute))
