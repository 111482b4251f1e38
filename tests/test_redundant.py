"""Tension distribution for m > n (control/_redundant.py) and its compiled twin (sim/_kernel.distribute)."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import TIGHT, assert_routes_agree, final_state
from idapbc.control import IDAPBCController, InputBounds, distribute_tensions
from idapbc.control._redundant import reference_tensions
from idapbc.design import certify, potential_shaping
from idapbc.model import CableRobot
from idapbc.numeric import compile_design, layout
from idapbc.sim import SimOptions, _kernel, compile_closed_loop, simulate


def _problem(seed: int, n: int, extra: int, finite_upper: bool):
    rng = np.random.default_rng(seed)
    m = n + extra
    G = rng.normal(size=(n, m))
    lo = rng.uniform(0.5, 2.0, m)
    hi = lo + rng.uniform(5.0, 20.0, m) if finite_upper else np.full(m, np.inf)
    f = G @ rng.uniform(0.0, 15.0, m)  # a force some tensions produce (not necessarily inside the bounds)
    return G, f, lo, hi


def _kernel_distribute(G, f, lo, hi, margin=1.0):
    n, m = G.shape
    off = layout(n, m, 0, 0)
    w = np.zeros(off["size"])
    w[off["margin"]] = margin
    w[off["lo"]:off["lo"] + m] = lo
    w[off["hi"]:off["hi"] + m] = hi
    w[off["G"]:off["G"] + n * m] = G.reshape(-1)
    w[off["f"]:off["f"] + n] = f
    _kernel.distribute(w, n, m, off["G"], off["f"], off["lo"], off["hi"], off["uu"], off["scratch"])
    return w[off["uu"]:off["uu"] + m]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4), st.integers(1, 4), st.booleans())
def test_force_is_produced_and_compiled_twin_agrees(seed, n, extra, finite_upper):
    G, f, lo, hi = _problem(seed, n, extra, finite_upper)
    u = distribute_tensions(G, f, lo, hi)
    assert np.allclose(G @ u, f, rtol=1e-9, atol=1e-9)
    assert np.allclose(_kernel_distribute(G, f, lo, hi), u, rtol=1e-10, atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 3), st.integers(1, 3))
def test_unclamped_solution_is_nearest_to_the_reference(seed, n, extra):
    G, _, lo, hi = _problem(seed, n, extra, True)
    ref = reference_tensions(lo, hi)
    rng = np.random.default_rng(seed + 1)
    f = G @ (ref + rng.normal(0, 0.5, ref.size))  # close to the reference: no bound is met
    u = distribute_tensions(G, f, lo, hi)
    assert np.all(u >= lo) and np.all(u <= hi)
    null = np.linalg.svd(G)[2][n:].T  # basis of ker G
    for _ in range(5):
        other = u + null @ rng.normal(size=null.shape[1])
        assert np.linalg.norm(u - ref) <= np.linalg.norm(other - ref) + 1e-12


def test_clamping_keeps_tensions_in_bounds_when_the_reference_cannot():
    # a planar point under two upper cables and one lower one: pulling down hard drives the lower cable to its
    # lower bound; the clamped solution still produces the force, with every tension inside the bounds
    G = np.array([[0.6, -0.6, 0.0], [0.8, 0.8, -1.0]])
    lo, hi = np.ones(3), np.full(3, 100.0)
    f = np.array([0.0, 150.0])  # the unclamped nearest solution would ask for u3 < 1
    u = distribute_tensions(G, f, lo, hi)
    assert np.allclose(G @ u, f) and np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    assert u[2] == pytest.approx(1.0)  # the lower cable sits at its bound
    assert np.allclose(_kernel_distribute(G, f, lo, hi), u, atol=1e-12)


def test_distribution_is_continuous_across_a_clamp():
    G = np.array([[0.6, -0.6, 0.0], [0.8, 0.8, -1.0]])
    lo, hi = np.ones(3), np.full(3, 100.0)
    s = np.linspace(100.0, 158.0, 11601)
    U = np.array([distribute_tensions(G, np.array([0.0, v]), lo, hi) for v in s])
    assert np.max(np.abs(np.diff(U, axis=0))) < 0.01  # steps of 0.005 in f: no jump where the clamp starts (~f = 145)
    assert U[0, 2] > 1.0 and U[-1, 2] == pytest.approx(1.0)


def test_one_sided_and_missing_bounds_give_the_documented_reference():
    lo = np.array([1.0, -np.inf, 2.0, -np.inf])
    hi = np.array([np.inf, 5.0, 4.0, np.inf])
    assert reference_tensions(lo, hi, margin=0.5).tolist() == [1.5, 4.5, 3.0, 0.0]


def test_rank_loss_is_not_silent():
    G = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])  # rank 1 < n = 2
    assert np.all(np.isnan(distribute_tensions(G, np.array([1.0, 2.0]), np.zeros(3), np.full(3, np.inf))))


def _robot(kind, anchors, mass, target):
    m, g = sp.symbols("m g", positive=True)
    gravity = (0, -g) if kind == "planar-point" else (0, -g, 0)
    model = CableRobot(kind=kind, anchors=anchors, attachments=None, mass=m, gravity=gravity,
                       parameters={"m": mass, "g": 9.81}, name=f"{kind}-{len(anchors)}").model()
    d = potential_shaping(model, target, gains=2.0, Kv=3.0)
    assert certify(d).ok
    k = len(anchors)
    return IDAPBCController(compile_design(d), InputBounds.create(k, [1.0] * k, [80.0] * k, input_kind="tension"))


@pytest.mark.parametrize("kind, anchors, mass, target, q0", [
    ("planar-point", [(0, 0), (4, 0), (2, 1.0)], 2.0, [2.0, -2.0], [1.0, -1.0]),
    ("spatial-point", [(0, 0, 0), (4, 0, 0), (2, 0, 3), (2, 1, 1.5)], 3.0, [2.0, -2.0, 1.2], [1.5, -1.5, 1.0]),
])
def test_redundant_robots_native_equals_scipy_with_tensions_in_bounds(kind, anchors, mass, target, q0):
    ctrl = _robot(kind, anchors, mass, target)
    loop = compile_closed_loop(ctrl)
    tr = loop.run(q0, None, 15.0)
    ref = simulate(ctrl, q0, 15.0, options=SimOptions(backend="scipy", method="DOP853", rtol=1e-8, atol=1e-10))
    assert tr.metrics["stop_reason"] == "completed" and tr.metrics["final_error"] < 1e-3
    # each route's global error against itself at TIGHT, plus rounding (tests/_helpers.py)
    assert_routes_agree(tr, ref, loop.run(q0, None, 15.0, **TIGHT), simulate(ctrl, q0, 15.0, options=SimOptions(backend="scipy", method="DOP853", **TIGHT)),
                        final_state, lambda r: r.u)
    assert np.all(tr.u_unsat >= 1.0 - 1e-9) and np.all(tr.u_unsat <= 80.0 + 1e-9)  # no saturation was needed
