"""Benchmark of ``idapbc bounds`` on every name ``idapbc list`` shows: seconds, CPU seconds, work, guaranteed vs sampled.

One row per (name, leg, input): ``seconds`` (wall) and ``cpu_seconds`` of the whole name (design, certificate,
invariant set, enclosures, sample; the process and its branch-and-bound worker processes, ``IDAPBC_WORKERS``;
the machine may be loaded by others, so the CPU seconds and the work are the numbers to compare; ``load`` is the
1-minute load average when the name started), ``work`` (box evaluations: deterministic), ``proved``, ``guaranteed``, ``sampled`` (a dense
seeded sample of the same set, with each input's extreme momentum direction), ``attained`` (the branch and bound's
values at points of the set), ``ratio`` (guaranteed width / sampled width), or ``not_applicable`` with the
one-line reason.  Prints a text table, then (``--json``) one JSON object ``{"rows": [...]}``.

    .venv/bin/python benchmarks/bench_bounds.py [--jobs 1] [--json] [NAME ...]

``--jobs`` names at once (default 1: each name's wall time is its own, on both cores).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def one(name: str) -> list[dict[str, Any]]:
    from idapbc.errors import IdapbcError
    from idapbc.scenarios import bounds_study, run_target

    def cpu_now() -> float:
        ch = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + ch.ru_utime + ch.ru_stime

    load = round(os.getloadavg()[0], 1)
    start, cpu = time.perf_counter(), cpu_now()
    try:
        res = bounds_study(run_target(name, None), simulate=False)
    except IdapbcError as exc:
        return [
            {
                "name": name,
                "not_applicable": str(exc).splitlines()[0],
                "seconds": round(time.perf_counter() - start, 2),
                "cpu_seconds": round(cpu_now() - cpu, 2),
                "load": load,
            }
        ]
    seconds, cpu_s = time.perf_counter() - start, cpu_now() - cpu
    rows = []
    for leg in res["legs"]:
        for inp in leg["inputs"]:
            rows.append(
                {
                    "name": name,
                    "leg": leg["name"],
                    "input": inp["name"],
                    "seconds": round(seconds, 2),
                    "cpu_seconds": round(cpu_s, 2),
                    "load": load,
                    "work": leg["evaluations"],
                    "proved": res["proved"],
                    "guaranteed": inp["guaranteed"],
                    "direct": inp["direct"],
                    "chain": inp["chain"],
                    "route": inp["route"],
                    "sampled": inp["sampled"],
                    "attained": inp.get("attained"),
                    "ratio": None if inp["ratio"] is None else round(inp["ratio"], 3),
                    "ok": res["ok"],
                }
            )
    return rows


def _fmt(r: list[float | None] | None) -> str:
    if r is None:
        return "-"
    return "[" + ", ".join("?" if v is None else f"{v:.4g}" for v in r) + "]"


def table(rows: list[dict[str, Any]]) -> str:
    head = f"{'name':28s} {'input':6s} {'s':>6s} {'cpu s':>6s} {'load':>5s} {'boxes':>8s} {'proved':6s} {'guaranteed':>22s} {'sampled':>22s} {'ratio':>6s}"
    lines = [head, "-" * len(head)]
    for r in rows:
        if "not_applicable" in r:
            lines.append(
                f"{r['name']:28s} {'':6s} {r['seconds']:6.1f} {r['cpu_seconds']:6.1f} {r['load']:5.1f} "
                f"not applicable: {r['not_applicable']}"
            )
            continue
        name = r["name"] if r["leg"] == r["name"] else r["leg"]
        lines.append(
            f"{name[:28]:28s} {r['input'][:6]:6s} {r['seconds']:6.1f} {r['cpu_seconds']:6.1f} {r['load']:5.1f} {r['work']:8d} "
            f"{'yes' if r['proved'] else 'no':6s} {_fmt(r['guaranteed']):>22s} {_fmt(r['sampled']):>22s} "
            f"{'-' if r['ratio'] is None else format(r['ratio'], '.2f'):>6s}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="also print the rows as one JSON object (after the table)")
    args = ap.parse_args(argv)
    from idapbc.model import list_models, list_ph_models
    from idapbc.scenarios import list_scenarios

    names = args.names or sorted(set(list_scenarios()) | set(list_models()) | set(list_ph_models()))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(one, names))
    rows = [r for rs in results for r in rs]
    print(table(rows), flush=True)
    if args.json:
        print(json.dumps({"rows": rows}, indent=1, allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
