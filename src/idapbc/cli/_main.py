"""The ``idapbc`` command: a thin layer from argv to the public API."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from idapbc.errors import IdapbcError
from idapbc.model import list_models
from idapbc.scenarios import list_scenarios, load_scenario
from idapbc.sim import Trajectory, atomic_write_bytes

__all__ = ["main"]


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def report(traj: Trajectory) -> dict[str, Any]:
    """The JSON report of a scenario run."""
    m = traj.metrics
    keys = ["final_error", "settling_time", "min_input", "max_input", "min_tension", "final_lengths", "certificate",
            "target", "timings", "expectations", "Hd_initial", "Hd_final", "Hd_max_increase", "rhs_evaluations"]
    out = {"scenario": traj.meta.get("scenario"), "model": traj.meta.get("model")}
    out.update({k: m[k] for k in keys if k in m})
    out["constants"] = traj.meta.get("constants", {})
    out["coordinates"] = list(traj.coordinate_names)
    out["inputs"] = list(traj.input_names)
    return _clean(out)


def _fmt_vec(names: Sequence[str], values: Sequence[float]) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values, strict=True))


def summary(traj: Trajectory, certificate_text: str) -> str:
    m = traj.metrics
    t = m["timings"]
    st = m["settling_time"]
    lines = [
        f"scenario {traj.meta.get('scenario')} ({traj.meta.get('source')})",
        traj.meta.get("design", ""),
        certificate_text,
        "closed loop:",
        f"  q0 = {_fmt_vec(traj.coordinate_names, traj.meta['q0'])}",
        f"  q* = {_fmt_vec(traj.coordinate_names, m['target'])}",
        f"  q(T) = {_fmt_vec(traj.coordinate_names, traj.q[-1])}   (T = {m['t_final']:g} s)",
        f"  final error |q(T) - q*| = {m['final_error']:.3e}",
        f"  2% settling time = {'not settled' if st is None else f'{st:.3f} s'}",
        f"  inputs min = [{', '.join(f'{v:.4g}' for v in m['min_input'])}], max = [{', '.join(f'{v:.4g}' for v in m['max_input'])}]",
    ]
    if "min_tension" in m:
        ok = "positive" if m["min_tension"] > 0 else "NOT POSITIVE: a cable went slack"
        lines.append(f"  min tension = {m['min_tension']:.4g} ({ok})")
    if "final_lengths" in m:
        lines.append(f"  final cable lengths = [{', '.join(f'{v:.6g}' for v in m['final_lengths'])}]")
    lines.append(f"  Hd: {m['Hd_initial']:.6g} -> {m['Hd_final']:.6g} (largest increase {m['Hd_max_increase']:.2e})")
    for name, e in m.get("expectations", {}).items():
        lines.append(f"  expected {name} {e['limit']:g}: {'ok' if e['ok'] else 'NOT MET'}")
    lines.append("timings: " + ", ".join(f"{k} = {v:.3f} s" for k, v in t.items()))
    return "\n".join(lines)


def _cmd_list(args: argparse.Namespace) -> int:
    scen, models = list_scenarios(), list_models()
    if args.json:
        print(json.dumps({"scenarios": scen, "models": models}, indent=2))
        return 0
    print("scenarios (idapbc run NAME):")
    for k, v in scen.items():
        print(f"  {k:24s} {v}")
    print("models:")
    for k, v in models.items():
        print(f"  {k:24s} {v}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set or None)
    traj = scenario.run()
    if args.out:
        out = Path(args.out)
        traj.save(out / "trajectory.npz")
        traj.plot(out)
        text = json.dumps(report(traj), indent=2).encode()
        atomic_write_bytes(out / "report.json", lambda fh: fh.write(text))
    if args.json:
        print(json.dumps(report(traj), indent=2))
    else:
        print(summary(traj, scenario.certificate.summary()))
        if args.out:
            print(f"wrote {Path(args.out) / 'trajectory.npz'}, report.json, q.png, u.png, Hd.png")
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    """``idapbc design MODEL-or-FILE``: G_perp, matching equations, solution, route, certificate."""
    from idapbc.design import benchmark_variants, certify, design_report, format_design_report
    from idapbc.model import get_model, load_model_file
    from idapbc.scenarios import apply_overrides, build_design, validate_config

    target = args.model
    model = get_model(target) if target in list_models() else load_model_file(target)
    method = "catalog" if benchmark_variants(model.name) else "kinetic"
    config = validate_config(apply_overrides({"design": {"method": method}}, args.set or None), f"idapbc design {target}")
    design = build_design(model, config["design"], f"idapbc design {target}")
    cert = certify(design, raise_on_failure=False)
    rep = design_report(design, cert)
    print(json.dumps(_clean(rep), indent=2) if args.json else format_design_report(rep))
    return 0 if cert.ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idapbc", description="IDA-PBC design, certification and simulation of underactuated mechanical systems")
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list built-in scenarios and catalog models")
    p_list.add_argument("--json", action="store_true", help="print JSON")
    p_list.set_defaults(func=_cmd_list)
    p_run = sub.add_parser("run", help="run a built-in scenario or a scenario TOML file")
    p_run.add_argument("scenario", help="built-in scenario name (see 'idapbc list') or path to a .toml file")
    p_run.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scenario entry, e.g. design.target=[3.0,-3.5,null] (repeatable)")
    p_run.add_argument("--json", action="store_true", help="print one JSON object with the metrics")
    p_run.add_argument("--out", metavar="DIR", help="write trajectory.npz, report.json and PNG plots to DIR")
    p_run.set_defaults(func=_cmd_run)
    p_des = sub.add_parser("design", help="design and certify IDA-PBC for a catalog model or a model file")
    p_des.add_argument("model", help="catalog model name (see 'idapbc list') or path to a model TOML file")
    p_des.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="design options, e.g. design.variant=A.4, design.target=[0,0], design.gains.kp=3 (repeatable)")
    p_des.add_argument("--json", action="store_true", help="print one JSON object")
    p_des.set_defaults(func=_cmd_design)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return int(args.func(args))
    except IdapbcError as exc:
        print(f"idapbc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"idapbc: error: {exc}", file=sys.stderr)
        return 2
