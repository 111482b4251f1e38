"""Controllers: laws as programs (IDA-PBC (2.15), the observer of Prop. 3, PD with gravity compensation), bounds."""

from idapbc.control import _laws_ch5  # noqa: F401,E402  (registers theorem3, theorem4, ida-pbc-tanh, two-phase)
from idapbc.control._bounds import InputBounds
from idapbc.control._idapbc import Controller, IDAPBCController
from idapbc.control._laws import LAWS, law_names, make_program
from idapbc.control._laws_ch6 import l2_gain_check, prop7_condition  # registers the Chapter 6/7 laws in LAWS
from idapbc.control._ph import PHController
from idapbc.control._redundant import distribute_tensions

__all__ = ["LAWS", "l2_gain_check", "prop7_condition", "Controller", "IDAPBCController", "law_names", "make_program", "InputBounds", "PHController", "distribute_tensions"]
