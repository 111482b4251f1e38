"""Thesis robots with natural damping ``R = r I`` (Assumption 6 of Theorem 5 and Prop. 4: ``0 < sigma <= min r_i``).

* ``aras-ucdr-damped``: the ARAS UCDR (Sec. 3.4.1) with ``R = diag(r, r, r)``, r = 0.005 by default (the value
  Sec. 7.1.2 gives for the spatial study; the thesis gives none for ARAS);
* ``spatial-ucdr-damped``: the spatial UCDR (Sec. 3.2) with ``R = diag(r, r, r)``, r = 0.005 (Sec. 7.1.2:
  r1 = r2 = r3 = 0.005), defaults m = 2, b = 3 of the Prop. 4 study.

``r`` is a model parameter, so ``[plant] params`` can change it.
"""

from __future__ import annotations

from dataclasses import replace

import sympy as sp

from idapbc.model._cable_presets import aras_ucdr_robot
from idapbc.model._catalog import register_model, spatial_ucdr_robot
from idapbc.model._mechanical import MechanicalModel

__all__: list[str] = []

_CACHE: dict[str, MechanicalModel] = {}


def _damped(name: str, base, defaults: dict[str, float], description: str) -> MechanicalModel:  # noqa: ANN001
    if name not in _CACHE:
        robot = base()
        r = sp.Symbol("r", real=True, positive=True)
        _CACHE[name] = replace(robot, damping=[r, r, r], parameters={**robot.parameters, **defaults, "r": 0.005},
                               name=name, description=description).model()
    return _CACHE[name]


@register_model("aras-ucdr-damped", "ARAS planar UCDR with natural damping R = r I, r = 0.005 (Assumption 6)")
def _aras_damped() -> MechanicalModel:
    return _damped("aras-ucdr-damped", aras_ucdr_robot, {}, "ARAS planar UCDR with natural damping R = r I")


@register_model("spatial-ucdr-damped", "spatial UCDR, m = 2, b = 3, natural damping R = r I, r = 0.005 (Sec. 7.1.2)")
def _spatial_damped() -> MechanicalModel:
    return _damped("spatial-ucdr-damped", spatial_ucdr_robot, {"m": 2.0, "b": 3.0},
                   "spatial UCDR (point mass on two cables) with natural damping R = r I (Prop. 4 study)")
