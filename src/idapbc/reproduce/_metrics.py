"""Metrics measured on a run, by name, for the checks of the study registry.

Names (``C`` a coordinate name, ``legK_`` a prefix restricting to leg K of a multi-leg run):

* ``final_error``, ``settling_time``, ``min_input``, ``max_input``, ``max_abs_input`` (over all inputs and times),
  ``min_requested_input`` (the law's input before saturation)
* ``final_abs_error_C``: ``|C(T) - C*|``
* ``tail_amplitude_C``: ``max |C - C*|`` over the last 20 % of the run (or leg)
* ``tail_mean_abs_error_C``: ``|mean(C - C*)|`` over the last 20 %
* ``tail_ratio_C``: ``tail_amplitude_C / |C(0) - C*|`` (how far the swing has decayed)
* ``max_p_norm``: ``max_t |p(t)|``; ``max_ptilde_norm``: ``max_t |Md^-1 p|``; ``Hd_drop``: ``Hd(0) - Hd(T)``
* ``c_p_at_L``: the bound (5.7) on |p|, ``sqrt(2 Hd_drop / L)`` with ``L = lambda_min{Md^-1}`` (corrected form: the
  thesis prints it without the 2)
* ``c_p_margin_at_L``: ``c_p_at_L - max_p_norm`` (positive: the bound holds)
* ``min_input_first_Ts``: smallest input over ``t <= T`` seconds
* ``final_lengths_error``: ``max_i |l_i(T) - l_id|`` against ``design.target_lengths``
* ``bounds_exceeded:LO1,LO2:HI1,HI2``: 1 if an input leaves ``[LO, HI]``, else 0
* ``hd_non_increasing``: 1 if Hd never rose beyond integration error within a leg, else 0
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from idapbc.errors import ScenarioError
from idapbc.viz import hd_behaviour, target_segments

__all__ = ["measure"]


def _window(traj: Any, leg: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t, q, u, target)`` of the whole run or of one leg (1-based)."""
    segs = target_segments(traj)
    if leg is None:
        return traj.t, traj.shown[1], traj.u, np.asarray(traj.target, dtype=float)
    if not 1 <= leg <= len(segs):
        raise ScenarioError(f"metric for leg {leg}: the run has {len(segs)} leg(s)")
    t0, t1, tgt = segs[leg - 1]
    sel = (traj.t >= t0) & (traj.t <= t1)
    return traj.t[sel], traj.shown[1][sel], traj.u[sel], tgt


def _coord(traj: Any, name: str) -> int:
    names = traj.shown[0]  # q's names, or the state's of a port-Hamiltonian run
    if name not in names:
        raise ScenarioError(f"metric names coordinate {name!r}; the run's coordinates are {list(names)}")
    return list(names).index(name)


def measure(name: str, traj: Any, config: Mapping[str, Any], compiled: Any = None) -> float | None:
    """The metric ``name`` of ``traj`` (``config``: the scenario's validated configuration, ``compiled``: its
    compiled design, for metrics in ``Md``); None if undefined."""
    leg = None
    m = re.fullmatch(r"leg(\d+)_(.+)", name)
    if m:
        leg, name = int(m.group(1)), m.group(2)
    t, q, u, tgt = _window(traj, leg)
    tail = t >= t[0] + 0.8 * (t[-1] - t[0])
    if name == "final_error":
        return float(np.linalg.norm(q[-1] - tgt))
    if name == "settling_time":
        if leg is None:
            st = traj.metrics.get("settling_time")
        else:
            st = (traj.metrics.get("legs") or [{}])[leg - 1].get("settling_time")
        return None if st is None else float(st)
    if name == "min_input":
        return float(np.min(u))
    if name == "max_input":
        return float(np.max(u))
    if name == "min_requested_input":  # the law's input before saturation
        sel = slice(None) if leg is None else np.isin(traj.t, t)
        return float(np.min(np.asarray(traj.u_unsat)[sel]))
    if name == "max_abs_input":
        return float(np.max(np.abs(u)))
    if name == "max_p_norm":
        return float(np.max(np.linalg.norm(traj.p, axis=1)))
    if name == "max_ptilde_norm":  # max_t |Md(q)^-1 p|
        if compiled is None or not np.asarray(traj.p).size:
            return None
        return float(max(np.linalg.norm(np.linalg.solve(compiled.terms(qk, pk)[0], pk)) for qk, pk in zip(traj.q, traj.p, strict=True)))
    if name == "Hd_drop":
        return float(traj.Hd[0] - traj.Hd[-1])
    if name == "hd_non_increasing":
        ok = hd_behaviour(traj)["non_increasing"]
        return None if ok is None else float(ok)
    if name == "final_lengths_error":
        ld = config.get("design", {}).get("target_lengths")
        if ld is None or not traj.lengths.size:
            return None
        return float(np.max(np.abs(traj.lengths[-1] - np.asarray(ld, dtype=float))))
    m = re.fullmatch(r"c_p_at_([0-9.eE+-]+)", name)
    if m:
        return math.sqrt(2.0 * max(float(traj.Hd[0] - traj.Hd[-1]), 0.0) / float(m.group(1)))
    m = re.fullmatch(r"c_p_margin_at_([0-9.eE+-]+)", name)
    if m:  # c_p (5.7, corrected) - max |p|
        c_p = math.sqrt(2.0 * max(float(traj.Hd[0] - traj.Hd[-1]), 0.0) / float(m.group(1)))
        return c_p - float(np.max(np.linalg.norm(traj.p, axis=1)))
    m = re.fullmatch(r"min_input_first_([0-9.]+)s", name)
    if m:
        return float(np.min(u[t <= t[0] + float(m.group(1))]))
    m = re.fullmatch(r"bounds_exceeded:(.+):(.+)", name)
    if m:
        lo = np.array([float(v) for v in m.group(1).split(",")])
        hi = np.array([float(v) for v in m.group(2).split(",")])
        return float(bool(np.any(u < lo - 1e-9) or np.any(u > hi + 1e-9)))
    for prefix in ("final_abs_error_", "tail_amplitude_", "tail_mean_abs_error_", "tail_ratio_"):
        if name.startswith(prefix):
            i = _coord(traj, name[len(prefix):])
            e = q[:, i] - tgt[i]
            if prefix == "final_abs_error_":
                return float(abs(e[-1]))
            if prefix == "tail_amplitude_":
                return float(np.max(np.abs(e[tail])))
            if prefix == "tail_mean_abs_error_":
                return float(abs(np.mean(e[tail])))
            return float(np.max(np.abs(e[tail])) / abs(e[0])) if e[0] != 0 else None
    raise ScenarioError(f"unknown metric {name!r} (see idapbc.reproduce._metrics)")
