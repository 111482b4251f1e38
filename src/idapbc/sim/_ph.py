"""Simulation of port-Hamiltonian closed loops: x' = f(x) + g(x) u(t, x) (A.1) with the controller (2.5)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from idapbc.control import PHController
from idapbc.errors import SimulationError
from idapbc.sim._metrics import compute_metrics
from idapbc.sim._options import SCIPY_METHODS
from idapbc.sim._trajectory import Trajectory

__all__ = ["ph_trajectory"]


def ph_trajectory(controller: PHController, x0: Sequence[float], t_final: float, *,
                  plant_params: Mapping[str, float] | None, method: str, rtol: float, atol: float,
                  samples: int | None, solve_ivp_kwargs: Mapping[str, Any]) -> Trajectory:
    """:func:`idapbc.sim.simulate` of a port-Hamiltonian controller (SciPy ``solve_ivp``); the plant may have
    its own parameter values (mismatch).

    Returns a :class:`Trajectory` with the states in ``x`` (``q`` and ``p`` are empty), the inputs, ``Hd`` along
    the run and the metrics of :func:`compute_metrics`.
    """
    design = controller.compiled.design
    model = design.model
    n = model.n
    x0 = np.asarray(x0, dtype=float)
    problems = []
    if x0.shape != (n,):
        problems.append(f"x0 has {x0.size} entries, expected {n} ({list(model.state_names)})")
    elif not np.all(np.isfinite(x0)):
        problems.append("x0 must be finite")
    if not (np.isfinite(t_final) and t_final > 0):
        problems.append(f"t_final must be positive and finite, got {t_final}")
    if method not in SCIPY_METHODS:
        problems.append(f"method {method!r} is not one of {list(SCIPY_METHODS)}")
    if problems:
        raise SimulationError(problems, header=f"cannot simulate ({len(problems)} problems)")
    theta = model.param_values(plant_params or {})
    compiled = controller.compiled

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        f, g = compiled.plant(x, theta)
        return f + g @ controller(t, x)

    count = samples or max(201, int(round(100 * t_final)) + 1)
    t_eval = np.linspace(0.0, t_final, count)
    from scipy.integrate import solve_ivp

    start = time.perf_counter()
    with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
        try:
            sol = solve_ivp(rhs, (0.0, t_final), x0, method=method, rtol=rtol, atol=atol, t_eval=t_eval,
                            **dict(solve_ivp_kwargs or {}))
        except (FloatingPointError, np.linalg.LinAlgError) as exc:
            raise SimulationError(f"the closed loop left the model's domain (numerical failure: {exc})") from exc
    elapsed = time.perf_counter() - start
    if sol.status < 0:
        raise SimulationError(f"integration failed: {sol.message}")
    x = sol.y.T
    u_unsat = np.array([controller.unsaturated(xk) for xk in x])
    assert controller.bounds is not None
    u = controller.bounds.saturate(u_unsat)
    Hd = np.array([controller.Hd(xk) for xk in x])
    target = compiled.target
    empty = np.zeros((len(sol.t), 0))
    metrics = compute_metrics(sol.t, x, u, Hd, target, empty, "force")
    stats = {"rhs_evaluations": int(sol.nfev), "integration_s": elapsed, "integrator": f"scipy-{method}"}
    meta = {"model": model.name, "model_kind": "port-hamiltonian", "controller_params": model.params,
            "plant_params": dict(zip(model.params, theta.tolist(), strict=True)), "method": method, "rtol": rtol,
            "atol": atol, "x0": x0.tolist(), "bounds": controller.bounds.to_dict(), "design_method": design.method}
    return Trajectory(t=sol.t, q=empty, p=empty, u=u, u_unsat=u_unsat, Hd=Hd, lengths=empty, target=target,
                      coordinate_names=(), input_names=model.input_names, metrics=metrics, meta=meta, x=x,
                      state_names=model.state_names, stats=stats)
