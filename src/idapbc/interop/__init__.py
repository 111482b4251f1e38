"""Interoperability: a scenario's controller as a C99 pair (:func:`export_c`), as an FMI 2.0 Co-Simulation FMU
(:func:`export_fmu`, the controller or the closed loop) and as python-control systems
(:func:`to_control`, needs the extra ``control``: ``pip install 'idapbc[control]'``).

This package sits at the top of the layers, beside :mod:`idapbc.scenarios`.
"""

from idapbc.interop._c import check_writable_dir, export_c
from idapbc.interop._control import ControlSystems, to_control
from idapbc.interop._fmu import c_compiler, export_fmu

__all__ = ["ControlSystems", "c_compiler", "check_writable_dir", "export_c", "export_fmu", "to_control"]
