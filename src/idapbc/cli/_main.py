"""The ``idapbc`` command: a thin layer from argv to the public API."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from idapbc.cli._workspace import add_workspace_parser
from idapbc.errors import IdapbcError
from idapbc.model import list_models, list_ph_models
from idapbc.scenarios import list_scenarios, load_scenario
from idapbc.sim import Trajectory, atomic_write_bytes, json_safe

__all__ = ["main"]




def report(traj: Trajectory) -> dict[str, Any]:
    """The JSON report of a scenario run."""
    m = traj.metrics
    keys = ["final_error", "settling_time", "min_input", "max_input", "min_tension", "final_lengths", "certificate",
            "target", "timings", "expectations", "Hd_initial", "Hd_final", "Hd_max_increase", "rhs_evaluations",
            "stop_reason", "integrator"]
    out = {"scenario": traj.meta.get("scenario"), "model": traj.meta.get("model")}
    out.update({k: m[k] for k in keys if k in m})
    out["constants"] = traj.meta.get("constants", {})
    out["coordinates"] = list(traj.coordinate_names)
    out["inputs"] = list(traj.input_names)
    return json_safe(out)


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
    scen, models, ph_models = list_scenarios(), list_models(), list_ph_models()
    if args.json:
        print(json.dumps({"scenarios": scen, "models": models, "port_hamiltonian_models": ph_models}, indent=2))
        return 0
    print("scenarios (idapbc run NAME):")
    for k, v in scen.items():
        print(f"  {k:24s} {v}")
    print("models:")
    for k, v in models.items():
        print(f"  {k:24s} {v}")
    print("port-Hamiltonian models:")
    for k, v in ph_models.items():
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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from idapbc.scenarios import sweep

    summary = sweep(args.scenario, vary=args.vary or [], sample=args.sample or [], samples=args.samples, seed=args.seed,
                    overrides=args.set or [], out=args.out, fmt=args.format, chunk_size=args.chunk_size,
                    scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress)
    if args.json:
        print(json.dumps(json_safe(summary), indent=2))
    else:
        print(f"sweep {args.scenario}: {summary['runs']} runs, {summary['converged']} converged, "
              f"{summary['wall_s']:.3f} s ({summary['throughput_per_s'] or 0:.1f} runs/s), "
              f"{summary['resumed_chunks']} of {summary['chunks']} chunks resumed")
        for name, st in summary["metrics"].items():
            if st["min"] is not None:
                print(f"  {name:18s} min {st['min']:.4g}  median {st['median']:.4g}  max {st['max']:.4g}")
        if args.out:
            print(f"wrote {Path(args.out)}/results.{args.format or 'parquet/csv'}, summary.json")
    return 0


def _cmd_roa(args: argparse.Namespace) -> int:
    from idapbc.scenarios._roa import region_of_attraction
    from idapbc.scenarios._sweep import _encode, default_format

    scenario = load_scenario(args.scenario, args.set or None)
    roa = region_of_attraction(scenario, args.grid or [], tol=args.tol)
    summary = roa.summary()
    if args.out:
        out = Path(args.out)
        fmt = args.format or default_format()
        data = _encode(roa.table(), fmt)
        atomic_write_bytes(out / f"roa.{fmt}", lambda fh: fh.write(data))
        text = json.dumps(json_safe(summary), indent=2).encode()
        atomic_write_bytes(out / "roa.json", lambda fh: fh.write(text))
        if len(roa.axes) == 2:
            roa.plot(out / "roa.png")
    if args.json:
        print(json.dumps(json_safe(summary), indent=2))
    else:
        print(f"region of attraction of {args.scenario}: {summary['converged']} of {summary['points']} grid points converge "
              f"with inputs in bounds")
        print(f"  Hd level-set estimate (2.7): c = {summary['level_c']}, {summary['estimate_points']} grid points, "
              f"{summary['estimate_points_converged']} of them converge")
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
    print(json.dumps(json_safe(rep), indent=2) if args.json else format_design_report(rep))
    return 0 if cert.ok else 1


def _cmd_bounds(args: argparse.Namespace) -> int:
    """``idapbc bounds NAME|FILE``: guaranteed Theorem 2 / Remark 5-6 bounds beside a simulated run; ``--tune KEY``."""
    from idapbc.scenarios import bounds_study, format_bounds, scenario_toml, tune_gain

    if args.tune:
        res = tune_gain(args.scenario, args.tune, args.set or None, args.box or [], rel_tol=args.tune_tol)
        if args.out and res["config"] is not None:
            text = scenario_toml(res["config"], f"tuned by idapbc bounds --tune {args.tune}: factor {res['factor']:g}").encode()
            atomic_write_bytes(Path(args.out), lambda fh: fh.write(text))
        out = {k: v for k, v in res.items() if k != "config"}
        if args.json:
            print(json.dumps(json_safe(out), indent=2, allow_nan=False))
        else:
            print(f"tune {res['path']} of {res['scenario']}: " + (f"largest factor {res['factor']:g} (value {res['value']})"
                  if res["fits"] else "no value fits the limits") + f", {res['evaluations']} bound computations, {res['seconds']:.1f} s")
            if args.out and res["config"] is not None:
                print(f"wrote {args.out}")
        return 0 if res["fits"] else 1
    if args.out:
        print("idapbc: error: --out is only used with --tune (the tuned scenario file)", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario, args.set or None)
    res = bounds_study(scenario, args.box or [], simulate=not args.no_simulate)
    print(json.dumps(json_safe(res), indent=2, allow_nan=False) if args.json else format_bounds(res))
    held = res.get("simulated", {}).get("holds", True)
    return 0 if res["proved"] and held else 1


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
    add_workspace_parser(sub)
    p_sw = sub.add_parser("sweep", help="run a grid / Monte Carlo sweep of a scenario (in-process or on Dask)")
    p_sw.add_argument("scenario")
    p_sw.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry first (repeatable)")
    p_sw.add_argument("--vary", action="append", metavar="KEY=START:STOP:COUNT",
                      help="grid over a scenario key, e.g. simulation.q0[1]=-3:-1:11 (repeatable: cartesian product)")
    p_sw.add_argument("--sample", action="append", metavar="KEY=LAW",
                      help="Monte Carlo: plant.params.m=normal(2.0,0.1) or uniform(lo,hi) (repeatable)")
    p_sw.add_argument("--samples", type=int, default=0, help="Monte Carlo draws per grid point")
    p_sw.add_argument("--seed", type=int, default=0, help="seed of the draws and of the measurement noise")
    p_sw.add_argument("--chunk-size", type=int, default=256, help="runs per chunk (memory and checkpoint unit)")
    p_sw.add_argument("--out", metavar="DIR", help="write chunks, results table and summary.json; resume from DIR")
    p_sw.add_argument("--format", choices=["parquet", "csv"], help="table format (default parquet when pyarrow is installed)")
    p_sw.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on this Dask scheduler")
    p_sw.add_argument("--workers", type=int, help="start a local Dask cluster with N worker processes")
    p_sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_sw.add_argument("--json", action="store_true", help="print the summary as JSON")
    p_sw.set_defaults(func=_cmd_sweep)
    p_roa = sub.add_parser("roa", help="region of attraction on a grid of initial configurations, beside the (2.7) estimate")
    p_roa.add_argument("scenario")
    p_roa.add_argument("--grid", action="append", metavar="COORD=START:STOP:COUNT", help="e.g. x=2:6:21 (repeatable)")
    p_roa.add_argument("--set", action="append", metavar="KEY=VALUE")
    p_roa.add_argument("--tol", type=float, help="convergence tolerance on |q(T) - q*|")
    p_roa.add_argument("--out", metavar="DIR", help="write roa.<fmt> (table), roa.json and roa.png")
    p_roa.add_argument("--format", choices=["parquet", "csv"])
    p_roa.add_argument("--json", action="store_true")
    p_roa.set_defaults(func=_cmd_roa)
    p_des = sub.add_parser("design", help="design and certify IDA-PBC for a catalog model or a model file")
    p_des.add_argument("model", help="catalog model name (see 'idapbc list') or path to a model TOML file")
    p_des.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="design options, e.g. design.variant=A.4, design.target=[0,0], design.gains.kp=3 (repeatable)")
    p_des.add_argument("--json", action="store_true", help="print one JSON object")
    p_des.set_defaults(func=_cmd_design)
    p_bd = sub.add_parser("bounds", help="guaranteed input and velocity bounds (Theorem 2, Remarks 5-6) beside a simulated run "
                          "(exit 1 when a bound is unproved or a simulated value leaves its bound)")
    p_bd.add_argument("scenario", help="built-in scenario name or path to a .toml file")
    p_bd.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry (repeatable)")
    p_bd.add_argument("--box", action="append", metavar="COORD=LO:HI",
                      help="region box for one coordinate (repeatable; default [bounds] region, else the workspace)")
    p_bd.add_argument("--tune", metavar="KEY", help="largest gain (e.g. k3, design.Kv, or 'scale' for all gains) whose bounds fit the limits")
    p_bd.add_argument("--tune-tol", type=float, default=0.02, metavar="REL", help="relative tolerance of the --tune search (default 0.02)")
    p_bd.add_argument("--out", metavar="FILE", help="with --tune: write the tuned scenario TOML")
    p_bd.add_argument("--no-simulate", action="store_true", help="bounds only, no simulated comparison")
    p_bd.add_argument("--json", action="store_true", help="print one JSON object")
    p_bd.set_defaults(func=_cmd_bounds)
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
