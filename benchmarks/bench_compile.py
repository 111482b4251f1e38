"""Compile and run cost of the native closed loop (issue: controllers as programs).

Prints, for the built-in scenarios: the cold compile (fresh cache directory: controller program -> generated
module -> machine code, plus the first run), the cached compile in a fresh process (the kernel, compiled once
per installation, is loaded before the clock starts; its load time is printed too), and the 20 s planar run
time (kernel only, median of repeats).  Run it against another checkout with ``PYTHONPATH=<checkout>/src``
to compare (the figures are printed in one format).

    python benchmarks/bench_compile.py [--json] [--only spidercam,planar-ucdr] [--repeat 3] [--baseline SRC]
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
from idapbc.sim import _kernel, _native
t0 = time.perf_counter()
_native._entries()  # the kernel (compiled once per installation) loaded first: not part of a model's compile
getattr(_kernel, "ready_all", lambda: 0)()  # every kernel function (an older checkout loads them at import)
kernel = time.perf_counter() - t0
name = sys.argv[1]
sc = idapbc.load_scenario(name)
_ = sc.compiled
start = time.perf_counter()
loop = sc.native
print(json.dumps({"compile_s": time.perf_counter() - start, "backend": getattr(loop, "backend", "?"), "kernel_s": kernel}))
"""


def _child(name: str, cache: str, src: str | None = None) -> dict:
    env = dict(os.environ, IDAPBC_CACHE_DIR=cache)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if src is not None:
        env["PYTHONPATH"] = src
    out = subprocess.run([sys.executable, "-c", CHILD, name], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _row(name: str, src: str | None, repeat: int = 1) -> dict:
    """Cold (a fresh cache directory) and cached compile of one scenario: the least of ``repeat`` fresh caches (the
    machine's speed drifts; the least time is the compile's own cost), and every cold time measured."""
    colds, cached = [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as cache:
            try:
                cold = _child(name, cache, src)
                warm = _child(name, cache, src)
            except subprocess.CalledProcessError as exc:
                return {"error": exc.stderr.strip().splitlines()[-1] if exc.stderr else str(exc)}
        colds.append(cold["compile_s"])
        cached.append(warm["compile_s"])
    return {"cold_s": min(colds), "cached_s": min(cached), "backend": cold["backend"], "kernel_load_s": warm["kernel_s"],
            "cold_all_s": colds, "cached_all_s": cached}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", default="")
    ap.add_argument("--baseline", default="", help="another checkout's src directory, measured alternately")
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches per scenario and checkout (the least time "
                    "is kept; the median over the catalog of every single time is printed too)")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be positive")
    import idapbc

    names = [n for n, kind in idapbc.list_scenarios().items()]
    names = [n for n in names if n not in ("maglev", "mems-switch", "food-chain")]  # port-Hamiltonian: no native loop
    if args.only:
        names = [n for n in names if n in args.only.split(",")]
    rows, base = {}, {}
    for name in names:
        rows[name] = _row(name, None, args.repeat)
        if args.baseline:
            base[name] = _row(name, args.baseline, args.repeat)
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
    base_colds = [r["cold_s"] for r in base.values() if "cold_s" in r]
    every = [t for r in rows.values() for t in r.get("cold_all_s", [])]
    summary = {"scenarios": rows, "median_cold_s": statistics.median(colds) if colds else None, "repeat": args.repeat,
               "median_cold_every_s": statistics.median(every) if every else None,
               "baseline": ({"src": args.baseline, "scenarios": base, "median_cold_s": statistics.median(base_colds),
                             "ratio_median_cold": statistics.median(base_colds) / statistics.median(colds)}
                            if base_colds and colds else None),
               "planar_20s_run_ms": 1e3 * statistics.median(times), "planar_20s_kernel_ms": 1e3 * statistics.median(kernel),
               "idapbc": idapbc.__file__}
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    for name, r in rows.items():
        if "error" in r:
            print(f"{name:24s} error: {r['error']}")
        else:
            b = base.get(name, {})
            extra = (f"   baseline cold {b['cold_s']:7.3f} s ({b['cold_s'] / r['cold_s']:.1f}x)  cached {b['cached_s']:6.3f} s"
                     if "cold_s" in b else "")
            print(f"{name:24s} cold {r['cold_s']:7.3f} s   cached {r['cached_s']:7.3f} s   ({r['backend']}){extra}")
    print(f"median cold compile over {len(colds)} scenarios: {summary['median_cold_s']:.3f} s"
          + (f" (least of {args.repeat} fresh caches each; median of all {len(every)} single times "
             f"{summary['median_cold_every_s']:.3f} s)" if args.repeat > 1 else ""))
    if summary["baseline"]:
        print(f"baseline median cold compile: {summary['baseline']['median_cold_s']:.3f} s "
              f"(ratio {summary['baseline']['ratio_median_cold']:.2f}x)")
    print(f"planar-ucdr 20 s: run() {summary['planar_20s_run_ms']:.3f} ms, kernel {summary['planar_20s_kernel_ms']:.3f} ms")


if __name__ == "__main__":
    main()
