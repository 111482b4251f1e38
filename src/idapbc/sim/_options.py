"""The options of :func:`idapbc.sim.simulate`: integrator, tolerances, backend, batch and realism settings
(events and realism: :mod:`idapbc.sim._realism`), and the scenario's ``[simulation]`` table as those options."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

__all__ = ["BACKENDS", "BATCH_METHOD", "RUN_METHOD", "REALISM_KEYS", "SCIPY_METHODS", "SWITCH_PROBES", "SimOptions",
           "default_integrator", "frozen_value", "native_method", "realism_options"]

REALISM_KEYS = ("control_rate", "noise", "seed", "box", "saturate")
# Native integrators (idapbc.sim._kernel.METHODS): DOP853 by default, single runs and batches (at rtol 1e-8 it needs
# half the evaluations of Dormand-Prince 5(4) on the planar UCDR, for a final state closer to the exact one:
# benchmarks/bench_scale.py, part b); a scenario's ``method = "RK45"`` (the SciPy route's name) runs natively as
# Dormand-Prince 5(4) with RK45's steps, ``"DOP853"`` as DOP853 with its steps.
RUN_METHOD = "dop853"
BATCH_METHOD = "dop853"
SCIPY_TO_NATIVE = {"RK45": "dopri5", "DOP853": "dop853"}
SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")  # solve_ivp's, on the SciPy backend
BACKENDS = ("auto", "compiled", "scipy")
_INTEGRATOR_BACKEND = {"numba": "compiled", "scipy": "scipy"}  # a scenario's simulation.integrator
SWITCH_PROBES = 4  # mode switches: the margins are also checked at 1/4, 1/2, 3/4 of each step (both integrators)


def default_integrator() -> str:
    """``"numba"`` when numba imports (it is a declared dependency), else ``"scipy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "scipy"


def native_method(sim: Mapping[str, Any], batch: bool = False) -> str:
    """``simulation.native_method`` of a ``[simulation]`` table, else the native twin of ``simulation.method``
    (``RK45`` -> ``dopri5``, ``DOP853`` -> ``dop853``), else the default of single runs or of batches."""
    return SimOptions.from_table(sim).native(batch)


def realism_options(sim: Mapping[str, Any]) -> dict[str, Any]:
    """The realism options (``control_rate, noise, seed, box, saturate``) of a ``[simulation]`` table."""
    return SimOptions.from_table(sim).realism()


def frozen_value(value: Any) -> Any:
    """Lists and arrays (nested) as tuples: an options value is hashable and cannot change."""
    if isinstance(value, (list, tuple)):
        return tuple(frozen_value(v) for v in value)
    if hasattr(value, "tolist"):
        return frozen_value(value.tolist())
    if isinstance(value, Mapping):
        return tuple(sorted((k, frozen_value(v)) for k, v in value.items()))
    return value


@dataclass(frozen=True)
class SimOptions:
    """One frozen value of the options of :func:`idapbc.sim.simulate` (``options=``).

    Integration: ``method`` is the SciPy name (``"DOP853"``, ``"RK45"``, ``"LSODA"``, ...); the compiled backend runs
    its native twin (``RK45`` -> ``dopri5``, anything else -> ``dop853``) unless ``native_method`` names one;
    ``rtol``, ``atol``; ``samples`` output times (default: 100 per second, at least 201, for a trajectory; 10 per
    second, at least 101, for a batch); ``max_steps`` (compiled backend); ``scipy_options``, further
    ``solve_ivp`` keyword arguments (a mapping; e.g. ``max_step``).

    Realism (:mod:`idapbc.sim._realism`): ``control_rate`` (zero-order hold), ``noise`` and ``seed``
    (measurement noise; a batch seeds run ``i`` with ``(seed, i)``, seed 0 when unset), ``box`` (stop when a
    coordinate leaves its interval), ``saturate`` (``False``: a tension below its lower bound stops the run).

    Backend: ``backend`` is ``"compiled"`` (the generated closed loop on the numba-compiled kernel),
    ``"scipy"`` (``solve_ivp``, the reference) or ``"auto"`` (compiled when numba imports; SciPy for a
    port-Hamiltonian controller, which has no compiled loop).  Batches: ``lanes`` (several runs per right-hand
    side call, SIMD; the same numbers as one at a time), ``chunk_size`` (runs per kernel call), ``keep``
    (states kept per run), ``converged_tol`` (a run converged when it completed with ``|q(T) - q*| <=`` it).
    """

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
    backend: str = "auto"
    lanes: bool = True
    chunk_size: int = 4096
    keep: int = 0
    converged_tol: float = 1e-3
    scipy_options: Any = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise", frozen_value(self.noise))
        object.__setattr__(self, "box", frozen_value(self.box))
        object.__setattr__(self, "scipy_options", frozen_value(dict(self.scipy_options)))

    @classmethod
    def from_table(cls, sim: Mapping[str, Any]) -> SimOptions:
        """The options of a scenario's ``[simulation]`` table (its keys are checked by the scenario schema);
        ``integrator = "numba"`` is the compiled backend, ``"scipy"`` SciPy's."""
        keys = {f.name for f in fields(cls)}
        kw = {k: v for k, v in sim.items() if k in keys}
        if sim.get("integrator"):
            kw["backend"] = _INTEGRATOR_BACKEND.get(sim["integrator"], sim["integrator"])
        return cls(**kw)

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
        """The compiled backend's settings of one run."""
        return {"samples": self.samples, "rtol": self.rtol, "atol": self.atol, "max_steps": self.max_steps,
                "method": self.native(), **self.realism()}

    def scipy_kwargs(self) -> dict[str, Any]:
        """The SciPy backend's settings of one run."""
        return {"samples": self.samples, "rtol": self.rtol, "atol": self.atol, "method": self.method,
                "solve_ivp_kwargs": dict(self.scipy_options), **self.realism()}

    def batch_kwargs(self) -> dict[str, Any]:
        """The compiled backend's settings of a batch (noise seeded per run from ``seed``, 0 if unset)."""
        real = self.realism()
        real["seed"] = 0 if self.seed is None else int(self.seed)
        return {"samples": self.samples, "rtol": self.rtol, "atol": self.atol, "max_steps": self.max_steps,
                "method": self.native(batch=True), "lanes": self.lanes, "chunk_size": self.chunk_size,
                "keep": self.keep, "tol": self.converged_tol, **real}
