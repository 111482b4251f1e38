"""Scenario ``[simulation]`` options of the compiled integrator (events and realism)."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from typing import Any

from idapbc.errors import ScenarioError

__all__ = ["REALISM_KEYS", "check_scipy_options", "default_integrator", "realism_options"]

REALISM_KEYS = ("control_rate", "noise", "seed", "box", "saturate")


def default_integrator() -> str:
    """``"numba"`` when numba imports (it is a declared dependency), else ``"scipy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "scipy"


def realism_options(sim: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :meth:`NativeLoop.run` from a ``[simulation]`` table."""
    return {"control_rate": sim.get("control_rate"), "noise": sim.get("noise"), "seed": sim.get("seed"),
            "box": sim.get("box"), "saturate": sim.get("saturate", True)}


def check_scipy_options(sim: Mapping[str, Any], source: str) -> None:
    """The SciPy reference integrates the continuous loop only: reject the compiled-only options."""
    used = [k for k in REALISM_KEYS if k in sim and not (k == "saturate" and sim[k] is True)]
    if used:
        raise ScenarioError(f"{source}: simulation.{', simulation.'.join(used)} need the compiled integrator; "
                            "remove them or set simulation.integrator = \"numba\"")
