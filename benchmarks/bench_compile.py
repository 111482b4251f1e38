"""Compile and run cost of the native closed loop (issue: controllers as programs).

Prints, for the built-in scenarios: the cold compile (fresh cache directory: controller program -> generated
module -> machine code, plus the first run), the cached compile in a fresh process (the kernel, compiled once
per installation, is loaded before the clock starts; its load time is printed too), and the 20 s planar run
time (kernel only, median of repeats).  Run it against another checkout with ``PYTHONPATH=<checkout>/src``
to compare (the figures are printed in one format).

    python benchmarks/bench_compile.py [--json] [--only spidercam,planar-ucdr]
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

CHILD = r"""
import json, sys, time
import idapbc
from idapbc.sim import _native
t0 = time.perf_counter()
_native._entries()  # the kernel (compiled once per installation) loaded first: not part of a model's compile
kernel = time.perf_counter() - t0
name = sys.argv[1]
sc = idapbc.load_scenario(name)
_ = sc.compiled
start = time.perf_counter()
loop = sc.native
print(json.dumps({"compile_s": time.perf_counter() - start, "backend": getattr(loop, "backend", "?"), "kernel_s": kernel}))
"""


def _child(name: str, cache: str) -> dict:
    env = dict(os.environ, IDAPBC_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", CHILD, name], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", default="")
    args = ap.parse_args()
    import idapbc

    names = [n for n, kind in idapbc.list_scenarios().items()]
    names = [n for n in names if n not in ("maglev", "mems-switch", "food-chain")]  # port-Hamiltonian: no native loop
    if args.only:
        names = [n for n in names if n in args.only.split(",")]
    rows = {}
    for name in names:
        with tempfile.TemporaryDirectory() as cache:
            try:
                cold = _child(name, cache)
                warm = _child(name, cache)
            except subprocess.CalledProcessError as exc:
                rows[name] = {"error": exc.stderr.strip().splitlines()[-1] if exc.stderr else str(exc)}
                continue
        rows[name] = {"cold_s": cold["compile_s"], "cached_s": warm["compile_s"], "backend": cold["backend"],
                      "kernel_load_s": warm["kernel_s"]}
    sc = idapbc.load_scenario("planar-ucdr")
    loop = sc.native
    times = []
    for _ in range(30):
        start = time.perf_counter()
        tr = loop.run([4.0, -2.0, 0.0], None, 20.0)
        times.append(time.perf_counter() - start)
    kernel = [tr.stats["integration_s"]]
    for _ in range(30):
        kernel.append(loop.run([4.0, -2.0, 0.0], None, 20.0).stats["integration_s"])
    colds = [r["cold_s"] for r in rows.values() if "cold_s" in r]
    summary = {"scenarios": rows, "median_cold_s": statistics.median(colds) if colds else None,
               "planar_20s_run_ms": 1e3 * statistics.median(times), "planar_20s_kernel_ms": 1e3 * statistics.median(kernel),
               "idapbc": idapbc.__file__}
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    for name, r in rows.items():
        if "error" in r:
            print(f"{name:24s} error: {r['error']}")
        else:
            print(f"{name:24s} cold {r['cold_s']:7.3f} s   cached {r['cached_s']:7.3f} s   ({r['backend']})")
    print(f"median cold compile over {len(colds)} scenarios: {summary['median_cold_s']:.3f} s")
    print(f"planar-ucdr 20 s: run() {summary['planar_20s_run_ms']:.3f} ms, kernel {summary['planar_20s_kernel_ms']:.3f} ms")


if __name__ == "__main__":
    main()
