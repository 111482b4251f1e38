"""Scenario ``[simulation]`` options of both integrators (events and realism, :mod:`idapbc.sim._realism`)."""

from __future__ import annotations

import importlib.util
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from functools import cache
from typing import Any

__all__ = ["BATCH_METHOD", "RUN_METHOD", "REALISM_KEYS", "SWITCH_PROBES", "SimOptions", "default_integrator", "frozen_value", "merge_options", "native_method",
           "realism_options"]

REALISM_KEYS = ("control_rate", "noise", "seed", "box", "saturate")
# Native integrators (idapbc.sim._kernel.METHODS): DOP853 by default, single runs and batches (at rtol 1e-8 it needs
# half the evaluations of Dormand-Prince 5(4) on the planar UCDR, for a final state closer to the exact one:
# benchmarks/bench_scale.py, part b); a scenario's ``method = "RK45"`` (the SciPy route's name) runs natively as
# Dormand-Prince 5(4) with RK45's steps, ``"DOP853"`` as DOP853 with its steps.
RUN_METHOD = "dop853"
BATCH_METHOD = "dop853"
SCIPY_TO_NATIVE = {"RK45": "dopri5", "DOP853": "dop853"}
SWITCH_PROBES = 4  # mode switches: the margins are also checked at 1/4, 1/2, 3/4 of each step (both integrators)


def default_integrator() -> str:
    """``"numba"`` when numba imports (it is a declared dependency), else ``"scipy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "scipy"


def native_method(sim: Mapping[str, Any], batch: bool = False) -> str:
    """``simulation.native_method`` of a ``[simulation]`` table, else the native twin of ``simulation.method``
    (``RK45`` -> ``dopri5``, ``DOP853`` -> ``dop853``), else the default of single runs or of batches."""
    return SimOptions.from_table(sim).native(batch)


def realism_options(sim: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :meth:`NativeLoop.run` and :func:`idapbc.sim.simulate` from a ``[simulation]`` table."""
    return SimOptions.from_table(sim).realism()


def frozen_value(value: Any) -> Any:
    """Lists and arrays (nested) as tuples: an options value is hashable and cannot change."""
    if isinstance(value, (list, tuple)):
        return tuple(frozen_value(v) for v in value)
    if hasattr(value, "tolist"):
        return frozen_value(value.tolist())
    return value


@dataclass(frozen=True)
class SimOptions:
    """One frozen value of the simulation options, taken by :meth:`NativeLoop.run`, :func:`simulate`,
    :func:`simulate_batch`, scenario runs, legs, sweeps and regions of attraction (``options=``).

    ``method`` is the SciPy name (``"DOP853"``, ``"RK45"``, ``"LSODA"``, ...) of the reference route;
    the compiled loop runs its native twin (``RK45`` -> ``dopri5``, anything else -> ``dop853``) unless
    ``native_method`` says otherwise.  The realism options are those of :mod:`idapbc.sim._realism`.
    """

    t_final: float = 20.0
    samples: int | None = None
    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    native_method: str | None = None
    control_rate: float | None = None
    noise: Any = None
    seed: int | None = None
    box: Any = None
    saturate: bool = True
    max_steps: int = 200_000

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise", frozen_value(self.noise))
        object.__setattr__(self, "box", frozen_value(self.box))

    @classmethod
    def from_table(cls, sim: Mapping[str, Any]) -> SimOptions:
        """The options of a scenario's ``[simulation]`` table (its keys are checked by the scenario schema)."""
        keys = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in sim.items() if k in keys})

    def replace(self, **changes: Any) -> SimOptions:
        return replace(self, **changes)

    def native(self, batch: bool = False) -> str:
        """The compiled loop's integrator (:data:`idapbc.sim._kernel.METHODS`)."""
        return self.native_method or SCIPY_TO_NATIVE.get(self.method) or (BATCH_METHOD if batch else RUN_METHOD)

    def realism(self) -> dict[str, Any]:
        """``control_rate, noise, seed, box, saturate`` as keyword arguments."""
        return {"control_rate": self.control_rate, "noise": self.noise, "seed": self.seed, "box": self.box,
                "saturate": self.saturate}

    def run_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :meth:`NativeLoop.run`."""
        return {"t_final": self.t_final, "samples": self.samples, "rtol": self.rtol, "atol": self.atol,
                "max_steps": self.max_steps, "method": self.native(), **self.realism()}

    def simulate_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`idapbc.sim.simulate` (the SciPy route)."""
        return {"t_final": self.t_final, "samples": self.samples, "rtol": self.rtol, "atol": self.atol,
                "method": self.method, **self.realism()}

    def batch_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`idapbc.sim.simulate_batch` (noise seeded per run from ``seed``, 0 if unset)."""
        real = self.realism()
        real["seed"] = 0 if self.seed is None else int(self.seed)
        return {"t_final": self.t_final, "samples": self.samples, "rtol": self.rtol, "atol": self.atol,
                "method": self.native(batch=True), **real}


def _differs(value: Any, default: Any) -> bool:
    if default is None or isinstance(default, bool):
        return value is not default
    try:
        return bool(value != default)
    except (TypeError, ValueError):  # an array
        return True


@cache
def _defaults(func: Callable[..., Any]) -> dict[str, Any]:
    return {k: p.default for k, p in inspect.signature(func).parameters.items() if p.default is not p.empty}


def merge_options(options: SimOptions, given: Mapping[str, Any], func: Callable[..., Any],
                  kind: str) -> dict[str, Any]:
    """The keyword arguments of ``options`` for ``func`` (``kind``: ``run``, ``simulate`` or ``batch``); an argument
    in ``given`` that differs from ``func``'s own default is an error (pass one or the other)."""
    defaults = _defaults(func)
    clash = sorted(k for k, v in given.items() if k in defaults and _differs(v, defaults[k]))
    if clash:
        raise TypeError(f"pass either options= or the keyword arguments {clash}, not both "
                        f"(options.replace({clash[0]}=...) changes one)")
    return {**given, **getattr(options, f"{kind}_kwargs")()}
