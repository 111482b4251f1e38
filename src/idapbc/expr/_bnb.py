"""Interval branch and bound: rigorous suprema over a box intersected with a sublevel set.

``Region(symbols, box, constraint, level)`` is ``{x in box : constraint(x) <= level}``
(``constraint`` a SymPy expression, e.g. ``Vd - Vd(q*)``; points where it is
undefined are not in the region).  :func:`maximize` returns an
:class:`Enclosure`: ``bound`` is an upper bound of the supremum **by
construction** (the maximum of interval upper bounds over boxes that cover
the region), ``estimate`` the largest value found at a point of the region
(a lower bound of the supremum, up to floating point), so ``bound -
estimate`` shows how tight the bound is.  When the budget runs out before the
gap closes, ``bound`` is still valid, only looser (``converged`` False); if it
is infinite the supremum is *unproved*.

The budget counts work, not time: rounds, boxes kept (``max_pool``) and box
evaluations (``max_evaluations``), so the same input gives the same enclosure
on an idle machine and on a busy one.  ``Budget.seconds`` (default ``None``:
none) is only an outer guard; an enclosure it stopped says so
(``stopped_by == "seconds"``), since that result depends on the machine.

Examples
--------
>>> import sympy as sp
>>> x, y = sp.symbols("x y", real=True)
>>> reg = Region((x, y), [(-2, 2), (-2, 2)], x**2 + y**2, 1.0)       # the unit disc
>>> enc = maximize(ScalarQuantity(x + y, (x, y)), reg)
>>> bool(enc.estimate <= 2**0.5 <= enc.bound <= 2**0.5 + 1e-3), enc.converged
(True, True)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import IdapbcError
from idapbc.expr._interval import IntervalProgram, MeanValueProgram, symmetric_eigen_enclosure

__all__ = ["Budget", "EigenQuantity", "Enclosure", "Progress", "Quantity", "Region", "RegionError", "ScalarQuantity", "VectorQuantity", "bound_all",
           "default_workers", "maximize", "minimize"]


class RegionError(IdapbcError):
    """The stated region is empty or malformed."""


@dataclass(frozen=True)
class Budget:
    """Limits of one branch-and-bound run, in units of work (the outcome does not depend on machine load).

    ``rel_tol``/``abs_tol``: the gap that counts as converged; ``batch``: boxes split per round; ``max_rounds``;
    ``max_pool``: boxes kept; ``max_evaluations``: box evaluations (two per box: the interval extension and the
    value at its centre); ``seconds``: an optional wall-clock guard (``None``: none), reported as such when it
    stops a run.
    """

    rel_tol: float = 1e-3
    abs_tol: float = 1e-9
    batch: int = 1024
    max_rounds: int = 200
    max_pool: int = 200_000
    max_evaluations: int = 100_000
    seconds: float | None = None
    mean_value: bool = False  # intersect with the mean-value form: tighter per box, slower per box

    def __post_init__(self) -> None:
        problems = [f"Budget.{k} = {v!r}: expected a positive integer" for k, v in
                    (("batch", self.batch), ("max_rounds", self.max_rounds), ("max_pool", self.max_pool),
                     ("max_evaluations", self.max_evaluations)) if not (isinstance(v, int) and v > 0)]
        if self.seconds is not None and not (self.seconds > 0):
            problems.append(f"Budget.seconds = {self.seconds!r}: expected a positive number or None (no wall-clock guard)")
        if problems:
            raise RegionError(problems)


class Quantity:
    """A function of the box coordinates with an interval extension (``interval``) and point values (``point``)."""

    symbols: tuple[sp.Symbol, ...]
    label: str = ""

    def interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def point(self, x: np.ndarray) -> np.ndarray:
        lo, hi = self.interval(x, x)
        return 0.5 * lo + 0.5 * hi


class ScalarQuantity(Quantity):
    """A scalar SymPy expression (``mean_value``: intersect with the mean-value form, :class:`MeanValueProgram`)."""

    def __init__(self, expr: sp.Expr, symbols: Sequence[sp.Symbol], label: str = "", mean_value: bool = False,
                 program: Any = None) -> None:
        self.expr = sp.sympify(expr)
        self.symbols = tuple(symbols)
        self.label = label
        # ``program``: an evaluator of ``[expr]`` built already (e.g. a TaylorProgram over a symengine-CSE'd program)
        self._prog = program if program is not None else (MeanValueProgram if mean_value else IntervalProgram)([self.expr], self.symbols)

    def interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self._prog(lo, hi)
        return a[:, 0], b[:, 0]


class EigenQuantity(Quantity):
    """An eigenvalue functional of a symmetric matrix expression ``A(x)`` (entries: natural or mean-value extension).

    ``which``: ``"max"`` (lambda_max), ``"min"`` (lambda_min), ``"radius"`` (spectral radius
    ``max |lambda|``), ``"sqrt_max"`` (``sqrt(lambda_max)``: the spectral norm of ``B`` when ``A = B^T B``).
    """

    def __init__(self, matrix: sp.MatrixBase, symbols: Sequence[sp.Symbol], which: str, label: str = "",
                 mean_value: bool = False) -> None:
        A = sp.Matrix(matrix)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"EigenQuantity needs a square matrix, got {A.shape}")
        if which not in ("max", "min", "radius", "sqrt_max"):
            raise ValueError(f"unknown eigenvalue functional {which!r}")
        self.n = A.shape[0]
        self.which = which
        self.symbols = tuple(symbols)
        self.label = label
        self._prog = (MeanValueProgram if mean_value else IntervalProgram)(list(A), self.symbols)

    def _entries(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self._prog(lo, hi)
        n = self.n
        return a.reshape(-1, n, n), b.reshape(-1, n, n)

    def interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self._entries(lo, hi)
        (mn_lo, mn_hi), (mx_lo, mx_hi), _ = symmetric_eigen_enclosure(a, b)
        if self.which == "max":
            return mx_lo, mx_hi
        if self.which == "min":
            return mn_lo, mn_hi
        with np.errstate(invalid="ignore"):
            if self.which == "radius":
                hi_r = np.maximum(np.abs(mn_lo), np.abs(mx_hi))
                lo_r = np.maximum(np.maximum(mx_lo, -mn_hi), 0.0)
                return lo_r, hi_r
            return np.sqrt(np.maximum(mx_lo, 0.0)), np.nextafter(np.sqrt(np.maximum(mx_hi, 0.0)), np.inf)

    def point(self, x: np.ndarray) -> np.ndarray:
        a, b = self._entries(x, x)
        with np.errstate(invalid="ignore"):
            c = 0.5 * a + 0.5 * b
            ok = np.all(np.isfinite(c), axis=(1, 2))
            eig = np.linalg.eigvalsh(np.where(ok[:, None, None], 0.5 * (c + np.swapaxes(c, 1, 2)), 0.0))
            val = {"max": eig[:, -1], "min": eig[:, 0], "radius": np.max(np.abs(eig), axis=1),
                   "sqrt_max": np.sqrt(np.maximum(eig[:, -1], 0.0))}[self.which]
        return np.where(ok, val, np.nan)


@dataclass(frozen=True)
class Region:
    """``{x in box : constraint(x) <= level}`` (no constraint: the box)."""

    symbols: tuple[sp.Symbol, ...]
    box: Sequence[tuple[float, float]]
    constraint: sp.Expr | None = None
    level: float = np.inf
    mean_value: bool = False
    _prog: IntervalProgram | MeanValueProgram | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        box = np.asarray(self.box, dtype=float)
        problems = []
        if box.shape != (len(self.symbols), 2):
            problems.append(f"the box has shape {box.shape}, expected {len(self.symbols)} (lo, hi) pairs")
        elif not np.all(np.isfinite(box)):
            problems.append(f"the box must be finite, got {box.tolist()}")
        elif np.any(box[:, 0] > box[:, 1]):
            bad = [str(s) for s, (a, b) in zip(self.symbols, box, strict=True) if a > b]
            problems.append(f"the box has lo > hi for {bad}")
        if problems:
            raise RegionError(problems)
        object.__setattr__(self, "symbols", tuple(self.symbols))
        object.__setattr__(self, "box", tuple((float(a), float(b)) for a, b in box))
        if self.constraint is not None and self._prog is None:  # a given evaluator of [constraint] is kept
            object.__setattr__(self, "_prog", (MeanValueProgram if self.mean_value else IntervalProgram)([self.constraint], self.symbols))

    def constraint_interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._prog is None:
            z = np.full(lo.shape[0], -np.inf)
            return z, z
        a, b = self._prog(lo, hi)
        return a[:, 0], b[:, 0]

    def contains(self, x: np.ndarray) -> np.ndarray:
        a, b = self.constraint_interval(x, x)
        return (0.5 * a + 0.5 * b) <= self.level

    def paving(self, budget: Budget | None = None, depth: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Boxes covering the region: the box bisected ``depth`` times, boxes proved outside dropped."""
        budget = budget or Budget()
        box = np.asarray(self.box)
        lo, hi = box[None, :, 0].copy(), box[None, :, 1].copy()
        width0 = np.where(box[:, 1] > box[:, 0], box[:, 1] - box[:, 0], 1.0)
        for _ in range(depth):
            lo, hi = self._feasible(lo, hi)
            if lo.shape[0] == 0 or 2 * lo.shape[0] > budget.max_pool:
                break
            lo, hi = _bisect(lo, hi, width0)
        lo, hi = self._feasible(lo, hi)
        if lo.shape[0] == 0:
            raise RegionError(f"the region is empty: no point of the box {list(self.box)} has constraint <= {self.level:g}")
        return lo, hi

    def _feasible(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        clo, _ = self.constraint_interval(lo, hi)
        keep = clo <= self.level  # NaN (undefined on the whole box) and > level are dropped
        return lo[keep], hi[keep]


def _bisect(lo: np.ndarray, hi: np.ndarray, width0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rel = (hi - lo) / width0
    k = np.argmax(rel, axis=1)
    rows = np.arange(lo.shape[0])
    mid = 0.5 * (lo[rows, k] + hi[rows, k])
    lo2, hi2 = lo.copy(), hi.copy()
    hi1 = hi.copy()
    hi1[rows, k] = mid
    lo2[rows, k] = mid
    return np.concatenate([lo, lo2]), np.concatenate([hi1, hi2])


@dataclass(frozen=True)
class Enclosure:
    """``bound``: guaranteed ``>= sup f`` (``sense = "sup"``) or ``<= inf f`` (``"inf"``) over the region.

    ``estimate`` is a value of ``f`` at a point of the region (``argbest``), so the true extremum lies
    between ``estimate`` and ``bound``.  ``proved`` is False when the bound is infinite.  ``stopped_by``:
    ``"converged"``, ``"max_rounds"``, ``"max_pool"``, ``"max_evaluations"`` (work limits: the same on every
    machine) or ``"seconds"`` (the wall-clock guard: time, not the method, stopped it).
    """

    bound: float
    estimate: float
    argbest: tuple[float, ...] | None
    converged: bool
    sense: str
    boxes: int
    evaluations: int
    seconds: float
    label: str = ""
    stopped_by: str = "converged"

    @property
    def proved(self) -> bool:
        return bool(np.isfinite(self.bound))

    @property
    def gap(self) -> float:
        return abs(self.bound - self.estimate)

    def to_dict(self) -> dict[str, Any]:
        return {"bound": self.bound if self.proved else None, "estimate": self.estimate, "sense": self.sense,
                "proved": self.proved, "converged": self.converged, "gap": self.gap if self.proved else None,
                "argbest": list(self.argbest) if self.argbest is not None else None, "boxes": self.boxes,
                "evaluations": self.evaluations, "seconds": self.seconds, "stopped_by": self.stopped_by}


Progress = Callable[[dict[str, Any]], None]
"""A callback of :func:`maximize` / :func:`minimize`, called once per round with ``label``, ``sense``, ``round``,
``boxes`` (kept), ``evaluations`` (so far), ``bound`` and ``estimate`` (the current gap is their difference, in the
sense of the search) and ``done`` (True on the last call)."""


def maximize(quantity: Quantity, region: Region, budget: Budget | None = None,
             paving: tuple[np.ndarray, np.ndarray] | None = None, progress: Progress | None = None,
             workers: int | None = None) -> Enclosure:
    """Guaranteed upper bound (and an attained estimate) of ``sup quantity`` over ``region``.

    ``progress`` (optional) is called once per branch-and-bound round (see :data:`Progress`); it never changes the
    result.  ``workers``: processes that evaluate each round's boxes (default 1; the result is the same for every
    number)."""
    return _search(quantity.interval, quantity.point, region, budget or Budget(), paving, "sup", quantity.label, progress,
                   workers)


def minimize(quantity: Quantity, region: Region, budget: Budget | None = None,
             paving: tuple[np.ndarray, np.ndarray] | None = None, progress: Progress | None = None,
             workers: int | None = None) -> Enclosure:
    """Guaranteed lower bound (and an attained estimate) of ``inf quantity`` over ``region`` (``progress``: as in
    :func:`maximize`, with the bound and estimate of the infimum)."""

    def neg_interval(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = quantity.interval(lo, hi)
        return -b, -a

    enc = _search(neg_interval, lambda x: -quantity.point(x), region, budget or Budget(), paving, "inf", quantity.label,
                  progress, workers)
    return Enclosure(-enc.bound, -enc.estimate, enc.argbest, enc.converged, "inf", enc.boxes, enc.evaluations, enc.seconds,
                     enc.label, enc.stopped_by)


_TASKS: dict[int, Callable[..., Any]] = {}
"""Box evaluations a worker process may run, by key: registered before the pool forks, so the workers inherit
them (nothing is pickled but the boxes and the results)."""

MIN_PARALLEL = 256
"""A round splits its boxes among the workers only when it has at least this many (fewer: in process)."""


def default_workers() -> int:
    """Worker processes of one branch and bound: ``IDAPBC_WORKERS`` when set, else ``min(2, cpu_count)``."""
    import os

    env = os.environ.get("IDAPBC_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise RegionError(f"IDAPBC_WORKERS = {env!r}: expected a positive integer (1: no worker processes)") from None
    return max(1, min(2, os.cpu_count() or 1))


def _run_task(args: tuple[int, tuple[np.ndarray, ...]]) -> Any:
    key, arrays = args
    return _TASKS[key](*arrays)


class _Chunks:
    """``fn(*arrays)`` on row blocks of the arrays, in ``workers`` forked processes when there are enough rows.

    Every box is evaluated by itself (element-wise interval arithmetic), so the blocks' results, concatenated in
    order, are the serial ones bit for bit: the same enclosure with 1 or 2 workers.  The pool is forked lazily, at
    the first round with :data:`MIN_PARALLEL` boxes; where processes cannot be forked (a daemonic worker, no
    ``fork``) everything runs in process."""

    def __init__(self, fn: Callable[..., Any], workers: int | None) -> None:
        self.fn = fn
        self.workers = default_workers() if workers is None else max(1, int(workers))
        self.key = id(self)
        self.pool: Any = None

    def __call__(self, *arrays: np.ndarray) -> list[Any]:
        N = arrays[0].shape[0]
        if self.workers > 1 and N >= MIN_PARALLEL and self.pool is None:
            self._start()
        if self.pool is None or N < MIN_PARALLEL:
            return [self.fn(*arrays)]
        cuts = np.linspace(0, N, self.workers + 1).astype(int)
        parts = [(self.key, tuple(a[cuts[i]:cuts[i + 1]] for a in arrays)) for i in range(self.workers)]
        return self.pool.map(_run_task, parts, chunksize=1)

    def _start(self) -> None:
        import gc
        import multiprocessing as mp

        _TASKS[self.key] = self.fn
        gc.freeze()  # the collector of a worker would otherwise write to (and so copy) every page of the heap
        try:
            self.pool = mp.get_context("fork").Pool(self.workers)
        except (AssertionError, OSError, ValueError):  # a daemonic process, or no fork on this platform
            self.workers = 1
            self.pool = None
        finally:
            gc.unfreeze()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None
        _TASKS.pop(self.key, None)


def _constraint_split(region: Region, lo: np.ndarray, hi: np.ndarray, known: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(keep, whole, centre_in)`` per box: ``keep`` the box may meet the region (constraint's lower bound <= level),
    ``whole`` the box lies in it entirely (upper bound <= level: so do its sub-boxes, which need no constraint
    evaluation: ``known``), ``centre_in`` its centre is in the region (a point evaluation only where undecided)."""
    N = lo.shape[0]
    if region.constraint is None or region._prog is None:
        ones = np.ones(N, bool)
        return ones, ones, ones
    keep, whole = known.copy(), known.copy()
    todo = np.flatnonzero(~known)
    if todo.size:
        clo, chi = region.constraint_interval(lo[todo], hi[todo])
        keep[todo] = clo <= region.level  # NaN (undefined on the whole box) and > level are dropped
        whole[todo] = chi <= region.level
    centre = whole.copy()
    open_ = np.flatnonzero(keep & ~whole)
    if open_.size:
        c = 0.5 * lo[open_] + 0.5 * hi[open_]
        centre[open_] = region.contains(c)
    return keep, whole, centre


def _search(interval: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]], point: Callable[[np.ndarray], np.ndarray],
            region: Region, budget: Budget, paving: tuple[np.ndarray, np.ndarray] | None, sense: str, label: str,
            progress: Progress | None = None, workers: int | None = None) -> Enclosure:
    start = time.perf_counter()
    box = np.asarray(region.box)
    width0 = np.where(box[:, 1] > box[:, 0], box[:, 1] - box[:, 0], 1.0)
    lo, hi = paving if paving is not None else region.paving(budget, depth=4)
    evaluations = 0
    best, arg = -np.inf, None

    def block(lo: np.ndarray, hi: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, ...]:
        keep, whole, inside = _constraint_split(region, lo, hi, known)
        lo, hi, whole, inside = lo[keep], hi[keep], whole[keep], inside[keep]
        _, fhi = interval(lo, hi)
        fhi = np.where(np.isnan(fhi), np.inf, fhi)
        c = 0.5 * lo + 0.5 * hi
        vals = point(c)
        vals = np.where(inside & np.isfinite(vals), vals, -np.inf)
        return lo, hi, fhi, vals, whole

    # one objective's searches are short (the invariant set's extents, Theorem 2's constants): forking a pool for
    # each costs more than it saves (the workers copy the pages they touch), so they run in process unless asked
    chunks = _Chunks(block, 1 if workers is None else workers)

    def evaluate(lo: np.ndarray, hi: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, ...]:
        nonlocal best, arg, evaluations
        parts = chunks(lo, hi, known)
        lo, hi, fhi, vals, whole = (np.concatenate([p[i] for p in parts]) for i in range(5))
        evaluations += 2 * lo.shape[0]
        if vals.size and vals.max() > best:
            j = int(np.argmax(vals))
            best, arg = float(vals[j]), tuple(float(v) for v in 0.5 * lo[j] + 0.5 * hi[j])
        return lo, hi, fhi, vals, whole

    def loop(lo: np.ndarray, hi: np.ndarray) -> Enclosure:
        lo, hi, fhi, _, whole = evaluate(lo, hi, np.zeros(lo.shape[0], bool))
        if lo.shape[0] == 0:
            raise RegionError(f"the region is empty: no point of the box {list(region.box)} has constraint <= {region.level:g}")
        converged = False
        stopped_by = "max_rounds"
        sign = 1.0 if sense == "sup" else -1.0

        def report(k: int, upper: float, done: bool) -> None:
            if progress is not None:
                progress({"label": label, "sense": sense, "round": k, "boxes": int(lo.shape[0]), "evaluations": evaluations,
                          "bound": sign * upper, "estimate": sign * best, "done": done})

        for k in range(budget.max_rounds):
            keep = fhi >= best
            lo, hi, fhi, whole = lo[keep], hi[keep], fhi[keep], whole[keep]
            upper = float(fhi.max())
            report(k, upper, False)
            scale = max([abs(v) for v in (best, upper) if np.isfinite(v)], default=0.0)
            tol = max(budget.abs_tol, budget.rel_tol * scale)
            if np.isfinite(best) and np.isfinite(upper) and upper - best <= tol:
                converged, stopped_by = True, "converged"
                break
            if lo.shape[0] > budget.max_pool:
                stopped_by = "max_pool"
                break
            if evaluations >= budget.max_evaluations:
                stopped_by = "max_evaluations"
                break
            if budget.seconds is not None and time.perf_counter() - start > budget.seconds:
                stopped_by = "seconds"
                break
            cand = np.flatnonzero(fhi > best + tol)
            if cand.size > budget.batch:
                cand = cand[np.argpartition(-fhi[cand], budget.batch)[: budget.batch]]
            rest = np.ones(lo.shape[0], bool)
            rest[cand] = False
            nlo, nhi = _bisect(lo[cand], hi[cand], width0)
            nlo, nhi, nf, _, nw = evaluate(nlo, nhi, np.concatenate([whole[cand], whole[cand]]))
            lo, hi, fhi = np.concatenate([lo[rest], nlo]), np.concatenate([hi[rest], nhi]), np.concatenate([fhi[rest], nf])
            whole = np.concatenate([whole[rest], nw])
        upper = float(fhi.max()) if fhi.size else best
        report(budget.max_rounds, upper, True)
        return Enclosure(upper, best, arg, converged, sense, int(lo.shape[0]), evaluations, time.perf_counter() - start, label,
                         stopped_by)

    try:
        return loop(lo, hi)
    finally:
        chunks.close()


class VectorQuantity(Quantity):
    """``k`` functions of the box coordinates at once, for :func:`bound_all` (one evaluation serves every one).

    ``interval(lo, hi) -> (flo, fhi)`` and ``point(x) -> values``, arrays of shape ``(N, k)`` for ``N`` boxes
    (points); ``labels``: one per column.  A column may be NaN where the function is undefined on the whole box.
    """

    def __init__(self, interval: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
                 point: Callable[[np.ndarray], np.ndarray], symbols: Sequence[sp.Symbol], labels: Sequence[str]) -> None:
        self._interval, self._point = interval, point
        self.symbols = tuple(symbols)
        self.labels = tuple(labels)
        self.label = ", ".join(self.labels)

    def interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._interval(lo, hi)

    def point(self, x: np.ndarray) -> np.ndarray:
        return self._point(x)


def bound_all(quantity: VectorQuantity, objectives: Sequence[tuple[int, str]], region: Region,
              budget: Budget | None = None, paving: tuple[np.ndarray, np.ndarray] | None = None,
              progress: Progress | None = None, label: str = "", workers: int | None = None) -> list[Enclosure]:
    """Guaranteed bounds of several objectives over ``region`` in one branch and bound with one shared pool of boxes.

    ``objectives``: ``(column, "sup" | "inf")`` pairs of ``quantity``'s columns; the result has one
    :class:`Enclosure` per objective, in order (each ``bound`` an enclosure by construction, ``estimate`` a value
    at a point of the region).  Every box carries the enclosures of every column, so one evaluation of the law
    serves all of them (separate :func:`maximize` / :func:`minimize` calls would pave and evaluate the region once
    per objective).  A box leaves the pool when its bound of every objective is below the value attained there
    (it holds no extremum); each round splits, for every
    objective not yet converged, its worst boxes (``budget.batch`` shared among them), along the relatively widest
    side.  ``evaluations`` of every enclosure is the shared work (box evaluations: interval + centre value).
    Sub-boxes of a box inside the region entirely need no constraint evaluation; centres are evaluated only where the
    box straddles the region's boundary.  ``workers``: processes that evaluate each round's boxes (default
    :func:`default_workers`); every box is evaluated by itself, so the result is the same for every number.
    """
    budget = budget or Budget()
    start = time.perf_counter()
    K = len(objectives)
    cols = np.array([c for c, _ in objectives], dtype=int)
    sign = np.array([1.0 if s == "sup" else -1.0 for _, s in objectives])
    if not all(s in ("sup", "inf") for _, s in objectives):
        raise ValueError(f"objective senses must be 'sup' or 'inf', got {[s for _, s in objectives]}")
    labels = [f"{s} {quantity.labels[c] if c < len(quantity.labels) else c}" for c, s in objectives]
    box = np.asarray(region.box)
    width0 = np.where(box[:, 1] > box[:, 0], box[:, 1] - box[:, 0], 1.0)
    lo, hi = paving if paving is not None else region.paving(budget, depth=4)
    evaluations = 0
    best = np.full(K, -np.inf)
    arg: list[tuple[float, ...] | None] = [None] * K
    dropped = np.full(K, -np.inf)

    def block(lo: np.ndarray, hi: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, ...]:
        keep, whole, inside = _constraint_split(region, lo, hi, known)
        lo, hi, whole, inside = lo[keep], hi[keep], whole[keep], inside[keep]
        if not lo.shape[0]:
            return lo, hi, np.zeros((0, K)), np.zeros((0, K)), whole
        flo, fhi = quantity.interval(lo, hi)
        with np.errstate(invalid="ignore"):
            U = np.where(sign > 0, fhi[:, cols], -flo[:, cols])
        U = np.where(np.isnan(U), np.inf, U)
        V = np.full((lo.shape[0], K), -np.inf)
        at = np.flatnonzero(inside)  # values only at centres in the region (the others would be dropped anyway)
        if at.size:
            c = 0.5 * lo[at] + 0.5 * hi[at]
            with np.errstate(invalid="ignore"):
                Vc = np.asarray(quantity.point(c), dtype=float)[:, cols] * sign
            V[at] = np.where(np.isfinite(Vc), Vc, -np.inf)
        return lo, hi, U, V, whole

    chunks = _Chunks(block, workers)

    def evaluate(lo: np.ndarray, hi: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        nonlocal evaluations
        parts = chunks(lo, hi, known)
        lo, hi, U, V, whole = (np.concatenate([p[i] for p in parts]) for i in range(5))
        evaluations += 2 * lo.shape[0]
        if not lo.shape[0]:
            return lo, hi, U, whole
        j = np.argmax(V, axis=0)
        for k in np.flatnonzero(V[j, np.arange(K)] > best):
            best[k] = float(V[j[k], k])
            arg[k] = tuple(float(v) for v in 0.5 * lo[j[k]] + 0.5 * hi[j[k]])
        return lo, hi, U, whole

    try:
        lo, hi, U, whole = evaluate(lo, hi, np.zeros(lo.shape[0], bool))
        if lo.shape[0] == 0:
            raise RegionError(f"the region is empty: no point of the box {list(region.box)} has constraint <= {region.level:g}")
        converged = np.zeros(K, bool)
        stopped = "max_rounds"
        upper = np.full(K, np.inf)
        tol = np.full(K, budget.abs_tol)

        def report(k: int, done: bool) -> None:
            if progress is None:
                return
            open_ = np.flatnonzero(~converged)
            w = int(open_[np.argmax(upper[open_] - best[open_])]) if open_.size else 0
            progress({"label": label or quantity.label, "sense": f"{K} bounds, worst {labels[w]}", "round": k,
                      "boxes": int(lo.shape[0]), "evaluations": evaluations, "bound": float(sign[w] * upper[w]),
                      "estimate": float(sign[w] * best[w]), "done": done})

        for k in range(budget.max_rounds):
            upper = np.maximum(np.max(U, axis=0), np.maximum(dropped, best))
            scale = np.maximum(np.where(np.isfinite(best), np.abs(best), 0.0), np.where(np.isfinite(upper), np.abs(upper), 0.0))
            tol = np.maximum(budget.abs_tol, budget.rel_tol * scale)
            converged = np.isfinite(best) & np.isfinite(upper) & (upper - best <= tol)
            useful = U > (best + tol)[None, :]  # worth splitting for that objective
            drop = np.all(U < best[None, :], axis=1)  # cannot hold any extremum: below every attained value
            if drop.any():
                dropped = np.maximum(dropped, np.max(U[drop], axis=0))
                lo, hi, U, useful, whole = lo[~drop], hi[~drop], U[~drop], useful[~drop], whole[~drop]
            report(k, False)
            if converged.all():
                stopped = "converged"
                break
            if lo.shape[0] > budget.max_pool:
                stopped = "max_pool"
                break
            if evaluations >= budget.max_evaluations:
                stopped = "max_evaluations"
                break
            if budget.seconds is not None and time.perf_counter() - start > budget.seconds:
                stopped = "seconds"
                break
            todo = np.flatnonzero(~converged)
            quota = max(1, budget.batch // max(1, todo.size))
            chosen = np.zeros(lo.shape[0], bool)
            for j in todo:
                cand = np.flatnonzero(useful[:, j])
                if cand.size > quota:
                    cand = cand[np.argpartition(-U[cand, j], quota)[:quota]]
                chosen[cand] = True
            if not chosen.any():  # nothing left to split (every open objective is attained up to rounding)
                stopped = "converged"
                break
            nlo, nhi = _bisect(lo[chosen], hi[chosen], width0)
            nlo, nhi, nU, nw = evaluate(nlo, nhi, np.concatenate([whole[chosen], whole[chosen]]))
            lo, hi, U = np.concatenate([lo[~chosen], nlo]), np.concatenate([hi[~chosen], nhi]), np.concatenate([U[~chosen], nU])
            whole = np.concatenate([whole[~chosen], nw])
        upper = np.maximum(np.max(U, axis=0) if U.shape[0] else np.full(K, -np.inf), np.maximum(dropped, best))
        converged = np.isfinite(best) & np.isfinite(upper) & (upper - best <= tol)
        report(budget.max_rounds, True)
        seconds = time.perf_counter() - start
        out = []
        for j in range(K):
            b, e = float(sign[j] * upper[j]), float(sign[j] * best[j])
            out.append(Enclosure(b, e, arg[j], bool(converged[j]), objectives[j][1], int(lo.shape[0]), evaluations, seconds,
                                 labels[j], "converged" if converged[j] else stopped))
        return out
    finally:
        chunks.close()
