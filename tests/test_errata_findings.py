"""Evidence of the errata that are findings of this package's runs (``idapbc.errata``, source ``idapbc``): the printed
law run beside the corrected one in ``idapbc reproduce``, and bounds that do not certify what the thesis says.

Each test measures the numbers its erratum states (issue 26).
"""

import numpy as np
import pytest

from idapbc import errata
from idapbc.scenarios import load_scenario


def _finding(erratum_id):
    e = errata.get(erratum_id)
    assert e.source == errata.PACKAGE and e.status == "confirmed"
    return e


def test_printed_optimal_ju_stalls_short_of_the_target():
    """J_u* of (5.41) in full (ju = "optimal", sgn smoothed as in the studies) stops short of q* on both robots;
    the studies' ju = "minimal" converges; on the SpiderCrane the printed law still leaves [-3, 3] x [22, 28]."""
    _finding("ju-optimal-stall")
    cam = load_scenario("aras-cam-theorem4", ['controller.ju="optimal"']).run()
    assert cam.metrics["stop_reason"] == "completed" and cam.t[-1] == pytest.approx(10.0)
    assert np.linalg.norm(cam.q[-1] - cam.target) == pytest.approx(0.189, abs=5e-4)
    assert np.all(cam.u_unsat >= 0.5 - 1e-9) and np.all(cam.u_unsat <= 60 + 1e-9)  # in the bounds, but stalled
    assert load_scenario("aras-cam-theorem4").run().metrics["final_error"] < 1e-3  # the study's "minimal"
    crane = load_scenario("spidercrane-theorem3", ['controller.ju="optimal"']).run()
    assert crane.metrics["stop_reason"] == "completed" and crane.t[-1] == pytest.approx(60.0)
    assert np.linalg.norm(crane.q[-1] - crane.target) == pytest.approx(0.193, abs=5e-4)
    u = crane.u_unsat
    assert u[:, 0].min() == pytest.approx(-4.54, abs=5e-3) and u[:, 0].max() == pytest.approx(8.14, abs=5e-3)
    assert u[:, 1].min() == pytest.approx(18.90, abs=5e-3) and u[:, 1].max() == pytest.approx(31.74, abs=5e-3)


def test_fig_7_11_plain_law_lets_x_drift():
    """Plain IDA-PBC (Prop. 4's law, no adaptation) on the perturbed plant: y keeps its error, and x drifts away."""
    _finding("fig-7.11-x-drift")
    tr = load_scenario("spatial-ucdr-uncertain").run()
    assert tr.metrics["stop_reason"] == "completed"
    ex = tr.q[:, 0] - tr.target[0]
    at = ex[np.searchsorted(tr.t, [50.0, 100.0, 200.0, 300.0, 400.0, 500.0])]
    assert at[0] == pytest.approx(3.4, abs=0.05) and ex[-1] == pytest.approx(7.34, abs=0.01)
    assert np.all(np.diff([*at, ex[-1]]) > 0.2)  # drifting, not settling: still 0.25 m further each 100 s
    assert abs(tr.q[-1, 1] - tr.target[1]) > 0.01  # the steady y error of the thesis is there too
    assert tr.u_unsat.min() == pytest.approx(-148.5, abs=0.5) and tr.u_unsat.max() == pytest.approx(155.9, abs=0.5)


def test_fig_7_12_b_is_not_identifiable_at_rest():
    """b^' of (6.22) vanishes at rest, whatever the error: b^ stops short of the plant's 3.03 and x keeps an error."""
    _finding("fig-7.12-b-at-rest")
    sc = load_scenario("spatial-ucdr-adaptive")
    ctrl = sc.controller
    q = np.array([1.4, -2.4, 0.1])  # away from q* = (1.5, -2.5, 0)
    z = np.array([0.0, 0.0, 0.0, 2.0, 3.0])  # m^ = 2, b^ = 3 (the plant's b is 3.03)
    _, zdot_rest = ctrl.evaluate(0.0, q, np.zeros(3), z, saturate=False)
    _, zdot_moving = ctrl.evaluate(0.0, q, np.array([0.3, 0.0, 0.0]), z, saturate=False)
    assert zdot_rest[4] == 0.0 and abs(zdot_moving[4]) > 1e-6
    tr = sc.run()
    b_hat = tr.z[:, 4]
    gap = 3.03 - b_hat[-1]
    assert gap == pytest.approx(2.4e-3, abs=2e-4)  # short of the plant's b at the end ...
    late, earlier = np.ptp(b_hat[tr.t >= 500.0]), np.ptp(b_hat[(tr.t >= 100.0) & (tr.t <= 200.0)])
    assert late < gap / 4 and late < earlier  # ... and b^ moves only as fast as the (slowing) robot
    assert tr.metrics["final_error"] == pytest.approx(0.079, abs=2e-3)
    assert abs(tr.q[-1, 0] - tr.target[0]) > 0.05


def test_two_phase_switch_level_is_not_certified_by_7_13():
    """At the study's switch, Hd = 95.8; on {Vd - Vd* <= Hd_switch} at rest the phase-2 IDA-PBC itself requests
    more than the limits |u1 - g| <= 10, |u2| <= 10, so no upper bound (7.13) of it over that set can fit them."""
    _finding("remark7-switch-level")
    two = load_scenario("vtol-two-phase", ["simulation.t_final=10.0", "simulation.samples=1001"])
    tp = two.run()
    ts = tp.monitor("t_switch")[-1]
    k = int(np.searchsorted(tp.t, ts))
    level = float(tp.Hd[k])
    assert ts == pytest.approx(3.44, abs=0.01) and level == pytest.approx(95.8, abs=0.1)
    ns = load_scenario("vtol-nonsmooth")  # phase 2: the same design and gains
    assert ns.config["design"] == two.config["design"] and ns.config["model"] == two.config["model"]
    ctrl, comp = ns.controller, ns.compiled
    rng = np.random.default_rng(0)
    Q = rng.uniform([-60.0, -30.0, -1.3], [60.0, 30.0, 1.3], size=(20000, 3))
    v0 = comp.Vd(np.zeros(3))
    inside = Q[np.array([comp.Vd(q) for q in Q]) - v0 <= level]
    U = np.array([ctrl.unsaturated(q, np.zeros(3)) for q in inside])
    assert np.max(np.abs(U[:, 0] - 9.81)) > 40.0 and np.max(np.abs(U[:, 1])) > 20.0


def test_prop7_integrand_is_not_curl_free():
    """(6.36)'s integrand F on the pendubot design of Fig. 7.21: its curl at q* is -2.96 (d = 25), not 0."""
    from idapbc.control import prop7_condition

    _finding("prop7-curl")
    sc = load_scenario("pendubot-prop7")
    c = prop7_condition(sc.design)
    curl = np.asarray(c["curl_at_target"], dtype=float)
    assert curl[0][1] == pytest.approx(-2.96, abs=0.01) and curl[1][0] == pytest.approx(2.96, abs=0.01)


@pytest.mark.slow
def test_remark5_lower_bound_is_negative_for_the_planar_gains():
    """`idapbc bounds planar-ucdr` (Fig. 7.2's gains): the lower bound (5.16) of each tension over the Hd(t0) set is
    negative, and its velocity terms alone exceed the largest static tension found in the set."""
    from idapbc.bounds import theorem2_bounds

    _finding("remark5-planar-lower")
    sc = load_scenario("planar-ucdr")
    sim = sc.config["simulation"]
    b = theorem2_bounds(sc.design, sim["q0"], sim["p0"], extent=False)
    assert b.input_lower[0] == pytest.approx(-61.9, abs=0.1) and b.input_lower[1] == pytest.approx(-77.7, abs=0.1)
    for i, name in enumerate(("T1", "T2")):
        row = b.estimates["derived"]["inputs"][i]
        assert row["velocity_terms"] > b.constants[f"sigma[{name}]"].estimate > 0  # the bound, not the tension, is negative
