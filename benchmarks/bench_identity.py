"""Identity oracle of the compiled loop: every built-in scenario's numbers, bit for bit, in one JSON file.

For each built-in scenario (``idapbc list``) it records

* ``run``: ``Scenario.run()`` (the compiled loop, or the legs of ``simulation.legs``): every metric (as the exact
  hex of each float), the run statistics that are deterministic (``rhs_evaluations``, ``steps``) and a SHA-256 of
  each trajectory array (``t, q, p, u, u_unsat, Hd, lengths, z, monitors``, their bytes);
* ``batch_lanes`` / ``batch_scalar``: :func:`idapbc.simulate` (a batch) of ``scenario.native`` from ``q0`` and
  ``LANES + 3`` seeded perturbations of it (a full lane group and a partial one), with ``IDAPBC_BATCH_LANES`` on
  and off: every column of :data:`idapbc.sim._native.METRICS` (hex) and a hash of the kept states;
* ``batch_plant``: the same in lanes with the plant's parameters perturbed (the general right-hand side);
* ``batch_options``: one batch with the scenario's own ``[simulation]`` options (held input, noise, box, ...);
* ``export_c``: a hash of each file of ``idapbc export --lang c`` (or the error's type when the scenario does
  not export).

A step that raises records the exception's type and message instead (the message must stay the same too).
Run it once per ``IDAPBC_VECTOR_MATH`` setting of interest; ``--compare OLD.json`` prints every difference
between OLD and this run (exit 1 when any, 0 when identical).  Run against another checkout with
``PYTHONPATH=<checkout>/src``; ``--fresh-cache`` uses an empty ``IDAPBC_CACHE_DIR`` (generated modules and their
object code built again, not loaded).

    python benchmarks/bench_identity.py [--out FILE.json] [--compare OLD.json] [--only a,b] [--fresh-cache]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

_ARRAYS = ("t", "q", "p", "u", "u_unsat", "Hd", "lengths", "z", "monitors")
_STATS = ("rhs_evaluations", "steps")
_VOLATILE = {"timings"}  # wall-clock times: not part of the identity
BATCH_T = 5.0  # horizon of the batches (s)
BATCH_KEEP = 7  # kept states per batch run


def exact(value: Any) -> Any:
    """``value`` with every float as its exact hex (nested lists and dicts kept); non-numbers as text."""
    if isinstance(value, dict):
        return {str(k): exact(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [exact(v) for v in value]
    if isinstance(value, np.ndarray):
        return exact(value.tolist())
    if isinstance(value, (bool, np.bool_)) or value is None or isinstance(value, str):
        return value if not isinstance(value, np.bool_) else bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value).hex()
    return repr(value)


def digest(array: Any) -> str:
    """SHA-256 of an array's dtype, shape and bytes (``None`` and non-arrays by their repr)."""
    if array is None:
        return "None"
    try:
        a = np.ascontiguousarray(np.asarray(array))
    except Exception as exc:  # noqa: BLE001 - a lazy output that fails: its failure is the record
        return f"error {type(exc).__name__}: {exc}"
    if a.dtype == object:
        return "object " + hashlib.sha256(repr(a.tolist()).encode()).hexdigest()
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def guarded(step: Any) -> Any:
    """``step()``, or ``{"error": "Type: message"}`` when it raises."""
    try:
        return step()
    except Exception as exc:  # noqa: BLE001 - the oracle records every outcome, failures included
        return {"error": f"{type(exc).__name__}: {exc}"}


def record_run(sc: Any) -> dict[str, Any]:
    traj = sc.run()
    metrics = {k: v for k, v in traj.metrics.items() if k not in _VOLATILE}
    return {"metrics": exact(metrics), "stats": {k: traj.stats.get(k) for k in _STATS if k in traj.stats},
            "arrays": {name: digest(getattr(traj, name, None)) for name in _ARRAYS}}


def _start(sc: Any, rng: np.random.Generator) -> np.ndarray:
    from idapbc.sim import _kernel

    q0 = np.asarray(sc.config["simulation"]["q0"], dtype=float)
    B = _kernel.LANES + 3
    scale = 0.02 * np.maximum(np.abs(q0), 0.1)
    return q0 + np.vstack([np.zeros(q0.size), rng.standard_normal((B - 1, q0.size)) * scale])


def record_batch(sc: Any, lanes: bool, plant: bool = False, options: bool = False) -> dict[str, Any]:
    from idapbc import SimOptions, simulate

    rng = np.random.default_rng(24)
    q0 = _start(sc, rng)
    p0 = np.asarray(sc.config["simulation"].get("p0", [0.0] * q0.shape[1]), dtype=float)
    p0 = np.tile(p0, (q0.shape[0], 1))
    loop = sc.native
    kw: dict[str, Any] = {}
    if plant:
        model = loop.model
        values = dict(zip(model.params, np.asarray(model.param_values(), dtype=float).tolist(), strict=True))
        factors = 1.0 + 0.03 * rng.uniform(-1.0, 1.0, (q0.shape[0], len(values)))
        kw["plant_params"] = [{k: v * f for (k, v), f in zip(values.items(), row, strict=True)} for row in factors]
    if options:  # the scenario's [simulation] options, on the compiled backend whatever its integrator
        opts = sc.sim_options.replace(backend="compiled", keep=BATCH_KEEP)
        t1 = min(float(sc.config["simulation"].get("t_final", 20.0)), BATCH_T)
    else:
        opts, t1 = SimOptions(keep=BATCH_KEEP), BATCH_T
    old = os.environ.get("IDAPBC_BATCH_LANES")
    os.environ["IDAPBC_BATCH_LANES"] = "1" if lanes else "0"
    try:
        res = simulate(loop, np.concatenate([q0, p0], axis=1), t1, options=opts, **kw)
    finally:
        if old is None:
            os.environ.pop("IDAPBC_BATCH_LANES", None)
        else:
            os.environ["IDAPBC_BATCH_LANES"] = old
    return {"metrics": {k: exact(np.asarray(v)) for k, v in sorted(res.metrics.items())},
            "converged": np.asarray(res.converged).tolist(), "trajectories": digest(res.trajectories)}


def record_export(sc: Any) -> dict[str, Any]:
    from idapbc.interop import export_c

    with tempfile.TemporaryDirectory() as tmp:
        info = export_c(sc, tmp)
        return {Path(f).name: hashlib.sha256(Path(f).read_bytes()).hexdigest() for f in info["files"]}


def record(name: str) -> dict[str, Any]:
    from idapbc.scenarios import load_scenario

    sc = load_scenario(name)
    out: dict[str, Any] = {"run": guarded(lambda: record_run(sc))}
    if getattr(sc, "integrator", None) == "numba" and "q0" in sc.config.get("simulation", {}):
        out["batch_lanes"] = guarded(lambda: record_batch(sc, True))
        out["batch_scalar"] = guarded(lambda: record_batch(sc, False))
        out["batch_plant"] = guarded(lambda: record_batch(sc, True, plant=True))
        out["batch_options"] = guarded(lambda: record_batch(sc, True, options=True))
    out["export_c"] = guarded(lambda: record_export(sc))
    return out


def differences(old: Any, new: Any, path: str = "") -> list[str]:
    """Every place where ``old`` and ``new`` differ, as ``path: old -> new`` lines."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            if k not in new:
                out.append(f"{path}/{k}: only in the old file")
            elif k not in old:
                out.append(f"{path}/{k}: only in the new file")
            else:
                out += differences(old[k], new[k], f"{path}/{k}")
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for i, (a, b) in enumerate(zip(old, new, strict=True)) for d in differences(a, b, f"{path}[{i}]")]
    return [] if old == new else [f"{path}: {old!r} -> {new!r}"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the record to this JSON file")
    ap.add_argument("--compare", help="a record of an earlier run: print every difference, exit 1 when any")
    ap.add_argument("--only", help="comma-separated scenario names (default: every built-in)")
    ap.add_argument("--fresh-cache", action="store_true", help="an empty IDAPBC_CACHE_DIR for this run")
    args = ap.parse_args(argv)
    tmp = None
    if args.fresh_cache:
        tmp = tempfile.TemporaryDirectory(prefix="idapbc-identity-")
        os.environ["IDAPBC_CACHE_DIR"] = tmp.name
    import idapbc
    from idapbc.scenarios import list_scenarios

    names = sorted(list_scenarios()) if not args.only else [s.strip() for s in args.only.split(",") if s.strip()]
    start = time.perf_counter()
    report: dict[str, Any] = {
        "meta": {"idapbc": str(Path(idapbc.__file__).resolve().parent),
                 "vector_math": os.environ.get("IDAPBC_VECTOR_MATH", "auto"),
                 "backend": os.environ.get("IDAPBC_NATIVE_BACKEND", "llvm")},
        "scenarios": {}}
    for name in names:
        t0 = time.perf_counter()
        report["scenarios"][name] = record(name)
        print(f"{name:28s} {time.perf_counter() - t0:7.1f} s", file=sys.stderr, flush=True)
    report["meta"]["wall_s"] = round(time.perf_counter() - start, 1)
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    if tmp is not None:
        tmp.cleanup()
    if not args.compare:
        if not args.out:
            print(json.dumps(report, indent=1, sort_keys=True))
        return 0
    old = json.loads(Path(args.compare).read_text())
    if old["meta"].get("vector_math") != report["meta"]["vector_math"]:
        print(f"note: IDAPBC_VECTOR_MATH was {old['meta'].get('vector_math')} in {args.compare}, "
              f"{report['meta']['vector_math']} now", file=sys.stderr)
    olds = old["scenarios"] if not args.only else {k: v for k, v in old["scenarios"].items() if k in names}
    diffs = differences(olds, report["scenarios"])
    for line in diffs:
        print(line)
    print(f"{len(diffs)} differences over {len(names)} scenarios", file=sys.stderr)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
