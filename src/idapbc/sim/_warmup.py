"""The one-time compile of the simulation kernel, announced and done ahead of time, on every core.

numba compiles the kernel's functions (``cache=True``) at their first use after an install, then every process
loads the machine code from numba's cache in a fraction of a second.  :func:`warm_kernel` does it on purpose
(``idapbc warmup``; the Makefile's install step warms what a single run needs, ``make test`` all of it), and
:func:`announce_kernel` prints a progress line before a first use that will compile, so nobody waits without a
word.

The functions form a call graph (a caller's compile types its callees, which numba then loads from the cache).
:func:`kernel_graph` reads it from the functions' own code; :func:`plan` orders it so that each function is
compiled after its callees, the longest chain of work first, on ``jobs`` worker processes at once.  A stamp file
per scope (named by the kernel's sources, their paths and the numba and Python versions) records that this
installation's functions of that scope were compiled.
"""

from __future__ import annotations

import atexit
import hashlib
import io
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.errors import SimulationError
from idapbc.sim._kernel_cache import kernel_digest

__all__ = ["SCOPES", "announce_kernel", "await_kernel", "kernel_graph", "kernel_stamp", "plan", "start_background",
           "warm_kernel"]

_SIM = Path(__file__).parent
# the entry points of each scope: "run" is what one simulation of a smooth law needs (the single-run driver, its
# outputs at the samples, the sample metrics), which the first `idapbc run` compiles in the background while it
# designs; "all" is every kernel function (the batch and lane drivers, and the Filippov driver of exact-sign laws,
# which would more than double the first run's compile: 33 -> 79 s CPU for planar-ucdr's first run when it was
# in "run").  Both also compile the tension distribution the kernel is handed (a numba.cfunc, not one of the
# kernel's dispatchers: warm_kernel makes it after them)
_RUN_ENTRIES = ("run_one_f", "outputs_at_f", "sample_errors", "make_functions")
SCOPES = ("run", "all")


def kernel_stamp(scope: str = "all") -> Path:
    """The stamp of this installation's compiled kernel functions of ``scope`` (in :func:`idapbc._io.cache_dir`),
    named by the digest of the kernel's sources (:func:`idapbc.sim._kernel_cache.kernel_digest`)."""
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {list(SCOPES)}, got {scope!r}")
    digest = hashlib.sha256(f"{scope}\x00{kernel_digest()}".encode()).hexdigest()[:16]
    return cache_dir() / f"idapbc_kernel_{scope}_{digest}.ok"


def _loaded() -> bool:
    return "idapbc.sim._kernel" in sys.modules


def _compiled(scope: str) -> bool:
    return kernel_stamp(scope).is_file() or kernel_stamp("all").is_file()


def announce_kernel(stream: TextIO | None = None, force: bool = False, scope: str = "run") -> bool:
    """Print a progress line when the kernel functions of ``scope`` are not known to be compiled for this
    installation (to a terminal only, unless ``force``); True when it printed."""
    out = sys.stderr if stream is None else stream
    if _compiled(scope) or (scope == "run" and _loaded()):
        return False
    if not (force or (hasattr(out, "isatty") and out.isatty())):
        return False
    what = "the simulation kernel" if scope == "run" else "the batch and lane drivers of the simulation kernel"
    print(f"idapbc: compiling {what} (numba, once per installation; 'idapbc warmup' does it ahead of time, "
          "on every core) ...", file=out, flush=True)
    return True


# --- the call graph and its schedule ------------------------------------------------------------------------


def _key(dispatcher: Any) -> str:
    fn = dispatcher.py_func
    return f"{fn.__module__}:{fn.__name__}"


def _names(code: Any) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if hasattr(const, "co_names"):
            names |= _names(const)
    return names


def kernel_graph() -> dict[str, tuple[str, ...]]:
    """Every kernel function (``module:name``, callees first) and the kernel functions its code calls."""
    from idapbc.sim import _kernel

    declared = {id(d): d for d, _ in _kernel._DECLARED.values()}

    def calls(fn: Any, kinds: set[int], seen: set[int]) -> set[str]:
        # the declared functions fn's code names, also through the generic functions and the field hooks it calls
        # (compiled into their caller, for the kinds of field the caller names: :mod:`._kernel._fields`)
        found: set[str] = set()
        for name in _names(fn.__code__):
            value = fn.__globals__.get(name)
            if id(value) in declared:
                found.add(_key(value))
            elif id(value) not in seen and (hasattr(value, "py_func") or hasattr(value, "impls")):
                seen.add(id(value))
                impls = [i for k, i in value.impls if id(k) in kinds] if hasattr(value, "impls") else [value.py_func]
                for inner in impls:
                    found |= calls(inner, kinds, seen)
        return found

    graph: dict[str, tuple[str, ...]] = {}
    for d in declared.values():
        fn = d.py_func
        kinds = {id(fn.__globals__.get(name)) for name in _names(fn.__code__)}
        graph[_key(d)] = tuple(sorted(calls(fn, kinds, {id(d)}) - {_key(d)}))
    return graph


def _closure(graph: Mapping[str, tuple[str, ...]], roots: Iterable[str]) -> set[str]:
    seen: set[str] = set()
    stack = list(roots)
    while stack:
        node = stack.pop()
        if node not in seen:
            seen.add(node)
            stack.extend(graph[node])
    return seen


def scope_functions(scope: str) -> list[str]:
    """The kernel functions of ``scope`` (``module:name``), callees first."""
    graph = kernel_graph()
    if scope == "all":
        return list(graph)
    roots = [k for k in graph if k.rsplit(":", 1)[1] in _RUN_ENTRIES]
    keep = _closure(graph, roots)
    return [k for k in graph if k in keep]


def plan(graph: Mapping[str, tuple[str, ...]], cost: Mapping[str, float], done: set[str],
         running: set[str]) -> list[str]:
    """The functions ready to compile now (every callee done, not done or running), the one heading the longest
    remaining chain of ``cost`` first."""
    chain: dict[str, float] = {}

    def longest(node: str) -> float:  # the cost of node plus its heaviest chain of callers
        if node not in chain:
            callers = [c for c, callees in graph.items() if node in callees and c not in done]
            chain[node] = cost.get(node, 1.0) + max((longest(c) for c in callers), default=0.0)
        return chain[node]

    ready = [n for n, callees in graph.items()
             if n not in done and n not in running and all(c in done for c in callees)]
    return sorted(ready, key=lambda n: (-longest(n), n))


def _cost(key: str) -> float:
    """A compile-time estimate of a kernel function: its source lines (numba's time grows with the code)."""
    from idapbc.sim import _kernel

    for d, _ in _kernel._DECLARED.values():
        if _key(d) == key:
            code = d.py_func.__code__
            lines = [ln for _, _, ln in code.co_lines() if ln is not None]
            return float(max(lines) - min(lines) + 1) if lines else 1.0
    return 1.0


def _compile_in_worker(key: str, callees: tuple[str, ...]) -> tuple[str, float]:
    """Worker process: compile (or load) one kernel function after loading its callees (callees first) from
    numba's cache.  A callee must be loaded with its declared signature before its caller is typed: otherwise
    the caller's compile specializes (compiles anew) the callee for its own argument types."""
    import importlib

    from idapbc.sim import _kernel

    start = time.perf_counter()
    for name in (*callees, key):
        module, attr = name.rsplit(":", 1)
        _kernel.ready(getattr(importlib.import_module(module), attr))
    return key, time.perf_counter() - start


def _tee(*steps: Callable[[str | None], None]) -> Callable[[str | None], None]:
    def step(name: str | None) -> None:
        for s in steps:
            s(name)

    return step


def _parallel(keys: list[str], jobs: int, step: Callable[[str | None], None],
              cancel: threading.Event | None = None) -> None:
    """Compile ``keys`` (a callee-closed set) in ``jobs`` spawned worker processes, callees before callers."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from multiprocessing import get_context

    full = kernel_graph()
    graph = {k: tuple(c for c in full[k] if c in keys) for k in keys}
    cost = {k: _cost(k) for k in keys}
    done: set[str] = set()
    futures: dict[Any, str] = {}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        while len(done) < len(keys):
            if cancel is not None and cancel.is_set():
                for future in futures:
                    future.cancel()
                wait(list(futures))
                return
            for key in plan(graph, cost, done, set(futures.values()))[: max(0, jobs - len(futures))]:
                step(key.rsplit(":", 1)[1])
                below = _closure(graph, graph[key])
                futures[pool.submit(_compile_in_worker, key, tuple(k for k in keys if k in below))] = key
            finished, _ = wait(list(futures), timeout=0.5, return_when=FIRST_COMPLETED)
            for future in finished:
                done.add(futures.pop(future))
                future.result()  # a compile error in a worker is raised here
                step(None)


def default_jobs() -> int:
    """The worker processes of a warm-up: ``$IDAPBC_WARMUP_JOBS``, else the cores this process may use (1 turns
    the background warm-up of ``idapbc run`` off: the kernel then compiles in the process, at first use)."""
    env = os.environ.get("IDAPBC_WARMUP_JOBS", "").strip()
    if env:
        try:
            jobs = int(env)
        except ValueError:
            raise SimulationError(f"IDAPBC_WARMUP_JOBS={env!r} is not a whole number of worker processes; "
                                  "set it to 1 or more, or unset it (default: the usable cores)") from None
        if jobs < 1:
            raise SimulationError(f"IDAPBC_WARMUP_JOBS={env!r}: give at least 1 worker process, or unset it")
        return jobs
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def warm_kernel(stream: TextIO | None = None, progress: bool | None = None, scope: str = "all",
                jobs: int | None = None, *, observer: Callable[[str | None], None] | None = None,
                cancel: threading.Event | None = None) -> dict[str, Any]:
    """Compile (or load from numba's cache) the kernel functions of ``scope`` now; returns what it did.

    ``scope``: ``"run"`` (what one simulation needs) or ``"all"`` (also the batch and lane drivers).  ``jobs``
    (default: the usable cores): worker processes that compile at once when the functions are not known to be
    compiled; with one job, or when they are, this process compiles or loads them itself, callees first.
    ``progress`` (default: when not known to be compiled): a progress bar on ``stream`` with the function being
    compiled beside it, refreshed every second (plain lines when ``stream`` is not a terminal).  ``observer``
    is told each step as the progress is (:func:`start_background`); ``cancel``, once set, stops it after the
    functions being compiled (nothing half-written: numba writes its cache files whole)."""
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {list(SCOPES)}, got {scope!r}")
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    out = sys.stderr if stream is None else stream
    stamp = kernel_stamp(scope)
    known = _compiled(scope)
    was_loaded = _loaded()
    announce_kernel(out, force=True, scope=scope)
    start = time.perf_counter()
    from idapbc.sim import _kernel

    keys = scope_functions(scope)
    show = (not known and not was_loaded) if progress is None else progress
    parallel = jobs > 1 and not known and not was_loaded
    with _Progress(len(keys), out, show) as bar:
        step = bar.step if observer is None else _tee(bar.step, observer)
        if parallel:
            _parallel(keys, jobs, step, cancel)
        else:
            by_key = {_key(d): d for d, _ in _kernel._DECLARED.values()}
            for key in keys:
                if cancel is not None and cancel.is_set():
                    break
                step(key.rsplit(":", 1)[1])
                _kernel.ready(by_key[key])
                step(None)
    if cancel is not None and cancel.is_set():
        return {"kernel": str(_SIM), "scope": scope, "functions": len(keys), "jobs": jobs, "state": "cancelled",
                "seconds": time.perf_counter() - start, "stamp": str(stamp)}
    for key in keys:  # this process loads the entry points (from the cache just written), their callees with them
        module, name = key.rsplit(":", 1)
        if name in _RUN_ENTRIES or scope == "all":
            _kernel.ready(getattr(sys.modules[module], name))
    _kernel.distribute_value()  # the tension distribution's cfunc (compiled, or loaded from numba's cache)
    seconds = time.perf_counter() - start
    try:
        atomic_write_bytes(stamp, lambda fh: fh.write(f"compiled {time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode()))
    except OSError:
        pass  # a read-only cache: the next first use announces itself again, nothing worse
    state = ("in this process already" if was_loaded else "loaded from numba's cache" if known
             else f"first warm-up of this installation ({jobs} worker process{'es' if jobs > 1 else ''})"
             if parallel else "first warm-up of this installation")
    return {"kernel": str(_SIM), "scope": scope, "functions": len(keys), "jobs": jobs if parallel else 1,
            "state": state, "seconds": seconds, "stamp": str(stamp)}


class _Background:
    """A warm-up running in a thread of this process (its workers in processes of their own)."""

    def __init__(self, scope: str) -> None:
        self.scope, self.done, self.total, self.name = scope, 0, len(scope_functions(scope)), ""
        self.cancel = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True, name="idapbc-kernel-warmup")

    def _observe(self, name: str | None) -> None:
        if name is None:
            self.done += 1
        else:
            self.name = name

    def _run(self) -> None:
        try:
            warm_kernel(io.StringIO(), progress=False, scope=self.scope, observer=self._observe, cancel=self.cancel)
        except BaseException as exc:  # noqa: BLE001 - reported by await_kernel, which compiles in-process instead
            self.error = exc


_BACKGROUND: _Background | None = None


def start_background(scope: str = "run", jobs: int | None = None) -> bool:
    """Start compiling the kernel functions of ``scope`` in worker processes now, while this process does other
    work (``idapbc run`` designs and certifies meanwhile), when they are not known to be compiled and there is
    more than one core; True when it started.  :func:`await_kernel` waits for it."""
    global _BACKGROUND
    if _BACKGROUND is not None or _compiled(scope) or _loaded() or (jobs or default_jobs()) < 2:
        return False
    _BACKGROUND = _Background(scope)
    _BACKGROUND.thread.start()
    atexit.register(_stop_background)
    return True


def _stop_background() -> None:
    """At exit: stop a warm-up nobody waited for after the functions being compiled."""
    if _BACKGROUND is not None and _BACKGROUND.thread.is_alive():
        _BACKGROUND.cancel.set()
        _BACKGROUND.thread.join()


def await_kernel(stream: TextIO | None = None) -> None:
    """Before the kernel is used: wait for a background warm-up (a progress bar over its remaining functions on a
    terminal, one line elsewhere), or announce a compile that is about to happen in this process."""
    out = sys.stderr if stream is None else stream
    bg = _BACKGROUND
    if bg is None or not bg.thread.is_alive():
        announce_kernel(out)
        return
    tty = bool(getattr(out, "isatty", lambda: False)())
    if not tty:
        print(f"idapbc: waiting for the simulation kernel's first compile ({bg.done}/{bg.total} functions done, "
              "once per installation) ...", file=out, flush=True)
        bg.thread.join()
        return
    from tqdm import tqdm

    with tqdm(total=bg.total, initial=bg.done, file=out, desc="idapbc: compiling the simulation kernel (once)",
              unit="function", bar_format="{desc} {n_fmt}/{total_fmt} functions [{elapsed}]{postfix}") as bar:
        while bg.thread.is_alive():
            bg.thread.join(0.5)
            bar.n = bg.done
            bar.set_postfix_str(f"compiling {bg.name}" if bg.done < bg.total else "", refresh=True)
        bar.n = bg.done
        bar.refresh()


class _Progress:
    """Progress over the kernel's functions.  On a terminal: a tqdm bar redrawn every ``tick`` seconds by a thread
    of its own (numba holds the interpreter for seconds on one function, but lets other threads run between its
    Python steps).  Elsewhere (a file, a pipe, a CI log): plain lines, one per function and one every
    ``plain_tick`` seconds while a function takes long, never a carriage return."""

    def __init__(self, total: int, out: TextIO, show: bool, tick: float = 1.0, plain_tick: float = 10.0) -> None:
        from tqdm import tqdm

        self.tty = bool(getattr(out, "isatty", lambda: False)())
        self.out, self.total, self.done, self.name = out, total, 0, ""
        self.start = time.perf_counter()
        self.bar = tqdm(total=total, file=out, disable=not (show and self.tty), desc="idapbc: simulation kernel",
                        unit="function", mininterval=0.2,
                        bar_format="{desc} {n_fmt}/{total_fmt} functions [{elapsed}]{postfix}")
        self.tick, self.show = (tick if self.tty else plain_tick), show
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True, name="idapbc-kernel-progress")

    def _line(self, text: str) -> None:
        elapsed = time.perf_counter() - self.start
        print(f"idapbc: simulation kernel {self.done}/{self.total} functions [{int(elapsed) // 60:02d}:{int(elapsed) % 60:02d}]"
              f"{', ' + text if text else ''}", file=self.out, flush=True)

    def _run(self) -> None:
        while not self.stop.wait(self.tick):
            if self.tty:
                self.bar.refresh()
            else:
                with self.lock:
                    if self.name:
                        self._line(f"still compiling {self.name}")

    def step(self, name: str | None) -> None:
        with self.lock:
            if name is None:
                self.done += 1
                self.bar.update(1)
            else:
                self.name = name
                if self.tty:
                    self.bar.set_postfix_str(f"compiling {name}", refresh=True)
                elif self.show:
                    self._line(f"compiling {name}")

    def __enter__(self) -> _Progress:
        if self.show:
            self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join()
        self.bar.set_postfix_str("", refresh=False)
        self.bar.close()
        if self.show and not self.tty:
            self.name = ""
            self._line("done")
