"""One compiled loop per process for each scenario structure (sweeps, regions of attraction, Dask workers).

A scenario's compiled closed loop (:attr:`Scenario.native`: design,
certificate, generated code, machine code) depends on its model, design,
bounds, controller, certificate options and disturbances, not on its
``[simulation]``, ``[plant]``, ``[expected]`` or ``[scenario]`` tables, which
the batch kernel takes at run time (initial states, horizon, tolerances,
plant parameters, realism options, thresholds).  :func:`compiled_scenario`
keys scenarios by that structural identity and builds the loop of each
identity once per process; a Dask worker process keeps its loops between
the chunks it runs.  The cache lives as long as the process (as the
in-process module cache of the generated code does).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

__all__ = ["RUNTIME_SECTIONS", "clear_loop_cache", "compiled_scenario", "loop_cache_info", "structural_identity"]

RUNTIME_SECTIONS = ("scenario", "simulation", "plant", "expected")  # taken by the kernel at run time

_LOOPS: dict[str, Any] = {}
_LOCK = threading.Lock()  # a Dask worker may run chunks in several threads
_COUNTS = {"builds": 0, "hits": 0}


def _stamp(path: Path) -> list[Any]:
    """A file's identity for the cache: its resolved path, modification time and size."""
    try:
        st = path.stat()
    except OSError:
        return [str(path), None, None]
    return [str(path.resolve()), st.st_mtime_ns, st.st_size]


def structural_identity(scenario: Any) -> str:
    """What the compiled loop of ``scenario`` depends on, as canonical JSON.

    The configuration without :data:`RUNTIME_SECTIONS`, and the stamp of a
    ``[model] file`` (resolved beside the scenario), so an edited model file
    makes a new loop.
    """
    config = {k: v for k, v in scenario.config.items() if k not in RUNTIME_SECTIONS}
    model_file = config.get("model", {}).get("file")
    stamp = None
    if model_file is not None:
        path = Path(model_file)
        if not path.is_absolute() and scenario.base_dir is not None:
            path = Path(scenario.base_dir) / path
        stamp = _stamp(path)
    return json.dumps([type(scenario).__qualname__, config, stamp], sort_keys=True, default=repr)


def compiled_scenario(scenario: Any) -> Any:
    """The scenario of this process holding the compiled loop of ``scenario``'s structure.

    The first scenario of an identity builds its loop (``scenario.native``) and
    is kept; later ones get it back.  Take run-time options (``[simulation]``,
    ``[plant]``, ``[expected]``) from your own scenario, the loop and the
    compiled design from the returned one.
    """
    key = structural_identity(scenario)
    with _LOCK:
        held = _LOOPS.get(key)
        if held is not None:
            _COUNTS["hits"] += 1
            return held
        _ = scenario.native  # design, certificate, compile (errors propagate; nothing is cached then)
        _LOOPS[key] = scenario
        _COUNTS["builds"] += 1
        return scenario


def loop_cache_info() -> dict[str, int]:
    """``{"loops": held, "builds": loops built, "hits": requests served from the cache}`` in this process."""
    with _LOCK:
        return {"loops": len(_LOOPS), **_COUNTS}


def clear_loop_cache() -> None:
    """Forget the loops of this process (and reset the counts)."""
    with _LOCK:
        _LOOPS.clear()
        _COUNTS.update(builds=0, hits=0)
