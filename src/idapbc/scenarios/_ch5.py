"""Scenario pieces of the Chapter 5 studies (the laws' ``[controller]`` keys are their declarations in
``idapbc.control``).

* ``[design] method = "quadratic-pd"``: ``Md = M``, ``Vd = (q - q*)^T Kp (q - q*)`` (Sec. 7.2.2, no 1/2), gravity
  compensated by the law (fully actuated models only); ``design.Kp`` a number, diagonal or matrix.  It states
  the Theorem 4 split ``Vdn = 0`` (so (5.44) reduces to (5.43)).
* ``[expected]`` keys checked on the run: ``input_min`` / ``input_max`` (one number per input: every sample of
  input i lies above / below it), ``max_abs_input_between`` ([lo, hi]), ``stop_reason`` ("completed", ...),
  ``monitor_max`` / ``monitor_min`` (tables monitor = limit over the run), ``monitor_final_min`` /
  ``monitor_final_max`` (monitor = limit on its last sample), ``monitor_first_time_max`` (tables monitor =
  ``[value, t]``: the monitor reaches ``value`` (>=) by time ``t`` and stays there; e.g. kbar = 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp

from idapbc.control import gain_matrix
from idapbc.design import Design
from idapbc.errors import ScenarioError
from idapbc.model import MechanicalModel
from idapbc.scenarios._config import register_keys, register_kind
from idapbc.scenarios._designs import register_design_method

__all__ = ["check_expectations"]

TOL = 1e-9  # input_min / input_max: a law that sits on a limit (k-bar < 1) touches it up to rounding

def _pairs(key: str, v: Any) -> dict[str, list[float]]:
    if not isinstance(v, dict):
        raise ScenarioError(f"{key}: expected a table name = [value, time], got {v!r}")
    out = {}
    for name, pair in v.items():
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, (int, float)) for x in pair)):
            raise ScenarioError(f"{key}.{name}: expected [value, time], got {pair!r}")
        out[name] = [float(x) for x in pair]
    return out


register_kind("pairs", _pairs)
register_keys("design", {"Kp": "matrix"})
register_keys("expected", {"input_min": "vector", "input_max": "vector", "max_abs_input_between": "vector",
                           "stop_reason": "str", "monitor_max": "params", "monitor_min": "params",
                           "monitor_final_min": "params", "monitor_final_max": "params",
                           "monitor_first_time_max": "pairs"})


@register_design_method("quadratic-pd")
def _quadratic_pd(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    """Md = M, Vd = (q - q*)^T Kp (q - q*), gravity compensated (fully actuated)."""
    if model.m != model.n:
        raise ScenarioError(f"{source}: method = \"quadratic-pd\" needs a fully actuated model (m = n), "
                            f"{model.name!r} has m = {model.m}, n = {model.n}")
    target = section.get("target")
    if target is None or len(target) != model.n or any(t is None for t in target):
        raise ScenarioError(f"{source}: method = \"quadratic-pd\" needs a full target q* ({model.n} numbers)")
    Kp = gain_matrix(section.get("Kp", 1.0), model.n, "design.Kp")
    if np.min(np.linalg.eigvalsh(Kp)) <= 0:
        raise ScenarioError(f"{source}: design.Kp must be positive definite")
    e = sp.Matrix([c - sp.Float(t, 17) for c, t in zip(model.coordinates, target, strict=True)])
    Vd = (e.T * sp.Matrix(Kp.tolist()).applyfunc(lambda x: sp.Float(x, 17)) * e)[0, 0]
    return Design(model, target, model.M, sp.expand(Vd), J2=None, Kv=section.get("Kv", 1.0),
                  method="quadratic-pd (Sec. 7.2.2)", structure={"theorem4": {"Vdn": 0}},
                  notes=["Md = M, Vd = (q - q*)^T Kp (q - q*) (no 1/2, as in Sec. 7.2.2); the law compensates "
                         "gravity (u_A = G^-1 grad V, Theorem 4's Vdn = 0)"], constants={"Kp_max": float(np.max(Kp))})


def check_expectations(exp: Mapping[str, Any], metrics: Mapping[str, Any], traj: Any) -> dict[str, dict[str, Any]]:
    """The ``[expected]`` keys of this module, on a run (``traj``) and its metrics."""
    out: dict[str, dict[str, Any]] = {}
    if {"input_min", "input_max", "max_abs_input_between"} & set(exp):  # on the samples: the outputs are computed
        u = np.asarray(traj.u, dtype=float)
    if "input_min" in exp:
        lim = np.asarray(exp["input_min"], dtype=float)
        val = u.min(axis=0)
        out["input_min"] = {"limit": lim.tolist(), "value": val.tolist(), "ok": lim.size == val.size and bool(np.all(val >= lim - TOL))}
    if "input_max" in exp:
        lim = np.asarray(exp["input_max"], dtype=float)
        val = u.max(axis=0)
        out["input_max"] = {"limit": lim.tolist(), "value": val.tolist(), "ok": lim.size == val.size and bool(np.all(val <= lim + TOL))}
    if "max_abs_input_between" in exp:
        lo, hi = exp["max_abs_input_between"]
        val = float(np.max(np.abs(u)))
        out["max_abs_input_between"] = {"limit": [lo, hi], "value": val, "ok": lo <= val <= hi}
    if "stop_reason" in exp:
        val = metrics.get("stop_reason")
        out["stop_reason"] = {"limit": exp["stop_reason"], "value": val, "ok": val == exp["stop_reason"]}
    for key, pick, cmp in (("monitor_max", np.max, lambda v, lim: v <= lim), ("monitor_min", np.min, lambda v, lim: v >= lim),
                           ("monitor_final_max", lambda s: s[-1], lambda v, lim: v <= lim),
                           ("monitor_final_min", lambda s: s[-1], lambda v, lim: v >= lim)):
        for name, lim in exp.get(key, {}).items():
            if name not in traj.monitor_names:
                out[f"{key}.{name}"] = {"limit": lim, "value": None, "ok": False}
                continue
            val = float(pick(traj.monitor(name)))
            out[f"{key}.{name}"] = {"limit": lim, "value": val, "ok": bool(cmp(val, lim))}
    for name, (value, t_max) in exp.get("monitor_first_time_max", {}).items():
        if name not in traj.monitor_names:
            out[f"monitor_first_time_max.{name}"] = {"limit": [value, t_max], "value": None, "ok": False}
            continue
        s = traj.monitor(name)
        below = np.nonzero(s < value)[0]
        t_reach = float(traj.t[0]) if below.size == 0 else (float(traj.t[below[-1] + 1]) if below[-1] + 1 < s.size else None)
        out[f"monitor_first_time_max.{name}"] = {"limit": [value, t_max], "value": t_reach,
                                                 "ok": t_reach is not None and t_reach <= t_max}
    return out
