"""Controllers: IDA-PBC (2.15) with damping injection, bounds and saturation."""

from idapbc.control._bounds import InputBounds
from idapbc.control._idapbc import IDAPBCController
from idapbc.control._ph import PHController
from idapbc.control._redundant import distribute_tensions

__all__ = ["IDAPBCController", "InputBounds", "PHController", "distribute_tensions"]
