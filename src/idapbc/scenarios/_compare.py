"""Side-by-side comparison of scenarios (Sec. 7.1-7.2: IDA-PBC against sliding mode, PD, joint-space PD).

:func:`compare` runs several scenarios, or one scenario under several ``controller.law=...`` overrides, and
returns one row of comparable metrics per run (:func:`comparison_row`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from idapbc.control import law_names, law_spec
from idapbc.errors import ScenarioError
from idapbc.scenarios._config import parse_override
from idapbc.scenarios._scenario import Scenario, load_scenario
from idapbc.sim import Trajectory

__all__ = ["compare", "comparison_row"]


def comparison_row(traj: Trajectory, label: str = "", bounds: Any = None) -> dict[str, Any]:
    """The metrics of one run for a comparison table.

    ``error``: final ``q - q*`` per coordinate; ``settling_time``: 2 % band (None: not settled); ``u_min``,
    ``u_max`` per input; ``min_tension``; ``bound_active_s``: time with some input held at a bound (the law's
    value ``u_unsat`` outside ``[bounds.lower, bounds.upper]``; without bounds, ``u != u_unsat``);
    ``energy``: integral of ``|u|^2``; ``chattering``: total variation of u (sum over inputs of ``sum |du|``);
    ``Hd_increase``: the largest increase of the law's storage between samples.
    """
    t, u = traj.t, traj.u
    m = traj.metrics
    dt = np.diff(t)
    if bounds is not None:
        lo, hi = np.asarray(bounds.lower, dtype=float), np.asarray(bounds.upper, dtype=float)
        active = np.any((traj.u_unsat < lo - 1e-12) | (traj.u_unsat > hi + 1e-12), axis=1)
    else:
        active = np.any(np.abs(traj.u - traj.u_unsat) > 1e-12, axis=1)
    row: dict[str, Any] = {
        "run": label or traj.meta.get("scenario", ""),
        "law": traj.meta.get("law", "ida-pbc"),
        "error": dict(zip(traj.shown[0], (traj.shown[1][-1] - traj.target).tolist(), strict=True)),
        "final_error": float(m["final_error"]),
        "settling_time": m.get("settling_time"),
        "u_min": dict(zip(traj.input_names, u.min(axis=0).tolist(), strict=True)),
        "u_max": dict(zip(traj.input_names, u.max(axis=0).tolist(), strict=True)),
        "min_tension": m.get("min_tension"),
        "bound_active_s": float(np.sum(dt[active[:-1]])) if t.size > 1 else 0.0,
        "energy": float(np.trapezoid(np.sum(u ** 2, axis=1), t)) if t.size > 1 else 0.0,
        "chattering": float(np.sum(np.abs(np.diff(u, axis=0)))),
        "Hd_increase": float(m.get("Hd_max_increase", 0.0)),
        "t_final": float(t[-1]),
        "stop_reason": m.get("stop_reason"),
    }
    return row


def _own_parameters(sc: Scenario, laws: Sequence[str]) -> Scenario:
    """``sc`` with the ``[controller]`` keys its law does not declare but one of ``laws`` does left out: in a
    comparison across laws each run takes its own law's parameters (a key no compared law declares stays, and is
    reported as unknown by the run's law)."""
    sec = dict(sc.config.get("controller", {}))
    own = set(law_spec(sec.get("law", "ida-pbc")).param_names)
    others = {p.name for law in laws for p in law_spec(law).params} - own
    dropped = [k for k in sec if k in others]
    if not dropped:
        return sc
    return replace(sc, config={**sc.config, "controller": {k: v for k, v in sec.items() if k not in dropped}},
                   timings={})


def compare(sources: Sequence[str], overrides: Sequence[str] | None = None) -> tuple[list[dict[str, Any]], list[Trajectory]]:
    """Run the scenarios ``sources`` (names or TOML files) and return ``(rows, trajectories)``.

    ``overrides`` apply to every run, except ``controller.law=...``: given more than once, each law is a run
    of every source (e.g. one scenario under ``ida-pbc`` and ``observer``).  A comparison is meant on one plant
    (model, its parameters and ``[plant] params``) and one start ``q0``: each row carries them (``plant``,
    ``q0``) and ``same_plant_and_start`` says whether all runs agree.  Across laws, each run takes only its own
    law's ``[controller]`` parameters (from the file or ``--set``): ``--set controller.law=observer --set
    controller.A=10 --set controller.law=robust --set controller.K=1.5 --set controller.eps=0.01`` gives A to the
    observer and K, eps to the robust law; a parameter that no compared law takes is an error of every run.
    """
    if not sources:
        raise ScenarioError("compare needs at least one scenario (a built-in name or a .toml file)")
    overrides = list(overrides or [])
    laws = [o for o in overrides if parse_override(o)[0] == ["controller", "law"]]
    common = [o for o in overrides if o not in laws]
    variants = [[*common, law] for law in laws] if len(laws) > 1 else [overrides]
    rows, trajs, starts = [], [], []
    for src in sources:
        compared = []
        if len(variants) > 1:  # the laws of this comparison: the file's own and the overridden ones
            base = load_scenario(src, common or None).config.get("controller", {}).get("law", "ida-pbc")
            compared = [base, *(str(parse_override(o)[1]) for o in laws)]
            unknown = [law for law in compared if law not in law_names()]
            if unknown:
                raise ScenarioError(f"controller.law: {unknown[0]!r} is not one of {list(law_names())}")
        for over in variants:
            sc = load_scenario(src, over or None)
            if compared:
                sc = _own_parameters(sc, compared)
            cfg = sc.config
            model = cfg.get("model", {})
            plant = {**sc.model.params, **cfg.get("plant", {}).get("params", {})}
            q0 = [float(v) for v in cfg.get("simulation", {}).get("q0", ())]
            name = str(model.get("name", model.get("file")))
            starts.append((name, tuple(sorted(plant.items())), tuple(q0)))
            tr = sc.run()
            label = src if len(variants) == 1 else f"{src} [{parse_override(over[-1])[1]}]"
            row = comparison_row(tr, label, sc.bounds)
            row.update(model=name, plant=plant, q0=q0)
            rows.append(row)
            trajs.append(tr)
    same = len(set(starts)) == 1
    for row in rows:
        row["same_plant_and_start"] = same
    return rows, trajs
