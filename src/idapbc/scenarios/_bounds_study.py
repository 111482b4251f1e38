"""``idapbc bounds``: Theorem 2 / Remark 5-6 bounds of a scenario beside a simulated run, and gain selection (Sec. 5.1.1).

The region is the sublevel set of ``Hd`` through the scenario's initial state
intersected with a box: ``--box`` entries, else ``[bounds] region``, else the
model's workspace domain.  ``simulated`` compares every guaranteed bound with
the extreme along ``Scenario.run()`` (the law before saturation, ``u_unsat``).
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from idapbc.bounds import Budget
from idapbc.errors import IdapbcError, ScenarioError
from idapbc.model import MechanicalModel
from idapbc.scenarios._config import register_keys
from idapbc.scenarios._scenario import Scenario, load_scenario

__all__ = ["BoundsNotApplicable", "bounds_study", "format_bounds", "parse_box", "scenario_toml", "tune_gain"]

register_keys("bounds", {"region": "box"})


def parse_box(coordinate_names: Sequence[str], specs: Sequence[str], base: Sequence[Sequence[float]] | None) -> list[tuple[float, float]] | None:
    """``["x=lo:hi", ...]`` over ``base`` (missing coordinates keep the base interval)."""
    names = list(coordinate_names)
    box = [tuple(map(float, b)) for b in base] if base is not None else None
    if not specs:
        return box  # type: ignore[return-value]
    problems = []
    if box is None:
        box = [(math.nan, math.nan)] * len(names)
    box = list(box)
    for spec in specs:
        name, sep, rng = spec.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2:
            problems.append(f"--box {spec!r}: expected COORD=LO:HI, e.g. {names[0]}=-1:1")
            continue
        if name.strip() not in names:
            problems.append(f"--box {spec!r}: unknown coordinate {name.strip()!r}; the coordinates are {names}")
            continue
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            problems.append(f"--box {spec!r}: LO and HI must be numbers")
            continue
        if not (math.isfinite(lo) and math.isfinite(hi)):
            problems.append(f"--box {spec!r}: LO and HI must be finite")
        elif lo > hi:
            problems.append(f"--box {spec!r}: LO = {lo:g} exceeds HI = {hi:g}")
        else:
            box[names.index(name.strip())] = (lo, hi)
    missing = [n for n, (a, _) in zip(names, box, strict=True) if math.isnan(a)]
    if missing and not problems:
        problems.append(f"the model has no workspace domain: --box needs every coordinate, missing {missing}")
    if problems:
        raise ScenarioError(problems, header=f"invalid --box ({len(problems)} problems)")
    return box


def _initial_state(scenario: Scenario) -> tuple[list[float], list[float]]:
    sim = dict(scenario.config.get("simulation", {}))
    n = scenario.model.n
    if "q0" not in sim:
        raise ScenarioError(f"{scenario.source}: [simulation] needs q0 ({n} numbers): Theorem 2 bounds start from Hd(q0, p0)")
    q0, p0 = list(sim["q0"]), list(sim.get("p0", [0.0] * n))
    if len(q0) != n or len(p0) != n:
        raise ScenarioError(f"simulation.q0 / p0 need {n} entries ({list(scenario.model.coordinate_names)})")
    return q0, p0


def _box_of(scenario: Scenario, box_specs: Sequence[str]) -> list[tuple[float, float]] | None:
    model = scenario.model
    base = scenario.config.get("bounds", {}).get("region")
    if base is not None and len(base) != model.n:
        raise ScenarioError(f"bounds.region has {len(base)} intervals, expected {model.n} ({list(model.coordinate_names)})")
    if base is None and model.domain is not None:
        base = [list(b) for b in model.domain]
    return parse_box(model.coordinate_names, box_specs, base)


def _applicable(scenario: Any) -> None:
    """Raise :class:`BoundsNotApplicable` (one line) when Theorem 2's closed loop is not the scenario's."""
    if not isinstance(getattr(scenario, "model", None), MechanicalModel):
        raise BoundsNotApplicable(f"{scenario.name}: Theorem 2 bounds apply to mechanical models (2.18); it is a "
                                  f"{type(scenario).__name__} (port-Hamiltonian scenarios have no p, Md, Kv)")
    law = dict(scenario.config.get("controller", {})).get("law", "ida-pbc")
    if law != "ida-pbc":
        raise BoundsNotApplicable(f"{scenario.name}: law {law!r} is not the IDA-PBC law (2.15) with damping injection that "
                                  "Theorem 2 bounds (its closed loop need not keep Hd' <= 0, or its input has other terms)")
    if dict(scenario.config.get("design", {})).get("method") == "prop6":  # closed loop (6.31): Hd' <= 0 fails
        from idapbc.bounds import check_hd_decreases
        from idapbc.expr import RegionError

        try:
            check_hd_decreases(scenario.design, [_initial_state(scenario)])
        except RegionError as exc:
            raise BoundsNotApplicable(f"{scenario.name}: {exc}") from None


class BoundsNotApplicable(ScenarioError):
    """The theorem behind ``idapbc bounds`` does not apply to this scenario (the CLI exits 2 with the reason)."""


def _legs(scenario: Scenario) -> list[tuple[Scenario, list[tuple[list[float], list[float]]], str]]:
    """``[(scenario of the leg, its initial states, where they come from)]``: one entry without legs."""
    q0, p0 = _initial_state(scenario)
    legs = scenario.config.get("simulation", {}).get("legs")
    if not legs:
        return [(scenario, [(q0, p0)], "simulation.q0, p0")]
    out = []
    base = dict(scenario.config.get("design", {}))
    base.pop("target", None)
    base.pop("target_lengths", None)
    prev = None
    for i, leg in enumerate(legs):
        config = copy.deepcopy(dict(scenario.config))
        config["simulation"] = {k: v for k, v in config["simulation"].items() if k != "legs"}
        config["design"] = dict(base, **{k: v for k, v in leg.items() if k != "t_final"})
        sc = Scenario(name=f"{scenario.name} leg {i}", source=f"{scenario.source}, simulation.legs[{i}]", config=config,
                      base_dir=scenario.base_dir)
        if prev is None:
            out.append((sc, [(q0, p0)], "simulation.q0, p0"))
        else:  # the previous leg hands over near its target, at rest (its run settles there)
            out.append((sc, [([float(v) for v in prev.design.target], [0.0] * scenario.model.n)],
                        f"at rest at leg {i - 1}'s target (where that leg settles)"))
        prev = sc
    return out


def _law_check(scenario: Scenario, design: Any, points: np.ndarray) -> dict[str, Any]:
    """The bounded law (``law_expressions`` + distribution) equals the scenario's controller at sample points."""
    import sympy as sp

    from idapbc.bounds import law_expressions
    from idapbc.model import distribute_tensions

    model = design.model
    ctrl = scenario.controller
    exprs, kind = law_expressions(design)
    f = sp.lambdify([*model.coordinates, *model.momenta], exprs, modules="numpy")
    worst = 0.0
    bounds = ctrl.bounds
    for x in points:
        q, p = x[:model.n], x[model.n:]
        ref = np.asarray(ctrl.unsaturated(q, p), dtype=float)
        val = np.asarray(f(*q, *p), dtype=float).reshape(-1)
        if kind == "force":
            G = np.asarray(sp.lambdify(model.coordinates, _num_G(design))(*q), dtype=float)
            val = distribute_tensions(G, val, np.asarray(bounds.lower, float), np.asarray(bounds.upper, float), ctrl.margin)
        worst = max(worst, float(np.max(np.abs(val - ref)) / max(1.0, float(np.max(np.abs(ref))))))
    return {"points": int(len(points)), "max_relative_difference": worst, "ok": bool(worst < 1e-6)}


def _num_G(design: Any) -> Any:
    model = design.model
    return model.G.xreplace(dict(zip(model.parameter_symbols, model.param_values(), strict=True)))


def bounds_study(scenario: Scenario, box_specs: Sequence[str] = (), *, simulate: bool = True, budget: Any = None,
                 progress: Any = None, samples: int = 20_000, seed: int = 0) -> dict[str, Any]:
    """Guaranteed input ranges of ``scenario`` (JSON-ready dict), per leg when it has ``simulation.legs``.

    The region is computed: the sublevel set of Hd through the initial state, enclosed in a box by branch and
    bound (:func:`idapbc.bounds.invariant_region`; ``--box`` / ``[bounds] region`` only give the first box to
    try).  Per input: ``guaranteed`` (the intersection of ``direct``, the law enclosed over the set, and
    ``chain``, Theorem 2's constants), ``sampled`` (a dense seeded sample of the same set) and ``ratio``
    (guaranteed width / sampled width).  ``simulate`` adds the run's extremes.  ``expectations`` lists what must
    hold (the bounds are proved, the sample and the run stay inside them, the bounded law is the controller's).
    """
    from idapbc.bounds import BoundsBudget, guaranteed_inputs, sample_inputs

    _applicable(scenario)
    start = time.perf_counter()
    legs = _legs(scenario)
    box = _box_of(scenario, box_specs)
    bsec = scenario.config.get("bounds", {})
    m = scenario.model.m
    out_legs = []
    for sc, starts, origin in legs:
        design = sc.design
        _ = sc.certificate  # bounds of certified designs only (raises CertificateError otherwise)
        t0 = time.perf_counter()
        ctrl = sc.controller
        lower, upper = np.asarray(ctrl.bounds.lower, float), np.asarray(ctrl.bounds.upper, float)
        res = guaranteed_inputs(design, starts, lower=lower, upper=upper, margin=ctrl.margin, box=box,
                                budget=budget if isinstance(budget, BoundsBudget) else None, progress=progress)
        seconds = time.perf_counter() - t0
        smp = sample_inputs(design, res.region, lower=lower, upper=upper, margin=ctrl.margin, samples=samples, seed=seed)
        pts = np.array(smp["argmin"] + smp["argmax"])
        check = _law_check(sc, design, pts)
        inputs = []
        for i, name in enumerate(res.names):
            g_lo, g_hi = res.lower[i], res.upper[i]
            s_lo, s_hi = smp["lower"][i], smp["upper"][i]
            width = s_hi - s_lo
            ratio = (g_hi - g_lo) / width if width > 0 and np.isfinite(g_hi - g_lo) else None
            inputs.append({"name": name, "guaranteed": [_fin(g_lo), _fin(g_hi)],
                           "direct": [_fin(res.direct.lower[i]), _fin(res.direct.upper[i])],
                           "chain": None if res.chain is None else [_fin(res.chain[i][0]), _fin(res.chain[i][1])],
                           "route": res.best_route(i), "sampled": [s_lo, s_hi], "ratio": ratio,
                           "sample_inside": bool(g_lo <= s_lo and s_hi <= g_hi)})
        leg = {"name": sc.name, "target": [float(v) for v in design.target], "starts": origin, "inputs": inputs,
               "level": res.region.level, "q_box": [list(b) for b in res.region.q_box],
               "p_box": [list(b) for b in res.region.p_box], "kinetic_level": res.region.kinetic,
               "search_box": [list(b) for b in res.region.search_box], "pieces": list(res.direct.pieces),
               "periodic": list(getattr(res.region, "periodic", ())),
               "evaluations": res.evaluations, "converged": res.direct.converged, "seconds": seconds,
               "samples": smp["points"], "seed": seed, "law_check": check, "notes": list(res.notes),
               "chain_details": None if res.chain_bounds is None else
               {k: res.chain_bounds.to_dict()[k] for k in ("c_p", "c_p_tilde", "c_p1", "c_p_tilde1", "c_p2", "c_p_tilde2",
                                                           "input_upper", "input_lower")}}
        out_legs.append(leg)
    out: dict[str, Any] = {"scenario": scenario.name, "legs": out_legs, "inputs": [i["name"] for i in out_legs[0]["inputs"]],
                           "coordinates": list(scenario.model.coordinate_names)}
    lo = [min(leg["inputs"][i]["guaranteed"][0] if leg["inputs"][i]["guaranteed"][0] is not None else -math.inf
              for leg in out_legs) for i in range(m)]
    hi = [max(leg["inputs"][i]["guaranteed"][1] if leg["inputs"][i]["guaranteed"][1] is not None else math.inf
              for leg in out_legs) for i in range(m)]
    out["input_range"] = [[_fin(a), _fin(b)] for a, b in zip(lo, hi, strict=True)]
    out["proved"] = all(math.isfinite(v) for v in (*lo, *hi))
    out["actuator_limits"] = {"lower": _vec_or_none(bsec.get("lower"), m), "upper": _vec_or_none(bsec.get("upper"), m)}
    out["fits_limits"] = _fits(lo, hi, out["actuator_limits"]) if out["proved"] else False
    out.update(_conditions(scenario, legs, out["actuator_limits"]))
    out["evaluations"] = sum(leg["evaluations"] for leg in out_legs)
    expectations = {"proved": out["proved"],
                    "sample_inside": all(i["sample_inside"] for leg in out_legs for i in leg["inputs"]),
                    "law_is_the_controller": all(leg["law_check"]["ok"] for leg in out_legs)}
    if simulate:
        out["simulated"] = _simulated(scenario, lo, hi)
        expectations["simulated_inside"] = out["simulated"]["holds"]
    out["expectations"] = expectations
    out["ok"] = all(expectations.values())
    out["seconds"] = time.perf_counter() - start
    out["bounds_seconds"] = sum(leg["seconds"] for leg in out_legs)
    return out


def _conditions(scenario: Scenario, legs: Sequence[Any], limits: Mapping[str, Any]) -> dict[str, Any]:
    """Lemma 1 for the actuator limits (the reduction (5.27) -> (5.28) of Theorems 3-4) and, for cable robots, the
    refutation of Remark 5 (5.16) by points of each leg's Hd(t0) set (:mod:`idapbc.control._conditions`)."""
    from idapbc.control import lemma1_check, remark5_witness

    out: dict[str, Any] = {}
    if limits["lower"] is not None and limits["upper"] is not None:
        out["lemma1"] = lemma1_check(limits["lower"], limits["upper"])
    model = scenario.model
    if model.input_kind == "tension" and model.m <= model.n:
        try:
            out["remark5"] = [remark5_witness(sc.design, *starts[0]).to_dict() | {"leg": sc.name} for sc, starts, _ in legs]
        except IdapbcError as exc:  # the region of a leg cannot be built: say so, the bounds above stand
            out["remark5_error"] = str(exc)
    return out


def _fin(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _vec_or_none(v: Any, m: int) -> list[float] | None:
    if v is None:
        return None
    arr = np.broadcast_to(np.asarray(v, dtype=float), (m,))
    return [float(x) for x in arr]


def _fits(lo: Sequence[float], hi: Sequence[float], limits: Mapping[str, Any]) -> bool | None:
    if limits["lower"] is None and limits["upper"] is None:
        return None
    ok = True
    if limits["lower"] is not None:
        ok &= all(a >= b for a, b in zip(lo, limits["lower"], strict=True))
    if limits["upper"] is not None:
        ok &= all(a <= b for a, b in zip(hi, limits["upper"], strict=True))
    return bool(ok)


def _simulated(scenario: Scenario, lo: Sequence[float], hi: Sequence[float]) -> dict[str, Any]:
    """The run's unsaturated inputs (the law before saturation) against the guaranteed range."""
    traj = scenario.run()
    u = traj.u_unsat if traj.u_unsat is not None and np.size(traj.u_unsat) else traj.u
    sim = {"min_input": [float(v) for v in np.min(u, axis=0)], "max_input": [float(v) for v in np.max(u, axis=0)],
           "stop_reason": traj.metrics.get("stop_reason"), "t_final": float(traj.t[-1]), "samples": int(traj.t.size)}
    sim["holds"] = bool(all(a >= x and b <= y for a, b, x, y in zip(sim["min_input"], sim["max_input"], lo, hi, strict=True)))
    return sim


# ----------------------------------------------------------------------------- gain selection (Sec. 5.1.1)
def _get(config: Mapping[str, Any], dotted: Sequence[str]) -> Any:
    cur: Any = config
    for k in dotted:
        if not isinstance(cur, Mapping) or k not in cur:
            return None
        cur = cur[k]
    return cur


def _resolve_key(config: Mapping[str, Any], key: str) -> tuple[str, list[str]]:
    """``scale`` (all design.gains), a dotted key, or a gain name; returns (kind, dotted path)."""
    if key == "scale":
        gains = _get(config, ["design", "gains"])
        if not isinstance(gains, Mapping) or not gains:
            raise ScenarioError("--tune scale: the scenario has no design.gains to scale")
        return "scale", ["design", "gains"]
    path = key.split(".")
    if len(path) == 1:
        gains = _get(config, ["design", "gains"]) or {}
        if key in gains:
            path = ["design", "gains", key]
        elif key == "Kv":
            path = ["design", "Kv"]
    value = _get(config, path)
    if value is None:
        gains = sorted((_get(config, ["design", "gains"]) or {}).keys())
        raise ScenarioError(f"--tune {key!r}: no such key in the scenario; tune one of the gains {gains}, design.Kv, or 'scale'")
    if not isinstance(value, (int, float, list)) or isinstance(value, bool):
        raise ScenarioError(f"--tune {key!r}: its value {value!r} is not a number")
    return "value", path


def _with_value(config: Mapping[str, Any], kind: str, path: list[str], original: Any, factor: float) -> dict[str, Any]:
    cfg = copy.deepcopy(dict(config))
    cur = cfg
    for k in path[:-1]:
        cur = cur[k]

    def scaled(v: Any) -> Any:
        return [x * factor for x in v] if isinstance(v, list) else v * factor

    if kind == "scale":
        cur[path[-1]] = {k: scaled(v) for k, v in original.items()}
    else:
        cur[path[-1]] = scaled(original)
    return cfg


def tune_gain(name_or_path: str | Path, key: str, overrides: Sequence[str] | None = None, box_specs: Sequence[str] = (), *,
              max_factor: float = 64.0, rel_tol: float = 0.02, budget: Budget | None = None) -> dict[str, Any]:
    """The largest multiple of a gain (or of all ``design.gains``: ``key = "scale"``) whose guaranteed input range fits
    the scenario's ``[bounds] lower/upper`` (Sec. 5.1.1).

    Doubling from the scenario's value (or halving when it does not fit), then bisection to ``rel_tol``.  Each
    candidate is a new design with its own certificate and Theorem 2 bounds (a candidate whose design or
    certificate fails counts as not fitting, with the reason in ``history``).
    """
    base = load_scenario(name_or_path, overrides)
    if not isinstance(base, Scenario) or not isinstance(base.model, MechanicalModel):
        raise ScenarioError(f"{base.source}: --tune needs a mechanical scenario (Theorem 2 bounds)")
    kind, path = _resolve_key(base.config, key)
    original = copy.deepcopy(_get(base.config, path))
    limits = base.config.get("bounds", {})
    if limits.get("lower") is None and limits.get("upper") is None:
        raise ScenarioError("--tune needs actuator limits: set bounds.lower and/or bounds.upper (e.g. --set 'bounds.upper=[60, 60]')")
    history: list[dict[str, Any]] = []
    results: dict[float, dict[str, Any] | None] = {}

    def fits(factor: float) -> bool:
        cfg = _with_value(base.config, kind, path, original, factor)
        sc = Scenario(name=base.name, source=f"{base.source} (tuned {key} x {factor:g})", config=cfg, base_dir=base.base_dir)
        entry: dict[str, Any] = {"factor": factor, "value": _get(cfg, path)}
        try:
            res = bounds_study(sc, box_specs, simulate=False, budget=budget)
        except IdapbcError as exc:
            entry.update(fits=False, reason=str(exc).splitlines()[0])
            history.append(entry)
            results[factor] = None
            return False
        entry.update(fits=bool(res["fits_limits"]), input_range=res["input_range"], proved=res["proved"])
        history.append(entry)
        results[factor] = res
        return bool(res["fits_limits"]) and bool(res["proved"])

    start = time.perf_counter()
    if fits(1.0):
        lo, hi = 1.0, None
        f = 2.0
        while f <= max_factor:
            if fits(f):
                lo = f
                f *= 2.0
            else:
                hi = f
                break
    else:
        lo, hi = None, 1.0
        f = 0.5
        while f >= 1.0 / max_factor:
            if fits(f):
                lo = f
                break
            hi = f
            f /= 2.0
    if lo is not None and hi is not None:
        while hi - lo > rel_tol * lo:
            mid = 0.5 * (lo + hi)
            if fits(mid):
                lo = mid
            else:
                hi = mid
    tuned = None if lo is None else _with_value(base.config, kind, path, original, lo)
    if tuned is not None and box_specs:  # the region the bounds were computed on travels with the tuned file
        tuned.setdefault("bounds", {})["region"] = [list(b) for b in _box_of(base, box_specs)]
    return {"scenario": base.name, "key": key, "path": ".".join(path), "original": original,
            "factor": lo, "value": None if tuned is None else _get(tuned, path),
            "limited_by_search": lo is not None and hi is None,
            "fits": lo is not None, "evaluations": len(history), "seconds": time.perf_counter() - start,
            "history": history, "bounds": None if lo is None else results.get(lo), "config": tuned}


def _toml_value(v: Any) -> str:
    if v is None:
        return '"null"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            raise ScenarioError(f"cannot write the non-finite number {v} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ScenarioError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def scenario_toml(config: Mapping[str, Any], header: str = "") -> str:
    """A scenario config as TOML (sections of scalars, arrays and inline tables)."""
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    for section, table in config.items():
        if not isinstance(table, Mapping):
            raise ScenarioError(f"scenario section {section!r} is not a table")
        lines.append(f"\n[{_toml_key(section)}]")
        for k, v in table.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines).lstrip("\n") + "\n"


def format_bounds(res: Mapping[str, Any]) -> str:
    """A readable summary of :func:`bounds_study`'s result."""

    def f(x: Any) -> str:
        return "unproved" if x is None else f"{x:.4g}"

    def rng(r: Any) -> str:
        return "-" if r is None else f"[{f(r[0])}, {f(r[1])}]"

    lines = [f"bounds of {res['scenario']}: guaranteed input ranges over the invariant set of Hd (the law enclosed over "
             "the set, intersected with Theorem 2's chain of constants), beside a dense seeded sample of the set"]
    for leg in res["legs"]:
        box = ", ".join(f"{c} in [{a:.4g}, {b:.4g}]" for c, (a, b) in zip(_coords(res, leg), leg["q_box"], strict=False))
        lines.append(f"  {leg['name']}: start {leg['starts']}; Hd - Hd* <= {leg['level']:.6g}; q-box (computed) {box}; "
                     f"1/2 p'Md^-1 p <= {leg['kinetic_level']:.6g}")
        for i in leg["inputs"]:
            ratio = "-" if i["ratio"] is None else f"{i['ratio']:.2f}"
            lines.append(f"    {i['name']}: guaranteed {rng(i['guaranteed'])} ({i['route']}; direct {rng(i['direct'])}, "
                         f"chain {rng(i['chain'])}), sampled [{i['sampled'][0]:.4g}, {i['sampled'][1]:.4g}], ratio {ratio}")
        lines.append(f"    {leg['evaluations']} box evaluations, {leg['samples']} samples (seed {leg['seed']}), "
                     f"{leg['seconds']:.2f} s; law = controller at sample points: {leg['law_check']['ok']}")
        lines += [f"    note: {n}" for n in leg["notes"]]
    if res.get("fits_limits") is not None and res["actuator_limits"]["upper"] is not None:
        lines.append(f"  guaranteed range inside the actuator limits: {res['fits_limits']}")
    if res.get("lemma1"):
        lem = res["lemma1"]
        lines.append(f"  Lemma 1 for the actuator limits ((5.27) -> (5.28), used by Theorems 3-4; the ranges above are compared "
                     f"input by input): {lem['verdict']}: {lem['detail']}")
    for w in res.get("remark5") or []:
        ups = ", ".join(f"{n} <= {u:.4g}" for n, u in zip(w["inputs"], w["upper"], strict=True))
        verdict = ("violated (witness point): Remark 5 cannot certify positive tension" if w["verdict"].startswith("violated")
                   else "not refuted by points of the set")
        lines.append(f"  Remark 5 (5.16) on {w['leg']}: {verdict} ({ups} N at points of the Hd(t0) set)")
    sim = res.get("simulated")
    if sim:
        lines.append(f"  simulated (t = 0..{sim['t_final']:g}): inputs in [{', '.join(f'{v:.4g}' for v in sim['min_input'])}] .. "
                     f"[{', '.join(f'{v:.4g}' for v in sim['max_input'])}], inside the guaranteed range: {sim['holds']}")
    failed = [k for k, v in res["expectations"].items() if not v]
    lines.append(f"  expectations: {'all met' if not failed else 'failed: ' + ', '.join(failed)}; computed in {res['seconds']:.2f} s")
    return "\n".join(lines)


def _coords(res: Mapping[str, Any], leg: Mapping[str, Any]) -> list[str]:
    return list(res.get("coordinates") or [f"q{i + 1}" for i in range(len(leg["q_box"]))])
