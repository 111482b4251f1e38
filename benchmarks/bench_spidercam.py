"""Where the time of a large robot goes: model, design, certificate, code generation, backend, kernel, run.

Issue 15 item 5 (spidercam design + certificate + compile under 1 s warm, under 3 s cold; ``idapbc run
spidercam`` under 1.5 s warm, end to end) and issue 10 (cold compile = compile_design + native loop <= 0.5 s,
cached <= 0.05 s).  Each figure is measured in a fresh process: "cold" with a fresh cache directory
(``IDAPBC_CACHE_DIR``: generated code, machine code and proved certificates), "warm" again with the same one.  The
numba kernel (compiled once per installation, ``idapbc warmup``) is loaded first and timed on its own.  With
``--baseline SRC`` the same children run against another checkout's ``src`` in the same run and the ratios are
printed beside (absolute times on a shared machine are noisy; the ratios are not); the warm ``idapbc run`` and
``idapbc run --out DIR`` (trajectory, report and six plots; no target of its own) alternate between the checkouts.

    python benchmarks/bench_spidercam.py [--json] [--scenario spidercam] [--baseline /path/to/other/src] [--cli N]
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

SRC = str(Path(__file__).resolve().parents[1] / "src")

CHILD = r"""
import json, sys, time
clock = time.perf_counter
t0 = clock()
import idapbc.cli._main  # what the command line imports before it does anything
from idapbc.scenarios import load_scenario
t1 = clock()
from idapbc.sim import _native
_native._entries()
t2 = clock()
from idapbc.numeric import _codegen, _program

acc = {"cse": 0.0, "print": 0.0, "generate": 0.0, "backend": 0.0}

def timed(owner, name, key):
    fn = getattr(owner, name)
    def wrapper(*a, **k):
        s = clock()
        try:
            return fn(*a, **k)
        finally:
            acc[key] += clock() - s
    setattr(owner, name, wrapper)

timed(_program, "_cse", "cse")
timed(_program.Printer, "doprint", "print")
timed(_codegen, "generate_source", "generate")
timed(_native, "_compiled_functions", "backend")
sc = load_scenario(sys.argv[1])
st = {"imports_s": t1 - t0, "kernel_load_s": t2 - t1}
for stage, attr in (("model_s", "model"), ("design_s", "design"), ("certificate_s", "certificate"),
                    ("compile_design_s", "compiled"), ("controller_s", "controller"), ("native_loop_s", "native")):
    s = clock()
    getattr(sc, attr)
    st[stage] = clock() - s
st["codegen_cse_s"] = acc["cse"]
st["printing_s"] = acc["print"]
st["codegen_other_s"] = acc["generate"] - acc["cse"] - acc["print"]
st["backend_compile_s"] = acc["backend"]
st["native_other_s"] = st["native_loop_s"] - acc["generate"] - acc["backend"]
s = clock()
sc.run()
st["first_run_s"] = clock() - s
st["design_certificate_compile_s"] = sum(st[k] for k in ("model_s", "design_s", "certificate_s", "compile_design_s",
                                                         "controller_s", "native_loop_s"))
st["issue10_compile_s"] = st["compile_design_s"] + st["controller_s"] + st["native_loop_s"]
st["backend"] = sc.native.backend
st["certificate_cached"] = bool(getattr(sc.certificate, "cached", False))
print(json.dumps(st))
"""


# A normal installation keeps Python's bytecode (__pycache__, git-ignored); a shell with PYTHONDONTWRITEBYTECODE set
# (as on the machines this project is developed on) recompiles idapbc's ~100 modules in every process, about 0.2 s.
# The children write and use it, as a user's processes do, unless --no-bytecode-cache is given.
_BYTECODE = {"cache": True}


def _env(src: str, cache: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=src, IDAPBC_CACHE_DIR=cache, MPLBACKEND="Agg")
    if _BYTECODE["cache"]:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _stages(src: str, name: str, cache: str) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, name], capture_output=True, text=True, env=_env(src, cache), check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _cli_once(src: str, name: str, cache: str, out: str | None = None) -> float:
    """Wall time of ``idapbc run NAME`` (``--out DIR``: with the trajectory, report and plots) in a fresh process:
    imports included."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "idapbc", "run", name, *(["--out", out] if out else [])], capture_output=True,
                   env=_env(src, cache), check=False)
    return time.perf_counter() - start


def measure(srcs: dict[str, str], name: str, cli: int) -> dict:
    """Cold and warm stages of each checkout (its own fresh cache), then the warm command lines of all of them
    interleaved (this, baseline, this, ...: the same load of a shared machine on each) and their medians."""
    with tempfile.TemporaryDirectory() as tmp:
        caches = {k: str(Path(tmp) / k) for k in srcs}
        rows = {k: {"cold": _stages(src, name, caches[k]), "warm": _stages(src, name, caches[k])} for k, src in srcs.items()}
        for key, out in (("cli_run_warm_s", False), ("cli_run_out_warm_s", True)):
            times: dict[str, list[float]] = {k: [] for k in srcs}
            for _ in range(cli):
                for k, src in srcs.items():
                    times[k].append(_cli_once(src, name, caches[k], str(Path(tmp) / f"out-{k}") if out else None))
            for k in srcs:
                if times[k]:
                    rows[k][key] = statistics.median(times[k])
    return rows


TARGETS = {"warm design_certificate_compile_s": 1.0, "cold design_certificate_compile_s": 3.0, "cli_run_warm_s": 1.5,
           "cold issue10_compile_s": 0.5, "warm issue10_compile_s": 0.05,
           "cli_run_out_warm_s": None}  # run --out (six plots): reported beside, no target of its own


def _figure(row: dict, key: str) -> float | None:
    if " " in key:
        kind, k = key.split(" ")
        return row.get(kind, {}).get(k)
    return row.get(key)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--scenario", default="spidercam")
    ap.add_argument("--baseline", default="", help="another checkout's src directory, measured in the same run")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="children inherit PYTHONDONTWRITEBYTECODE (every process compiles idapbc's sources again)")
    ap.add_argument("--cli", type=int, default=3, help="repeats of the warm 'idapbc run' and 'idapbc run --out', interleaved with the baseline's (0: skip)")
    args = ap.parse_args(argv)
    _BYTECODE["cache"] = not args.no_bytecode_cache
    runs = measure({"this": SRC, **({"baseline": args.baseline} if args.baseline else {})}, args.scenario, args.cli)
    table = {}
    for key, target in TARGETS.items():
        value = _figure(runs["this"], key)
        if value is None:
            continue
        entry = {"value": value, "target": target, "ok": target is None or value <= target}
        if "baseline" in runs:
            base = _figure(runs["baseline"], key)
            entry["baseline"] = base
            entry["speedup"] = base / value if base and value else None
        table[key] = entry
    summary = {"scenario": args.scenario, "src": SRC, "baseline_src": args.baseline or None, "targets": table, "stages": runs}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    stages = [k for k in runs["this"]["cold"] if k.endswith("_s")]
    head = f"{'stage':32s} {'cold':>8s} {'warm':>8s}" + (f" {'base cold':>10s} {'base warm':>10s}" if "baseline" in runs else "")
    print(head)
    for k in stages:
        line = f"{k:32s} {runs['this']['cold'][k]:8.3f} {runs['this']['warm'][k]:8.3f}"
        if "baseline" in runs:
            line += f" {runs['baseline']['cold'].get(k, float('nan')):10.3f} {runs['baseline']['warm'].get(k, float('nan')):10.3f}"
        print(line)
    for key, e in table.items():
        extra = f"  baseline {e['baseline']:.3f} s, {e['speedup']:.1f}x" if e.get("baseline") else ""
        goal = "no target" if e["target"] is None else f"target {e['target']:.2f} s  {'ok' if e['ok'] else 'MISSED'}"
        print(f"{key:40s} {e['value']:7.3f} s  {goal}{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
