"""Scenario design methods ``theorem1`` and ``prop6``, and multi-leg runs (``simulation.legs``).

``[design]`` keys added here: ``target_lengths`` (desired cable lengths, the
target pose then follows from the forward kinematics), ``offset`` (Theorem 1
in the shifted form of (7.7)).  ``design.gains.k`` is a number or one per
cable; ``design.Kv`` a number, a diagonal or a matrix.

``[simulation] legs = [{target = [...], t_final = ...}, ...]`` runs the legs
one after the other in one trajectory: leg i is designed for its own target
(or ``target_lengths``), certified, and starts where leg i-1 ended.  Legs
run with the scenario's integrator and ``[simulation]`` options: the
zero-order hold restarts at each leg, leg i's noise is seeded with
``seed + i``, and an event (box, slack cable, ...) ends the run in its leg.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp

from idapbc.control import IDAPBCController
from idapbc.design import Design, certify, prop6_design, theorem1_design
from idapbc.errors import IdapbcError, ScenarioError
from idapbc.model import MechanicalModel
from idapbc.numeric import compile_design
from idapbc.scenarios._config import _check_value, register_keys, register_kind
from idapbc.scenarios._designs import register_design_method, resolve_gains
from idapbc.sim import Trajectory, compile_closed_loop, simulate

__all__ = ["run_legs"]


def _bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(f"{key}: expected true or false, got {v!r}")
    return v


_LEG_KEYS = {"target": "target", "target_lengths": "vector", "t_final": "positive"}


def _legs(key: str, v: Any) -> list[dict[str, Any]]:
    if not isinstance(v, list) or not v or not all(isinstance(x, dict) for x in v):
        raise ScenarioError(f"{key}: expected a list of tables such as [{{target = [...], t_final = 10.0}}, ...], got {v!r}")
    out = []
    problems = []
    for i, leg in enumerate(v):
        unknown = sorted(set(leg) - set(_LEG_KEYS))
        if unknown:
            problems.append(f"{key}[{i}]: unknown key(s) {unknown}; a leg takes {sorted(_LEG_KEYS)}")
            continue
        if ("target" in leg) == ("target_lengths" in leg):
            problems.append(f"{key}[{i}]: give exactly one of target or target_lengths")
        if "t_final" not in leg:
            problems.append(f"{key}[{i}]: missing t_final (seconds for this leg)")
        try:
            out.append({k: _check_value(f"{key}[{i}].{k}", _LEG_KEYS[k], x) for k, x in leg.items()})
        except ScenarioError as exc:
            problems.extend(exc.problems)
    if problems:
        raise ScenarioError(problems)
    return out


register_kind("bool", _bool)
register_kind("legs", _legs)
register_keys("design", {"target_lengths": "vector", "offset": "bool"})
register_keys("simulation", {"legs": "legs"})


def _targets(model: MechanicalModel, section: Mapping[str, Any], source: str) -> dict[str, Any]:
    has_t, has_l = "target" in section, "target_lengths" in section
    if has_t == has_l:
        raise ScenarioError(f"{source}: [design] needs exactly one of target = [...] ({model.n} entries, \"null\" to solve) "
                            f"or target_lengths = [...] ({model.m} cable lengths)")
    if has_t:
        if len(section["target"]) != model.n:
            raise ScenarioError(f"design.target has {len(section['target'])} entries, expected {model.n} "
                                f"({list(model.coordinate_names)})")
        return {"target": list(section["target"])}
    if len(section["target_lengths"]) != model.m:
        raise ScenarioError(f"design.target_lengths has {len(section['target_lengths'])} entries, expected {model.m} (one per cable)")
    return {"target_lengths": list(section["target_lengths"])}


def _gains(model: MechanicalModel, section: Mapping[str, Any]) -> Any:
    return resolve_gains(section.get("gains", {"k": 1.0}), tuple(f"k{i + 1}" for i in range(model.m)), model.m)


@register_design_method("theorem1")
def _theorem1(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    """Theorem 1: Vd = V + sum c_i l_i + sum k_i S(l_i - l_id), Md = M."""
    invariants = section.get("invariants", "lengths")
    if invariants not in model.invariants:
        raise ScenarioError(f"design.invariants: {invariants!r} is not one of {sorted(model.invariants)}")
    funcs = model.invariants[invariants]
    gains = resolve_gains(section.get("gains", {"k": 1.0}), tuple(f"k{i + 1}" for i in range(len(funcs))), len(funcs))
    return theorem1_design(model, **_targets(model, section, source), gains=gains, Kv=section.get("Kv", 1.0),
                           shape=section.get("shape", "lncosh"), invariants=invariants, offset=section.get("offset", False))


@register_design_method("prop6")
def _prop6(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    """Proposition 6: Vd = sum k_i ln cosh(l_i - l_id), stability by (6.30)."""
    return prop6_design(model, **_targets(model, section, source), gains=_gains(model, section), Kv=section.get("Kv", 1.0))


def run_legs(scenario: Any) -> Trajectory:
    """Run ``simulation.legs`` of a scenario as one trajectory (see the module docstring)."""
    from idapbc.scenarios._designs import build_design

    sim = dict(scenario.config.get("simulation", {}))
    model = scenario.model
    q = np.asarray(sim.get("q0", []), dtype=float)
    if q.shape != (model.n,):
        raise ScenarioError(f"simulation.q0 has {q.size} entries, expected {model.n} ({list(model.coordinate_names)})")
    p = np.asarray(sim.get("p0", [0.0] * model.n), dtype=float)
    base = dict(scenario.config.get("design", {}))
    base.pop("target", None)
    base.pop("target_lengths", None)
    plant, plant_params = scenario.plant
    native = scenario.integrator == "numba"
    # the native loop takes the disturbance formulas, SciPy their NumPy functions
    exprs = scenario.disturbance_exprs if native else (None, None)
    matched, unmatched = (None, None) if native else scenario.disturbances
    options = scenario.sim_options
    tsym = sp.Symbol("t", real=True)
    parts: list[Trajectory] = []
    legs_info = []
    t0 = 0.0
    law_sec = dict(scenario.config.get("controller", {}))
    law = law_sec.pop("law", "ida-pbc")
    z = None  # the controller state runs on from leg to leg
    for i, leg in enumerate(sim["legs"]):
        section = dict(base, **{k: v for k, v in leg.items() if k != "t_final"})
        try:
            design = build_design(model, section, scenario.source)
            cert = certify(design, **scenario.certify_options())
        except IdapbcError as exc:
            raise ScenarioError([f"simulation.legs[{i}]: {p_}" for p_ in exc.problems]) from exc
        try:  # the scenario's law (with its parameters) on the leg's design
            ctrl = IDAPBCController(compile_design(design, plant if plant.model is model else None), scenario.bounds,
                                    law=law, params=law_sec)
        except IdapbcError as exc:
            raise ScenarioError([f"controller: {p_}" for p_ in exc.problems]) from exc
        shift = t0
        # each leg restarts the zero-order hold at its start; its noise draws are seeded with seed + leg index
        opts = options.replace(seed=None if options.seed is None else int(options.seed) + i)
        x0 = np.concatenate([q, p] if z is None else [q, p, z])
        if native:  # the disturbances of t, shifted to the leg's start; legs of one design structure share a module
            d_m, d_u = ([e.xreplace({tsym: tsym + shift}) for e in ex] if ex is not None and shift else ex for ex in exprs)
            system: Any = compile_closed_loop(ctrl, matched=d_m, unmatched=d_u)
            kwargs: dict[str, Any] = {}
        else:
            system = ctrl
            kwargs = {"plant": plant, "matched": (lambda t, s=shift: matched(t + s)) if matched else None,
                      "unmatched": (lambda t, s=shift: unmatched(t + s)) if unmatched else None}
        traj = simulate(system, x0, leg["t_final"], options=opts, plant_params=plant_params, **kwargs)
        legs_info.append({"target": list(design.target), "t_start": t0, "t_final": leg["t_final"],
                          "final_error": traj.metrics["final_error"], "settling_time": traj.metrics["settling_time"],
                          "min_tension": traj.metrics.get("min_tension"), "certified": cert.ok,
                          "constants": dict(design.constants), "stop_reason": traj.metrics["stop_reason"]})
        parts.append(traj)
        q, p, z = traj.q[-1], traj.p[-1], traj.z[-1]
        t0 += float(traj.t[-1])
        if traj.metrics["stop_reason"] != "completed":  # an event ended the run: later legs do not start
            break
    offsets = np.cumsum([0.0] + [float(tr.t[-1]) for tr in parts[:-1]])
    keep = [slice(None)] + [slice(1, None)] * (len(parts) - 1)  # drop repeated junction samples
    cat = lambda name: np.concatenate([getattr(tr, name)[k] for tr, k in zip(parts, keep, strict=True)])  # noqa: E731
    t = np.concatenate([tr.t[k] + off for tr, k, off in zip(parts, keep, offsets, strict=True)])
    last = parts[-1]
    ms = [tr.metrics for tr in parts]  # the legs' metrics combined (each over its own run's points)
    metrics = {"final_error": last.metrics["final_error"],
               "min_input": np.min([m_["min_input"] for m_ in ms], axis=0).tolist(),
               "max_input": np.max([m_["max_input"] for m_ in ms], axis=0).tolist(),
               "max_abs_input": max(m_["max_abs_input"] for m_ in ms), "Hd_initial": ms[0]["Hd_initial"],
               "Hd_final": last.metrics["Hd_final"],
               "Hd_max_increase": max(m_["Hd_max_increase"] for m_ in ms),  # Hd changes between legs
               "t_final": float(t[-1])}
    if model.input_kind == "tension":
        metrics["min_tension"] = min(m_["min_tension"] for m_ in ms)
    if "final_lengths" in last.metrics:
        metrics["final_lengths"] = last.metrics["final_lengths"]
    metrics["legs"] = legs_info
    metrics["stop_reason"] = last.metrics["stop_reason"]
    st = legs_info[-1]["settling_time"]  # settling of the last leg, on the common time axis
    metrics["settling_time"] = None if st is None else st + legs_info[-1]["t_start"]
    stats = {"integrator": last.stats.get("integrator"),
             "rhs_evaluations": sum(int(tr.stats.get("rhs_evaluations", 0)) for tr in parts),
             "steps": sum(int(tr.stats.get("steps", 0)) for tr in parts),
             "integration_s": sum(float(tr.stats.get("integration_s", 0.0)) for tr in parts)}
    meta = dict(parts[0].meta, legs=len(parts))

    def outputs() -> dict[str, np.ndarray]:  # the legs' outputs, computed when first read
        return {name: cat(name) for name in ("u", "u_unsat", "Hd", "lengths", "monitors")}

    lazy = Trajectory.LAZY
    return Trajectory(t=t, q=cat("q"), p=cat("p"), u=lazy, u_unsat=lazy, Hd=lazy, lengths=lazy, target=last.target,
                      coordinate_names=last.coordinate_names, input_names=last.input_names, metrics=metrics, meta=meta,
                      z=cat("z"), z_names=last.z_names, monitors=lazy, monitor_names=last.monitor_names, stats=stats,
                      outputs=outputs)
