"""One call a search can make many times: a design and its initial states in, each input's guaranteed range out.

:func:`guaranteed_inputs` computes the invariant set (:func:`~idapbc.bounds.invariant_region`), encloses the law
itself over it (:func:`~idapbc.bounds.enclose_inputs`, "direct") and, where Theorem 2 applies (``m <= n``), the
chain of constants (5.9)/(5.15)/(5.16) over the same q-box (:func:`~idapbc.bounds.theorem2_bounds`, "chain"); the
range reported is their intersection (both are enclosures, so it is one too).  Every budget counts work (box
evaluations), never time: the same input gives the same answer on every machine, and ``evaluations`` says what it
cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from idapbc.bounds._inputs import InputEnclosure, enclose_inputs
from idapbc.bounds._invariant import InvariantRegion, invariant_region
from idapbc.bounds._pointmass import pointmass_applies
from idapbc.bounds._theorem2 import Theorem2Bounds, theorem2_bounds
from idapbc.bounds._tighten import tighten_region
from idapbc.design import Design
from idapbc.errors import IdapbcError
from idapbc.expr import Budget, Progress

__all__ = ["BoundsBudget", "GuaranteedInputs", "chain_range", "guaranteed_inputs"]


@dataclass(frozen=True)
class BoundsBudget:
    """The work limits of :func:`guaranteed_inputs` (each a :class:`~idapbc.expr.Budget` of box evaluations).

    ``region``: each extent and ``sup Md_jj`` of the invariant set; ``direct``: the one shared search of every
    input's ``inf`` and ``sup`` (and every distribution piece's), the per-name work cap of the law's enclosure;
    ``chain``: each constant of Theorem 2 (``None``: skip the chain); ``face_work``: each face proof.
    ``chain_varying_GtG``: also compute the chain when ``G^T G`` depends on ``q`` (cable robots).  Off by default:
    there Theorem 2's constants are suprema of the symbolic ``adj(G^T G) / det(G^T G)``, whose interval programs
    cost 3-50x the direct enclosure (aras-cam: 107 of its 118 s CPU), and on the built-ins they were 10-100x wider
    than the direct range (aras-ucdr T1 [-584, 1426] vs [-19.9, 43.4] N, spatial-ucdr [-29, 71] vs [12.0, 22.2] N,
    planar-ucdr unproved), so the intersection was always the direct range.
    """

    region: Budget = field(default_factory=lambda: Budget(rel_tol=2e-3, max_evaluations=20_000))
    direct: Budget = field(default_factory=lambda: Budget(rel_tol=1e-2, max_evaluations=100_000))
    chain: Budget | None = field(default_factory=lambda: Budget(rel_tol=1e-2, max_evaluations=6_000))
    face_work: int = 20_000
    chain_varying_GtG: bool = False


def _varying_GtG(design: Design) -> bool:
    from idapbc.bounds._theorem2 import _numeric

    _, num = _numeric(design)
    G = num(design.model.G)
    return bool((G.T * G).free_symbols & set(design.model.coordinates))


def chain_range(res: Theorem2Bounds) -> tuple[list[float], list[float]]:
    """Per input, Theorem 2's range: ``[max(lower (5.16), -upper), min(upper (5.9)/(5.15), sup sigma + velocity)]``."""
    lo, hi = [], []
    for U, L, row in zip(res.input_upper, res.input_lower, res.estimates["derived"]["inputs"], strict=True):
        vel = row.get("velocity_terms", np.inf)
        if not (np.isfinite(U) and np.isfinite(L) and np.isfinite(vel)):
            lo.append(-np.inf)
            hi.append(np.inf)
            continue
        lo.append(max(L, -U))
        hi.append(min(U, row["sigma_max"] + vel))
    return lo, hi


@dataclass(frozen=True)
class GuaranteedInputs:
    """The result of :func:`guaranteed_inputs`: ``lower``/``upper`` per input (the intersection of the routes),
    ``direct`` and ``chain`` ranges, the invariant set, the work spent (``evaluations``) and notes."""

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    direct: InputEnclosure
    chain: tuple[tuple[float, float], ...] | None
    chain_bounds: Theorem2Bounds | None
    region: InvariantRegion
    evaluations: int
    notes: tuple[str, ...] = ()

    @property
    def proved(self) -> bool:
        return all(np.isfinite(v) for v in (*self.lower, *self.upper))

    def best_route(self, i: int) -> str:
        d = (self.direct.lower[i], self.direct.upper[i])
        if self.chain is None:
            return "direct"
        c = self.chain[i]
        if (self.lower[i], self.upper[i]) == d:
            return "direct"
        if (self.lower[i], self.upper[i]) == c:
            return "chain"
        return "both"

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {"inputs": list(self.names), "range": [[num(a), num(b)] for a, b in zip(self.lower, self.upper, strict=True)],
                "direct": [[num(a), num(b)] for a, b in zip(self.direct.lower, self.direct.upper, strict=True)],
                "chain": None if self.chain is None else [[num(a), num(b)] for a, b in self.chain],
                "route": [self.best_route(i) for i in range(len(self.names))], "proved": self.proved,
                "evaluations": self.evaluations, "region": self.region.to_dict(), "pieces": list(self.direct.pieces),
                "converged": self.direct.converged, "notes": list(self.notes)}


def _intersect(a: InputEnclosure, b: InputEnclosure) -> InputEnclosure:
    """The intersection of two enclosures of the same inputs (each bound the tighter of the two)."""
    encs = {**a.enclosures, **{f"{k} (over (q, t))": e for k, e in b.enclosures.items()}}
    return replace(a, lower=tuple(max(x, y) for x, y in zip(a.lower, b.lower, strict=True)),
                   upper=tuple(min(x, y) for x, y in zip(a.upper, b.upper, strict=True)), enclosures=encs,
                   evaluations=a.evaluations + b.evaluations, converged=a.converged or b.converged,
                   notes=(*a.notes, "intersected with the same search over (q, t), t = sqrt(2 K(q)) a coordinate"))


def guaranteed_inputs(design: Design, starts: Sequence[tuple[Sequence[float], Sequence[float]]], *, Kv: Any = None,
                      lower: Any = None, upper: Any = None, margin: float = 1.0, box: Sequence[Sequence[float]] | None = None,
                      budget: BoundsBudget | None = None, progress: Progress | None = None) -> GuaranteedInputs:
    """Guaranteed range of every input of the IDA-PBC law from the initial states ``starts`` (module docstring).

    Parameters
    ----------
    design : Design (model parameter values are the controller's)
    starts : ``[(q0, p0), ...]``; the set is the sublevel set of Hd through the most energetic one
    Kv : damping injection gain (default the design's)
    lower, upper, margin : the tension distribution's bounds and reference margin (``m > n`` only)
    box : the first box of the invariant-set search (default the workspace; grown when needed)
    budget : :class:`BoundsBudget` (work, not time)
    progress : a :data:`~idapbc.expr.Progress` callback (e.g. :class:`~idapbc.bounds.BoundsProgress`)

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import benchmark_design
    >>> d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    >>> g = guaranteed_inputs(d, [([0.5, -0.1], [0.1, 0.0])])
    >>> g.proved, bool(g.lower[0] <= -9.86 and g.upper[0] >= 9.86)   # the simulated max |u| is 9.86
    (True, True)
    """
    budget = budget or BoundsBudget()
    region = invariant_region(design, starts, box=box, budget=budget.region, face_work=budget.face_work, progress=progress)
    # the extents searched again inside the first box, |p_j| per q (bounds/_tighten.py): never wider, often far tighter
    region = tighten_region(design, region, budget=budget.region, progress=progress)
    direct = enclose_inputs(design, region, Kv=Kv, lower=lower, upper=upper, margin=margin, budget=budget.direct,
                            mean_value=False, progress=progress)
    if pointmass_applies(design) and any("affine in p" in note for note in direct.notes):
        # a point-mass cable robot's law is cheap: also search over (q, t), t = sqrt(2 K(q)) a coordinate (tighter
        # where the momentum spread dominates, looser on large sets); both are enclosures, so their intersection is
        lifted = enclose_inputs(design, region, Kv=Kv, lower=lower, upper=upper, margin=margin, budget=budget.direct,
                                mean_value=False, progress=progress, lift=True)
        direct = _intersect(direct, lifted)
    notes = list(region.notes) + list(direct.notes)
    lo, hi = list(direct.lower), list(direct.upper)
    chain = chain_res = None
    work = region.evaluations + direct.evaluations
    run_chain = budget.chain is not None and design.model.m <= design.model.n
    if run_chain and not budget.chain_varying_GtG and _varying_GtG(design):
        run_chain = False
        notes.append("the chain of constants (5.9)/(5.15)/(5.16) was not computed: G^T G depends on q, so its constants "
                     "bound the symbolic (G^T G)^-1 (on the built-in cable robots 10-100x wider than the direct range, "
                     "at 3-50x its cost); BoundsBudget(chain_varying_GtG=True) computes it")
    if run_chain:
        # the chain of constants over the same q-box, from the most energetic start
        q0, p0 = region.starts[0]
        if len(region.starts) > 1:
            from idapbc.bounds._invariant import hd_level

            q0, p0 = max(region.starts, key=lambda s: hd_level(design, [s]))
        d_chain = design if Kv is None else replace(design, Kv=np.asarray(Kv, dtype=float))
        try:
            chain_res = theorem2_bounds(d_chain, q0, p0, region.q_box, budget=budget.chain, progress=progress, extent=False)
        except IdapbcError as exc:
            notes.append(f"the chain of constants (5.9)/(5.15)/(5.16) was not computed: {str(exc).splitlines()[0]}")
        if chain_res is not None:
            work += sum(e.evaluations for e in chain_res.constants.values())
            c_lo, c_hi = chain_range(chain_res)
            chain = tuple(zip(c_lo, c_hi, strict=True))
            lo = [max(a, b) for a, b in zip(lo, c_lo, strict=True)]
            hi = [min(a, b) for a, b in zip(hi, c_hi, strict=True)]
    return GuaranteedInputs(direct.names, tuple(lo), tuple(hi), direct, chain, chain_res, region, int(work), tuple(notes))
