"""Frozen simulation results that save to and load from ``.npz`` without loss."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from idapbc._io import atomic_write_bytes, json_safe

__all__ = ["Trajectory", "atomic_write_bytes", "json_safe"]

_ARRAYS = ("t", "q", "p", "u", "u_unsat", "Hd", "lengths", "target", "z", "monitors")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A closed-loop run: time ``t`` (N,), ``q``, ``p`` (N, n), ``u`` (N, m) applied inputs,
    ``u_unsat`` (N, m) before saturation, ``Hd`` (N,), cable ``lengths`` (N, k) or
    empty, the ``target`` q*, names, ``metrics`` and free-form ``meta``; the controller state ``z`` (N, nz) with
    ``z_names`` and the law's ``monitors`` (N, k) with ``monitor_names`` (empty for a stateless law without
    monitors).  ``Hd`` is the law's storage function (Hd (2.10) for IDA-PBC, Hd_new (6.5) for the observer)."""

    t: np.ndarray
    q: np.ndarray
    p: np.ndarray
    u: np.ndarray
    u_unsat: np.ndarray
    Hd: np.ndarray
    lengths: np.ndarray
    target: np.ndarray
    coordinate_names: tuple[str, ...]
    input_names: tuple[str, ...]
    metrics: Mapping[str, Any] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    z: np.ndarray | None = None
    z_names: tuple[str, ...] = ()
    monitors: np.ndarray | None = None
    monitor_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        rows = len(np.asarray(self.t))
        if self.z is None:
            object.__setattr__(self, "z", np.zeros((rows, 0)))
        if self.monitors is None:
            object.__setattr__(self, "monitors", np.zeros((rows, 0)))
        object.__setattr__(self, "z_names", tuple(self.z_names))
        object.__setattr__(self, "monitor_names", tuple(self.monitor_names))
        for name in _ARRAYS:
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "coordinate_names", tuple(self.coordinate_names))
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "metrics", dict(self.metrics))
        object.__setattr__(self, "meta", dict(self.meta))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save as ``.npz`` (arrays bit for bit, metrics and meta as JSON), atomically."""
        header = {
            "format": "idapbc-trajectory/1",
            "coordinate_names": list(self.coordinate_names),
            "input_names": list(self.input_names),
            "z_names": list(self.z_names),
            "monitor_names": list(self.monitor_names),
            "metrics": self.metrics,
            "meta": self.meta,
        }
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        blob = np.frombuffer(json.dumps(header, allow_nan=True).encode(), dtype=np.uint8)
        return atomic_write_bytes(path, lambda fh: np.savez(fh, header=blob, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Load a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(bytes(data["header"]).decode())
            if header.get("format") != "idapbc-trajectory/1":
                raise ValueError(f"{path} is not an idapbc trajectory file (format {header.get('format')!r})")
            arrays = {k: np.array(data[k]) for k in _ARRAYS if k in data.files}  # files before z: no z, monitors
        return cls(coordinate_names=header["coordinate_names"], input_names=header["input_names"],
                   metrics=header["metrics"], meta=header["meta"], z_names=header.get("z_names", ()),
                   monitor_names=header.get("monitor_names", ()), **arrays)

    def monitor(self, name: str) -> np.ndarray:
        """One monitor signal over time."""
        if name not in self.monitor_names:
            raise KeyError(f"no monitor {name!r}; this run has {list(self.monitor_names)}")
        return self.monitors[:, self.monitor_names.index(name)]

    def replace(self, **changes: Any) -> Trajectory:
        """A copy with some fields changed."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def equals(self, other: Trajectory) -> bool:
        """Exact equality of every array, name, metric and meta entry."""
        same = all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _ARRAYS)
        return (same and self.coordinate_names == other.coordinate_names and self.input_names == other.input_names
                and self.z_names == other.z_names and self.monitor_names == other.monitor_names
                and json.dumps(self.metrics, sort_keys=True) == json.dumps(other.metrics, sort_keys=True)
                and json.dumps(self.meta, sort_keys=True) == json.dumps(other.meta, sort_keys=True))

    def plot(self, path: str | os.PathLike[str] | None = None):  # noqa: ANN201
        """Plot q(t), u(t), Hd(t) (see :func:`idapbc.viz.plot_trajectory`)."""
        from idapbc.viz import plot_trajectory  # viz sits above sim; imported lazily on request

        return plot_trajectory(self, path)
