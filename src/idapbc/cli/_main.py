"""The ``idapbc`` command: a thin layer from argv to the public API."""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from idapbc.cli._io import _strict, dumps, remove_empty_outputs
from idapbc.cli._io import check_out as _check_out
from idapbc.cli._workspace import add_workspace_parser
from idapbc.errors import IdapbcError, ScenarioError
from idapbc.expr import DEFAULT_TIME_LIMIT, DEFAULT_WORK
from idapbc.model import list_models, list_ph_models
from idapbc.scenarios import list_scenarios, load_scenario
from idapbc.sim import StopReason, Trajectory, atomic_write_bytes

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_RUN_FAILED", "dumps", "main"]

EXIT_OK = 0  # completed, every expectation met
EXIT_RUN_FAILED = 1  # the run stopped early (stop_reason other than "completed") or an expectation was not met
EXIT_BAD_INPUT = 2  # bad input, a rejected (or unproved) design, or an internal error
EXIT_INTERRUPTED = 130  # Ctrl-C


def run_status(traj: Trajectory) -> int:
    """0 when the run completed and met every expectation, else 1."""
    m = traj.metrics
    stopped = m.get("stop_reason", "completed") != "completed"
    unmet = any(not e["ok"] for e in m.get("expectations", {}).values())
    return EXIT_RUN_FAILED if stopped or unmet else EXIT_OK


def report(traj: Trajectory) -> dict[str, Any]:
    """The JSON report of a scenario run."""
    m = traj.metrics
    keys = ["final_error", "settling_time", "min_input", "max_input", "min_tension", "final_lengths", "certificate",
            "target", "timings", "expectations", "Hd_initial", "Hd_final", "Hd_max_increase", "stop_reason"]
    out = {"scenario": traj.meta.get("scenario"), "model": traj.meta.get("model")}
    out.update({k: m[k] for k in keys if k in m})
    out["stats"] = dict(traj.stats)  # rhs_evaluations, steps, integration_s, integrator: how, not what
    out["constants"] = traj.meta.get("constants", {})
    out["coordinates"] = list(traj.shown[0])  # q's names, or the state's (port-Hamiltonian)
    out["inputs"] = list(traj.input_names)
    out["law"] = traj.meta.get("law", "ida-pbc")
    out["z_final"] = {nm: float(traj.z[-1, k]) for k, nm in enumerate(traj.z_names)} if len(traj.t) else {}
    out["monitors"] = {nm: {"min": float(traj.monitors[:, k].min()), "max": float(traj.monitors[:, k].max()),
                            "final": float(traj.monitors[-1, k])}
                       for k, nm in enumerate(traj.monitor_names)} if len(traj.t) else {}
    out["certificate_status"] = traj.meta.get("certificate_status", "certified")
    out["ok"] = run_status(traj) == EXIT_OK
    return _strict(out)


def _fmt_value(v: Any) -> str:
    """A limit or a measured value of an expectation: a number, a string, or a list of them."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return str(v)
    try:
        return f"{float(v):g}"
    except (TypeError, ValueError):
        return str(v)


def _fmt_vec(names: Sequence[str], values: Sequence[float]) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values, strict=True))


def summary_head(name: str | None, source: str | None, design: str, certificate_text: str) -> str:
    """The first lines of a run's summary: the scenario, its design and the design's certificate."""
    return "\n".join([f"scenario {name} ({source})", design, certificate_text])


def summary(traj: Trajectory, certificate_text: str) -> str:
    """A run's readable summary: :func:`summary_head` and :func:`summary_tail`."""
    return "\n".join([summary_head(traj.meta.get("scenario"), traj.meta.get("source"), traj.meta.get("design", ""),
                                    certificate_text), summary_tail(traj)])


def summary_tail(traj: Trajectory) -> str:
    """The closed loop's part of a run's summary (after :func:`summary_head`)."""
    m = traj.metrics
    t = m["timings"]
    st = m["settling_time"]
    stop = m.get("stop_reason", "completed")
    names, shown = traj.shown
    q = "q" if traj.mechanical else "x"
    lines = [
        "closed loop:",
        f"  {q}0 = {_fmt_vec(names, traj.meta['q0' if traj.mechanical else 'x0'])}",
        f"  {q}* = {_fmt_vec(names, m['target'])}",
        f"  stop reason: {stop}" + ("" if stop == "completed" else f" at t = {traj.t[-1]:.6g} s (the run did not "
                                                                   f"complete: {StopReason.of(stop).message})"),
        f"  {q}(T) = {_fmt_vec(names, shown[-1])}   (T = {m['t_final']:g} s)",
        f"  final error |{q}(T) - {q}*| = {m['final_error']:.3e}",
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
        value = f" (measured {_fmt_value(e['value'])})" if "value" in e else ""
        lines.append(f"  expected {name} {_fmt_value(e['limit'])}: {'ok' if e['ok'] else 'NOT MET'}{value}")
    lines.append("timings: " + ", ".join(f"{k} = {v:.3f} s" for k, v in t.items()))
    lines.append("result: " + ("ok" if run_status(traj) == EXIT_OK else
                               "FAILED (" + ", ".join([f"stopped: {stop}"] * (stop != "completed")
                                                      + [f"expected {k} NOT MET" for k, e in m.get("expectations", {}).items()
                                                         if not e["ok"]]) + ")"))
    return "\n".join(lines)


def _cmd_list(args: argparse.Namespace) -> int:
    scen, models, ph_models = list_scenarios(), list_models(), list_ph_models()
    if args.json:
        print(dumps({"scenarios": scen, "models": models, "port_hamiltonian_models": ph_models}))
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


def _certificate_overrides(args: argparse.Namespace) -> list[str]:
    """``--accept-unproved``, ``--budget``, ``--time-limit`` as ``certificate.*`` overrides (every certifying verb)."""
    sets = []
    if getattr(args, "accept_unproved", False):
        sets.append("certificate.accept_unproved=true")
    if getattr(args, "budget", None) is not None:
        sets.append(f"certificate.budget={args.budget!r}")
    if getattr(args, "time_limit", None) is not None:
        sets.append(f"certificate.time_limit={args.time_limit!r}")
    return sets


def _scenario_overrides(args: argparse.Namespace) -> list[str] | None:
    sets = list(getattr(args, "set", None) or []) + _certificate_overrides(args)
    return sets or None


def _stage(text: str) -> None:
    """A progress line on a terminal's stderr (pipes and captured output get only the results)."""
    if getattr(sys.stderr, "isatty", lambda: False)():
        print(f"idapbc: {text}", file=sys.stderr, flush=True)


def _cmd_run(args: argparse.Namespace) -> int:
    import time

    from idapbc.scenarios import run_target

    out = _check_out(args.out)
    # a scenario, or a model with the design 'idapbc design' makes
    scenario = run_target(args.scenario, _scenario_overrides(args), load=load_scenario)
    if getattr(scenario, "integrator", None) == "numba":
        from idapbc.sim import start_kernel_warmup

        start_kernel_warmup()  # a first run after an install: the kernel compiles on the other cores meanwhile
    from idapbc.scenarios import Scenario

    streamed = not args.json and isinstance(scenario, Scenario)
    if streamed:  # the design and its certificate first, as they come (the closed loop follows)
        print(summary_head(scenario.name, scenario.source, scenario.description, _certificate_text(scenario)),
              flush=True)
    _stage(f"{args.scenario}: model, design, certificate, compiled loop, simulation ...")
    start = time.perf_counter()
    traj = scenario.run()
    if not args.json:  # the result before the files: the plots take seconds
        print(summary_tail(traj) if streamed else summary(traj, _certificate_text(scenario)), flush=True)
    if out is not None:
        _stage(f"{args.scenario}: done in {time.perf_counter() - start:.1f} s; writing the trajectory, report and "
               f"plots to {out} ...")
        traj.save(out / "trajectory.npz")
        written = ["trajectory.npz", "report.json", *(p.name for p in _write_plots(traj, scenario.model, out))]
        text = dumps(report(traj) | _conditions_json(scenario)).encode()
        atomic_write_bytes(out / "report.json", lambda fh: fh.write(text))
        if not args.json:
            print(f"wrote {out}/: {', '.join(written)}")
    if args.json:
        print(dumps(report(traj) | _conditions_json(scenario)))
    return run_status(traj)


def _certificate_text(scenario: Any) -> str:
    text = scenario.certificate.summary() if getattr(scenario, "has_design", True) else "certificate: none (the law uses no design)"
    return "\n".join([text, *_conditions_lines(scenario)])


_CONDITIONS: dict[int, dict[str, Any]] = {}  # per scenario object of this process: computed once for text and JSON


def _conditions(scenario: Any) -> dict[str, Any]:
    """The gain conditions of the scenario's law (Theorem 5 / Prop. 4; Lemma 1 for Theorems 3-4), or why not checked."""
    from idapbc.control import scenario_condition_results

    if getattr(type(scenario), "law", None) is None:  # a scenario without a law (port-Hamiltonian)
        return {}
    if id(scenario) not in _CONDITIONS:
        try:
            _CONDITIONS[id(scenario)] = scenario_condition_results(scenario)
        except IdapbcError as exc:
            _CONDITIONS[id(scenario)] = {"error": f"gain conditions: not checked ({exc})"}
    return _CONDITIONS[id(scenario)]


def _conditions_lines(scenario: Any) -> list[str]:
    from idapbc.control import scenario_conditions

    res = _conditions(scenario)
    return [res["error"]] if "error" in res else scenario_conditions(scenario, res) if res else []


def _conditions_json(scenario: Any) -> dict[str, Any]:
    res = _conditions(scenario)
    return {k: (v.to_dict() if hasattr(v, "to_dict") else v) for k, v in res.items()}


def _write_plots(traj: Trajectory, model: Any, out: Path) -> list[Path]:
    """q, u, Hd, p (and cable lengths) plots with the model's units, and the geometry picture of a robot."""
    from idapbc.errors import ModelError
    from idapbc.viz import plot_geometry, plot_trajectory

    paths = list(plot_trajectory(traj, out, model=model).values())
    try:
        paths.append(plot_geometry(model, traj, out / "geometry.png"))
    except ModelError:  # no drawing for this model (a [system] file): the time plots say everything
        pass
    return paths


def _animation_model(traj: Trajectory) -> Any:
    """The model of a saved trajectory: the catalog model it names, else its built-in scenario's model."""
    from idapbc.viz import resolve_model

    model = resolve_model(traj)
    if model is None and str(traj.meta.get("source", "")).startswith("built-in scenario"):
        model = load_scenario(traj.meta["scenario"]).model
    return model


def _cmd_animate(args: argparse.Namespace) -> int:
    """``idapbc animate NAME|trajectory.npz --out FILE.gif``."""
    from idapbc.viz import animate

    if Path(args.out).suffix.lower() != ".gif":
        raise IdapbcError(f"--out {args.out}: animate writes a GIF; give a file name ending in .gif, e.g. --out "
                          f"{Path(args.out).with_suffix('.gif').name}")
    if args.source.endswith(".npz"):
        if args.set:
            raise ScenarioError("--set applies to a scenario name, not to a saved trajectory")
        if _certificate_overrides(args):
            raise ScenarioError("--accept-unproved, --budget and --time-limit apply to a scenario name, not to a saved "
                                "trajectory (nothing is certified)")
        traj = Trajectory.load(args.source)
        model = _animation_model(traj)
    else:
        scenario = load_scenario(args.source, _scenario_overrides(args))
        traj, model = scenario.run(), scenario.model
    path = animate(traj, args.out, model=model, max_frames=args.frames, fps=args.fps)
    print(f"wrote {path} ({min(args.frames, len(traj.t))} frames, {path.stat().st_size / 1e3:.0f} kB)")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    """``idapbc reproduce [--only 7.2,7.30] --out DIR [--json]``: every study of Chapter 7, report.html."""
    import time

    from idapbc.reproduce import run_studies, select_studies, write_report

    only = [f for part in (args.only or []) for f in part.split(",")] or None
    studies = select_studies(only)
    start = time.perf_counter()
    results = run_studies(studies, args.out, animations=not args.no_animations, progress=not args.no_progress,
                          overrides=_certificate_overrides(args))
    total = time.perf_counter() - start
    page = write_report(results, Path(args.out) / "report.html", total_seconds=total)
    if args.json:
        print(dumps([r.to_dict() for r in results]))
    else:
        for r in results:
            print(f"Fig. {r.study.figure:5s} {r.verdict:15s} {r.seconds:6.2f} s  {r.reason}")
        print(f"wrote {page} ({page.stat().st_size / 1e6:.1f} MB) in {total:.1f} s")
    return 1 if any(r.verdict == "failed" for r in results) else 0


def _cmd_errata(args: argparse.Namespace) -> int:
    """``idapbc errata [--status S] [--figure 7.N] [--json]``: the thesis's errata as data."""
    from idapbc import errata
    from idapbc.reproduce import select_studies

    figure = args.figure.strip().removeprefix("Fig.").strip() if args.figure is not None else None
    if figure is not None:
        known = {s.figure for s in select_studies()} | {f for e in errata.ERRATA for f in e.figures}
        if figure not in known:
            order = sorted(known, key=lambda f: tuple(int(x) if x.isdigit() else 0 for x in f.split(".")))
            raise IdapbcError(f"errata --figure {args.figure}: the thesis has no such figure among those this package "
                              f"studies; use one of {', '.join(order)}")
    entries = errata.select(status=args.status, figure=figure)
    if args.json:
        print(errata.to_json(entries))
    elif entries:
        print(errata.format_errata(entries))
    else:  # a valid question with an empty answer: exit 0, and say so
        asked = " and ".join(x for x in (f"status {args.status}" if args.status else "",
                                         f"Fig. {figure}" if figure else "") if x)
        others = len(errata.select(figure=figure)) if figure and args.status else 0
        print(f"no errata match {asked}" + (f" ({others} with another status: drop --status to see them)" if others else ""))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from idapbc.scenarios import sweep

    out = _check_out(args.out)
    try:
        summary = sweep(args.scenario, vary=args.vary or [], sample=args.sample or [], samples=args.samples, seed=args.seed,
                        overrides=_scenario_overrides(args) or [], out=out, fmt=args.format, chunk_size=args.chunk_size,
                        scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress,
                        converged_tol=args.converged_tol)
    except KeyboardInterrupt:
        if out is None:
            raise KeyboardInterrupt("nothing was kept (no --out); with --out DIR an interrupted sweep resumes") from None
        done = len(list((out / "chunks").glob("chunk-*"))) if (out / "chunks").is_dir() else 0
        raise KeyboardInterrupt(f"{done} finished chunk{'s' if done != 1 else ''} kept in {out}: rerun the same command "
                                "(same --out) to resume from them") from None
    if args.json:
        print(dumps(summary))
    else:
        print(f"sweep {args.scenario}: {summary['runs']} runs, {summary['converged']} converged "
              f"(|q(T) - q*| <= {summary['converged_tol']:g}), "
              f"{summary['wall_s']:.3f} s (setup {summary['setup_s']:.3f} s, then {summary['throughput_per_s'] or 0:.1f} runs/s), "
              f"{summary['resumed_chunks']} of {summary['chunks']} chunks resumed")
        print("  stop reasons: " + ", ".join(f"{k} {v}" for k, v in summary.get("stop_reasons", {}).items()))
        for name, st in summary["metrics"].items():
            if st["min"] is not None:
                print(f"  {name:18s} min {st['min']:.4g}  median {st['median']:.4g}  max {st['max']:.4g}")
        if out is not None:
            print(f"wrote {out}/results.{summary['table_format']}, summary.json")
    return EXIT_OK


def _cmd_roa(args: argparse.Namespace) -> int:
    from idapbc.scenarios import encode_table as _encode
    from idapbc.scenarios import region_of_attraction, require_format

    if args.tol is not None and not (math.isfinite(args.tol) and args.tol > 0):
        raise IdapbcError(f"--tol {args.tol:g}: the convergence tolerance must be a positive finite number, e.g. --tol 1e-3")
    out = _check_out(args.out)
    fmt = require_format(args.format) if out is not None else None
    scenario = load_scenario(args.scenario, _scenario_overrides(args))
    roa = region_of_attraction(scenario, args.grid or [], tol=args.tol)
    summary = roa.summary()
    if out is not None:
        data = _encode(roa.table(), fmt)
        atomic_write_bytes(out / f"roa.{fmt}", lambda fh: fh.write(data))
        text = dumps(summary).encode()
        atomic_write_bytes(out / "roa.json", lambda fh: fh.write(text))
        if len(roa.axes) <= 2:  # a 1-D grid: final error against the swept coordinate
            from idapbc.viz import plot_roa

            plot_roa(roa, out / "roa.png", title=scenario.name)
        elif not args.json:
            print(f"no roa.png: a picture needs a grid over 1 or 2 coordinates, this one has {len(roa.axes)}")
    if args.json:
        print(dumps(summary))
    else:
        print(f"region of attraction of {args.scenario}: {summary['converged']} of {summary['points']} grid points converge "
              f"with inputs in bounds")
        print(f"  Hd level-set estimate (2.7): c = {summary['level_c']}, {summary['estimate_points']} grid points, "
              f"{summary['estimate_points_converged']} of them converge")
    return EXIT_OK


def _cmd_design(args: argparse.Namespace) -> int:
    """``idapbc design NAME-or-FILE``: G_perp, matching equations, solution, route, certificate."""
    from idapbc.design import design_report, format_design_report
    from idapbc.scenarios import design_target

    design, cert = design_target(args.model, _scenario_overrides(args), f"idapbc design {args.model}")
    rep = design_report(design, cert)
    if not cert.ok:
        bad = [c for c in cert.checks if c.status == "failed" or c.status == "unproved" and not cert.accept_unproved]
        rep["error"] = f"design {design.method!r} is {cert.status}: " + "; ".join(f"{c.name}: {c.detail or c.method}" for c in bad)
        rep["kind"] = "CertificateError"
    print(dumps(rep) if args.json else format_design_report(rep))
    if not cert.ok and not args.json:
        print(f"idapbc: error: {rep['error']}", file=sys.stderr)
    return EXIT_OK if cert.ok else EXIT_BAD_INPUT


def _cmd_export(args: argparse.Namespace) -> int:
    """``idapbc export NAME|FILE --lang c|fmu --out DIR``: the scenario's applied law as idapbc_law.h / idapbc_law.c,
    or as an FMI 2.0 Co-Simulation FMU (``--closed-loop``: of plant + law)."""
    from idapbc.interop import c_compiler, check_writable_dir, export_c, export_fmu

    if args.closed_loop and args.lang != "fmu":
        raise IdapbcError(f"--closed-loop exports an FMU of plant + law; it needs --lang fmu (got --lang {args.lang})")
    check_writable_dir(args.out)  # before the design and compile work
    if args.lang == "fmu":
        c_compiler()  # a missing C compiler is known before the design work
    scenario = load_scenario(args.scenario, _scenario_overrides(args))
    legs = scenario.config.get("simulation", {}).get("legs")
    if legs:
        scenario = _leg_scenario(scenario, 0 if args.leg is None else args.leg)
    elif args.leg is not None:
        raise ScenarioError(f"--leg {args.leg}: scenario {scenario.name!r} has no simulation.legs; drop --leg")
    if args.lang == "fmu":
        info = export_fmu(scenario, args.out, closed_loop=args.closed_loop)
    else:
        info = export_c(scenario, args.out)
    if legs:
        info["leg"] = 0 if args.leg is None else args.leg
    leg_note = f"; the controller of leg {info['leg']} of {len(legs)} (--leg N for another)" if legs else ""
    if args.json:
        print(dumps(info))
    elif args.lang == "fmu":
        print(f"wrote {info['file']} (FMI 2.0 Co-Simulation, {info['kind']} of law {info['law']}: inputs "
              f"{', '.join(info['inputs']) or '(none)'}; outputs {', '.join(info['outputs'])}; "
              f"{len(info['parameters'])} parameters)" + leg_note)
    else:
        print(f"wrote {', '.join(info['files'])} (law {info['law']}: IDAPBC_NQ = {info['nq']}, "
              f"IDAPBC_NU = {info['nu']}, IDAPBC_NZ = {info['nz']})" + leg_note)
    return 0


def _leg_scenario(scenario: Any, leg: int) -> Any:
    """The scenario with one leg of ``simulation.legs`` as its design (its target) and horizon, no legs."""
    import copy
    import dataclasses

    legs = scenario.config["simulation"]["legs"]
    if not 0 <= leg < len(legs):
        raise ScenarioError(f"--leg {leg}: scenario {scenario.name!r} has {len(legs)} legs, numbered 0 to {len(legs) - 1}")
    config = copy.deepcopy(dict(scenario.config))
    sim = config["simulation"]
    chosen = sim.pop("legs")[leg]
    sim["t_final"] = chosen["t_final"]
    config["design"] = dict(config.get("design", {}), **{k: v for k, v in chosen.items() if k != "t_final"})
    return dataclasses.replace(scenario, config=config, timings={})
def _cmd_bounds(args: argparse.Namespace) -> int:
    """``idapbc bounds NAME|FILE``: guaranteed Theorem 2 / Remark 5-6 bounds beside a simulated run; ``--tune KEY``."""
    from idapbc.scenarios import bounds_study, format_bounds, scenario_toml, tune_gain

    if args.tune:
        res = tune_gain(args.scenario, args.tune, _scenario_overrides(args), args.box or [], rel_tol=args.tune_tol)
        if args.out and res["config"] is not None:
            text = scenario_toml(res["config"], f"tuned by idapbc bounds --tune {args.tune}: factor {res['factor']:g}").encode()
            atomic_write_bytes(Path(args.out), lambda fh: fh.write(text))
        out = {k: v for k, v in res.items() if k != "config"}
        if args.json:
            print(dumps(out))
        else:
            print(f"tune {res['path']} of {res['scenario']}: " + (f"largest factor {res['factor']:g} (value {res['value']})"
                  if res["fits"] else "no value fits the limits") + f", {res['evaluations']} bound computations, {res['seconds']:.1f} s")
            if args.out and res["config"] is not None:
                print(f"wrote {args.out}")
        return 0 if res["fits"] else 1
    if args.out:
        print("idapbc: error: --out is only used with --tune (the tuned scenario file)", file=sys.stderr)
        return 2
    from idapbc.bounds import BoundsProgress
    from idapbc.scenarios import run_target

    scenario = run_target(args.scenario, _scenario_overrides(args))
    progress = None if args.quiet else BoundsProgress(sys.stderr, desc=f"idapbc bounds {scenario.name}")
    try:
        res = bounds_study(scenario, args.box or [], simulate=not args.no_simulate, progress=progress)
    finally:
        if progress is not None:
            progress.close()
    print(dumps(res) if args.json else format_bounds(res))
    return 0 if res["ok"] else 1

def _cmd_tune(args: argparse.Namespace) -> int:
    """``idapbc tune NAME|FILE --inputs LO:HI``: certified gains whose guaranteed inputs fit the limits (issue 25)."""
    from idapbc.scenarios import format_tune, plot_tradeoff, tune, tuned_toml

    out = _check_out(args.out)
    res = tune(args.scenario, args.inputs, overrides=_scenario_overrides(args) or [], region=args.region or [],
               gains=args.gains or [], min_rate=args.rate, budget=args.candidates, verify=args.verify, seed=args.seed,
               scheduler=args.scheduler, progress=not args.quiet)
    written = []
    if out is not None:
        if res["config"] is not None:
            text = tuned_toml(res).encode()
            atomic_write_bytes(out / "tuned.toml", lambda fh: fh.write(text))
            written.append("tuned.toml")
        plot_tradeoff(res, out / "tradeoff.png")
        report = dumps({k: v for k, v in res.items() if k != "config"}).encode()
        atomic_write_bytes(out / "tune.json", lambda fh: fh.write(report))
        written += ["tradeoff.png", "tune.json"]
    if args.json:
        print(dumps({k: v for k, v in res.items() if k != "config"}))
    else:
        print(format_tune(res))
        if written:
            print(f"wrote {out}/: {', '.join(written)}")
    return EXIT_OK if res["found"] else EXIT_RUN_FAILED


def _cmd_compare(args: argparse.Namespace) -> int:
    from idapbc.scenarios import compare, parse_override

    out = _check_out(args.out)
    rows, trajs = compare(args.scenarios, _scenario_overrides(args))
    written: list[str] = []
    if out is not None:
        from idapbc.viz import plot_comparison

        for k, tr in enumerate(trajs):
            tr.save(out / f"run{k}.npz")
        text = dumps(rows).encode()
        atomic_write_bytes(out / "compare.json", lambda fh: fh.write(text))
        laws = [s for s in args.set or [] if parse_override(s)[0] == ["controller", "law"]]
        common = [s for s in args.set or [] if s not in laws or len(laws) == 1]  # several laws: in the run labels
        title = " vs ".join(dict.fromkeys(args.scenarios)) + (f" (--set {', '.join(common)})" if common else "")
        plots = plot_comparison(trajs, [r["run"] for r in rows], out, title=title)
        written = [f"run{k}.npz" for k in range(len(trajs))] + ["compare.json"] + [p.name for p in plots.values()]
    if args.json:
        print(dumps(rows))
        return 0
    fmt = lambda v: "-" if v is None else f"{v:.4g}"  # noqa: E731
    head = ["run", "law", "final error", "error per coordinate", "settling [s]", "u min", "u max", "min T",
            "bound [s]", "int |u|^2", "TV(u)", "Hd incr"]
    table = [[r["run"], r["law"], fmt(r["final_error"]), " ".join(f"{k}={v:.2e}" for k, v in r["error"].items()),
              fmt(r["settling_time"]), " ".join(fmt(v) for v in r["u_min"].values()),
              " ".join(fmt(v) for v in r["u_max"].values()), fmt(r["min_tension"]), fmt(r["bound_active_s"]),
              fmt(r["energy"]), fmt(r["chattering"]), fmt(r["Hd_increase"])] for r in rows]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *table, strict=True)]
    for line in [head, *table]:
        print("  ".join(str(x).ljust(w) for x, w in zip(line, widths, strict=True)))
    if rows and not rows[0]["same_plant_and_start"]:
        print("note: the runs differ in plant or start q0: " + "; ".join(
            f"{r['run']}: {r['model']} {r['plant']} q0 = {r['q0']}" for r in rows))
    if written:
        print(f"wrote {out}/: {', '.join(written)}")
    return 0


def _cmd_warmup(args: argparse.Namespace) -> int:
    from idapbc.sim import warm_kernel

    if args.jobs is not None and args.jobs < 1:
        raise IdapbcError(f"--jobs {args.jobs}: give at least 1 worker process (default: the usable cores)")
    info = warm_kernel(scope=args.scope, jobs=args.jobs)
    if args.json:
        print(dumps(info))
    else:
        what = "simulation kernel" if args.scope == "all" else "single-run simulation kernel"
        print(f"idapbc: {what} ready: {info['functions']} functions, {info['state']} in {info['seconds']:.1f} s")
    return 0


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that remembers its last error, so ``main`` can print it as JSON with ``--json``."""

    last_error: str | None = None

    def error(self, message: str) -> Any:  # argparse's hook: prints usage and the message, exits 2
        _Parser.last_error = f"{self.prog}: {message} (see '{self.prog} --help')"
        super().error(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="idapbc", description="IDA-PBC design, certification and simulation of underactuated mechanical systems")
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list built-in scenarios and catalog models")
    p_list.add_argument("--json", action="store_true", help="print JSON")
    p_list.set_defaults(func=_cmd_list)
    p_run = sub.add_parser("run", help="run a built-in scenario or a scenario TOML file (or a model: the design 'idapbc design' makes)")
    p_run.add_argument("scenario", help="built-in scenario or catalog model name (see 'idapbc list'), or a scenario or model "
                       "(.toml) file; a model runs from q0 = q* + 5%% of its domain for 20 s (--set simulation.q0=[...])")
    p_run.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scenario entry, e.g. design.target=[3.0,-3.5,null] (repeatable)")
    p_run.add_argument("--json", action="store_true", help="print one JSON object with the metrics")
    p_run.add_argument("--out", metavar="DIR", help="write trajectory.npz, report.json and PNG plots to DIR")
    _add_certificate_options(p_run)
    p_run.set_defaults(func=_cmd_run)
    p_warm = sub.add_parser("warmup", help="compile the simulation kernel now (once per installation; make demo/test do it)")
    p_warm.add_argument("--json", action="store_true", help="print JSON")
    p_warm.add_argument("--scope", choices=("run", "all"), default="all",
                        help="run: what one simulation needs (make demo); all: also the batch and lane drivers (default)")
    p_warm.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="worker processes that compile at once on a first warm-up (default: the usable cores)")
    p_warm.set_defaults(func=_cmd_warmup)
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
    p_sw.add_argument("--chunk-size", type=int, default=None,
                      help="runs per chunk (checkpoint, progress and Dask unit; default: sized by the sweep, 256 to 4096, "
                           "or the chunk size of the sweep being resumed)")
    p_sw.add_argument("--out", metavar="DIR", help="write chunks, results table and summary.json; resume from DIR")
    p_sw.add_argument("--format", choices=["parquet", "csv"], help="table format (default parquet when pyarrow is installed)")
    p_sw.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on this Dask scheduler")
    p_sw.add_argument("--workers", type=_worker_count, help="start a local Dask cluster with N worker processes (N >= 1)")
    p_sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_sw.add_argument("--json", action="store_true", help="print the summary as JSON")
    p_sw.add_argument("--converged-tol", type=float, metavar="TOL",
                      help="a run converged when |q(T) - q*| <= TOL (default: expected.final_error_max, else 1e-3)")
    _add_certificate_options(p_sw)
    p_sw.set_defaults(func=_cmd_sweep)
    p_roa = sub.add_parser("roa", help="region of attraction on a grid of initial configurations, beside the (2.7) estimate")
    p_roa.add_argument("scenario")
    p_roa.add_argument("--grid", action="append", metavar="COORD=START:STOP:COUNT", help="e.g. x=2:6:21 (repeatable)")
    p_roa.add_argument("--set", action="append", metavar="KEY=VALUE")
    p_roa.add_argument("--tol", type=float, help="convergence tolerance on |q(T) - q*|")
    p_roa.add_argument("--out", metavar="DIR", help="write roa.<fmt> (table), roa.json and roa.png")
    p_roa.add_argument("--format", choices=["parquet", "csv"])
    p_roa.add_argument("--json", action="store_true")
    _add_certificate_options(p_roa)
    p_roa.set_defaults(func=_cmd_roa)
    p_cmp = sub.add_parser("compare", help="run several scenarios (or one under several controller.law=...) side by side")
    p_cmp.add_argument("scenarios", nargs="+", help="built-in scenario names or .toml files")
    p_cmp.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override for every run; controller.law=... given more than once makes one run per law")
    p_cmp.add_argument("--json", action="store_true", help="print the table as a list of rows")
    p_cmp.add_argument("--out", metavar="DIR", help="write run<k>.npz, compare.json and the overlay plots compare_q.png, compare_u.png to DIR")
    _add_certificate_options(p_cmp)
    p_cmp.set_defaults(func=_cmd_compare)
    p_des = sub.add_parser("design", help="design and certify IDA-PBC for a catalog model or a model file")
    p_des.add_argument("model", help="scenario or catalog model name (see 'idapbc list'), or a scenario or model TOML file")
    p_des.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="design options, e.g. design.variant=A.4, design.target=[0,0], design.gains.kp=3 (repeatable)")
    p_des.add_argument("--json", action="store_true", help="print one JSON object")
    _add_certificate_options(p_des)
    p_des.set_defaults(func=_cmd_design)
    p_exp = sub.add_parser("export", help="write a scenario's controller as C99 (idapbc_law.h, idapbc_law.c; libm only) "
                           "or as an FMI 2.0 Co-Simulation FMU (of the controller, or --closed-loop of plant + law)")
    p_exp.add_argument("scenario", help="built-in scenario name (see 'idapbc list') or path to a .toml file")
    p_exp.add_argument("--lang", choices=["c", "fmu"], required=True,
                       help="target (c: C99; fmu: FMI 2.0 Co-Simulation FMU, compiled with the system C compiler)")
    p_exp.add_argument("--out", metavar="DIR", required=True,
                       help="directory for idapbc_law.h and idapbc_law.c, or for <modelIdentifier>.fmu")
    p_exp.add_argument("--closed-loop", action="store_true",
                       help="--lang fmu: the closed loop (plant + law, fixed-step RK4 in fmi2DoStep; outputs q, p, u) "
                       "instead of the controller")
    p_exp.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry first (repeatable)")
    p_exp.add_argument("--json", action="store_true", help="print the file names and IDAPBC_NQ/NU/NZ as JSON")
    p_exp.add_argument("--leg", type=int, metavar="N", help="a scenario with simulation.legs: the controller of leg N "
                       "(0-based; default 0)")
    _add_certificate_options(p_exp)
    p_exp.set_defaults(func=_cmd_export)
    p_an = sub.add_parser("animate", help="animated GIF of a scenario run or a saved trajectory, drawn as its mechanism")
    p_an.add_argument("source", help="built-in scenario name, scenario .toml file, or trajectory.npz (from 'idapbc run --out')")
    p_an.add_argument("--out", required=True, metavar="FILE.gif", help="the GIF to write")
    p_an.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry (repeatable)")
    p_an.add_argument("--frames", type=_frame_count, default=60,
                      help=f"frame budget (default 60, evenly spaced in time; at most {MAX_FRAMES}, each takes about 0.1 s to draw)")
    p_an.add_argument("--fps", type=float, default=15.0, help="frames per second of the GIF (default 15)")
    _add_certificate_options(p_an)
    p_an.set_defaults(func=_cmd_animate)
    p_rep = sub.add_parser("reproduce", help="re-run every study of Chapter 7 (and Fig. 3.2): figures, verdicts, report.html")
    p_rep.add_argument("--only", action="append", metavar="7.2,7.30", help="only these figures (comma-separated, repeatable)")
    p_rep.add_argument("--out", required=True, metavar="DIR", help="write report.html, report.json and fig-*/ there")
    p_rep.add_argument("--json", action="store_true", help="print the studies as JSON (figure, scenario, verdict, metrics)")
    p_rep.add_argument("--no-animations", action="store_true", help="no animations of the cable-robot studies")
    p_rep.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_certificate_options(p_rep)
    p_rep.set_defaults(func=_cmd_reproduce)
    p_er = sub.add_parser("errata", help="the thesis's errata (confirmed, refuted, unverified: by their evidence) as data")
    p_er.add_argument("--status", choices=["confirmed", "refuted", "unverified"],
                      help="only entries with this status (derived from the evidence: a test, or REFERENCE.md)")
    p_er.add_argument("--figure", metavar="7.N", help="only entries that bear on this thesis figure")
    p_er.add_argument("--json", action="store_true", help="print a JSON list")
    p_er.set_defaults(func=_cmd_errata)
    p_bd = sub.add_parser("bounds", help="guaranteed input ranges over the invariant set of Hd (the law itself and Theorem 2's "
                          "constants) beside a dense sample and a simulated run (exit 1 when a bound is unproved or a "
                          "sampled or simulated value leaves it; 2 when the theorem does not apply)")
    p_bd.add_argument("scenario", help="built-in scenario name or path to a .toml file")
    p_bd.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry (repeatable)")
    p_bd.add_argument("--box", action="append", metavar="COORD=LO:HI",
                      help="first box of the invariant-set search for one coordinate (repeatable; default [bounds] region, "
                           "else the workspace; grown where the sublevel set reaches it)")
    p_bd.add_argument("--tune", metavar="KEY", help="largest gain (e.g. k3, design.Kv, or 'scale' for all gains) whose bounds fit the limits")
    p_bd.add_argument("--tune-tol", type=float, default=0.02, metavar="REL", help="relative tolerance of the --tune search (default 0.02)")
    p_bd.add_argument("--out", metavar="FILE", help="with --tune: write the tuned scenario TOML")
    p_bd.add_argument("--no-simulate", action="store_true", help="bounds only, no simulated comparison")
    p_bd.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p_bd.add_argument("--json", action="store_true", help="print one JSON object")
    _add_certificate_options(p_bd)
    p_bd.set_defaults(func=_cmd_bounds)
    p_tu = sub.add_parser("tune", help="search the design's free gains for certified gains whose guaranteed input range "
                          "fits the limits, fastest first (exit 1 when none within the budget, 2 on bad input)")
    p_tu.add_argument("scenario", help="built-in scenario name or path to a .toml file")
    p_tu.add_argument("--inputs", required=True, metavar="LO:HI",
                      help="input limits: LO:HI for every input, or LO1:HI1,...,LOm:HIm (e.g. 1:60 N)")
    p_tu.add_argument("--region", action="append", metavar="COORD=LO:HI",
                      help="initial configurations at rest (a box; other coordinates at q0; repeatable or comma-separated); "
                           "with simulation.legs COORD=LO:HI applies to every leg (other coordinates at the leg's start) "
                           "and COORD@LEG=LO:HI to leg LEG only (from 0); default the scenario's initial state(s)")
    p_tu.add_argument("--gains", action="append", metavar="NAME=LO:HI",
                      help="the free gains and their ranges (e.g. k3=0.01:1,Kv=0.5:5); default every number of [design] "
                           "and design.gains over [v/10, 4v]")
    p_tu.add_argument("--rate", type=float, metavar="PER_S",
                      help="rate target (1/s): maximise the guaranteed margin among candidates at least this fast "
                           "(default: maximise the rate)")
    p_tu.add_argument("--candidates", type=_work_budget, default=24, metavar="N",
                      help="work budget of the search: candidates screened (design, certificate, rate, sampled inputs; "
                           "default 24); --budget is the certificate's, as on every certifying verb")
    p_tu.add_argument("--verify", type=int, default=4, metavar="N",
                      help="guaranteed-range computations at most (the costly step; default 4; 0: screen only, exit 1)")
    p_tu.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube and the samples (default 0)")
    p_tu.add_argument("--scheduler", metavar="ADDRESS", help="evaluate the candidates on this Dask scheduler (same answer)")
    p_tu.add_argument("--out", metavar="DIR", help="write tuned.toml (the chosen gains), tradeoff.png and tune.json")
    p_tu.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario entry (repeatable)")
    p_tu.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p_tu.add_argument("--json", action="store_true", help="print one JSON object")
    _add_certificate_options(p_tu)
    p_tu.set_defaults(func=_cmd_tune)
    return parser


CERTIFYING_VERBS = ("run", "sweep", "roa", "design", "export", "animate", "reproduce", "bounds", "compare", "tune")
"""The verbs that certify a design: each takes the same certificate options (tests/test_cli.py checks it)."""


def _add_certificate_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--accept-unproved", action="store_true",
                   help="let certificate checks that are unproved (the work budget or the time guard ended the proof, "
                        "no counterexample found) pass; outputs say so")
    p.add_argument("--budget", type=_work_budget, metavar="TERM_OPERATIONS",
                   help=f"work budget of each symbolic proof: term operations per residual entry, counted, so the "
                        f"verdict is the same on every machine (default {DEFAULT_WORK})")
    p.add_argument("--time-limit", type=_seconds, metavar="SECONDS",
                   help=f"outer wall-clock guard of the certificate (default {DEFAULT_TIME_LIMIT:g} s): when it fires, "
                        "the check is unproved and says that time, not the mathematics, stopped it (exit 2)")


def _work_budget(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer (term operations per residual entry, e.g. "
                                         f"{DEFAULT_WORK}), got {text!r}; the time guard is --time-limit SECONDS") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def _worker_count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of worker processes, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1 worker process, got {v}; omit --workers to run in this process")
    return v


MAX_FRAMES = 1000
"""``animate --frames`` at most: a frame takes about 0.1 s to draw, so 1000 are a couple of minutes (66 s of GIF at 15 fps)."""


def _frame_count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"expected at least 2, got {v}")
    if v > MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"{v} frames is more than the {MAX_FRAMES} allowed (each takes about 0.1 s to draw); "
                                         f"use --frames {MAX_FRAMES} or fewer, and --fps to set the playing time")
    return v


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status: 0 ok, 1 run failed or stopped early, 2 bad input or rejected design, 130 Ctrl-C.

    Every exception becomes one line on stderr (and ``{"error": ..., "kind": ...}`` on stdout with ``--json``);
    ``IDAPBC_DEBUG=1`` prints the traceback of unexpected ones.
    """
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    _Parser.last_error = None
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        code = int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else EXIT_BAD_INPUT
        if code != EXIT_OK and "--json" in argv[: argv.index("--") if "--" in argv else len(argv)]:
            print(dumps({"error": _Parser.last_error or "bad command line (see 'idapbc --help')", "kind": "UsageError"}))
        return code
    want_json = bool(getattr(args, "json", False))
    debug = os.environ.get("IDAPBC_DEBUG", "") not in ("", "0")
    try:
        return int(args.func(args))
    except KeyboardInterrupt as exc:
        remove_empty_outputs()
        note = f"; {exc}" if str(exc) else ""  # e.g. the sweep's: how to resume
        print(f"idapbc: interrupted{note}", file=sys.stderr)
        if want_json:
            print(dumps({"error": f"interrupted{note}", "kind": "KeyboardInterrupt"}))
        return EXIT_INTERRUPTED
    except IdapbcError as exc:
        message, kind = str(exc), type(exc).__name__
    except OSError as exc:
        message, kind = f"{exc.filename + ': ' if exc.filename else ''}{exc.strerror or exc}", type(exc).__name__
    except MemoryError:
        message, kind = "out of memory: the request is too large for this machine (reduce t_final, samples, grid sizes)", "MemoryError"
    except RecursionError:
        message, kind = "input nested too deeply (a formula or value inside too many brackets)", "RecursionError"
    except Exception as exc:  # the last line of defence: one line, not a traceback
        if debug:
            traceback.print_exc()
        message = (f"internal error ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no message'}); "
                   "please report it with the command line" + ("" if debug else " (IDAPBC_DEBUG=1 shows the traceback)"))
        kind = type(exc).__name__
    remove_empty_outputs()  # a failed command leaves no empty --out folder behind
    print(f"idapbc: error: {message}", file=sys.stderr)
    if want_json:
        print(dumps({"error": message, "kind": kind}))
    return EXIT_BAD_INPUT
