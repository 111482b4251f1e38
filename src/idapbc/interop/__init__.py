"""Interoperability: a scenario's controller as a C99 pair (:func:`export_c`) and as python-control systems
(:func:`to_control`, needs the extra ``control``: ``pip install 'idapbc[control]'``).

This package sits at the top of the layers, beside :mod:`idapbc.scenarios`.
"""

from idapbc.interop._c import check_writable_dir, export_c
from idapbc.interop._control import ControlSystems, to_control

__all__ = ["ControlSystems", "check_writable_dir", "export_c", "to_control"]
