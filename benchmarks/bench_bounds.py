"""Benchmark of ``idapbc bounds`` on every name ``idapbc list`` shows: seconds, work, guaranteed vs sampled range.

Prints one JSON object: ``{"rows": [...]}``, one row per (name, leg, input) with ``seconds`` (the bounds of the
whole name: design, certificate, invariant set, enclosures, sample), ``work`` (box evaluations), ``guaranteed``,
``sampled``, ``ratio`` (guaranteed width / sampled width), or ``not_applicable`` with the one-line reason.

    .venv/bin/python benchmarks/bench_bounds.py [--jobs 2] [NAME ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def one(name: str) -> list[dict[str, Any]]:
    from idapbc.errors import IdapbcError
    from idapbc.scenarios import bounds_study, run_target

    start = time.perf_counter()
    try:
        res = bounds_study(run_target(name, None), simulate=False)
    except IdapbcError as exc:
        return [{"name": name, "not_applicable": str(exc).splitlines()[0], "seconds": time.perf_counter() - start}]
    seconds = time.perf_counter() - start
    rows = []
    for leg in res["legs"]:
        for inp in leg["inputs"]:
            rows.append({"name": name, "leg": leg["name"], "input": inp["name"], "seconds": round(seconds, 2),
                         "work": leg["evaluations"], "guaranteed": inp["guaranteed"], "direct": inp["direct"],
                         "chain": inp["chain"], "route": inp["route"], "sampled": inp["sampled"],
                         "ratio": None if inp["ratio"] is None else round(inp["ratio"], 3), "ok": res["ok"]})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    from idapbc.model import list_models, list_ph_models
    from idapbc.scenarios import list_scenarios

    names = args.names or sorted(set(list_scenarios()) | set(list_models()) | set(list_ph_models()))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(one, names))
    rows = [r for rs in results for r in rs]
    print(json.dumps({"rows": rows}, indent=1, allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
