"""Cold start of ``idapbc run planar-ucdr --out DIR`` (make demo's study) after an install: when the first result
(the design and its certificate) and the closed loop appear on stdout, and when the run ends.

"Cold" = an empty numba cache (NUMBA_CACHE_DIR) and an empty idapbc cache (IDAPBC_CACHE_DIR), so the kernel,
the generated module and the certificate are all made anew.  Two ways, alternated in the same session, each
``--repeat`` times:

* ``background``: the default: the single-run kernel compiles in worker processes on the other cores while the
  process designs and certifies (``idapbc.sim.start_kernel_warmup``);
* ``in-process`` (the baseline): ``IDAPBC_WARMUP_JOBS=1``, the kernel compiles in the process at its first use
  (what ``make demo`` did before, minus its separate ``idapbc warmup`` step).

``--pip`` also times a cold ``pip install -e .`` into a new virtual environment (no pip cache), the part of a cold
``make demo`` before the run.  Prints JSON: seconds to the first result, to the closed loop and to the end, per
way (medians), and their ratios.

    python benchmarks/bench_cold_start.py [--repeat 1] [--pip] [--scenario planar-ucdr]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed_run(scenario: str, way: str) -> dict[str, float]:
    """One cold run: seconds from the start to the certificate line, the 'closed loop:' line and the exit."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/numba", IDAPBC_CACHE_DIR=f"{tmp}/idapbc", MPLBACKEND="Agg")
        if way == "in-process":
            env["IDAPBC_WARMUP_JOBS"] = "1"
        else:
            env.pop("IDAPBC_WARMUP_JOBS", None)
        cmd = [sys.executable, "-u", "-m", "idapbc", "run", scenario, "--out", f"{tmp}/out"]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
        marks: dict[str, float] = {}
        assert proc.stdout is not None
        for line in proc.stdout:
            now = time.perf_counter() - start
            if line.startswith("certificate") and "certificate_s" not in marks:
                marks["certificate_s"] = now
            if line.startswith("closed loop:"):
                marks["closed_loop_s"] = now
        rc = proc.wait()
        marks["end_s"] = time.perf_counter() - start
        if rc != 0 or len(marks) != 3:
            raise SystemExit(f"{way}: idapbc run {scenario} exited {rc} with marks {marks}")
        return marks


def cold_pip() -> float:
    """Seconds of a cold ``python -m venv`` + ``pip install -e .`` (no pip cache), as make demo does."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "venv", f"{tmp}/v"], check=True)
        subprocess.run([f"{tmp}/v/bin/python", "-m", "pip", "install", "-q", "--no-cache-dir", "-e", str(ROOT)],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="cold runs per way (alternated)")
    ap.add_argument("--pip", action="store_true", help="also time a cold pip install into a new venv")
    ap.add_argument("--scenario", default="planar-ucdr")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    runs: dict[str, list[dict[str, float]]] = {"background": [], "in-process": []}
    for _ in range(args.repeat):
        for way in runs:
            runs[way].append(timed_run(args.scenario, way))
    med = {way: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for way, rs in runs.items()}
    out = {"scenario": args.scenario, "cores": len(os.sched_getaffinity(0)), "load_average": os.getloadavg()[0],
           "repeat": args.repeat, "median": med,
           "ratio_in_process_over_background": {k: med["in-process"][k] / med["background"][k] for k in med["background"]}}
    if args.pip:
        out["pip_install_s"] = pip = cold_pip()
        out["cold_make_demo_estimate_s"] = {k: pip + v for k, v in med["background"].items()}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
