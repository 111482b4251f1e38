"""The tension distribution of redundantly actuated robots (m > n inputs) as the kernel's function value ``dist``,
which the generated right-hand sides call: :func:`idapbc.model._distribution.distribute` (the one
implementation) compiled by numba, and the entries of ``w`` it touches (which the lane code copies)."""

from __future__ import annotations

import types

from idapbc.model import _distribution as _model
from idapbc.model._distribution import distribute_footprint
from idapbc.numeric import W_MARGIN
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import DIST_SIG

__all__ = ["distribute", "distribute_footprint"]

if _model.W_MARGIN != W_MARGIN:  # pragma: no cover - the generated code's layout and the model's must agree
    raise ImportError(f"idapbc.model._distribution.W_MARGIN is {_model.W_MARGIN}, the work vector's margin entry "
                      f"is {W_MARGIN} (idapbc.numeric.W_MARGIN): make them equal")


def _here(fn: types.FunctionType) -> types.FunctionType:
    """``fn`` (its code and globals) as a function of this module: the kernel function is then found here by its
    name (``idapbc warmup`` compiles each kernel function by ``module:name``), its code stays the model's."""
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__module__ = __name__
    copy.__qualname__ = fn.__qualname__
    copy.__doc__ = fn.__doc__
    return copy


distribute = _jit(DIST_SIG, cache=True, error_model="numpy", **_LEAF)(_here(_model.distribute))
