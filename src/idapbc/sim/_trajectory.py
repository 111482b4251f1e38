"""Frozen simulation results that save to and load from ``.npz`` without loss."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Trajectory", "atomic_write_bytes", "json_safe"]

_ARRAYS = ("t", "q", "p", "u", "u_unsat", "Hd", "lengths", "target")


def json_safe(obj: Any) -> Any:
    """A copy of nested dicts/lists with non-finite floats replaced by ``None`` (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def atomic_write_bytes(path: str | os.PathLike[str], write: Any) -> Path:
    """Write through ``write(fileobj)`` to a temporary file, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0o022)  # mkstemp creates mode 0600; a result file gets the mode the user's umask gives
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A closed-loop run: time ``t`` (N,), ``q``, ``p`` (N, n), ``u`` (N, m) applied inputs,
    ``u_unsat`` (N, m) before saturation, ``Hd`` (N,), cable ``lengths`` (N, k) or
    empty, the ``target`` q*, names, ``metrics`` and free-form ``meta``."""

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

    def __post_init__(self) -> None:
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
            arrays = {k: np.array(data[k]) for k in _ARRAYS}
        return cls(coordinate_names=header["coordinate_names"], input_names=header["input_names"],
                   metrics=header["metrics"], meta=header["meta"], **arrays)

    def equals(self, other: Trajectory) -> bool:
        """Exact equality of every array, name, metric and meta entry."""
        same = all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _ARRAYS)
        return (same and self.coordinate_names == other.coordinate_names and self.input_names == other.input_names
                and json.dumps(self.metrics, sort_keys=True) == json.dumps(other.metrics, sort_keys=True)
                and json.dumps(self.meta, sort_keys=True) == json.dumps(other.meta, sort_keys=True))

    def plot(self, path: str | os.PathLike[str] | None = None):  # noqa: ANN201
        """Plot q(t), u(t), Hd(t) (see :func:`idapbc.viz.plot_trajectory`)."""
        from idapbc.viz import plot_trajectory  # viz sits above sim; imported lazily on request

        return plot_trajectory(self, path)
