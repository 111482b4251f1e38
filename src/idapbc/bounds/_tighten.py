"""A tighter box of the invariant set: its extents searched again inside the first box, and ``p`` bounded per ``q``.

:func:`~idapbc.bounds.invariant_region` finds each extent of ``{Vd - Vd* <= c}`` by branch and bound inside the
search box whose faces the level was proved not to reach; that box can be several times the set (spatial-ucdr's
is 4 x 4 x 0.6 m for a set of 0.9 x 0.37 x 0.07 m), so within the work budget the search stops with extents up to
2.8 times the set's.  The set lies inside ``q_box``, so the same searches inside ``q_box`` (a finer first paving
for the same work) give extents that enclose it too; :func:`tighten_region` repeats them while a coordinate
shrinks by more than ``min_gain``.

The momentum box: on the set ``1/2 p^T Md^-1 p <= c - (Vd(q) - Vd*)``, so ``p_j^2 <= 2 (c - (Vd(q) - Vd*))
Md_jj(q)`` (the extreme of ``p_j`` on that ellipsoid) and ``|p_j| <= sqrt(sup_q 2 (c - Vd + Vd*) Md_jj)``, one
branch and bound per ``j`` over the q-set: never wider than ``sqrt(2 K sup Md_jj)`` with ``K = c - inf (Vd -
Vd*)`` (both suprema taken separately there); the smaller of the two is kept.  ``K`` itself is searched again
inside the new box.  Every number is an enclosure (outward rounded); the budget counts box evaluations.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import sympy as sp

from idapbc.bounds._invariant import InvariantRegion
from idapbc.bounds._theorem2 import _numeric, _up
from idapbc.design import Design
from idapbc.expr import Budget, Progress, Region, ScalarQuantity, TaylorProgram, cse_program, maximize, minimize

__all__ = ["tighten_region"]


def _extents(region: Region, budget: Budget, progress: Progress | None) -> tuple[np.ndarray, int]:
    """Each coordinate's range over ``region`` (one shared first paving), intersected with its box."""
    box = np.asarray(region.box, dtype=float)
    paving = region.paving(budget)
    out = box.copy()
    spent = 0
    for i, s in enumerate(region.symbols):
        coord = ScalarQuantity(s, region.symbols, f"extent of {s} (again, inside the set's box)")
        lo = minimize(coord, region, budget, paving, progress=progress)
        hi = maximize(coord, region, budget, paving, progress=progress)
        spent += lo.evaluations + hi.evaluations
        a, b = max(lo.bound, box[i, 0]), min(hi.bound, box[i, 1])
        a, b = a - 1e-12 * max(1.0, abs(a)), b + 1e-12 * max(1.0, abs(b))
        out[i] = (max(a, box[i, 0]), min(b, box[i, 1]))
    return out, spent


def tighten_region(
    design: Design,
    region: InvariantRegion,
    *,
    budget: Budget | None = None,
    rounds: int = 3,
    min_gain: float = 0.02,
    progress: Progress | None = None,
) -> InvariantRegion:
    """``region`` with its ``q_box``, ``kinetic`` and ``p_box`` searched again (module docstring); ``budget``: each
    search's work.  Returns a new :class:`~idapbc.bounds.InvariantRegion` (``evaluations`` includes this work) whose
    boxes lie inside the old ones; the old one when nothing shrank."""
    budget = budget or Budget(rel_tol=2e-3, max_evaluations=20_000)
    q = tuple(design.model.coordinates)
    p = tuple(design.model.momenta)
    n = len(q)
    shifted, level, prog = region.region.constraint, region.level, region.region._prog
    box = np.asarray(region.q_box, dtype=float)
    spent = 0
    for _ in range(rounds):
        new, w = _extents(Region(q, tuple(map(tuple, box)), shifted, level, _prog=prog), budget, progress)
        spent += w
        old_w, new_w = box[:, 1] - box[:, 0], new[:, 1] - new[:, 0]
        box = new
        if not np.any(new_w < (1.0 - min_gain) * old_w):
            break
    q_box = tuple((float(a), float(b)) for a, b in box)
    q_region = Region(q, q_box, shifted, level, _prog=prog)
    well = minimize(ScalarQuantity(shifted, q, "Vd - Vd* (inside the set's box)"), q_region, budget, progress=progress)
    spent += well.evaluations
    inf_vd = region.inf_Vd
    if np.isfinite(well.bound):
        inf_vd = max(inf_vd, min(0.0, float(well.bound)))
    kinetic = min(region.kinetic, _up(level - inf_vd))
    _, num = _numeric(design)
    Md = num(design.Md)
    pb = []
    for j in range(n):
        # p_j^2 <= 2 (c - Vd + Vd*) Md_jj at each q: one supremum over the q-set
        f = 2 * (sp.Float(level, 17) - shifted) * Md[j, j]
        enc = maximize(
            ScalarQuantity(f, q, f"2 (c - Vd + Vd*) Md[{j},{j}]", program=TaylorProgram(cse_program([f], q))),
            q_region,
            budget,
            progress=progress,
        )
        spent += enc.evaluations
        r_old = region.p_box[j][1]
        r = _up(float(np.sqrt(enc.bound))) if np.isfinite(enc.bound) and enc.bound >= 0 else np.inf
        r = min(r_old, r)
        pb.append((-r, r))
    p_box = tuple(pb)
    if q_box == tuple(region.q_box) and p_box == tuple(region.p_box) and kinetic == region.kinetic:
        return replace(region, evaluations=region.evaluations + spent)
    Hd_shift = region.state_region.constraint
    state_region = Region(q + p, q_box + p_box, Hd_shift, level, _prog=region.state_region._prog)
    notes = (
        *region.notes,
        "the set's box searched again inside the first one (extents, the kinetic level and |p_j| <= "
        "sqrt(sup 2 (c - Vd + Vd*) Md_jj) over the q-set)",
    )
    return replace(
        region,
        q_box=q_box,
        kinetic=kinetic,
        inf_Vd=inf_vd,
        p_box=p_box,
        region=q_region,
        state_region=state_region,
        evaluations=region.evaluations + spent,
        notes=notes,
    )
