"""Scenario ``[simulation]`` options of both integrators (events and realism, :mod:`idapbc.sim._realism`)."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from typing import Any

__all__ = ["REALISM_KEYS", "default_integrator", "realism_options"]

REALISM_KEYS = ("control_rate", "noise", "seed", "box", "saturate")


def default_integrator() -> str:
    """``"numba"`` when numba imports (it is a declared dependency), else ``"scipy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "scipy"


def realism_options(sim: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :meth:`NativeLoop.run` and :func:`idapbc.sim.simulate` from a ``[simulation]`` table."""
    return {"control_rate": sim.get("control_rate"), "noise": sim.get("noise"), "seed": sim.get("seed"),
            "box": sim.get("box"), "saturate": sim.get("saturate", True)}
