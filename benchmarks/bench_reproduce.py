"""Benchmark: ``idapbc reproduce`` end to end, per study and in total (issue 26, "Speed").

Prints one JSON object: ``jobs`` (worker processes), ``total_seconds`` (wall time of ``run_studies`` plus the
report), ``cpu_seconds`` (user + system time of this process and its workers: the work done, steadier than wall
time on a shared machine), ``load_average`` (1 min, at the start and at the end: was the machine idle?), and
``studies``: per figure its ``seconds`` (wall time of the study in its worker, its overlays included) and
``verdict``; ``slowest`` lists the five slowest.

With ``--compare-serial`` it also runs the same studies with ``jobs=1`` and exits 1 unless every verdict, reason,
check and metric is identical (the parallel run must not change a result).

Run: ``.venv/bin/python benchmarks/bench_reproduce.py [--only 7.2,7.30] [--jobs N] [--no-animations]
[--compare-serial] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _cpu() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _run(only: list[str] | None, out: Path, jobs: int | None, animations: bool) -> tuple[list[Any], float, float]:
    from idapbc.reproduce import run_studies, select_studies, write_report

    cpu0, start = _cpu(), time.perf_counter()
    results = run_studies(select_studies(only), out, animations=animations, progress=True, jobs=jobs)
    total = time.perf_counter() - start
    write_report(results, out / "report.html", total_seconds=total)
    return results, time.perf_counter() - start, _cpu() - cpu0


def _signature(results: list[Any]) -> list[dict[str, Any]]:
    """What must not depend on the number of workers: verdicts, reasons, checks, metrics, overlays."""
    keep = ("figure", "verdict", "reason", "checks", "metrics", "expectations", "overlays", "parameters")
    return [{k: v for k, v in r.to_dict().items() if k in keep} for r in results]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", metavar="7.2,7.30", help="only these figures (comma-separated)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: the cores available)")
    ap.add_argument("--no-animations", action="store_true", help="no animations of the cable-robot studies")
    ap.add_argument("--compare-serial", action="store_true", help="also run with jobs=1 and require identical results")
    ap.add_argument("--out", metavar="DIR", help="report directory (default: a temporary one)")
    args = ap.parse_args(argv)
    from idapbc.reproduce._run import default_jobs

    only = [f for part in (args.only or []) for f in part.split(",") if f] or None
    jobs = args.jobs or default_jobs()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "parallel"
        results, total, cpu = _run(only, out, jobs, not args.no_animations)
        report: dict[str, Any] = {
            "jobs": jobs, "cores": os.cpu_count(), "total_seconds": round(total, 2), "cpu_seconds": round(cpu, 2),
            "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "studies": {r.study.figure: {"seconds": round(r.seconds, 2), "verdict": r.verdict} for r in results},
            "slowest": [r.study.figure for r in sorted(results, key=lambda r: -r.seconds)[:5]],
        }
        code = 0
        if args.compare_serial:
            serial, s_total, s_cpu = _run(only, Path(tmp) / "serial", 1, not args.no_animations)
            same = _signature(serial) == _signature(results)
            report["serial"] = {"total_seconds": round(s_total, 2), "cpu_seconds": round(s_cpu, 2), "identical": same}
            code = 0 if same else 1
    print(json.dumps(report, indent=1))
    return code


if __name__ == "__main__":
    sys.exit(main())
