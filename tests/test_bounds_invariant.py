"""Issue 25: guaranteed input ranges over the computed invariant set (bounds/_invariant.py, _inputs.py, _guaranteed.py).

Soundness: a dense seeded sample of the invariant set, evaluated by the scenario's own controller (not by the
bounded expression), never leaves the enclosure, on a system the thesis does not treat (the inertia wheel
pendulum's catalog design)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from idapbc.bounds import BoundsBudget, Budget, guaranteed_inputs, invariant_region, sample_inputs
from idapbc.cli import main
from idapbc.design import benchmark_design
from idapbc.errors import IdapbcError
from idapbc.model import get_model
from idapbc.scenarios import bounds_study, load_scenario, run_target

SMALL = BoundsBudget(region=Budget(rel_tol=2e-3, max_evaluations=8000), direct=Budget(rel_tol=1e-2, max_evaluations=20000),
                     chain=None)


@pytest.fixture(scope="module")
def wheel_bounds():
    """The inertia wheel pendulum (not treated by the thesis): the catalog design ``idapbc bounds`` uses."""
    sc = run_target("inertia-wheel-pendulum", None)
    q0 = sc.config["simulation"]["q0"]
    g = guaranteed_inputs(sc.design, [(q0, [0.0] * sc.model.n)], budget=SMALL)
    return sc, g


def _states(g, seed, count):
    """States of the invariant set (q in its box where Vd - Vd* <= c, p inside the ellipsoid), seeded."""
    smp_q = []
    rng = np.random.default_rng(seed)
    reg = g.region
    qb, pb = np.asarray(reg.q_box), np.asarray(reg.p_box)
    while len(smp_q) < count:
        x = np.concatenate([qb[:, 0] + (qb[:, 1] - qb[:, 0]) * rng.random(len(qb)),
                            pb[:, 0] + (pb[:, 1] - pb[:, 0]) * rng.random(len(pb))])
        if reg.state_region.contains(x[None, :])[0]:
            smp_q.append(x)
    return np.array(smp_q)


def test_wheel_pendulum_enclosure_holds_for_the_controller_itself(wheel_bounds):
    sc, g = wheel_bounds
    assert g.proved
    n = sc.model.n
    X = _states(g, seed=7, count=400)
    U = np.array([sc.controller.unsaturated(x[:n], x[n:]) for x in X])
    assert np.all(U >= np.asarray(g.lower) - 1e-9) and np.all(U <= np.asarray(g.upper) + 1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_wheel_pendulum_any_seed_sample_stays_inside(wheel_bounds, seed):
    sc, g = wheel_bounds
    ctrl = sc.controller
    s = sample_inputs(sc.design, g.region, lower=ctrl.bounds.lower, upper=ctrl.bounds.upper, margin=ctrl.margin,
                      samples=300, seed=seed)
    assert all(a >= lo - 1e-9 for a, lo in zip(s["lower"], g.lower, strict=True))
    assert all(b <= hi + 1e-9 for b, hi in zip(s["upper"], g.upper, strict=True))


def test_invariant_box_encloses_the_sublevel_set_and_grows_from_a_small_start():
    d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    start = ([0.5, -0.1], [0.1, 0.0])
    r = invariant_region(d, [start], box=[(-0.1, 0.6), (-0.15, 0.05)], budget=Budget(max_evaluations=8000))
    assert r.grown >= 1  # the start box was too small: faces pushed out until the level no longer reaches them
    rng = np.random.default_rng(3)
    wide = np.column_stack([rng.uniform(-3, 3, 40000), rng.uniform(-1, 1, 40000)])
    inside = wide[r.region.contains(wide) & (np.abs(wide[:, 0]) < 1.9)]  # points of the sublevel set (this well)
    qb = np.asarray(r.q_box)
    assert inside.size and np.all(inside >= qb[:, 0]) and np.all(inside <= qb[:, 1])
    assert abs(r.level - 0.2415) < 1e-3


def test_ball_beam_range_contains_the_simulated_extreme_and_is_tight():
    d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    g = guaranteed_inputs(d, [([0.5, -0.1], [0.1, 0.0])], budget=BoundsBudget(chain=Budget(max_evaluations=3000)))
    assert g.lower[0] <= -9.86 and g.upper[0] >= 9.86  # REFERENCE.md: max |u| = 9.86 along the closed loop
    s = sample_inputs(d, g.region, samples=5000, seed=1)
    assert g.lower[0] <= s["lower"][0] and s["upper"][0] <= g.upper[0]
    assert (g.upper[0] - g.lower[0]) / (s["upper"][0] - s["lower"][0]) < 1.5
    assert g.chain is not None and g.upper[0] <= g.chain[0][1] and g.lower[0] >= g.chain[0][0]  # intersection


def test_same_answer_every_time_work_not_time():
    d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    a = guaranteed_inputs(d, [([0.5, -0.1], [0.1, 0.0])], budget=SMALL)
    b = guaranteed_inputs(d, [([0.5, -0.1], [0.1, 0.0])], budget=SMALL)
    assert a.lower == b.lower and a.upper == b.upper and a.evaluations == b.evaluations


def test_laws_other_than_ida_pbc_are_refused_with_the_reason():
    with pytest.raises(IdapbcError, match="not the IDA-PBC law"):
        bounds_study(load_scenario("planar-ucdr-smc"), simulate=False)


def test_cli_exit_2_with_one_line_for_port_hamiltonian(capsys):
    assert main(["bounds", "maglev", "--json", "--quiet"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert "mechanical models" in out["error"]


def test_cli_json_strict_and_exit_0_on_ball_beam(capsys):
    assert main(["bounds", "ball-beam", "--json", "--quiet", "--no-simulate"]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert out["ok"] and out["legs"][0]["inputs"][0]["sample_inside"]
