"""The invariant set's box searched again inside the first one (bounds/_tighten.py) and the affine-in-p route for
designs with Md != M (bounds/_inputs.py): the boxes and ranges stay enclosures of dense seeded samples of the set,
and they are tighter than before (spatial-ucdr: the box was 1.8-2.8x the sampled extents, the range 26x)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from idapbc.bounds import BoundsBudget, enclose_inputs, invariant_region, sample_inputs
from idapbc.bounds._inputs import law_expressions
from idapbc.bounds._theorem2 import _numeric
from idapbc.bounds._tighten import tighten_region
from idapbc.expr import Budget, fast_gradient
from idapbc.scenarios import run_target
from idapbc.scenarios._bounds_study import _box_of, _legs


def _set_sample(design, region, count, seed):
    """Points of {Vd - Vd* <= c} in the (first, wider) box, and at each the extreme |p_j| of the ellipsoid."""
    model = design.model
    _, num = _numeric(design)
    q = list(model.coordinates)
    Vd = num(design.Vd)
    vstar = float(Vd.xreplace(dict(zip(q, design.target, strict=True))))
    f = sp.lambdify(q, Vd - vstar, "numpy")
    fMd = sp.lambdify(q, [num(design.Md)[j, j] for j in range(model.n)], "numpy")
    box = np.asarray(region.q_box)
    Q = np.random.default_rng(seed).uniform(box[:, 0], box[:, 1], (count, model.n))
    v = np.asarray(f(*Q.T), float)
    Q, v = Q[v <= region.level], v[v <= region.level]
    Mdd = np.column_stack([np.broadcast_to(np.asarray(a, float), (Q.shape[0],)) for a in fMd(*Q.T)])
    P = np.sqrt(np.maximum(2.0 * (region.level - v), 0.0)[:, None] * Mdd)
    return Q, P


@pytest.fixture(scope="module")
def spatial():
    sc = run_target("spatial-ucdr", None)
    leg, starts, _ = _legs(sc)[0]
    bb = BoundsBudget()
    first = invariant_region(leg.design, starts, box=_box_of(sc, ()), budget=bb.region, face_work=bb.face_work)
    return leg, first, tighten_region(leg.design, first, budget=bb.region)


def test_tightened_box_encloses_a_dense_sample_of_the_set_and_is_far_tighter(spatial) -> None:
    leg, first, tight = spatial
    Q, P = _set_sample(leg.design, first, 300_000, seed=5)
    assert Q.shape[0] > 10_000
    qb, pb = np.asarray(tight.q_box), np.asarray(tight.p_box)
    assert np.all(Q >= qb[:, 0]) and np.all(Q <= qb[:, 1])
    assert np.all(P <= pb[:, 1]) and np.all(-P >= pb[:, 0])
    assert np.all(qb[:, 0] >= np.asarray(first.q_box)[:, 0]) and np.all(qb[:, 1] <= np.asarray(first.q_box)[:, 1])
    assert tight.kinetic <= first.kinetic and tight.kinetic >= tight.level
    sampled = Q.max(axis=0) - Q.min(axis=0)
    # before: 1.8 / 2.8 / 2.2 times the sampled extents, p 3x its extreme; after within 3 % / 2 %
    assert np.all((np.asarray(first.q_box)[:, 1] - np.asarray(first.q_box)[:, 0]) / sampled > 1.5)
    assert np.all((qb[:, 1] - qb[:, 0]) / sampled < 1.03)
    assert np.all(pb[:, 1] / P.max(axis=0) < 1.02)
    assert tight.evaluations > first.evaluations


def test_law_with_constant_md_other_than_m_takes_the_affine_route_and_stays_an_enclosure(spatial) -> None:
    leg, _, tight = spatial
    design, model = leg.design, leg.design.model
    assert not design.Md_equals_M
    exprs, _ = law_expressions(design)
    assert all(not (sp.sympify(g).free_symbols & set(model.momenta)) for e in exprs for g in fast_gradient(e, model.momenta))
    ctrl = leg.controller
    lo, hi = np.asarray(ctrl.bounds.lower, float), np.asarray(ctrl.bounds.upper, float)
    res = enclose_inputs(
        design, tight, lower=lo, upper=hi, margin=ctrl.margin, mean_value=False, budget=Budget(rel_tol=1e-2, max_evaluations=30_000)
    )
    assert any("affine in p" in note for note in res.notes)
    smp = sample_inputs(design, tight, lower=lo, upper=hi, margin=ctrl.margin, samples=6_000, seed=3)
    for i in range(model.m):
        assert res.lower[i] <= smp["lower"][i] and smp["upper"][i] <= res.upper[i]
        # before: 26x the sampled width (the 6-D (q, p) search in the loose box)
        assert (res.upper[i] - res.lower[i]) / (smp["upper"][i] - smp["lower"][i]) < 4.0
