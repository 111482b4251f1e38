"""Regions of attraction on a grid of initial configurations, beside the Hd level-set estimate (2.7).

The simulated region is the set of grid points ``q0`` (``p0 = 0``) from which
the compiled loop completes with ``|q(T) - q*| <= tol`` and the unsaturated
law stays inside the input bounds (tensions in bounds, so saturation never
acts).  The estimate of Prop. (2.7) (Sec. 2.1) is the largest bounded
sublevel set ``{Hd <= c}`` around ``x*``; at ``p = 0``, ``Hd = Vd``.  On the
grid it is computed exactly for the grid: ``c*`` is the lowest value at
which the sublevel component of the target's cell reaches the grid's edge
(a bisection over the grid's values, one labelling each), and the estimate is that component at
``Vd < c*``.  The grid spans the swept coordinates; the others stay at the
scenario's ``q0``, so with fewer swept coordinates than ``n`` this is the
estimate's section through that slice.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from idapbc.errors import ScenarioError
from idapbc.scenarios._loop_cache import compiled_scenario
from idapbc.scenarios._scenario import Scenario
from idapbc.scenarios._sweep import check_run_count, reject_unbatchable
from idapbc.sim import SimOptions, simulate

__all__ = ["RegionOfAttraction", "level_set_estimate", "region_of_attraction"]


@dataclass(frozen=True, eq=False)
class RegionOfAttraction:
    """Grid axes, per-point outcome and the (2.7) estimate."""

    names: tuple[str, ...]
    axes: tuple[np.ndarray, ...]
    points: np.ndarray          # (K, n) initial configurations
    converged: np.ndarray       # (shape) bool: converged with inputs in bounds
    final_error: np.ndarray
    bounds_violation: np.ndarray
    stop_reason: tuple[str, ...]
    Vd: np.ndarray              # (shape) Vd at the grid points (= Hd at p = 0)
    level: float                # c* of the estimate
    estimate: np.ndarray        # (shape) bool: inside {Vd < c*}, target's component

    def table(self) -> dict[str, list[Any]]:
        out: dict[str, list[Any]] = {n: self.points[:, j].tolist() for j, n in enumerate(self.coords)}
        out.update(converged=self.converged.ravel().tolist(), in_estimate=self.estimate.ravel().tolist(),
                   Vd=self.Vd.ravel().tolist(), final_error=self.final_error.ravel().tolist(),
                   bounds_violation=self.bounds_violation.ravel().tolist(), stop_reason=list(self.stop_reason))
        return out

    coords: tuple[str, ...] = ()
    target: tuple[float, ...] = ()           # q* (all coordinates), marked on the plot
    units: tuple[str, ...] = ()              # units of ``names`` (from the model), for the axis labels

    def summary(self) -> dict[str, Any]:
        inside = self.estimate
        return {"grid": {n: [float(a[0]), float(a[-1]), int(a.size)] for n, a in zip(self.names, self.axes, strict=True)},
                "points": int(self.converged.size), "converged": int(self.converged.sum()),
                "level_c": float(self.level) if np.isfinite(self.level) else None,
                "estimate_points": int(inside.sum()),
                "estimate_points_converged": int((inside & self.converged).sum()),
                "estimate_contained": bool(np.all(self.converged[inside])) if inside.any() else None}

    def plot(self, path: Any = None):  # noqa: ANN201
        from idapbc.viz import plot_roa

        return plot_roa(self, path)


def level_set_estimate(values: np.ndarray, target_index: tuple[int, ...]) -> tuple[float, np.ndarray]:
    """Largest ``c`` whose sublevel component of ``target_index`` stays off the grid edge, and that component.

    The level of a cell is the smallest possible maximum of ``values`` along a
    path (between face neighbours) from the grid's edge to it; ``c`` is the
    target's level.  It is one of the values: the smallest ``v`` at which the
    target is connected to the edge within ``{values <= v}`` (a bisection over
    the sorted values, each step one labelling of the grid).  The estimate is the
    target's component of ``{values < c}``.  With NaN values the priority flood
    from the edge decides instead (:func:`_flood_levels`).
    """
    values = np.asarray(values, dtype=float)
    shape = values.shape
    target_index = tuple(int(i) for i in target_index)
    if np.isnan(values).any():
        c = float(_flood_levels(values)[target_index])
    else:
        from scipy import ndimage

        structure = ndimage.generate_binary_structure(values.ndim, 1)
        edge = np.zeros(shape, dtype=bool)
        for d in range(values.ndim):
            sl: list[Any] = [slice(None)] * values.ndim
            sl[d] = [0, shape[d] - 1]
            edge[tuple(sl)] = True

        def reaches_edge(v: float) -> bool:
            labels, _ = ndimage.label(values <= v, structure=structure)
            mine = labels[target_index]
            return bool(mine) and bool(np.any(labels[edge] == mine))

        levels = np.unique(values[values >= values[target_index]])  # sorted; the largest always reaches the edge
        lo, hi = 0, levels.size - 1
        while lo < hi:
            mid = (lo + hi) // 2
            if reaches_edge(float(levels[mid])):
                hi = mid
            else:
                lo = mid + 1
        c = float(levels[lo])
    inside = values < c
    comp = np.zeros(shape, dtype=bool)
    if inside[target_index]:
        from scipy import ndimage

        labels, _ = ndimage.label(inside, structure=ndimage.generate_binary_structure(values.ndim, 1))
        comp = labels == labels[target_index]
    return c, comp


def _flood_levels(values: np.ndarray) -> np.ndarray:
    """The level of every cell by a priority flood from the edge (the reference of :func:`level_set_estimate`)."""
    shape = values.shape
    level = np.full(shape, np.inf)
    heap: list[tuple[float, tuple[int, ...]]] = []
    for idx in itertools.product(*[range(s) for s in shape]):
        if any(i == 0 or i == s - 1 for i, s in zip(idx, shape, strict=True)):
            level[idx] = values[idx]
            heapq.heappush(heap, (float(values[idx]), idx))
    done = np.zeros(shape, dtype=bool)
    while heap:
        lv, idx = heapq.heappop(heap)
        if done[idx]:
            continue
        done[idx] = True
        for d in range(len(shape)):
            for step in (-1, 1):
                nb = list(idx)
                nb[d] += step
                if 0 <= nb[d] < shape[d]:
                    t = tuple(nb)
                    new = max(lv, float(values[t]))
                    if new < level[t]:
                        level[t] = new
                        heapq.heappush(heap, (new, t))
    return level


def _parse_grid(model: Any, grid: list[str]) -> list[tuple[int, np.ndarray]]:
    from idapbc.scenarios._sweep import parse_vary

    out = []
    names = list(model.coordinate_names)
    for g in grid:
        name, _, rng = g.partition("=")
        idx = _coord(names, name)
        try:
            _, values = parse_vary(f"simulation.q0[{idx}]={rng}")
        except ScenarioError as exc:  # the sweep's parser names --vary and the key it was given
            why = str(exc).split(": ", 1)[-1]
            raise ScenarioError(f"--grid {g!r}: expected name=start:stop:count, e.g. --grid x=2:6:21"
                                + ("" if why.startswith("expected") else f" ({why})")) from None
        out.append((idx, values))
    if len({i for i, _ in out}) != len(out):
        raise ScenarioError(f"--grid names a coordinate twice: {grid}")
    return out


def _coord(names: list[str], key: str) -> int:
    key = key.strip()
    if key in names:
        return names.index(key)
    if key.startswith("simulation.q0[") and key.endswith("]"):
        idx = key[len("simulation.q0["):-1]
        if idx.isdigit() and int(idx) < len(names):
            return int(idx)
        raise ScenarioError(f"--grid {key!r}: the index must be 0 to {len(names) - 1} ({names})")
    raise ScenarioError(f"--grid {key!r}: expected a coordinate name {names} or simulation.q0[i]")


def region_of_attraction(scenario: Scenario, grid: list[str], *, tol: float | None = None,
                         chunk_size: int = 4096) -> RegionOfAttraction:
    """Simulate every grid point and compute the (2.7) estimate on the same grid.

    The grid runs as one batch on the compiled loop of the scenario's structure, built once per process
    (:func:`idapbc.scenarios._loop_cache.compiled_scenario`: a second region of the same scenario, or one that
    differs only in ``[simulation]``, reuses it).

    Parameters
    ----------
    scenario : Scenario
    grid : ``name=start:stop:count`` strings, ``name`` a coordinate (``x``) or ``simulation.q0[i]``
    tol : float, optional
        Convergence tolerance on ``|q(T) - q*|`` (default ``expected.final_error_max`` or 1e-3).

    Examples
    --------
    >>> from idapbc import load_scenario
    >>> roa = region_of_attraction(load_scenario("planar-ucdr", ["simulation.t_final=15"]), ["x=3.5:4.5:3", "y=-3:-2:3"])
    >>> roa.summary()["converged"]
    9
    """
    reject_unbatchable(scenario, "roa")
    model = scenario.model
    if not grid:
        q0 = scenario.config.get("simulation", {}).get("q0") or [0.0] * model.n
        example = []
        for i, name in enumerate(list(model.coordinate_names)[:2]):
            lo, hi = model.domain[i]
            if not (np.isfinite(lo) and np.isfinite(hi)):
                lo, hi = float(q0[i]) - 1.0, float(q0[i]) + 1.0
            example.append(f"--grid {name}={lo:.3g}:{hi:.3g}:21")
        raise ScenarioError(f"--grid needs at least one coordinate of {scenario.name} {list(model.coordinate_names)}, "
                            f"e.g. {' '.join(example)}")
    axes = _parse_grid(model, grid)
    check_run_count([a.size for _, a in axes], 1, model.n)  # before the grid is built
    sim = scenario.config.get("simulation", {})
    base = np.asarray(sim["q0"], dtype=float)
    shape = tuple(a.size for _, a in axes)
    mesh = np.meshgrid(*[a for _, a in axes], indexing="ij")
    points = np.tile(base, (int(np.prod(shape)), 1))
    for (i, _), m in zip(axes, mesh, strict=True):
        points[:, i] = m.ravel()
    tol = float(tol if tol is not None else scenario.config.get("expected", {}).get("final_error_max", 1e-3))
    params = dict(scenario.config.get("plant", {}).get("params", {})) or None
    held = compiled_scenario(scenario)  # the loop of this structure, built once per process
    options = SimOptions.from_table(sim).replace(converged_tol=tol, chunk_size=chunk_size, backend="compiled")
    res = simulate(held.native, points, sim.get("t_final", 20.0), options=options, plant_params=params)
    ok = res.converged & (res.metrics["bounds_violation"] <= 0.0)
    cd = held.compiled
    vd = np.array([cd.Vd(pt) for pt in points]).reshape(shape)  # per point: NumPy's vector kernels round differently
    target = np.asarray(cd.target)
    t_idx = tuple(int(np.argmin(np.abs(a - target[i]))) for i, a in axes)
    level, comp = level_set_estimate(vd, t_idx)
    return RegionOfAttraction(names=tuple(model.coordinate_names[i] for i, _ in axes), axes=tuple(a for _, a in axes),
                              points=points, converged=ok.reshape(shape), final_error=res.metrics["final_error"].reshape(shape),
                              bounds_violation=res.metrics["bounds_violation"].reshape(shape),
                              stop_reason=tuple(res.stop_reasons), Vd=vd, level=level,
                              estimate=comp, coords=tuple(model.coordinate_names), target=tuple(float(v) for v in target),
                              units=tuple(model.units.get(model.coordinate_names[i], "") for i, _ in axes))
