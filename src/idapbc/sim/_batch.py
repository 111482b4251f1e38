"""Batches of closed-loop runs on the compiled loop, in parallel over the cores, chunk by chunk, and their result."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from idapbc.errors import SimulationError
from idapbc.numeric import StateLayout
from idapbc.sim._native import METRICS, STATUS, NativeLoop, plant_theta

__all__ = ["BatchResult", "run_batch"]



@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per-run metrics (arrays of length B, named as :data:`METRICS`), ``converged`` and
    optional downsampled trajectories ``(B, keep, 2n + nz)`` (q, p, then the controller state z: ``layout``)."""

    metrics: Mapping[str, np.ndarray]
    converged: np.ndarray
    trajectories: np.ndarray | None
    sample_times: np.ndarray | None
    wall_s: float
    layout: StateLayout | None = None

    @property
    def runs(self) -> int:
        return int(self.converged.size)

    @property
    def stop_reasons(self) -> list[str]:
        return [STATUS[int(s)] for s in self.metrics["status"]]


def _param_matrix(loop: NativeLoop, B: int, plant_params: Any) -> np.ndarray:
    model = loop.model
    base = plant_theta(model, None)
    if plant_params is None:
        return np.tile(base, (B, 1))
    if isinstance(plant_params, Mapping):
        theta = np.tile(base, (B, 1))
        names = [s.name for s in model.parameter_symbols]
        unknown = sorted(set(plant_params) - set(names))
        if unknown:
            raise SimulationError(f"plant_params: unknown parameter(s) {unknown}; the model's parameters are {names}")
        for key, values in plant_params.items():
            arr = np.broadcast_to(np.asarray(values, dtype=float), (B,))
            theta[:, names.index(key)] = arr
        return theta
    rows = list(plant_params)
    if len(rows) != B:
        raise SimulationError(f"plant_params has {len(rows)} parameter sets, expected {B} (one per initial state)")
    return np.array([plant_theta(model, r) for r in rows])


def run_batch(loop: NativeLoop, x0: np.ndarray, t_final: float, *,
              plant_params: Mapping[str, Any] | Sequence[Mapping[str, float]] | None, run_ids: Sequence[int] | None,
              on_chunk: Callable[[int, dict[str, np.ndarray]], None] | None, samples: int | None, rtol: float,
              atol: float, max_steps: int, method: str, lanes: bool, chunk_size: int, keep: int, tol: float,
              control_rate: float | None, noise: Any, seed: int, box: Any, saturate: bool) -> BatchResult:
    """The compiled backend of :func:`idapbc.sim.simulate` for a batch: the runs from the rows of ``x0``
    (``(B, 2n + nz)``, the closed-loop states) in parallel, chunk by chunk (the working memory is bounded by the
    chunk, not the batch).

    ``plant_params``: a mapping name -> (B,) values or B mappings; the noise of run ``i`` is seeded by
    ``(seed, run_ids[i])`` (``run_ids`` default ``0 .. B-1``), so results do not depend on the chunking;
    ``on_chunk(first_index, metrics_of_chunk)`` is called as each chunk finishes.
    """
    B = x0.shape[0]
    problems = []
    if not (isinstance(chunk_size, int) and chunk_size > 0):
        problems.append(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if not (isinstance(keep, int) and keep >= 0):
        problems.append(f"keep must be a non-negative integer, got {keep!r}")
    if problems:
        raise SimulationError(problems, header=f"cannot simulate the batch ({len(problems)} problems)")
    theta = _param_matrix(loop, B, plant_params)
    samples = samples or max(101, int(round(10 * t_final)) + 1)
    ids = np.arange(B) if run_ids is None else np.asarray(run_ids, dtype=np.int64)
    if ids.shape != (B,):
        raise SimulationError(f"run_ids has {ids.size} entries, expected {B}")
    start = time.perf_counter()
    mets, trajs = [], []
    for first in range(0, B, chunk_size):
        sl = slice(first, min(B, first + chunk_size))
        # noise seeds (used only with measurement noise)
        seeds = None if noise is None else [[int(seed), int(ids[i])] for i in range(sl.start, sl.stop)]
        met, traj = loop.run_batch(x0[sl], theta[sl], t_final, samples=samples, keep=keep, rtol=rtol, atol=atol,
                                   control_rate=control_rate, noise=noise, seeds=seeds, box=box, saturate=saturate,
                                   max_steps=max_steps, method=method, lanes=lanes)
        mets.append(met)
        if traj is not None:
            trajs.append(traj)
        if on_chunk is not None:
            on_chunk(first, {k: met[:, j] for j, k in enumerate(METRICS)})
    met = np.concatenate(mets) if mets else np.zeros((0, len(METRICS)))
    wall = time.perf_counter() - start
    columns = {k: met[:, j].copy() for j, k in enumerate(METRICS)}
    converged = (columns["status"] == 0) & (columns["final_error"] <= tol)
    times = None
    if keep:
        count = samples
        t_eval = np.linspace(0.0, float(t_final), count)
        times = t_eval[np.linspace(0, count - 1, keep).round().astype(int)]
    return BatchResult(columns, converged, np.concatenate(trajs) if trajs else None, times, wall, loop.layout)
