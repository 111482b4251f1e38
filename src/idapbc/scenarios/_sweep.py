"""Sweeps over scenario keys: grids and Monte Carlo, chunked, in-process or on a Dask cluster.

A sweep is a table of runs; each run assigns values to scenario keys
(``simulation.q0[1]``, ``plant.params.m``, ``design.gains.k3``, ...).  Keys of
initial states and plant parameters are batched on one compiled loop
(a batch of :func:`idapbc.sim.simulate`); any other key changes the scenario
itself (design, bounds, ...) and its runs are grouped under their own
scenario.  Runs are cut into chunks (sized by the sweep, :func:`auto_chunk_size`);
each chunk's table is written to ``OUT/chunks/chunk-NNNNN.<fmt>`` as it
finishes (atomically), so an interrupted sweep resumes from the chunks
already written.  Results do not depend on where chunks run: the Monte Carlo
draws are made once from the seed, and the noise of run ``i`` is seeded by
``(seed, i)``.

Each process compiles the loop of a scenario structure once
(:mod:`idapbc.scenarios._loop_cache`): in process, consecutive chunks run as
one kernel batch; a Dask worker keeps its loops between chunks.  Tables are
columns of NumPy arrays from the kernel's metrics to the encoder.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from idapbc.errors import ScenarioError, check_memory
from idapbc.scenarios._config import register_choice, register_keys
from idapbc.scenarios._loop_cache import compiled_scenario
from idapbc.scenarios._scenario import Scenario, load_scenario
from idapbc.sim import METRICS, STATUS, SimOptions, atomic_write_bytes, json_safe, simulate

__all__ = ["SweepSpec", "auto_chunk_size", "parse_sample", "parse_vary", "run_chunk", "sweep", "sweep_runs", "table_columns"]

register_keys("simulation", {"integrator": "str", "control_rate": "positive", "noise": "vector_or_number",
                             "seed": "seed", "box": "box", "saturate": "bool"})
register_choice("simulation.integrator", "numba")
register_choice("simulation.integrator", "scipy")

_KEY = re.compile(r"^([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\.([A-Za-z_]\w*))?(?:\[(\d+)\])?$")
_NUM = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"


def reject_unbatchable(scenario: Any, verb: str) -> None:
    """What a batch cannot run is refused with the reason, not run otherwise: a port-Hamiltonian scenario (no
    compiled mechanical closed loop; ``idapbc run`` simulates it) and a scenario with ``simulation.legs`` (a batch runs
    one design to one target)."""
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"{getattr(scenario, 'source', scenario)}: idapbc {verb} runs batches of the compiled "
                            "closed loop of a mechanical scenario; this is a port-Hamiltonian scenario: simulate it with "
                            "idapbc run")
    if "legs" in scenario.config.get("simulation", {}):
        raise ScenarioError(f"{scenario.source}: simulation.legs is not supported by idapbc {verb} (a batch runs one "
                            "design to one target); remove simulation.legs from the file, or sweep each leg's target as "
                            "its own scenario")


def _check_key(key: str) -> tuple[str, str, str | None, int | None]:
    m = _KEY.match(key.strip())
    if not m:
        raise ScenarioError(f"sweep key {key!r} is not a scenario key such as simulation.q0[1] or plant.params.m")
    sec, name, sub, idx = m.group(1), m.group(2), m.group(3), m.group(4)
    return sec, name, sub, None if idx is None else int(idx)


def parse_vary(text: str) -> tuple[str, np.ndarray]:
    """``key=start:stop:count`` -> (key, the count values from start to stop)."""
    key, _, rng = text.partition("=")
    m = re.fullmatch(_NUM + ":" + _NUM + r":\s*(\d+)\s*", rng)
    if not key or not m:
        raise ScenarioError(f"--vary {text!r}: expected key=start:stop:count, e.g. simulation.q0[0]=3.5:4.5:11")
    count = int(m.group(3))
    if count < 1:
        raise ScenarioError(f"--vary {text!r}: count must be at least 1")
    if count > MAX_RUNS:
        raise ScenarioError(f"--vary {text!r}: {count:,} points is more than the {MAX_RUNS:,} runs allowed in one sweep")
    start, stop = float(m.group(1)), float(m.group(2))
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise ScenarioError(f"--vary {text!r}: start and stop must be finite numbers")
    _check_key(key)
    return key.strip(), np.linspace(start, stop, count)


def parse_sample(text: str) -> tuple[str, str, float, float]:
    """``key=normal(mu,sigma)`` or ``key=uniform(lo,hi)`` -> (key, law, a, b)."""
    key, _, law = text.partition("=")
    m = re.fullmatch(r"\s*(normal|uniform)\(" + _NUM + "," + _NUM + r"\)\s*", law)
    if not key or not m:
        raise ScenarioError(f"--sample {text!r}: expected key=normal(mu,sigma) or key=uniform(lo,hi)")
    a, b = float(m.group(2)), float(m.group(3))
    if not (np.isfinite(a) and np.isfinite(b)):
        raise ScenarioError(f"--sample {text!r}: the parameters must be finite numbers")
    if m.group(1) == "normal" and b < 0:
        raise ScenarioError(f"--sample {text!r}: sigma must be >= 0")
    if m.group(1) == "uniform" and b < a:
        raise ScenarioError(f"--sample {text!r}: uniform(lo,hi) needs lo <= hi")
    _check_key(key)
    return key.strip(), m.group(1), a, b


def sweep_runs(vary: Sequence[tuple[str, np.ndarray]], sample: Sequence[tuple[str, str, float, float]] = (),
               samples: int = 0, seed: int = 0) -> tuple[list[str], np.ndarray]:
    """The run table: the grid of ``vary`` (cartesian product) times ``samples`` Monte Carlo draws."""
    keys = [k for k, _ in vary] + [s[0] for s in sample]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"a key is given twice in --vary/--sample: {keys}")
    if sample and samples < 1:
        raise ScenarioError("--sample needs --samples N (N >= 1)")
    check_run_count([len(v) for _, v in vary], samples if sample else 1, len(keys))
    # the grid in itertools.product order (the last key varies fastest), each point repeated for its draws
    axes = [np.asarray(v, dtype=float) for _, v in vary]
    grid = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1) if axes else np.zeros((1, 0))
    reps = samples if sample else 1
    rng = np.random.default_rng(seed)
    draws = np.zeros((grid.shape[0] * reps, len(sample)))
    for j, (_, law, a, b) in enumerate(sample):
        draws[:, j] = rng.normal(a, b, draws.shape[0]) if law == "normal" else rng.uniform(a, b, draws.shape[0])
    return keys, np.concatenate([np.repeat(grid, reps, axis=0), draws], axis=1)


def _batched(key: str) -> bool:
    sec, name, sub, idx = _check_key(key)
    return (sec == "simulation" and name in ("q0", "p0") and idx is not None and sub is None) or \
           (sec == "plant" and name == "params" and sub is not None and idx is None)


def _structural(config: Mapping[str, Any], assignments: Mapping[str, float]) -> dict[str, Any]:
    """Overrides (dotted keys, whole values) for the non-batched keys of one run."""
    out: dict[str, Any] = {}
    for key, value in assignments.items():
        sec, name, sub, idx = _check_key(key)
        full = f"{sec}.{name}" + (f".{sub}" if sub else "")
        if idx is None:
            out[full] = float(value)
            continue
        base = out.get(full)
        if base is None:
            node: Any = config.get(sec, {}).get(name)
            if sub is not None:
                node = (node or {}).get(sub)
            if not isinstance(node, list):
                raise ScenarioError(f"sweep key {key!r}: {full} is not a list in the scenario, so it has no entry [{idx}]")
            base = list(node)
        if idx >= len(base):
            raise ScenarioError(f"sweep key {key!r}: {full} has {len(base)} entries")
        base[idx] = float(value)
        out[full] = base
    return out


def _validate_keys(base: Scenario, keys: Sequence[str], rows: np.ndarray, overrides: Sequence[str], name: str) -> None:
    """Every key names a scenario entry (checked before any run)."""
    problems = []
    model = base.model
    struct = {}
    for j, k in enumerate(keys):
        sec, key, sub, idx = _check_key(k)
        if _batched(k):
            if sec == "simulation" and idx >= model.n:
                problems.append(f"{k}: {sec}.{key} has {model.n} entries ({list(model.coordinate_names)})")
            if sec == "plant" and sub not in model.params:
                problems.append(f"{k}: unknown parameter {sub!r}; the model's parameters are {sorted(model.params)}")
        elif rows.size:
            struct[k] = rows[0, j]
    if problems:
        raise ScenarioError(problems, header=f"invalid sweep keys ({len(problems)} problems)")
    if struct:
        load_scenario(name, _merge_overrides(_structural(base.config, struct), overrides))


_CONFIGS: dict[tuple[Any, ...], Scenario] = {}


def _file_stamp(name: str) -> tuple[int, int] | None:
    path = Path(name)
    try:
        st = path.stat() if path.is_file() else None
    except OSError:
        st = None
    return None if st is None else (st.st_mtime_ns, st.st_size)


def _scenario(name: str, overrides: Sequence[str], struct: Mapping[str, Any]) -> Scenario:
    """The scenario of one group of runs (its configuration), loaded once per process and scenario file version."""
    key = (str(name), tuple(overrides), json.dumps(dict(struct), sort_keys=True), _file_stamp(str(name)))
    sc = _CONFIGS.get(key)
    if sc is None:
        sc = load_scenario(name, _merge_overrides(struct, overrides) if struct else (list(overrides) or None))
        _CONFIGS[key] = sc
    return sc


def _merge_overrides(struct: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    from idapbc.scenarios._config import parse_override

    merged: dict[str, Any] = {}
    for o in overrides:
        path, value = parse_override(o)
        merged[".".join(path)] = value
    merged.update(struct)
    return merged


_STOP_NAMES = np.empty(max(STATUS) + 1, dtype=object)  # status code -> stop reason
_STOP_NAMES[list(STATUS)] = list(STATUS.values())


def table_columns(keys: Sequence[str]) -> list[str]:
    """The columns of a sweep's table, in order: ``run``, the keys, ``converged``, ``stop_reason``, the metrics."""
    return ["run", *keys, "converged", "stop_reason", *[m for m in METRICS if m != "status"]]


def run_chunk(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Run one chunk of a sweep (a plain function of plain data, so Dask can ship it).

    ``spec``: ``scenario``, ``overrides`` (``--set`` strings), ``keys``,
    ``rows`` (values per run, ``(runs, keys)``), ``index`` (global run numbers),
    ``seed``, ``converged_tol`` (optional), ``threads`` (numba threads, optional).
    Returns the chunk's table as columns (NumPy arrays, :func:`table_columns`), ordered by run.

    Runs are grouped by the values of their non-batched keys; each group runs
    as one batch on the compiled loop of its scenario's structure, built once
    per process (:func:`idapbc.scenarios._loop_cache.compiled_scenario`).
    """
    if spec.get("threads"):
        import numba

        numba.set_num_threads(int(spec["threads"]))
    keys = list(spec["keys"])
    index = np.asarray(spec["index"], dtype=np.int64).reshape(-1)
    rows = np.asarray(spec["rows"], dtype=float).reshape(index.size, len(keys))
    struct_cols = [j for j, k in enumerate(keys) if not _batched(k)]
    base = _scenario(spec["scenario"], spec["overrides"], {})
    if struct_cols:
        values, inverse = np.unique(rows[:, struct_cols], axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        groups = [(_structural(base.config, {keys[j]: v for j, v in zip(struct_cols, values[g], strict=True)}),
                   np.flatnonzero(inverse == g)) for g in range(values.shape[0])]
    else:
        groups = [({}, np.arange(index.size))]
    parts: list[dict[str, np.ndarray]] = []
    for struct, members in groups:
        sc = _scenario(spec["scenario"], spec["overrides"], struct)
        loop = compiled_scenario(sc).native
        sim = sc.config.get("simulation", {})
        model = loop.model
        q0 = np.tile(np.asarray(sim["q0"], dtype=float), (members.size, 1))
        p0 = np.tile(np.asarray(sim.get("p0", [0.0] * model.n), dtype=float), (members.size, 1))
        params: dict[str, np.ndarray] = {}
        for j, k in enumerate(keys):
            if not _batched(k):
                continue
            sec, name, sub, idx = _check_key(k)
            col = rows[members, j]
            if sec == "simulation":
                (q0 if name == "q0" else p0)[:, idx] = col
            else:
                params[sub] = col  # type: ignore[index]
        for name, value in dict(sc.config.get("plant", {}).get("params", {})).items():
            params.setdefault(name, np.full(members.size, value))
        tol = float(spec.get("converged_tol", sc.config.get("expected", {}).get("final_error_max", 1e-3)))
        options = SimOptions.from_table(sim).replace(seed=int(spec.get("seed", 0)), converged_tol=tol,  # the sweep's seed
                                                      backend="compiled")
        res = simulate(loop, np.concatenate([q0, p0], axis=1), sim.get("t_final", 20.0), options=options,
                       plant_params=params or None, run_ids=index[members])
        part = {"run": index[members], **{k: rows[members, j] for j, k in enumerate(keys)},
                "converged": np.asarray(res.converged, dtype=bool),
                "stop_reason": _STOP_NAMES[res.metrics["status"].astype(np.int64)]}
        part.update({m: np.asarray(res.metrics[m], dtype=float) for m in METRICS if m != "status"})
        parts.append(part)
    cols = table_columns(keys)
    if len(parts) == 1:
        table = parts[0]
        order = None if index.size < 2 or bool(np.all(index[1:] >= index[:-1])) else np.argsort(index, kind="stable")
    else:
        table = {c: np.concatenate([p[c] for p in parts]) for c in cols}
        order = np.argsort(table["run"], kind="stable")
    return {c: (table[c] if order is None else table[c][order]) for c in cols}


def _column_text(values: Any) -> list[str]:
    """A column as CSV fields: ``repr`` of floats (round-trip exact), ``str`` of the rest."""
    items = values.tolist() if isinstance(values, np.ndarray) else list(values)
    return [repr(v) if isinstance(v, float) else str(v) for v in items]


def encode_table(table: Mapping[str, Any], fmt: str) -> bytes:
    """A table (columns: NumPy arrays or lists, all of one length) as Parquet or CSV bytes."""
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        pq.write_table(pa.table({k: (v if isinstance(v, np.ndarray) else list(v)) for k, v in table.items()}), buf)
        return buf.getvalue()
    cols = list(table)
    lines = [",".join(cols)]
    if cols:
        lines.extend(map(",".join, zip(*[_column_text(table[c]) for c in cols], strict=True)))
    return ("\n".join(lines) + "\n").encode()


def _decode(data: bytes, fmt: str) -> dict[str, np.ndarray]:
    """A chunk's table written by :func:`encode_table`, as columns."""
    if fmt == "parquet":
        import pyarrow.parquet as pq

        tab = pq.read_table(io.BytesIO(data))
        return {name: tab.column(name).to_numpy() for name in tab.column_names}
    lines = data.decode().splitlines()
    cols = lines[0].split(",")
    fields = list(zip(*[ln.split(",") for ln in lines[1:]], strict=True)) or [() for _ in cols]
    out: dict[str, np.ndarray] = {}
    for c, vals in zip(cols, fields, strict=True):
        if c == "run":
            out[c] = np.array([int(v) for v in vals], dtype=np.int64)
        elif c == "converged":
            out[c] = np.array(vals, dtype=object) == "True"
        elif c == "stop_reason":
            out[c] = np.array(vals, dtype=object)
        else:
            out[c] = np.array([float(v) for v in vals], dtype=float)
    return out


def default_format() -> str:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return "csv"
    return "parquet"


def require_format(fmt: str | None) -> str:
    """The table format to write: ``fmt`` checked (parquet needs pyarrow), or :func:`default_format`."""
    if fmt is None:
        return default_format()
    if fmt not in ("parquet", "csv"):
        raise ScenarioError(f"format {fmt!r} is not one of ['parquet', 'csv']")
    if fmt == "parquet" and default_format() != "parquet":
        raise ScenarioError("--format parquet needs pyarrow, which is not installed: pip install 'idapbc[dask]' "
                            "(or pyarrow), or use --format csv")
    return fmt


MAX_RUNS = 10_000_000  # a sweep's run table is built in memory; beyond this, split the sweep


def check_run_count(counts: Sequence[int], reps: int, columns: int) -> int:
    """The number of runs of a grid (product of ``counts``) times ``reps``, checked before anything is allocated."""
    runs = reps
    for c in counts:
        runs *= c
    if runs > MAX_RUNS:
        raise ScenarioError(f"the sweep has {runs:,} runs, more than the {MAX_RUNS:,} allowed in one sweep: "
                            "use fewer grid points or samples, or split it into several sweeps (--out each)")
    # the run table, the result table (Python lists, ~ 40 bytes a value) and the draws
    check_memory(runs * (columns + len(METRICS) + 4) * 48.0, f"a sweep of {runs:,} runs",
                 "use fewer grid points or samples, or split the sweep")
    return runs


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs (hashed into the output directory's manifest for resuming)."""

    scenario: str
    overrides: tuple[str, ...]
    keys: tuple[str, ...]
    rows: tuple[tuple[float, ...], ...]
    seed: int
    chunk_size: int

    def digest(self) -> str:
        return _digest(self.scenario, self.overrides, self.keys, self.rows, self.seed, self.chunk_size)


def _digest(scenario: str, overrides: Sequence[str], keys: Sequence[str], rows: Any, seed: int, chunk_size: int) -> str:
    """The manifest's digest of a sweep (``rows``: nested sequences or an array; tuples and lists hash alike)."""
    rows = rows.tolist() if isinstance(rows, np.ndarray) else rows
    text = json.dumps([scenario, list(overrides), list(keys), rows, seed, chunk_size])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


BATCH_RUNS = 4096  # runs per kernel call in process (a batch's chunk_size): consecutive chunks run together
BATCH_SECONDS = 2.0  # ... for about this long at most, so that the progress bar moves
MIN_CHUNK, MAX_CHUNK, CHUNKS = 256, 4096, 16


def auto_chunk_size(runs: int) -> int:
    """Runs per chunk when none is given: the sweep in :data:`CHUNKS` to ``2 * CHUNKS`` chunks (progress,
    checkpoints and Dask balance), a power of two from :data:`MIN_CHUNK` to :data:`MAX_CHUNK` runs, so that
    in-process batches of :data:`BATCH_RUNS` runs are whole chunks.  It depends on the sweep's size only, so a
    resumed sweep finds its chunks again."""
    per = max(1, -(-runs // CHUNKS))
    return int(min(MAX_CHUNK, max(MIN_CHUNK, 1 << (per.bit_length() - 1))))


def _summary(table: Mapping[str, Any], wall: float, computed: int, setup: float = 0.0) -> dict[str, Any]:
    runs = int(len(table.get("run", ())))
    reasons = Counter(np.asarray(table.get("stop_reason", ()), dtype=object).tolist())
    runs_s = wall - setup
    out: dict[str, Any] = {"runs": runs, "converged": int(np.count_nonzero(np.asarray(table.get("converged", ()), dtype=bool))),
                           "wall_s": wall, "setup_s": setup, "computed_runs": computed,
                           "throughput_per_s": computed / runs_s if runs_s > 0 and computed else None,
                           "stop_reasons": {str(r): int(reasons[r]) for r in sorted(reasons)}, "metrics": {}}
    for m in METRICS:
        if m == "status" or m not in table:
            continue
        arr = np.asarray(table[m], dtype=float)
        arr = arr[np.isfinite(arr)]
        out["metrics"][m] = ({"min": float(arr.min()), "median": float(np.median(arr)), "max": float(arr.max())}
                             if arr.size else {"min": None, "median": None, "max": None})
    return out


def sweep(scenario: str, *, vary: Sequence[str] = (), sample: Sequence[str] = (), samples: int = 0, seed: int = 0,
          overrides: Sequence[str] = (), out: str | Path | None = None, fmt: str | None = None,
          chunk_size: int | None = None, scheduler: str | None = None, workers: int | None = None,
          progress: bool = False, submit_hook: Callable[[Any], None] | None = None,
          converged_tol: float | None = None) -> dict[str, Any]:
    """Run a sweep; return its summary (``runs``, ``converged``, ``wall_s``, ``setup_s``, ``throughput_per_s``,
    metrics).

    ``wall_s`` is the whole sweep; ``setup_s`` the part of it spent, in process and before the first chunk,
    building (or loading from the caches) the scenario's design, certificate and compiled loop when no key
    changes the loop's structure (0 otherwise: the chunks build their loops); ``throughput_per_s`` is the
    computed runs over the rest, the runs' own rate.

    Parameters
    ----------
    scenario : built-in name or TOML path
    vary : ``key=start:stop:count`` strings (grid, cartesian product)
    sample : ``key=normal(mu,sigma)`` / ``key=uniform(lo,hi)`` strings, with ``samples`` draws per grid point
    seed : int
        Seed of the draws and of the measurement noise.
    overrides : ``--set`` strings applied to the scenario first
    out : directory, optional
        Chunks go to ``out/chunks``, the table to ``out/results.<fmt>``, the summary to ``out/summary.json``;
        chunks already there (same sweep) are not recomputed.
    fmt : ``"parquet"`` (needs pyarrow) or ``"csv"``
    chunk_size : int, optional
        Runs per chunk (the unit of checkpoints, progress and Dask tasks).  Default: the chunk size of the
        sweep in ``out`` when resuming, else :func:`auto_chunk_size` (sized by the sweep).  In process,
        consecutive chunks run in one kernel batch of up to :data:`BATCH_RUNS` runs (and about
        :data:`BATCH_SECONDS` of work, so the progress bar moves).
    scheduler : address of a running Dask scheduler, optional
    workers : int, optional
        Start a local Dask cluster with this many worker processes.  Each worker keeps the compiled loop
        of every scenario structure it has run between chunks.
    converged_tol : float, optional
        A run converged when ``|q(T) - q*| <= converged_tol`` (default: the scenario's
        ``expected.final_error_max``, else 1e-3); the summary reports it.
    progress : bool
        Show a progress bar (tqdm) on stderr.

    Examples
    --------
    >>> s = sweep("planar-ucdr", vary=["simulation.q0[0]=3.8:4.2:3"])
    >>> s["runs"], s["converged"]
    (3, 3)
    """
    from tqdm import tqdm

    fmt = require_format(fmt)
    if converged_tol is not None and not (np.isfinite(converged_tol) and converged_tol > 0):
        raise ScenarioError(f"--converged-tol {converged_tol:g}: expected a positive finite number, e.g. 1e-3")
    if chunk_size is not None and not (isinstance(chunk_size, int) and not isinstance(chunk_size, bool) and chunk_size > 0):
        raise ScenarioError(f"chunk size must be a positive integer, got {chunk_size!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ScenarioError(f"workers={workers!r}: expected at least 1 worker process; omit it (None) to run in this process")
    if scheduler and workers:
        raise ScenarioError("give either --scheduler ADDRESS (an existing cluster) or --workers N (a local one), not both")
    keys, rows = sweep_runs([parse_vary(v) for v in vary], [parse_sample(s) for s in sample], samples, seed)
    base = _scenario(str(scenario), list(overrides), {})  # validates the scenario and the keys early
    reject_unbatchable(base, "sweep")
    _validate_keys(base, keys, rows, overrides, str(scenario))
    tol = converged_tol if converged_tol is not None else float(base.config.get("expected", {}).get("final_error_max", 1e-3))
    outdir = Path(out) if out is not None else None
    manifest = outdir / "sweep.json" if outdir is not None else None
    old = json.loads(manifest.read_text()) if manifest is not None and manifest.is_file() else None
    if chunk_size is None:
        resumed = old.get("chunk_size") if old is not None else None
        chunk_size = resumed if isinstance(resumed, int) and resumed > 0 else auto_chunk_size(len(rows))
    starts = range(0, len(rows), chunk_size)
    chunks = [np.arange(i, min(len(rows), i + chunk_size)) for i in starts]
    done: dict[int, dict[str, np.ndarray]] = {}
    if outdir is not None and manifest is not None:
        digest = _digest(str(scenario), overrides, keys, rows, int(seed), chunk_size)
        info = {"format": "idapbc-sweep/1", "digest": digest, "scenario": str(scenario), "keys": keys,
                "overrides": list(overrides), "seed": seed, "chunk_size": chunk_size, "runs": len(rows), "chunks": len(chunks),
                "table_format": fmt, "converged_tol": tol}
        if old is not None:
            if old.get("digest") != digest or old.get("table_format") != fmt or old.get("converged_tol", tol) != tol:
                raise ScenarioError(f"{outdir} holds a different sweep (manifest {manifest}); use another --out directory")
            for i in range(len(chunks)):
                path = outdir / "chunks" / f"chunk-{i:05d}.{fmt}"
                if path.is_file():
                    done[i] = _decode(path.read_bytes(), fmt)
        else:
            text = json.dumps(info, indent=2).encode()
            atomic_write_bytes(manifest, lambda fh: fh.write(text))
    specs = {i: {"scenario": str(scenario), "overrides": list(overrides), "keys": keys, "rows": rows[idx],
                 "index": idx, "seed": int(seed), "converged_tol": tol} for i, idx in enumerate(chunks) if i not in done}

    def finish(i: int, table: dict[str, np.ndarray]) -> None:
        done[i] = table
        if outdir is not None:
            data = encode_table(table, fmt)
            atomic_write_bytes(outdir / "chunks" / f"chunk-{i:05d}.{fmt}", lambda fh: fh.write(data))

    start = time.perf_counter()
    setup = 0.0
    if specs and not (scheduler or workers) and all(_batched(k) for k in keys):
        _ = compiled_scenario(_scenario(str(scenario), list(overrides), {})).native  # the loop every chunk runs on
        setup = time.perf_counter() - start
    bar = tqdm(total=len(chunks), initial=len(done), disable=not progress, file=sys.stderr, unit="chunk", desc="sweep")
    try:
        if scheduler or workers:
            _run_dask(specs, finish, bar, scheduler, workers, submit_hook)
        else:
            _run_in_process(specs, finish, bar, max(BATCH_RUNS, chunk_size))
    finally:
        bar.close()
    wall = time.perf_counter() - start
    cols = table_columns(keys)
    table = {c: np.concatenate([np.asarray(done[i][c]) for i in range(len(chunks))]) for c in cols}
    summary = _summary(table, wall, int(sum(chunks[i].size for i in specs)), setup)
    summary.update({"chunks": len(chunks), "resumed_chunks": len(chunks) - len(specs), "keys": keys,
                    "converged_tol": tol, "table_format": fmt})
    if outdir is not None:
        data = encode_table(table, fmt)
        atomic_write_bytes(outdir / f"results.{fmt}", lambda fh: fh.write(data))
        text = json.dumps(json_safe(summary), indent=2).encode()
        atomic_write_bytes(outdir / "summary.json", lambda fh: fh.write(text))
    return summary


def _run_in_process(specs: Mapping[int, dict[str, Any]], finish: Callable[[int, dict[str, np.ndarray]], None], bar: Any,
                    batch_runs: int) -> None:
    """Run the chunks in order, consecutive ones together (one :func:`run_chunk` each, its table split back into
    the chunks' tables).

    A batch holds up to ``batch_runs`` runs and about :data:`BATCH_SECONDS` of work at the rate measured on
    the batches before (the first batch is one chunk), so the progress bar moves on slow scenarios too; it
    always holds at least one chunk.  Batching does not change the results (each run is independent).
    """
    pending = list(specs.items())
    first, limit = 0, 0  # the first batch: one chunk (its rate sizes the next ones)
    while first < len(pending):
        last, runs = first + 1, len(pending[first][1]["index"])
        while last < len(pending) and runs + len(pending[last][1]["index"]) <= limit:
            runs += len(pending[last][1]["index"])
            last += 1
        group = pending[first:last]
        start = time.perf_counter()
        if len(group) == 1:
            finish(group[0][0], run_chunk(group[0][1]))
        else:
            merged = dict(group[0][1], rows=np.concatenate([np.asarray(s["rows"], dtype=float) for _, s in group]),
                          index=np.concatenate([np.asarray(s["index"], dtype=np.int64) for _, s in group]))
            table = run_chunk(merged)  # ordered by run; the chunks' runs are consecutive ranges in increasing order
            at = 0
            for i, s in group:
                size = len(s["index"])
                finish(i, {k: v[at:at + size] for k, v in table.items()})
                at += size
        rate = runs / max(time.perf_counter() - start, 1e-9)
        limit = int(min(batch_runs, rate * BATCH_SECONDS))
        bar.update(len(group))
        first = last


def _chunk_key(i: int, spec: Mapping[str, Any]) -> str:
    """A Dask key naming chunk ``i`` of this sweep (its runs and settings)."""
    h = hashlib.sha256(json.dumps([spec["scenario"], list(spec["overrides"]), list(spec["keys"]), spec["seed"],
                                   spec.get("converged_tol")]).encode())
    h.update(np.ascontiguousarray(spec["rows"], dtype=float).tobytes())
    h.update(np.ascontiguousarray(spec["index"], dtype=np.int64).tobytes())
    return f"idapbc-chunk-{i}-{h.hexdigest()[:8]}"


def _run_dask(specs: Mapping[int, dict[str, Any]], finish: Callable[[int, dict[str, np.ndarray]], None], bar: Any,
              scheduler: str | None, workers: int | None, submit_hook: Callable[[Any], None] | None) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise ScenarioError("--scheduler/--workers need Dask: pip install 'idapbc[dask]'") from exc
    cluster = None
    if workers:
        if workers < 1:
            raise ScenarioError(f"--workers must be at least 1, got {workers}")
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        threads = 1 if workers else None
        futures = {}
        for i, s in specs.items():
            fut = client.submit(run_chunk, dict(s, threads=threads), key=_chunk_key(i, s), retries=3, pure=False)
            futures[fut] = i
        if submit_hook is not None:
            submit_hook(client)
        for fut in as_completed(futures):
            finish(futures[fut], fut.result())
            bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
