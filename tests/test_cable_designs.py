"""Theorem 1 and Prop. 6 for any cable robot: certified, stabilized, tensions inside their bounds."""

import numpy as np
import pytest

from _helpers import TIGHT, assert_routes_agree, final_state
from idapbc.control import IDAPBCController, InputBounds, distribute_tensions
from idapbc.design import certify, prop6_design, stiffness_6_30, theorem1_design
from idapbc.errors import CertificateError, DesignError
from idapbc.model import CableRobot, get_model, statics
from idapbc.numeric import compile_design
from idapbc.scenarios import load_scenario
from idapbc.sim import SimOptions, simulate


def _closed_loop(design, q0, t_final, lower, upper):
    bounds = InputBounds.create(design.model.m, lower, upper, input_kind="tension")
    return simulate(IDAPBCController(compile_design(design), bounds), np.r_[q0, np.zeros(design.model.n)], t_final, options=SimOptions(backend="scipy"))


@pytest.fixture(scope="module")
def asymmetric():
    """A planar body never used in the thesis: anchors at different heights, centre of mass off the
    line through its attachment points."""
    return CableRobot(kind="planar-rigid", anchors=[(0.0, 0.0), (3.0, 0.7)], attachments=[(-0.3, 0.12), (0.25, -0.08)],
                      mass=2.0, inertia=0.05, gravity=(0, -9.81), name="asymmetric").model()


@pytest.fixture(scope="module")
def tri_rigid():
    """A spatial rigid body on three cables: n = 6, m = 3, underactuation degree three."""
    return CableRobot(kind="spatial-rigid", anchors=[(2.0, 0.0, 3.0), (-1.0, 1.732, 2.6), (-1.0, -1.732, 2.8)],
                      attachments=[(0.24, -0.15, -0.28), (0.16, -0.04, 0.24), (-0.21, -0.14, 0.24)], mass=2.0,
                      inertia=[0.05, 0.06, 0.08], gravity=(0, 0, -9.81), name="tri-rigid").model()


def test_asymmetric_planar_body_theorem1(asymmetric):
    d = theorem1_design(asymmetric, [1.4, -1.5, None], gains=5.0, Kv=5.0)
    cert = certify(d)
    assert cert.ok and "structural" in cert["potential_matching (2.17)"].method
    u_star = statics(asymmetric).tensions(d.target)
    assert np.allclose([d.constants["c1"], d.constants["c2"]], u_star, rtol=1e-9)  # c_i are the static tensions
    traj = _closed_loop(d, [1.7, -1.2, 0.1], 10.0, 1.0, 60.0)
    assert traj.metrics["final_error"] < 1e-3
    assert traj.metrics["min_tension"] >= 1.0 - 1e-12 and np.max(traj.u) <= 60.0


def test_spatial_rigid_body_on_three_cables(tri_rigid):
    d = theorem1_design(tri_rigid, target_lengths=[2.4, 2.3, 2.5], gains=10.0, Kv=5.0)
    assert np.allclose(statics(tri_rigid).lengths(d.target), [2.4, 2.3, 2.5], atol=1e-8)
    cert = certify(d, points=8)
    assert cert.ok and d.structure["residuals"] == "projected"
    q0 = np.asarray(d.target) + [0.05, -0.05, 0.03, 0.05, -0.05, 0.08]
    traj = _closed_loop(d, q0, 25.0, 0.5, 60.0)
    err = np.linalg.norm(traj.q - d.target, axis=1)
    assert err[-1] < 0.02 * err[0]
    assert traj.metrics["Hd_max_increase"] < 1e-6  # Hd decreases along the (unsaturated) closed loop
    assert traj.metrics["min_tension"] >= 0.5 - 1e-12 and np.max(traj.u) <= 60.0


def test_planar_point_on_three_cables_more_cables_than_dof():
    model = CableRobot(kind="planar-point", anchors=[(0.0, 0.0), (4.0, 0.0), (2.0, 1.0)], attachments=None, mass=1.5,
                       gravity=(0, -9.81), name="tri-point").model()
    assert model.n == 2 and model.m == 3 and model.redundancy == 1 and model.underactuation == 0
    d = theorem1_design(model, [1.5, -1.0], gains=5.0, Kv=3.0)
    assert certify(d).ok
    traj = _closed_loop(d, [2.3, -1.4], 4.0, 1.0, 50.0)
    err = np.linalg.norm(traj.q - d.target, axis=1)
    assert err[-1] < 0.02 * err[0]
    assert traj.metrics["min_tension"] >= 1.0 - 1e-9
    assert np.allclose(traj.u, traj.u_unsat)  # the distribution met the bounds: no saturation needed


def test_distribute_tensions_keeps_force_and_margin():
    rng = np.random.default_rng(0)
    G = rng.normal(size=(2, 4))
    f = rng.normal(size=2)
    u = distribute_tensions(G, f, np.full(4, 0.5), np.full(4, 1e3))
    assert np.allclose(G @ u, f, atol=1e-9)
    assert np.all(u >= 0.5 - 1e-9)


@pytest.fixture(scope="module")
def spidercam_scenario():
    """Shared by the Prop. 6 test and the scenario run (the design and certificate are built once)."""
    return load_scenario("spidercam", ["simulation.t_final=40.0"])


def test_prop6_spidercam_6_30(spidercam_scenario):
    d = spidercam_scenario.design
    assert d.method == "prop6" and d.model.name == "spidercam"
    assert np.allclose(d.target, [-0.5147, 0.3349, 0.5501, 0.1738, 0.6288, 0.0740], atol=6e-5)
    cert = spidercam_scenario.certificate
    assert cert.ok
    assert "homogeneous_matching G_perp grad Vd = 0 (Prop. 6)" in cert.to_dict()
    # the chain-rule Hessian used for 6-DOF bodies agrees with finite differences of grad Vd
    import sympy as sp

    args = list(d.model.coordinates) + list(d.model.parameters)
    fg = sp.lambdify(args, d.grad_Vd)
    fh = sp.lambdify(args, d.hess_Vd)
    pv = d.model.param_values()
    for q in [np.asarray(d.target), np.asarray(d.target) + [0.1, -0.2, 0.1, 0.2, -0.1, 0.3]]:
        h = 1e-6
        fd = np.column_stack([(np.asarray(fg(*(q + h * e), *pv), dtype=float) - np.asarray(fg(*(q - h * e), *pv), dtype=float)).ravel()
                              / (2 * h) for e in np.eye(6)])
        assert np.allclose(np.asarray(fh(*q, *pv), dtype=float), fd, atol=1e-6)
    K, A = stiffness_6_30(d)
    assert np.min(np.linalg.eigvals(K).real) > 0 and np.max(np.linalg.eigvals(A).real) < 0
    # P grad V is not a gradient here (K asymmetric): (6.30) cannot be read as a symmetric Hessian test
    assert np.max(np.abs(K - K.T)) > 1.0


def test_prop6_rejects_unstable_pose():
    """An upside-down pendulum-like pose: the bar hangs *above* its attachment line -> (6.30) fails."""
    model = CableRobot(kind="planar-rigid", anchors=[(0.0, 0.0), (2.0, 0.0)], attachments=[(-0.2, -0.3), (0.2, -0.3)],
                       mass=1.0, inertia=0.02, gravity=(0, -9.81), name="top-heavy").model()
    d = prop6_design(model, [1.0, -1.0, 0.0], gains=1.0, Kv=1.0)
    with pytest.raises(CertificateError, match=r"\(6.30\)"):
        certify(d)


def test_design_errors_are_clear(asymmetric):
    with pytest.raises(DesignError, match="exactly one of target"):
        theorem1_design(asymmetric, [1.4, -1.5, None], target_lengths=[1.0, 2.0])
    with pytest.raises(DesignError, match="gains has 3 entries"):
        prop6_design(asymmetric, [1.4, -1.5, None], gains=[1.0, 2.0, 3.0])
    with pytest.raises(DesignError, match=r"\|c_i\| < k_i"):
        theorem1_design(asymmetric, [1.4, -1.5, None], gains=1.0, offset=True)


def test_offset_form_is_7_7():
    """spatial UCDR, (7.7): alpha = y*^2 - atanh(a), a = -m g / (2 k2 y*)."""
    model = get_model("spatial-ucdr")
    d = theorem1_design(model, [1.0, -6.0, 0.0], invariants="x_rho", gains=[2.0, 3.0], Kv=5.0, offset=True)
    a = -3.0 * 9.81 / (2 * 3.0 * -6.0)
    alpha = 36.0 - 0.5 * np.log((1 + a) / (1 - a))
    assert 36.0 - d.constants["delta2"] == pytest.approx(alpha, rel=1e-12) or \
        36.0 + d.constants["delta2"] == pytest.approx(alpha, rel=1e-12)
    assert certify(d).ok


def _aras_theta_star(x, y, a=0.24, b=1.49):
    """theta at which the ARAS body at (x, y) hangs in equilibrium, from statics alone (independent of the model code).

    Cables from the anchors (0, 0), (b, 0) to the attachments (x, y) + R(theta) (-a, 0), (x, y) + R(theta) (a, 0):
    the tensions that balance gravity must also give zero moment about the centre of mass.
    """
    from scipy.optimize import brentq

    def moment(th):
        r1 = a * np.array([-np.cos(th), -np.sin(th)])
        r2 = -r1
        u1 = np.array([0.0, 0.0]) - (np.array([x, y]) + r1)
        u2 = np.array([b, 0.0]) - (np.array([x, y]) + r2)
        u1, u2 = u1 / np.linalg.norm(u1), u2 / np.linalg.norm(u2)
        t1, t2 = np.linalg.solve(np.column_stack([u1, u2]), [0.0, 1.6 * 9.81])  # forces along the cables
        return r1[0] * t1 * u1[1] - r1[1] * t1 * u1[0] + r2[0] * t2 * u2[1] - r2[1] * t2 * u2[0]

    return brentq(moment, -1.0, 0.0, xtol=1e-14)


@pytest.mark.parametrize("name, t_final", [("spidercam", 40.0), ("aras-ucdr", None), ("spatial-ucdr-potential", 60.0)])
def test_cable_scenarios_stay_inside_bounds_and_approach_target(name, t_final, spidercam_scenario):
    sets = [f"simulation.t_final={t_final}"] if t_final else []
    sc = spidercam_scenario if name == "spidercam" else load_scenario(name, sets)
    traj = sc.run()
    m = traj.metrics
    lo, hi = sc.bounds.lower, sc.bounds.upper
    assert np.all(traj.u >= lo - 1e-12) and np.all(traj.u <= hi + 1e-12)
    assert m["min_tension"] > 0
    assert all(c["ok"] for c in m["certificate"].values())
    if name == "aras-ucdr":
        legs = m["legs"]
        assert len(legs) == 2 and all(leg["certified"] for leg in legs)
        # theta* of Sec. 7.2.1 is the root of (3.14) at (0.58, -0.914): -0.39405 (the thesis prints -0.392)
        assert legs[0]["target"][2] == pytest.approx(_aras_theta_star(0.58, -0.914), abs=1e-7)
        assert _aras_theta_star(0.58, -0.914) == pytest.approx(-0.39405, abs=5e-6)
        assert all(leg["final_error"] < 5e-3 for leg in legs)
        assert np.allclose(traj.q[-1], sc.config["simulation"]["q0"], atol=0.05)  # back at the start
        assert traj.t[-1] == pytest.approx(50.0)
    elif name == "spidercam":
        assert m["final_error"] < 1e-2
        assert np.allclose(m["final_lengths"], [5.0, 4.5, 5.5, 5.0], atol=1e-2)
    else:
        err = np.linalg.norm(traj.q - traj.target, axis=1)
        assert err[-1] < 0.25 * err[0]  # z converges very slowly, as Sec. 7.1.2 notes


def test_legs_honour_the_integrator_hold_noise_and_events():
    """simulation.legs with a zero-order hold and seeded noise: the native loop and SciPy agree, the hold and the
    noise change the run, and an event in the first leg ends the run there."""
    sets = ["simulation.control_rate=50", "simulation.noise=1e-4", "simulation.seed=5"]
    native = load_scenario("aras-ucdr", sets).run()
    ref = load_scenario("aras-ucdr", [*sets, 'simulation.integrator="scipy"']).run()
    plain = load_scenario("aras-ucdr").run()
    assert native.stats["integrator"].startswith("numba") and ref.stats["integrator"].startswith("scipy")
    assert native.metrics["stop_reason"] == ref.metrics["stop_reason"] == "completed"
    assert len(native.metrics["legs"]) == 2
    tight = [f"simulation.rtol={TIGHT['rtol']}", f"simulation.atol={TIGHT['atol']}"]
    # each route's global error against itself at TIGHT, plus rounding (tests/_helpers.py)
    assert_routes_agree(native, ref, load_scenario("aras-ucdr", [*sets, *tight]).run(),
                        load_scenario("aras-ucdr", [*sets, *tight, 'simulation.integrator="scipy"']).run(), final_state)
    assert np.max(np.abs(native.q[-1] - plain.q[-1])) > 1e-5  # the hold and the noise matter
    boxed = load_scenario("aras-ucdr", ["simulation.box=[[0.68,0.78],[-1.1,-0.98],[-1,1]]"]).run()
    assert boxed.metrics["stop_reason"] == "left_box" and len(boxed.metrics["legs"]) == 1 and boxed.t[-1] < 25.0
