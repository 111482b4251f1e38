"""Scenario ``[simulation]`` options of both integrators (events and realism, :mod:`idapbc.sim._realism`)."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from typing import Any

__all__ = ["BATCH_METHOD", "RUN_METHOD", "REALISM_KEYS", "default_integrator", "native_method", "realism_options"]

REALISM_KEYS = ("control_rate", "noise", "seed", "box", "saturate")
# Native integrators (idapbc.sim._kernel.METHODS): DOP853 by default, single runs and batches (at rtol 1e-8 it needs
# half the evaluations of Dormand-Prince 5(4) on the planar UCDR, for a final state closer to the exact one:
# benchmarks/bench_scale.py, part b); a scenario's ``method = "RK45"`` (the SciPy route's name) runs natively as
# Dormand-Prince 5(4) with RK45's steps, ``"DOP853"`` as DOP853 with its steps.
RUN_METHOD = "dop853"
BATCH_METHOD = "dop853"
SCIPY_TO_NATIVE = {"RK45": "dopri5", "DOP853": "dop853"}


def default_integrator() -> str:
    """``"numba"`` when numba imports (it is a declared dependency), else ``"scipy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "scipy"


def native_method(sim: Mapping[str, Any], batch: bool = False) -> str:
    """``simulation.native_method`` of a ``[simulation]`` table, else the native twin of ``simulation.method``
    (``RK45`` -> ``dopri5``, ``DOP853`` -> ``dop853``), else the default of single runs or of batches."""
    return (sim.get("native_method") or SCIPY_TO_NATIVE.get(sim.get("method", ""))
            or (BATCH_METHOD if batch else RUN_METHOD))


def realism_options(sim: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :meth:`NativeLoop.run` and :func:`idapbc.sim.simulate` from a ``[simulation]`` table."""
    return {"control_rate": sim.get("control_rate"), "noise": sim.get("noise"), "seed": sim.get("seed"),
            "box": sim.get("box"), "saturate": sim.get("saturate", True)}
