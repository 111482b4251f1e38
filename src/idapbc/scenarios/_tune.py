"""``idapbc tune``: design by specification (issue 25, item 4).

A user states input limits ``[LO, HI]`` (per input), the region of initial states (default: the scenario's
``q0, p0``; ``--region COORD=LO:HI`` a box of initial configurations at rest) and, optionally, a rate target.
:func:`tune` searches the scenario's free gains (:func:`free_gains`: the numbers of ``[design]`` and
``design.gains``, and the law's numeric ``[controller]`` parameters) for a design whose

* certificate holds (``certificate.ok``; a failed or unproved certificate rejects the candidate),
* *guaranteed* input range over the invariant set (the sublevel set of ``Hd`` through the region's initial
  states, :func:`idapbc.bounds.guaranteed_inputs`) lies inside the limits,

and, among those, maximises the convergence rate (``-max Re`` of the eigenvalues of the closed loop linearised
at ``(q*, 0)``, :func:`idapbc.sim.linearize_closed_loop`; the 2 % settling time over starts of the region is
reported beside it).  With a rate target (``min_rate``) it maximises the guaranteed margin to the limits among
the candidates at least that fast.

The search is deterministic (seeded) and counts work in candidates:

1. **Screen** (``budget`` candidates): the scenario's own gains, a seeded Latin hypercube over the gain box
   (log scale for positive ranges), then a pattern search (each gain times / divided by a step that halves when
   no move improves) around the best candidate.  A screened candidate is designed, certified, linearised,
   simulated from the region's starts, and its law evaluated at a dense seeded sample of the invariant set
   (values *at points of the set*: an inner estimate of the range, never a guarantee; a candidate whose sample
   leaves the limits cannot have a guaranteed range inside them, so it is infeasible without the enclosure).
2. **Verify** (at most ``verify`` candidates): the screened candidates the sample does not rule out, best first,
   get their guaranteed ranges.  The ranges are wider than the sample (by the enclosure's overestimate); the
   ratio measured on each verified candidate is used to skip the candidates whose sample, widened by it, would
   not fit.  The first verified candidate whose guaranteed range fits is the answer when the objective ranks it
   first among the remaining ones.

Candidates run in this process or on Dask (``scheduler``): each is a plain function of plain data
(:func:`evaluate_candidate`), the batches are formed from the results of the batches before, and results are
read in submission order, so both give the same answer.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from idapbc.errors import IdapbcError, ScenarioError
from idapbc.scenarios._bounds_study import _applicable, _box_of, _legs, scenario_toml
from idapbc.scenarios._scenario import Scenario, load_scenario

__all__ = [
    "GainRange",
    "evaluate_candidate",
    "format_tune",
    "free_gains",
    "parse_gain_ranges",
    "parse_limits",
    "parse_region",
    "plot_tradeoff",
    "tune",
    "tuned_toml",
]

SCREEN_SAMPLES = 4000  # points of the invariant set per screened candidate
SETTLING_STARTS = 8  # starts of a --region box simulated per candidate
_SHARED_PIECES = ("model", "law", "design", "certificate", "compiled", "bounds", "law_basis", "controller", "native")
NOT_GAINS = ("time_budget", "degree", "seed", "samples")  # numbers of [design] that are settings, not gains
RANGE_DOWN, RANGE_UP = 10.0, 4.0  # default range of a positive gain v: [v / 10, 4 v]


# ----------------------------------------------------------------------------- the specification
@dataclass(frozen=True)
class GainRange:
    """One free gain: its dotted scenario key, the scenario's value and the searched interval."""

    key: str
    value: float
    lo: float
    hi: float

    @property
    def log(self) -> bool:
        return self.lo > 0

    def at(self, s: float) -> float:
        """The gain at the unit coordinate ``s`` in [0, 1] (geometric when ``log``)."""
        s = min(1.0, max(0.0, s))
        if self.log:
            return float(math.exp(math.log(self.lo) + s * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + s * (self.hi - self.lo))

    def unit(self, v: float) -> float:
        if self.hi == self.lo:
            return 0.5
        if self.log:
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    @property
    def name(self) -> str:
        return self.key.split(".")[-1]


def parse_limits(text: str, m: int, names: Sequence[str]) -> tuple[list[float], list[float]]:
    """``"LO:HI"`` (every input) or ``"LO1:HI1,...,LOm:HIm"`` -> (lower, upper)."""
    parts = [s.strip() for s in str(text).split(",") if s.strip()]
    if len(parts) not in (1, m):
        raise ScenarioError(f"--inputs {text!r}: give one LO:HI for every input or {m} of them ({', '.join(names)}), e.g. --inputs 1:60")
    lo, hi = [], []
    for part in parts:
        a, sep, b = part.partition(":")
        try:
            x, y = float(a), float(b)
        except ValueError:
            x = y = math.nan
        if not sep or not (math.isfinite(x) and math.isfinite(y)):
            raise ScenarioError(f"--inputs {text!r}: {part!r} is not LO:HI with finite numbers, e.g. --inputs 1:60")
        if x >= y:
            raise ScenarioError(f"--inputs {text!r}: LO = {x:g} must be below HI = {y:g}")
        lo.append(x)
        hi.append(y)
    if len(lo) == 1:
        lo, hi = lo * m, hi * m
    return lo, hi


def parse_region(
    specs: Sequence[str], names: Sequence[str], q0: Sequence[float], leg_starts: Sequence[Sequence[float]] | None = None
) -> list[tuple[float, float]] | dict[str, list[list[tuple[float, float]] | None]] | None:
    """``["x=3.5:4.5,y=-2.5:-1.5", ...]`` -> a box of initial configurations at rest (other coordinates at ``q0``).

    With ``leg_starts`` (one start configuration per leg of ``simulation.legs``), ``COORD=LO:HI`` applies to every
    leg and ``COORD@K=LO:HI`` to leg ``K`` only (numbered from 0, as ``leg 0``, ``leg 1``); a leg's other coordinates
    stay at its own start, and a leg no item names keeps its own start (``None``).  Returns ``{"legs": [box or
    None, ...]}`` then, a box (or None) without legs."""
    items = [s.strip() for spec in specs for s in str(spec).split(",") if s.strip()]
    if not items:
        return None
    starts = [list(q0)] if leg_starts is None else [list(q) for q in leg_starts]
    boxes: list[list[tuple[float, float]] | None] = [None] * len(starts)
    parsed = []
    for item in items:
        name, sep, rng = item.partition("=")
        a, sep2, b = rng.partition(":")
        name, at, leg_text = name.strip().partition("@")
        name = name.strip()
        if not sep or not sep2:
            raise ScenarioError(f"--region {item!r}: expected COORD=LO:HI (every leg) or COORD@LEG=LO:HI, e.g. {names[0]}=3.5:4.5")
        if name not in names:
            raise ScenarioError(f"--region {item!r}: unknown coordinate {name!r}; the coordinates are {list(names)}")
        leg = None
        if at:
            try:
                leg = int(leg_text)
            except ValueError:
                leg = -1
            if not 0 <= leg < len(starts):
                have = f"legs 0 to {len(starts) - 1}" if leg_starts is not None else "no legs (only @0)"
                raise ScenarioError(f"--region {item!r}: LEG must be a leg number; the scenario has {have}")
        try:
            x, y = float(a), float(b)
        except ValueError:
            raise ScenarioError(f"--region {item!r}: LO and HI must be numbers") from None
        if not (math.isfinite(x) and math.isfinite(y)) or x > y:
            raise ScenarioError(f"--region {item!r}: need finite LO <= HI")
        parsed.append((list(names).index(name), leg, (x, y)))
    for general in (True, False):  # every-leg items first, then a leg's own items override them
        for i, leg, rng_ in parsed:
            if (leg is None) != general:
                continue
            for k in range(len(starts)) if leg is None else [leg]:
                if boxes[k] is None:
                    boxes[k] = [(float(v), float(v)) for v in starts[k]]
                boxes[k][i] = rng_
    if leg_starts is None:
        return boxes[0]
    return {"legs": boxes}


def _leg_box(region: Any, leg: int) -> list[tuple[float, float]] | None:
    """The box of initial configurations of leg ``leg``: ``region`` is None, a box (every leg) or ``{"legs": [...]}``."""
    if not region:
        return None
    if isinstance(region, Mapping):
        legs = region.get("legs") or []
        return legs[leg] if leg < len(legs) else None
    return region


def _get(config: Mapping[str, Any], key: str) -> Any:
    cur: Any = config
    for k in key.split("."):
        if not isinstance(cur, Mapping) or k not in cur:
            return None
        cur = cur[k]
    return cur


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def free_gains(scenario: Scenario) -> list[GainRange]:
    """The gains a search may change: every number of ``[design]`` and ``design.gains`` (shaping gains, ``Kv``,
    ``Md`` parameters such as ``mbar``) and the law's numeric ``[controller]`` parameters (from its ``@law``
    declaration), each over ``[v / 10, 4 v]`` (positive values; others need ``--gains``)."""
    from idapbc.control import law_spec

    config = scenario.config
    out: list[GainRange] = []
    design = dict(config.get("design", {}))
    for k, v in dict(design.get("gains", {})).items():
        if _number(v):
            out.append(_default_range(f"design.gains.{k}", float(v)))
    for k, v in design.items():
        if k not in ("gains", *NOT_GAINS) and _number(v):
            out.append(_default_range(f"design.{k}", float(v)))
    ctrl = dict(config.get("controller", {}))
    try:
        spec = law_spec(ctrl.get("law", "ida-pbc"))
    except Exception:  # an unknown law is reported by the scenario itself
        spec = None
    for p in getattr(spec, "params", ()) or ():
        v = ctrl.get(p.name)
        if p.kind in ("matrix", "number", "positive", "vector_or_number") and _number(v):
            out.append(_default_range(f"controller.{p.name}", float(v)))
    return [g for g in out if g.lo != g.hi]


def _default_range(key: str, v: float) -> GainRange:
    if v > 0:
        return GainRange(key, v, v / RANGE_DOWN, v * RANGE_UP)
    return GainRange(key, v, v, v)  # zero / negative: fixed unless --gains gives a range


def parse_gain_ranges(specs: Sequence[str], scenario: Scenario) -> list[GainRange]:
    """``["k3=0.01:1,Kv=0.5:5", ...]``: exactly these gains are free (a dotted key or its last part)."""
    items = [s.strip() for spec in specs for s in str(spec).split(",") if s.strip()]
    known = free_gains(scenario)
    if not items:
        if not known:
            raise ScenarioError(
                f"{scenario.name}: the scenario exposes no numeric gain to tune; name them with "
                "--gains KEY=LO:HI (e.g. --gains design.Kv=0.5:5)"
            )
        return known
    by_name: dict[str, list[str]] = {}
    for g in known:
        by_name.setdefault(g.name, []).append(g.key)
    out = []
    for item in items:
        name, sep, rng = item.partition("=")
        a, sep2, b = rng.partition(":")
        name = name.strip()
        if not sep or not sep2:
            raise ScenarioError(f"--gains {item!r}: expected NAME=LO:HI, e.g. --gains Kv=0.5:5")
        if "." in name:
            key = name
        elif len(by_name.get(name, [])) == 1:
            key = by_name[name][0]
        else:
            raise ScenarioError(
                f"--gains {item!r}: {name!r} is not one of the scenario's gains "
                f"{sorted({g.key for g in known})} (or ambiguous: use the dotted key)"
            )
        value = _get(scenario.config, key)
        if not _number(value):
            raise ScenarioError(f"--gains {item!r}: {key} is not a number in the scenario")
        try:
            x, y = float(a), float(b)
        except ValueError:
            raise ScenarioError(f"--gains {item!r}: LO and HI must be numbers") from None
        if not (math.isfinite(x) and math.isfinite(y)) or x >= y:
            raise ScenarioError(f"--gains {item!r}: need finite LO < HI")
        out.append(GainRange(key, float(value), x, y))
    return out


# ----------------------------------------------------------------------------- one candidate
def _config_with(base: Mapping[str, Any], gains: Mapping[str, float], lower: Sequence[float], upper: Sequence[float]) -> dict[str, Any]:
    cfg = copy.deepcopy(dict(base))
    for key, v in gains.items():
        cur = cfg
        parts = key.split(".")
        for k in parts[:-1]:
            cur = cur.setdefault(k, {})
        cur[parts[-1]] = float(v)
    cfg.setdefault("bounds", {})
    cfg["bounds"] = dict(cfg["bounds"], lower=[float(v) for v in lower], upper=[float(v) for v in upper])
    return cfg


def _candidate_scenario(spec: Mapping[str, Any]) -> Scenario:
    base = load_scenario(spec["scenario"], list(spec.get("overrides", ())))
    cfg = _config_with(base.config, spec["gains"], spec["lower"], spec["upper"])
    return Scenario(name=base.name, source=f"{base.source} (tune candidate)", config=cfg, base_dir=base.base_dir)


def _region_starts(
    spec: Mapping[str, Any], design: Any, leg_starts: list[tuple[list[float], list[float]]], leg: int = 0
) -> list[tuple[list[float], list[float]]]:
    """The starts whose Hd level defines leg ``leg``'s invariant set: the leg's own, or for its ``--region`` box the
    box's corners at rest and a state at q* whose kinetic energy is an upper bound of ``Vd - Vd*`` over the box."""
    box = _leg_box(spec.get("region"), int(leg))
    if not box:
        return leg_starts
    import itertools

    import sympy as sp

    from idapbc.bounds import Region, ScalarQuantity, maximize

    model = design.model
    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    q = tuple(model.coordinates)
    Vd = sp.sympify(design.Vd).xreplace(sub)
    star = {s: sp.Float(v, 30) for s, v in zip(q, design.target, strict=True)}
    shifted = Vd - sp.Float(float(sp.N(Vd.xreplace(star), 30)), 17)
    qbox = tuple((float(a), float(b)) for a, b in box)
    widened = tuple((a, b) if b > a else (a, a + 1e-12 * max(1.0, abs(a))) for a, b in qbox)
    reg = Region(q, widened, shifted, math.inf)
    from idapbc.bounds import Budget

    sup = maximize(ScalarQuantity(shifted, q, "Vd - Vd* over the region"), reg, Budget(rel_tol=1e-3, max_evaluations=20_000))
    if not math.isfinite(sup.bound):
        raise ScenarioError("sup (Vd - Vd*) over the --region box is not proved finite; give a smaller box")
    minv = np.asarray(sp.lambdify(q, sp.Matrix(design.Md_inv).xreplace(sub), modules="numpy")(*design.target), float)
    p = [0.0] * model.n
    p[0] = math.sqrt(2.0 * max(sup.bound, 0.0) / max(minv[0, 0], 1e-300)) * (1.0 + 1e-9) + 1e-12
    corners = [([float(c) for c in corner], [0.0] * model.n) for corner in itertools.product(*[(a, b) for a, b in qbox])]
    return [([float(v) for v in design.target], p), *corners[:64]]


def _sample_set(
    design: Any, starts: Sequence[tuple[Sequence[float], Sequence[float]]], samples: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """States of the sublevel set of Hd through ``starts`` (q uniform in a grown box, kept where Vd - Vd* <= c;
    p on the ellipsoid 1/2 p'Md^-1 p = c - (Vd - Vd*) for half, inside it for the rest).  Points, not a bound."""
    import sympy as sp

    from idapbc.bounds import hd_level

    model = design.model
    n = model.n
    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    q = list(model.coordinates)
    fV = sp.lambdify(q, sp.sympify(design.Vd).xreplace(sub), modules="numpy")
    fMd = sp.lambdify(q, list(sp.Matrix(design.Md).xreplace(sub)), modules="numpy")
    vstar = float(fV(*design.target))
    c = float(hd_level(design, starts))
    pts = np.array([list(s[0]) for s in starts] + [list(design.target)], dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if model.domain is not None:
        dom = np.asarray(model.domain, dtype=float)
        lo, hi = np.minimum(lo, dom[:, 0]), np.maximum(hi, dom[:, 1])
    pad = np.maximum(0.25 * (hi - lo), 0.1)
    lo, hi = lo - pad, hi + pad
    rng = np.random.default_rng(seed)
    draw = max(4 * samples, 20_000)
    kept = np.zeros((0, n))
    for _ in range(10):
        Q = lo + (hi - lo) * rng.random((draw, n))
        with np.errstate(all="ignore"):
            v = np.asarray(fV(*Q.T), dtype=float) * np.ones(draw) - vstar
        kept = Q[np.isfinite(v) & (v <= c)]
        w = hi - lo
        grew = False
        for i in range(n):
            if kept.size and np.any(kept[:, i] < lo[i] + 0.02 * w[i]):
                lo[i] -= 0.5 * w[i]
                grew = True
            if kept.size and np.any(kept[:, i] > hi[i] - 0.02 * w[i]):
                hi[i] += 0.5 * w[i]
                grew = True
        if not grew:
            break
    Q = kept[:samples]
    if Q.shape[0] == 0:
        return np.zeros((0, n)), np.zeros((0, n))
    N = Q.shape[0]
    with np.errstate(all="ignore"):
        v = np.asarray(fV(*Q.T), dtype=float) * np.ones(N) - vstar
        Mds = np.stack([np.broadcast_to(np.asarray(e, dtype=float), (N,)) for e in fMd(*Q.T)], axis=1).reshape(N, n, n)
    L = np.linalg.cholesky(0.5 * (Mds + np.swapaxes(Mds, 1, 2)))
    d = rng.standard_normal((N, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    radius = np.where(np.arange(N) % 2 == 0, 1.0, rng.random(N) ** (1.0 / n)) * np.sqrt(np.maximum(2.0 * (c - v), 0.0))
    P = np.einsum("kij,kj->ki", L, d * radius[:, None])
    return Q, P


def _settling(sc: Scenario, starts: Sequence[tuple[Sequence[float], Sequence[float]]]) -> tuple[float | None, bool, list]:
    """Largest 2 % settling time over the starts (None: one did not settle), every run completed, the runs'
    unsaturated input extremes."""
    worst = 0.0
    completed = True
    extremes = []
    for q0, p0 in starts:
        cfg = copy.deepcopy(dict(sc.config))
        cfg["simulation"] = dict(cfg.get("simulation", {}), q0=[float(v) for v in q0], p0=[float(v) for v in p0])
        run = Scenario(name=sc.name, source=sc.source, config=cfg, base_dir=sc.base_dir)
        run.preset(**{k: sc.built(k) for k in _SHARED_PIECES if sc.built(k) is not None})  # only q0, p0 differ
        traj = run.run()
        st = traj.metrics.get("settling_time")
        completed &= traj.metrics.get("stop_reason", "completed") == "completed"
        worst = math.inf if st is None else max(worst, float(st))
        u = traj.u_unsat if traj.u_unsat is not None and np.size(traj.u_unsat) else traj.u
        extremes.append((np.min(u, axis=0).tolist(), np.max(u, axis=0).tolist()))
    return (None if not math.isfinite(worst) else worst), bool(completed), extremes


def _rate(lin: Any) -> tuple[float, int]:
    """``-max Re`` of the closed-loop eigenvalues that feedback can move: the plant's uncontrollable eigenvalues
    (PBH test; fixed under every smooth feedback, e.g. the spatial UCDR's out-of-plane swing) are left out, one
    closed-loop eigenvalue each.  Returns (rate, how many were left out)."""
    eig = list(np.asarray(lin.eigenvalues, dtype=complex))
    fixed = 0
    for v in np.asarray(lin.uncontrollable, dtype=complex).reshape(-1):
        if not eig:
            break
        k = int(np.argmin([abs(e - v) for e in eig]))
        if abs(eig[k] - v) <= 1e-6 * max(1.0, abs(v)) + 10 * lin.tol:
            eig.pop(k)
            fixed += 1
    if not eig:
        return 0.0, fixed
    return float(-max(e.real for e in eig)) + 0.0, fixed


def evaluate_candidate(spec: Mapping[str, Any]) -> dict[str, Any]:
    """One candidate (plain data in, plain data out, so Dask can ship it).

    ``spec``: ``scenario``, ``overrides``, ``gains`` ({key: value}), ``lower``/``upper`` (the limits),
    ``region`` (a box of initial q, or None), ``seed``, ``stage`` (``"screen"`` or ``"verify"``) and, for
    ``verify``, ``bounds_budget`` (None: the default :class:`~idapbc.bounds.BoundsBudget`).
    """
    from idapbc.bounds import hd_level
    from idapbc.sim import linearize_closed_loop

    out: dict[str, Any] = {"gains": dict(spec["gains"]), "stage": spec["stage"]}
    t0 = time.perf_counter()
    try:
        sc = _candidate_scenario(spec)
        _applicable(sc)
        legs = _legs(sc)
        lo, hi = np.asarray(spec["lower"], float), np.asarray(spec["upper"], float)
        rates, sampled_lo, sampled_hi, certs = [], np.full(lo.size, math.inf), np.full(lo.size, -math.inf), []
        guaranteed_lo, guaranteed_hi = np.full(lo.size, math.inf), np.full(lo.size, -math.inf)
        proved, evaluations, level, uncontrollable = True, 0, [], 0
        settle_starts: list[tuple[list[float], list[float]]] = []
        set_levels: list[float] = []
        for k, (leg, starts, _origin) in enumerate(legs):
            design = leg.design
            cert = leg.certificate
            certs.append(cert.status)
            ctrl = leg.controller
            lin = linearize_closed_loop(ctrl)
            rate, fixed = _rate(lin)
            rates.append(rate)
            uncontrollable = max(uncontrollable, fixed)
            region_starts = _region_starts(spec, design, [(list(a), list(b)) for a, b in starts], k)
            set_levels.append(float(hd_level(design, region_starts)))  # the level of the leg's invariant set
            if spec["stage"] == "screen":
                Q, P = _sample_set(design, region_starts, int(spec.get("samples", SCREEN_SAMPLES)), int(spec.get("seed", 0)))
                U = np.array([np.asarray(ctrl.unsaturated(a, b), float) for a, b in zip(Q, P, strict=True)])
                U = U[np.all(np.isfinite(U), axis=1)] if U.size else U
                if U.size:
                    sampled_lo, sampled_hi = np.minimum(sampled_lo, U.min(axis=0)), np.maximum(sampled_hi, U.max(axis=0))
            else:
                from idapbc.bounds import BoundsBudget, guaranteed_inputs

                budget = spec.get("bounds_budget")
                res = guaranteed_inputs(
                    design,
                    region_starts,
                    lower=lo,
                    upper=hi,
                    margin=ctrl.margin,
                    box=_box_of(leg, []),
                    budget=BoundsBudget(**budget) if budget else None,
                )
                evaluations += res.evaluations
                proved &= res.proved
                guaranteed_lo = np.minimum(guaranteed_lo, np.asarray(res.lower, float))
                guaranteed_hi = np.maximum(guaranteed_hi, np.asarray(res.upper, float))
                level.append(float(res.region.level))
            if k == 0:
                box = _leg_box(spec.get("region"), 0)
                if box:
                    rng = np.random.default_rng(int(spec.get("seed", 0)))
                    b = np.asarray(box, float)
                    settle_starts = [
                        (list(b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random(b.shape[0])), [0.0] * b.shape[0]) for _ in range(SETTLING_STARTS)
                    ]
                else:
                    settle_starts = [(list(a), list(b)) for a, b in starts]
        settling, completed, runs = (
            _settling(sc, settle_starts) if not legs[0][0].config.get("simulation", {}).get("legs") else (None, True, [])
        )
        if sc.config.get("simulation", {}).get("legs"):  # the whole multi-leg run
            traj = sc.run()
            settling = traj.metrics.get("settling_time")
            completed = traj.metrics.get("stop_reason", "completed") == "completed"
        out.update(
            uncontrollable_modes=uncontrollable,
            ok=True,
            certificate=certs,
            rate=min(rates),
            rates=rates,
            settling_time=settling,
            runs_completed=completed,
            set_levels=set_levels,
        )
        if spec["stage"] == "screen":
            fin = bool(np.all(np.isfinite(sampled_lo)) and np.all(np.isfinite(sampled_hi)))
            out.update(
                sampled=[[float(a), float(b)] for a, b in zip(sampled_lo, sampled_hi, strict=True)] if fin else None,
                sampled_margin=float(np.min(np.minimum(sampled_lo - lo, hi - sampled_hi))) if fin else None,
            )
        else:
            fin = bool(proved and np.all(np.isfinite(guaranteed_lo)) and np.all(np.isfinite(guaranteed_hi)))
            margin = float(np.min(np.minimum(guaranteed_lo - lo, hi - guaranteed_hi))) if fin else None
            out.update(
                proved=bool(fin),
                evaluations=int(evaluations),
                level=level,
                guaranteed=[[_f(a), _f(b)] for a, b in zip(guaranteed_lo, guaranteed_hi, strict=True)],
                margin=margin,
                fits=bool(fin and margin is not None and margin >= 0),
            )
    except IdapbcError as exc:
        out.update(ok=False, reason=" ".join(line.strip() for line in str(exc).splitlines() if line.strip()))
    out["seconds"] = time.perf_counter() - t0
    return out


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# ----------------------------------------------------------------------------- the search
class _Evaluator:
    """Runs batches of candidate specs in this process or on Dask; results in submission order."""

    def __init__(self, scheduler: str | None) -> None:
        self.client = None
        if scheduler:
            try:
                from dask.distributed import Client
            except ImportError as exc:
                raise ScenarioError("--scheduler needs Dask: pip install 'idapbc[dask]'") from exc
            self.client = Client(scheduler)

    def map(self, specs: Sequence[Mapping[str, Any]], done: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
        if self.client is None:
            out = []
            for s in specs:
                r = evaluate_candidate(s)
                done(r)
                out.append(r)
            return out
        futures = [self.client.submit(evaluate_candidate, dict(s), pure=False) for s in specs]
        out = []
        for fut in futures:  # submission order: the same answer as in process
            r = fut.result()
            done(r)
            out.append(r)
        return out

    def close(self) -> None:
        if self.client is not None:
            self.client.close()


def _lhs(dim: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """A Latin hypercube of ``count`` points in [0, 1]^dim."""
    cut = (np.arange(count)[:, None] + rng.random((count, dim))) / count
    for j in range(dim):
        cut[:, j] = cut[rng.permutation(count), j]
    return cut


def _key(gains: Mapping[str, float]) -> tuple[float, ...]:
    return tuple(round(float(v), 12) for _, v in sorted(gains.items()))


def tune(
    scenario: str | Path,
    limits: str,
    *,
    overrides: Sequence[str] = (),
    region: Sequence[str] = (),
    gains: Sequence[str] = (),
    min_rate: float | None = None,
    budget: int = 24,
    verify: int = 4,
    seed: int = 0,
    scheduler: str | None = None,
    progress: bool = False,
    bounds_budget: Mapping[str, Any] | None = None,
    samples: int = SCREEN_SAMPLES,
) -> dict[str, Any]:
    """Search the free gains of ``scenario`` for certified gains whose guaranteed inputs fit ``limits`` (module
    docstring).  Returns a JSON-ready dict: ``found``, ``chosen`` (gains, rate, settling time, certificate,
    guaranteed ranges, margin), ``thesis`` (the scenario's own gains, screened and verified), ``candidates``
    (every evaluation), ``config`` (the tuned scenario, or None) and the work spent."""
    start = time.perf_counter()
    if not isinstance(budget, int) or budget < 1:
        raise ScenarioError(f"--candidates {budget!r}: give a positive number of candidates, e.g. --candidates 24")
    if not isinstance(verify, int) or verify < 0:
        raise ScenarioError(f"--verify {verify!r}: give how many guaranteed ranges to compute at most (0: screen only)")
    if min_rate is not None and not (math.isfinite(min_rate) and min_rate > 0):
        raise ScenarioError(f"--rate {min_rate!r}: the rate target must be a positive number (1/s)")
    base = load_scenario(scenario, list(overrides))
    _applicable(base)
    model = base.model
    names = list(model.input_names or [f"u{i + 1}" for i in range(model.m)])
    lower, upper = parse_limits(limits, model.m, names)
    sim = dict(base.config.get("simulation", {}))
    q0 = list(sim.get("q0", base.design.target))
    leg_starts = [s[0][0] for _, s, _ in _legs(base)] if sim.get("legs") else None
    box = parse_region(region, list(model.coordinate_names), q0, leg_starts)
    free = parse_gain_ranges(gains, base)
    thesis = {g.key: g.value for g in free}
    common = {
        "scenario": str(scenario),
        "overrides": list(overrides),
        "lower": lower,
        "upper": upper,
        "region": box,
        "seed": seed,
        "samples": int(samples),
        "bounds_budget": dict(bounds_budget) if bounds_budget else None,
    }

    from tqdm import tqdm

    bar = tqdm(total=budget + verify, disable=not progress, file=sys.stderr, unit="candidate", desc=f"tune {base.name}")
    evaluator = _Evaluator(scheduler)
    screened: dict[tuple[float, ...], dict[str, Any]] = {}
    order: list[dict[str, Any]] = []

    def done(r: dict[str, Any]) -> None:
        bar.update(1)
        if r.get("ok") and r["stage"] == "screen":
            bar.set_postfix_str(
                f"rate {r['rate']:.3g} 1/s, sampled margin {r['sampled_margin']:.3g}" if r.get("sampled_margin") is not None else ""
            )

    def run_batch(points: list[dict[str, float]]) -> list[dict[str, Any]]:
        fresh = []
        for p in points:
            if _key(p) not in screened and len(screened) + len(fresh) < budget and all(_key(p) != _key(f) for f in fresh):
                fresh.append(p)
        res = evaluator.map([dict(common, gains=p, stage="screen") for p in fresh], done)
        for p, r in zip(fresh, res, strict=True):
            screened[_key(p)] = r
            order.append(r)
        return res

    def score(r: dict[str, Any]) -> tuple[float, ...]:
        """Higher is better: sampled-feasible first, then the objective."""
        if not r.get("ok") or r.get("sampled_margin") is None:
            return (-2.0, -math.inf)
        feasible = r["sampled_margin"] >= 0 and (min_rate is None or r["rate"] >= min_rate)
        obj = r["sampled_margin"] if min_rate is not None else r["rate"]
        return (1.0 if feasible else 0.0, obj if feasible else r["sampled_margin"])

    try:
        rng = np.random.default_rng(seed)
        dim = len(free)
        run_batch([dict(thesis)])
        n_lhs = max(0, min(budget - 1, max(2 * dim + 2, budget // 2)))
        if n_lhs:
            units = _lhs(dim, n_lhs, rng)
            run_batch([{g.key: g.at(u[j]) for j, g in enumerate(free)} for u in units])
        step = 0.25
        while len(screened) < budget and step > 1e-3:
            best = max(order, key=score)
            centre = {g.key: g.unit(best["gains"][g.key]) for g in free}
            moves = []
            for g in free:
                for sgn in (1.0, -1.0):
                    u = dict(centre)
                    u[g.key] = min(1.0, max(0.0, centre[g.key] + sgn * step))
                    moves.append({h.key: h.at(u[h.key]) for h in free})
            res = run_batch(moves)
            if not res:
                step /= 2.0
                continue
            if max(score(r) for r in res) <= score(best):
                step /= 2.0
        if not any(r.get("ok") for r in order):
            raise ScenarioError(
                f"{base.name}: every one of the {len(order)} candidates was rejected; the scenario's own gains: {order[0].get('reason')}"
            )
        # verification: the sample does not rule them out, best first; skip those the measured overestimate rules out
        pool = [r for r in order if score(r)[0] >= 1.0]
        pool.sort(key=lambda r: score(r)[1], reverse=True)
        widen = 1.0
        verified: list[dict[str, Any]] = []
        chosen = None
        for r in pool:
            if len(verified) >= verify:
                break
            if not _predicted_fit(r["sampled"], lower, upper, widen):
                continue
            v = evaluator.map([dict(common, gains=r["gains"], stage="verify")], done)[0]
            v["sampled"] = r["sampled"]
            verified.append(v)
            if v.get("ok") and v.get("proved"):
                widen = max(widen, _overestimate(v["guaranteed"], r["sampled"]))
            else:
                widen *= 1.5
            if v.get("fits") and (min_rate is None or v["rate"] >= min_rate):
                chosen = v
                break
        thesis_verify = None
        if _key(thesis) in {_key(v["gains"]) for v in verified}:
            thesis_verify = next(v for v in verified if _key(v["gains"]) == _key(thesis))
        elif len(verified) < verify and order[0].get("ok"):
            thesis_verify = evaluator.map([dict(common, gains=thesis, stage="verify")], done)[0]
            thesis_verify["sampled"] = order[0].get("sampled")
            verified.append(thesis_verify)
        # the answer is the best verified candidate that fits (the scenario's own gains, verified last, may beat the
        # first fitting one: the overestimate measured on one candidate made the search skip them)
        fitting = [v for v in verified if v.get("fits") and (min_rate is None or v["rate"] >= min_rate)]
        if fitting:
            chosen = max(fitting, key=lambda v: v["rate"] if min_rate is None else v["margin"])
    finally:
        bar.close()
        evaluator.close()
    config = None
    if chosen is not None:
        config = _config_with(base.config, chosen["gains"], lower, upper)  # a --region box goes in the header
        what = ", ".join(f"{k.split('.')[-1]} = {v:.6g}" for k, v in chosen["gains"].items())
        sec = dict(config.get("scenario", {}))
        sec["description"] = f"{sec.get('description', base.name)}; TUNED by idapbc tune: {what}"
        config["scenario"] = sec
    from idapbc.viz import signal_units

    units = signal_units(list(model.coordinate_names), names, model, getattr(model, "input_kind", "force") or "force")
    return {
        "scenario": base.name,
        "inputs": names,
        "input_units": list(units.u),
        "input_quantity": units.input_quantity,
        "limits": {"lower": lower, "upper": upper},
        "region": box if box is not None else "the scenario's initial state(s) (simulation.q0, p0; per leg)",
        "free_gains": [{"key": g.key, "value": g.value, "range": [g.lo, g.hi], "scale": "log" if g.log else "linear"} for g in free],
        "objective": f"max guaranteed margin with rate >= {min_rate:g} 1/s"
        if min_rate is not None
        else "max convergence rate (-max Re eig of the linearised closed loop)",
        "found": chosen is not None,
        "chosen": chosen,
        "thesis": {"screen": order[0], "verify": thesis_verify},
        "screened": len(order),
        "verified": len(verified),
        "budget": budget,
        "verify_budget": verify,
        "seed": seed,
        "widen": widen,
        "candidates": order,
        "verifications": verified,
        "config": config,
        "seconds": time.perf_counter() - start,
    }


def _predicted_fit(sampled: Sequence[Sequence[float]], lower: Sequence[float], upper: Sequence[float], widen: float) -> bool:
    for (a, b), lo, hi in zip(sampled, lower, upper, strict=True):
        c, h = 0.5 * (a + b), 0.5 * (b - a) * widen
        if c - h < lo or c + h > hi:
            return False
    return True


def _overestimate(guaranteed: Sequence[Sequence[float | None]], sampled: Sequence[Sequence[float]]) -> float:
    """The largest ratio, over inputs, of the guaranteed half-width about the sample's centre to the sample's."""
    worst = 1.0
    for (ga, gb), (a, b) in zip(guaranteed, sampled, strict=True):
        if ga is None or gb is None:
            return math.inf
        c, h = 0.5 * (a + b), max(0.5 * (b - a), 1e-12)
        worst = max(worst, (c - ga) / h, (gb - c) / h)
    return worst


# ----------------------------------------------------------------------------- outputs
def tuned_toml(res: Mapping[str, Any]) -> str:
    """The tuned scenario as TOML (its header says how it was found)."""
    ch = res["chosen"]
    head = (
        f"tuned by idapbc tune {res['scenario']}: inputs in {res['limits']['lower']} .. {res['limits']['upper']}, "
        f"guaranteed {ch['guaranteed']} (margin {ch['margin']:.4g}), rate {ch['rate']:.4g} 1/s\n"
        + (
            f"from initial configurations at rest in the box {res['region']} (idapbc tune --region); idapbc bounds of "
            "this file bounds the set through simulation.q0, p0"
            if isinstance(res["region"], list)
            else "from initial configurations at rest in the boxes "
            + "; ".join(f"leg {k}: {'its own start' if b is None else b}" for k, b in enumerate(res["region"]["legs"]))
            + " (idapbc tune --region); idapbc bounds of this file bounds the sets through each leg's start"
            if isinstance(res["region"], Mapping)
            else "from simulation.q0, p0 (per leg)"
        )
    )
    return scenario_toml(res["config"], head)


def plot_tradeoff(res: Mapping[str, Any], path: str | Path) -> Path:
    """Rate against the tension margin: sampled margins (upper bounds of the guaranteed margin) of the screened
    candidates, guaranteed margins of the verified ones, feasible/infeasible, the scenario's (thesis) gains and
    the chosen ones marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from idapbc.viz import save_figure

    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    scr = [r for r in res["candidates"] if r.get("ok") and r.get("sampled_margin") is not None]
    if scr:
        m = np.array([r["sampled_margin"] for r in scr])
        rt = np.array([r["rate"] for r in scr])
        ax.scatter(
            m[m >= 0], rt[m >= 0], facecolors="none", edgecolors="tab:green", s=30, label="screened: sampled margin >= 0 (not ruled out)"
        )
        ax.scatter(m[m < 0], rt[m < 0], c="tab:red", marker="x", s=24, label="screened: sample leaves the limits")
    ver = [v for v in res["verifications"] if v.get("ok") and v.get("margin") is not None]
    for v in ver:
        ax.scatter([v["margin"]], [v["rate"]], c="tab:green" if v["fits"] else "tab:red", marker="s", s=46, edgecolors="k")
    ax.scatter([], [], c="tab:green", marker="s", edgecolors="k", label="verified: guaranteed range fits")
    ax.scatter([], [], c="tab:red", marker="s", edgecolors="k", label="verified: guaranteed range does not fit")
    th = res["thesis"]
    t_s = th["screen"]
    if t_s.get("ok") and t_s.get("sampled_margin") is not None:
        ax.scatter(
            [t_s["sampled_margin"]],
            [t_s["rate"]],
            marker="*",
            s=220,
            c="gold",
            edgecolors="k",
            label="scenario's (thesis) gains, sampled",
            zorder=5,
        )
    t_v = th.get("verify")
    if t_v and t_v.get("ok") and t_v.get("margin") is not None:
        ax.scatter(
            [t_v["margin"]],
            [t_v["rate"]],
            marker="P",
            s=160,
            c="gold",
            edgecolors="k",
            label="scenario's (thesis) gains, guaranteed",
            zorder=5,
        )
    if res["chosen"] is not None:
        ch = res["chosen"]
        ax.scatter(
            [ch["margin"]],
            [ch["rate"]],
            marker="o",
            s=260,
            facecolors="none",
            edgecolors="tab:blue",
            lw=2,
            label="chosen: " + ", ".join(f"{k.split('.')[-1]} = {v:.4g}" for k, v in ch["gains"].items()),
            zorder=6,
        )
    ax.axvline(0.0, color="0.4", lw=0.8, ls="--")
    unit = sorted(set(res.get("input_units") or [""]))
    what = res.get("input_quantity") or "input"
    ax.set_xlabel(f"{what} margin to the limits: min(u_min - LO, HI - u_max) [{', '.join(unit) or 'no unit given'}]")
    ax.set_ylabel("convergence rate -max Re(eig A) [1/s]")
    lim = res["limits"]
    fig.suptitle(
        f"idapbc tune {res['scenario']}: rate vs {what} margin, inputs in [{min(lim['lower']):g}, {max(lim['upper']):g}]",
        fontsize=11,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return save_figure(fig, Path(path))


def format_tune(res: Mapping[str, Any]) -> str:
    """A readable summary of :func:`tune`'s result."""
    lines = [
        f"tune {res['scenario']}: inputs {', '.join(res['inputs'])} in [{', '.join(f'{v:g}' for v in res['limits']['lower'])}]"
        f" .. [{', '.join(f'{v:g}' for v in res['limits']['upper'])}]; objective: {res['objective']}",
        "  free gains: "
        + ", ".join(f"{g['key']} in [{g['range'][0]:.4g}, {g['range'][1]:.4g}] (scenario {g['value']:g})" for g in res["free_gains"]),
        f"  {res['screened']} candidates screened (of {res['budget']}), {res['verified']} guaranteed ranges "
        f"computed (at most {res['verify_budget']}), seed {res['seed']}, {res['seconds']:.1f} s",
    ]

    def rng(r: Any) -> str:
        return "unproved" if r is None or None in r else f"[{r[0]:.4g}, {r[1]:.4g}]"

    for v in res["verifications"]:
        tag = "fits" if v.get("fits") else ("does not fit" if v.get("ok") else f"rejected: {v.get('reason')}")
        gains = ", ".join(f"{k.split('.')[-1]} = {x:.4g}" for k, x in v["gains"].items())
        if v.get("ok"):
            lines.append(
                f"  verified {gains}: rate {v['rate']:.4g} 1/s, guaranteed "
                f"{', '.join(rng(r) for r in v['guaranteed'])} (sampled {', '.join(rng(r) for r in v['sampled'] or [])}): {tag}"
            )
        else:
            lines.append(f"  verified {gains}: {tag}")
    ch = res["chosen"]
    if ch is None:
        lines.append(
            "  result: no certified candidate's guaranteed range fits the limits within the budget "
            "(raise --candidates / --verify, widen --gains, or loosen --inputs)"
        )
    else:
        st = "not settled" if ch["settling_time"] is None else f"{ch['settling_time']:.3g} s"
        lines.append("  chosen: " + ", ".join(f"{k} = {v:.6g}" for k, v in ch["gains"].items()))
        lines.append(
            f"    certificate {', '.join(ch['certificate'])}; rate {ch['rate']:.4g} 1/s; 2% settling {st}; "
            f"guaranteed {', '.join(f'{n} {rng(r)}' for n, r in zip(res['inputs'], ch['guaranteed'], strict=True))}"
            f"; margin {ch['margin']:.4g}"
        )
    return "\n".join(lines)
