"""G^+ r of point-mass cable robots through minors affine in the position (bounds/_pointmass.py): the same function
as the pseudo-inverse of the model's G (an independent NumPy evaluation), and the law's enclosure over the invariant
set holds a dense seeded sample of it and is far tighter (spatial-ucdr-potential: 480x the sampled width before)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from idapbc.bounds import BoundsBudget, enclose_inputs, invariant_region, sample_inputs
from idapbc.bounds._pointmass import pointmass_applies, pointmass_pseudo_inverse
from idapbc.bounds._theorem2 import _numeric
from idapbc.bounds._tighten import tighten_region
from idapbc.expr import Budget
from idapbc.scenarios import run_target
from idapbc.scenarios._bounds_study import _box_of, _legs


@pytest.fixture(scope="module")
def potential():
    sc = run_target("spatial-ucdr-potential", None)
    return sc, *_legs(sc)[0][:2]


def test_minor_form_is_the_pseudo_inverse_of_the_models_G(potential) -> None:
    _, leg, _ = potential
    design, model = leg.design, leg.design.model
    _, num = _numeric(design)
    rs = sp.symbols("r0:3", real=True)
    out = pointmass_pseudo_inverse(design, sp.Matrix(rs), num)
    assert out is not None
    f = sp.lambdify([*model.coordinates, *rs], out, "numpy")
    fG = sp.lambdify(list(model.coordinates), num(sp.Matrix(model.G)), "numpy")
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform([-10, -8, -3], [13, -1, 3])
        r = rng.normal(size=3) * 30
        ref = np.linalg.pinv(np.asarray(fG(*q), float)) @ r
        np.testing.assert_allclose(np.asarray(f(*q, *r), float), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    # the denominator is a sum of squares of affine minors: 9 (y^2 + z^2) for anchors (0, 0, 0) and (3, 0, 0)
    x, y, z = model.coordinates
    den = sp.denom(sp.together(out[0]))
    assert sp.simplify(den.subs({y: 1, z: 0}) / den.subs({y: 0, z: 1}) - 1) == 0


def test_potential_law_enclosure_holds_a_dense_sample_and_is_within_3x(potential) -> None:
    sc, leg, starts = potential
    design = leg.design
    bb = BoundsBudget()
    region = invariant_region(design, starts, box=_box_of(sc, ()), budget=bb.region, face_work=bb.face_work)
    region = tighten_region(design, region, budget=bb.region)
    ctrl = leg.controller
    lo, hi = np.asarray(ctrl.bounds.lower, float), np.asarray(ctrl.bounds.upper, float)
    enc = enclose_inputs(
        design, region, lower=lo, upper=hi, margin=ctrl.margin, mean_value=False, budget=Budget(rel_tol=1e-2, max_evaluations=60_000)
    )
    assert pointmass_applies(design)
    assert enc.proved
    smp = sample_inputs(design, region, lower=lo, upper=hi, margin=ctrl.margin, samples=8_000, seed=7)
    for i in range(design.model.m):
        assert enc.lower[i] <= smp["lower"][i] and smp["upper"][i] <= enc.upper[i]
        # 480x with the expanded inverse and Krawczyk's step (cables nearly parallel far from the anchors)
        assert (enc.upper[i] - enc.lower[i]) / (smp["upper"][i] - smp["lower"][i]) < 3.0
