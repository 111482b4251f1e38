"""Controllers: laws as programs (IDA-PBC (2.15), the observer of Prop. 3, PD with gravity compensation), bounds."""

from idapbc.control._bounds import InputBounds
from idapbc.control._idapbc import Controller, IDAPBCController
from idapbc.control._laws import LAWS, law_names, make_program
from idapbc.control._ph import PHController
from idapbc.control._redundant import distribute_tensions

__all__ = ["LAWS", "Controller", "IDAPBCController", "law_names", "make_program", "InputBounds", "PHController", "distribute_tensions"]
