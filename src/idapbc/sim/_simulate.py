"""One simulation entry point: plant + controller integrated with SciPy ``solve_ivp``."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from idapbc.control import IDAPBCController
from idapbc.errors import SimulationError
from idapbc.numeric import CompiledModel
from idapbc.sim._metrics import compute_metrics
from idapbc.sim._trajectory import Trajectory

__all__ = ["simulate"]

METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def simulate(
    controller: IDAPBCController,
    q0: Sequence[float],
    p0: Sequence[float] | None = None,
    t_final: float = 20.0,
    *,
    plant: CompiledModel | None = None,
    plant_params: Mapping[str, float] | None = None,
    method: str = "DOP853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    samples: int | None = None,
    matched: Callable[[float], np.ndarray] | None = None,
    unmatched: Callable[[float], np.ndarray] | None = None,
    solve_ivp_kwargs: Mapping[str, Any] | None = None,
) -> Trajectory:
    """Integrate ``q' = M^-1 p, p' = -grad_q H - R M^-1 p + G u`` with ``u = controller(t, q, p)``.

    Parameters
    ----------
    controller : IDAPBCController
        Its model and parameter values are the controller's belief.
    q0, p0 : initial configuration and momentum (``p0`` defaults to 0)
    t_final : float
    plant : CompiledModel, optional
        The plant's compiled model (defaults to the controller's model).
    plant_params : mapping, optional
        Plant parameter values that differ from the controller's (mismatch).
    method, rtol, atol : passed to :func:`scipy.integrate.solve_ivp`
    samples : int, optional
        Number of output samples (default: 100 per second, at least 201).
    matched : callable ``d(t) -> (m,)``, optional
        Matched disturbance entering with the inputs: ``p' = ... + G (u + d)``.
    unmatched : callable ``f(t) -> (n,)``, optional
        Unmatched generalized force: ``p' = ... + f``.
    solve_ivp_kwargs : mapping, optional
        Further options for ``solve_ivp`` (e.g. ``max_step``).

    Returns
    -------
    Trajectory
    """
    design_model = controller.compiled.design.model
    n = design_model.n
    q0 = np.asarray(q0, dtype=float)
    p0 = np.zeros(n) if p0 is None else np.asarray(p0, dtype=float)
    problems = []
    if q0.shape != (n,):
        problems.append(f"q0 has {q0.size} entries, expected {n} ({list(design_model.coordinate_names)})")
    if p0.shape != (n,):
        problems.append(f"p0 has {p0.size} entries, expected {n}")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(p0))):
        problems.append("q0 and p0 must be finite")
    if not (np.isfinite(t_final) and t_final > 0):
        problems.append(f"t_final must be positive and finite, got {t_final}")
    if method not in METHODS:
        problems.append(f"method {method!r} is not one of {list(METHODS)}")
    if not (rtol > 0 and atol > 0):
        problems.append(f"rtol and atol must be positive, got {rtol}, {atol}")
    if problems:
        raise SimulationError(problems, header=f"cannot simulate ({len(problems)} problems)")
    plant = plant or controller.compiled.model
    theta = plant.model.param_values(plant_params or {})

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, p = x[:n], x[n:]
        u = controller(t, q, p)
        _, v, gH, G, R = plant.momentum_gradient(q, p, theta)
        if matched is not None:
            u = u + matched(t)
        pdot = -gH - R @ v + G @ u
        if unmatched is not None:
            pdot = pdot + unmatched(t)
        return np.concatenate([v, pdot])

    count = samples or max(201, int(round(100 * t_final)) + 1)
    t_eval = np.linspace(0.0, t_final, count)
    start = time.perf_counter()
    with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
        try:
            sol = solve_ivp(rhs, (0.0, t_final), np.concatenate([q0, p0]), method=method, rtol=rtol, atol=atol,
                            t_eval=t_eval, **dict(solve_ivp_kwargs or {}))
        except (FloatingPointError, np.linalg.LinAlgError) as exc:
            raise SimulationError(f"the closed loop left the model's domain (numerical failure: {exc})") from exc
    elapsed = time.perf_counter() - start
    if sol.status < 0:
        raise SimulationError(f"integration failed: {sol.message}")
    t = sol.t
    q, p = sol.y[:n].T, sol.y[n:].T
    u_unsat = np.array([controller.unsaturated(qk, pk) for qk, pk in zip(q, p, strict=True)])
    assert controller.bounds is not None
    u = controller.bounds.saturate(u_unsat)
    Hd = np.array([controller.Hd(qk, pk) for qk, pk in zip(q, p, strict=True)])
    if "cable_lengths" in plant.output_names:
        lengths = np.array([plant.output("cable_lengths", qk, theta) for qk in q])
    else:
        lengths = np.zeros((len(t), 0))
    target = controller.compiled.target
    metrics = compute_metrics(t, q, u, Hd, target, lengths, design_model.input_kind)
    metrics["rhs_evaluations"] = int(sol.nfev)
    metrics["integration_s"] = elapsed
    meta = {
        "model": design_model.name,
        "controller_params": design_model.params,
        "plant_params": dict(zip(plant.model.params, theta.tolist(), strict=True)),
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "q0": q0.tolist(),
        "p0": p0.tolist(),
        "bounds": controller.bounds.to_dict() if controller.bounds is not None else None,
        "design_method": controller.compiled.design.method,
        "disturbance": {"matched": matched is not None, "unmatched": unmatched is not None},
    }
    return Trajectory(t=t, q=q, p=p, u=u, u_unsat=u_unsat, Hd=Hd, lengths=lengths, target=target,
                      coordinate_names=design_model.coordinate_names, input_names=design_model.input_names,
                      metrics=metrics, meta=meta)

