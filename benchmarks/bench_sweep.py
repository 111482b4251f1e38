"""Benchmark: ``idapbc sweep`` throughput against a batch of ``simulate`` on the same runs (issue 15, item 2).

Prints one JSON object.  For each ``--runs N`` (default 4,000 and 20,000): a
Monte Carlo sweep of planar-ucdr (20 s, rtol 1e-8, DOP853) over ``q0[0]``,
``q0[1]`` and the plant's mass, N draws,

* through the command line in this process (``idapbc.cli.main``, ``--json
  --no-progress``): the summary's ``throughput_per_s`` (the chunks) and N over
  the wall time of the whole call (parsing, draws, validation, summary);
* the baseline, in the same process and interleaved with it:
  ``idapbc.sim.simulate`` (a batch) on the same initial states and masses, on the
  same compiled loop (N over its wall time);
* their ratio (median of the per-repeat ratios; 1.0 = the sweep loses nothing), and the ratio of the
  process CPU times (the batch's over the whole CLI call's), steadier than wall times on a shared machine;
* the sweep's kernel share: the fraction of its chunks' wall time spent in ``NativeLoop.run_batch`` (one
  instrumented call; 1 - share is what the sweep adds around the kernel, whatever the machine's load);
* once, end to end: the same command in a new process (``python -m idapbc``):
  its wall time, including imports, design, certificate and the loop load.

The sweep's converged count and final-error statistics must equal the batch's (exit 1 otherwise).
Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs 4000 20000] [--repeat 5] [--quick]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

SAMPLE = ["simulation.q0[0]=uniform(3.5,4.5)", "simulation.q0[1]=uniform(-2.5,-1.5)", "plant.params.m=normal(2.0,0.05)"]
SEED = 1


def sweep_argv(runs: int, extra: list[str]) -> list[str]:
    return ["sweep", "planar-ucdr", *sum([["--sample", s] for s in SAMPLE], []), "--samples", str(runs),
            "--seed", str(SEED), "--json", "--no-progress", *extra]


def cli_in_process(argv: list[str]) -> tuple[dict, float, float]:
    from idapbc.cli import main

    buf = io.StringIO()
    start, cpu = time.perf_counter(), time.process_time()
    with contextlib.redirect_stdout(buf):
        code = main(argv)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    if code != 0:
        raise SystemExit(f"bench_sweep: idapbc {' '.join(argv)} exited {code}: {buf.getvalue()}")
    return json.loads(buf.getvalue()), wall, cpu


def batch_inputs(runs: int, overrides: list[str]):
    """The sweep's runs as the arguments of a batch (the same draws: idapbc.scenarios._sweep.sweep_runs)."""
    from idapbc.scenarios import load_scenario
    from idapbc.scenarios._sweep import parse_sample, sweep_runs

    sc = load_scenario("planar-ucdr", overrides or None)
    _, rows = sweep_runs([], [parse_sample(s) for s in SAMPLE], runs, SEED)
    sim = sc.config["simulation"]
    q0 = np.tile(np.asarray(sim["q0"], dtype=float), (runs, 1))
    q0[:, 0], q0[:, 1] = rows[:, 0], rows[:, 1]
    params = dict(sc.config["plant"]["params"], m=rows[:, 2])
    return sc, q0, params, float(sim.get("t_final", 20.0))


@contextlib.contextmanager
def kernel_clock():
    """Seconds spent in :meth:`NativeLoop.run_batch` (the kernel calls and their set-up) while the block runs."""
    from idapbc.sim import NativeLoop

    spent = [0.0]
    original = NativeLoop.run_batch

    def timed(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        start = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - start

    NativeLoop.run_batch = timed  # type: ignore[method-assign]
    try:
        yield spent
    finally:
        NativeLoop.run_batch = original  # type: ignore[method-assign]


def measure(runs: int, repeat: int, overrides: list[str]) -> dict:
    from idapbc.sim import SimOptions, simulate

    extra = sum([["--set", o] for o in overrides], [])
    argv = sweep_argv(runs, extra)
    sc, q0, params, t_final = batch_inputs(runs, overrides)
    loop = sc.native

    def batch() -> tuple[float, float, Any]:
        start, cpu = time.perf_counter(), time.process_time()
        res = simulate(loop, q0, t_final, plant_params=params, options=SimOptions(converged_tol=1e-3))
        return runs / (time.perf_counter() - start), time.process_time() - cpu, res

    rep, _, _ = cli_in_process(argv)  # warm: the sweep's loop, first kernel calls
    _, _, res = batch()
    converged = int(res.converged.sum())
    fe = res.metrics["final_error"]
    same_metrics = rep["metrics"]["final_error"] == {"min": float(fe.min()), "median": float(np.median(fe)),
                                                     "max": float(fe.max())}
    sweep_tp, sweep_e2e, batch_tp, ratios, cpu_ratios = [], [], [], [], []
    for r in range(repeat):  # interleaved, the order alternating (drift of a shared machine cancels)
        if r % 2:
            tp, batch_cpu, _ = batch()
            rep, wall, cpu = cli_in_process(argv)
        else:
            rep, wall, cpu = cli_in_process(argv)
            tp, batch_cpu, _ = batch()
        sweep_tp.append(rep["throughput_per_s"])
        sweep_e2e.append(runs / wall)
        batch_tp.append(tp)
        ratios.append(rep["throughput_per_s"] / tp)
        cpu_ratios.append(batch_cpu / cpu)
    with kernel_clock() as spent:  # one more call, instrumented: the share of the chunks' time in the kernel
        rep_k, _, _ = cli_in_process(argv)
    kernel_share = spent[0] / rep_k["wall_s"]
    env = dict(os.environ)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "idapbc", *argv], capture_output=True, text=True, env=env, check=False)
    sub_wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"bench_sweep: subprocess sweep exited {proc.returncode}: {proc.stderr.strip()}")
    sub = json.loads(proc.stdout)
    return {
        "runs": runs,
        "sweep_cli_in_process_throughput_per_s_median": statistics.median(sweep_tp),
        "sweep_cli_in_process_end_to_end_runs_per_s_median": statistics.median(sweep_e2e),
        "simulate_batch_runs_per_s_median": statistics.median(batch_tp),
        "ratio_sweep_to_simulate_batch_median": statistics.median(ratios),
        "ratio_sweep_to_simulate_batch_all": ratios,
        "cpu_ratio_simulate_batch_to_sweep_cli_median": statistics.median(cpu_ratios),
        "sweep_kernel_share": kernel_share,
        "sweep_chunks": rep["chunks"],
        "subprocess_wall_s": sub_wall,
        "subprocess_throughput_per_s": sub["throughput_per_s"],
        "subprocess_end_to_end_runs_per_s": runs / sub_wall,
        "converged_sweep": rep["converged"],
        "converged_simulate_batch": converged,
        "same_converged": rep["converged"] == converged == sub["converged"],
        "same_final_error_statistics": same_metrics and sub["metrics"] == rep["metrics"],
    }


def run(runs: list[int], repeat: int, overrides: list[str]) -> dict:
    import numba

    out = {"scenario": "planar-ucdr", "sample": SAMPLE, "seed": SEED, "overrides": overrides, "repeat": repeat,
           "numba_threads": numba.get_num_threads(), "cpu_count": os.cpu_count(),
           "sizes": [measure(n, repeat, overrides) for n in runs]}
    out["ok"] = all(s["same_converged"] and s["same_final_error_statistics"] for s in out["sizes"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, nargs="+", default=[4000, 20000], help="sweep sizes (Monte Carlo draws)")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved repeats per size (medians)")
    ap.add_argument("--quick", action="store_true", help="a tiny size (60 runs of 4 s, 1 repeat): the unit test")
    args = ap.parse_args(argv)
    if args.quick:
        report = run([60], 1, ["simulation.t_final=4"])
    else:
        report = run(args.runs, args.repeat, [])
    print(json.dumps(report, indent=2, allow_nan=False))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
