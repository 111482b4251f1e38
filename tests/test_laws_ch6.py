"""Chapter 6 laws (adaptive, robust, gravity-free IDA-PBC) and the Chapter 7 comparators: the sign of every law
checked by a Lyapunov or closed-loop test, the thesis's printed forms shown wrong where they are, and the studies."""

from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from idapbc import load_scenario
from idapbc.control import Controller, IDAPBCController, l2_gain_check, prop7_condition
from idapbc.errors import ScenarioError
from idapbc.sim import SimOptions, compile_closed_loop, simulate

# ------------------------------------------------------------------------------------------- helpers


def _with_params(ctrl, **params):
    """The same law with some run-time parameters changed (e.g. the printed sign of an adaptation gain)."""
    prog = replace(ctrl.program, params={**ctrl.program.params, **params})
    return Controller(prog, ctrl.bounds, ctrl.margin, ctrl.compiled)


def _run(ctrl, q0, t_final, plant_params=None, **kw):
    return compile_closed_loop(ctrl).run(q0, None, t_final, plant_params=plant_params or {}, **kw)


# --------------------------------------------------------------------------- Theorem 5: adaptive mass

@pytest.fixture(scope="module")
def aras_adaptive():
    sc = load_scenario("aras-ucdr-adaptive", ["simulation.noise=0.0"])  # noise-free; the 100 Hz hold stays
    return sc, sc.run()


def _plain_variant(name, tmp_path, overrides=()):
    """The built-in scenario ``name`` with its [controller] table replaced by the plain law (same plant, route)."""
    from importlib import resources

    text = (resources.files("idapbc.scenarios.data") / f"{name}.toml").read_text()
    head, rest = text.split("[controller]", 1)
    rest = rest[rest.index("\n["):]  # drop the table up to the next one
    path = tmp_path / f"{name}-plain.toml"
    path.write_text(head + '[controller]\nlaw = "ida-pbc"\n' + rest)
    return load_scenario(path, list(overrides))


def test_adaptive_mass_removes_the_y_offset_and_finds_the_plant_mass(aras_adaptive, tmp_path):
    """Figs. 7.24/7.25 in simulation, both legs of 7.2.1: plant 1.76 kg, controller 1.6 kg.  The plain law sags in
    y; Theorem 5 (with the corrected sign) brings y to y*, m^ to 1.76 inside its box, (6.17) non-increasing."""
    sc, tr = aras_adaptive
    m = tr.metrics
    assert all(e["ok"] for e in m["expectations"].values()), m["expectations"]
    assert tr.z_names == ("m_hat",) and len(m["legs"]) == 2
    m_hat = tr.z[:, 0]
    assert abs(m_hat[-1] - 1.76) < 0.02 * 1.76
    assert np.all(m_hat >= 1.2 - 1e-9) and np.all(m_hat <= 2.4 + 1e-9)
    assert m["Hd_max_increase"] <= 1e-6  # the storage is (6.17) with the plant's mass, per leg
    tp = _plain_variant("aras-ucdr-adaptive", tmp_path, ["simulation.noise=0.0"]).run()
    y_plain = abs(tp.q[-1, 1] - tp.target[1])
    y_adapt = abs(tr.q[-1, 1] - tr.target[1])
    assert y_plain > 0.01 and y_adapt < y_plain / 5
    assert tp.q[-1, 1] < tp.target[1]  # the heavier plant hangs below y*


def test_printed_adaptation_sign_moves_the_estimate_away(aras_adaptive):
    """(single leg, continuous time)
    Erratum (6.14): m^' = gamma mu with the printed mu is the negative of the law that cancels the m~ terms of
    (6.17); run with it, m^ ends on a bound of its box (m_up = 2.4: once above m the body rises above y*, and the
    printed law raises m^ further), farther from the plant's 1.76 than it started, and y never reaches y*."""
    sc, _ = aras_adaptive
    tr = _run(sc.controller, sc.config["simulation"]["q0"], 30.0, {"m": 1.76})
    assert abs(tr.z[-1, 0] - 1.76) < 1e-3
    printed = _with_params(sc.controller, gamma=np.array(-2.0))
    tw = _run(printed, sc.config["simulation"]["q0"], 30.0, {"m": 1.76})
    assert tw.z[-1, 0] == pytest.approx(2.4, abs=1e-6)
    assert abs(tw.z[-1, 0] - 1.76) > abs(1.6 - 1.76)
    assert abs(tw.q[-1, 1] - tw.target[1]) > 10 * abs(tr.q[-1, 1] - tr.target[1])


def _integrator_bound(ctrl, tr, thp, rtol=1e-8, atol=1e-10):
    """What the integrator's error control allows the storage to move over one step: each accepted step's local
    error e (embedded estimate) has RMS norm <= 1 in the scale atol + rtol |x|, so |e_i| <= sqrt(N) (atol + rtol |x_i|),
    and Hd moves by at most sum_i |dHd/dx_i| |e_i| (largest over the samples; dHd/dx by central differences)."""
    X = np.c_[tr.q, tr.p, tr.z]
    N = X.shape[1]
    worst = 0.0
    for x in X[:: max(1, len(X) // 200)]:
        g = np.zeros(N)
        for i in range(N):
            h = 1e-6 * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] -= h
            n = tr.q.shape[1]
            g[i] = (ctrl.storage(xp[:n], xp[n:2 * n], xp[2 * n:], thp) - ctrl.storage(xm[:n], xm[n:2 * n], xm[2 * n:], thp)) / (2 * h)
        worst = max(worst, float(np.sqrt(N) * np.sum(np.abs(g) * (atol + rtol * np.abs(x)))))
    return worst


@pytest.mark.parametrize("m_plant", [1.6 * 0.85, 1.6 * 1.10])
def test_adaptive_mass_with_the_plant_lighter_or_heavier(aras_adaptive, m_plant):
    """Cases the thesis did not run: plant 15 % below and 10 % above the controller's mass.  m^ finds the plant's
    mass, q reaches q*.  (With the study's kappa = 0.5 the storage is not checked here: (6.15) needs natural damping
    sigma > 0 large enough for the cross term; see the kappa = 0 test below.)"""
    sc, _ = aras_adaptive
    tr = _run(sc.controller, sc.config["simulation"]["q0"], 40.0, {"m": m_plant})
    assert tr.metrics["stop_reason"] == "completed"
    assert abs(tr.z[-1, 0] - m_plant) < 0.02 * m_plant
    assert tr.metrics["final_error"] < 1e-3


@pytest.mark.parametrize("m_plant", [1.6 * 0.9, 1.6 * 1.10])
def test_adaptive_mass_storage_under_mismatch(aras_adaptive, m_plant):
    """(6.17) with a plant 10 % lighter or heavier, kappa = 0 (dV/dt = -q'^T R q' - q'^T G Kv G^T tanh q'), the
    unsaturated law (the proof's): the law is fed q and p^ = M(q; 1.6 kg) q', so the m~ terms cancel exactly and
    (6.17), with the plant's mass (read from the run's plant parameters), rises by no more than the integrator's
    error bound.  (15 % lighter, m^ leaves its bound m_low = 1.2 at t = 0.42 s: a kink of the vector field where
    the error estimate of DOP853 does not hold; the storage moves by 1e-5 there.)"""
    sc, _ = aras_adaptive
    ctrl = _with_params(sc.controller, kappa=np.array(0.0))
    tr = _run(ctrl, sc.config["simulation"]["q0"], 40.0, {"m": m_plant}, saturate=False)
    assert tr.metrics["stop_reason"] == "completed"
    bound = _integrator_bound(ctrl, tr, sc.model.param_values({"m": m_plant}))
    assert bound < 1e-5  # a meaningful bound: the law fed the plant's p made (6.17) rise by 5e-5 to 2e-4
    assert float(np.max(np.diff(tr.Hd))) <= bound
    assert tr.metrics["Hd_max_increase"] <= bound
    assert tr.Hd[-1] < tr.Hd[0] - 1.0 and np.ptp(tr.z[:, 0]) > 0.1


def test_adaptive_mass_storage_follows_plant_params():
    """The storage's m is the plant's (plant.params.m), not a separate key: a controller.m_plant that contradicts
    it is an error naming both; one that repeats it is accepted."""
    with pytest.raises(ScenarioError, match=r"controller.m_plant = 1.7 contradicts plant.params.m = 1.9"):
        _ = load_scenario("aras-ucdr-adaptive", ["plant.params.m=1.9", "controller.m_plant=1.7"]).controller
    with pytest.raises(ScenarioError, match=r"controller.b_plant = 3.1 contradicts plant.params.b = 3.03"):
        _ = load_scenario("spatial-ucdr-adaptive", ["controller.b_plant=3.1"]).controller
    same = load_scenario("aras-ucdr-adaptive", ["plant.params.m=1.9", "controller.m_plant=1.9"]).controller
    assert "m_plant" not in same.program.params
    q, p, z = np.array([0.6, -0.9, 0.1]), np.array([0.1, -0.2, 0.01]), [1.7]
    th = same.model.param_values({"m": 1.9})
    # (6.17) = Hd(m) + kappa tanh(y - y*) p_y + (m - m^)^2 / (2 gamma): its m is the one passed as the plant's
    d = same.storage(q, p, z, th) - same.storage(q, p, z, same.model.param_values({"m": 1.8}))
    hd = [same.monitors(0.0, q, p, [mm])["Hd_hat"] for mm in (1.9, 1.8)]
    assert d == pytest.approx(hd[0] - hd[1] + ((1.9 - 1.7) ** 2 - (1.8 - 1.7) ** 2) / (2 * 2.0), rel=1e-9)


def test_adaptive_mass_projection_holds_the_estimate_at_the_bound(aras_adaptive):
    """True mass 3.0 outside [1.2, 2.4]: m^ stops at m_up, the run stays bounded (tensions saturate, no event)."""
    sc, _ = aras_adaptive
    tr = _run(sc.controller, sc.config["simulation"]["q0"], 20.0, {"m": 3.0})
    assert tr.metrics["stop_reason"] == "completed"
    assert tr.z[-1, 0] == pytest.approx(2.4, abs=1e-9) and np.max(tr.z[:, 0]) <= 2.4 + 1e-9
    assert np.all(np.isfinite(tr.q)) and np.max(np.abs(tr.q - tr.target)) < 1.0


def test_adaptive_mass_native_equals_scipy(aras_adaptive):
    sc, _ = aras_adaptive
    ctrl = sc.controller
    q0 = sc.config["simulation"]["q0"]
    tr = _run(ctrl, q0, 3.0, {"m": 1.76}, rtol=1e-10, atol=1e-12)
    ref = simulate(ctrl, q0, 3.0, plant=sc.compiled.model, plant_params={"m": 1.76}, options=SimOptions(backend="scipy", method="DOP853", rtol=1e-10, atol=1e-12))
    x, xr = np.c_[tr.q, tr.p, tr.z], np.c_[ref.q, ref.p, ref.z]
    assert x.shape == xr.shape and np.max(np.abs(x - xr)) < 1e-6
    assert np.allclose(tr.Hd, ref.Hd, atol=1e-6) and np.allclose(tr.u, ref.u, atol=1e-5)


def test_adaptive_mass_at_the_target_gives_the_scaled_static_tensions(aras_adaptive):
    """At rest at q*, u = G^+ (m^ / m) grad V: with m^ = m the static tensions of the plain design."""
    sc, _ = aras_adaptive
    q = sc.compiled.target
    plain = IDAPBCController(sc.compiled, sc.bounds)
    u0 = plain.unsaturated(q, np.zeros(3))
    assert np.allclose(sc.controller.unsaturated(q, np.zeros(3), [1.6]), u0, atol=1e-9)
    assert np.allclose(sc.controller.unsaturated(q, np.zeros(3), [2.0]), u0 * 2.0 / 1.6, atol=1e-9)


def test_adaptive_mass_parameters_are_checked():
    with pytest.raises(ScenarioError, match="m_hat0"):
        _ = load_scenario("aras-ucdr-adaptive", ["controller.m_hat0=3.0"]).controller
    with pytest.raises(ScenarioError, match="gamma"):
        _ = load_scenario("aras-ucdr-adaptive", ["controller.gamma=-1.0"]).controller


# ------------------------------------------------------------------------- Prop. 4: adaptive m and b

@pytest.fixture(scope="module")
def spatial_mb():
    ad, plain = load_scenario("spatial-ucdr-adaptive"), load_scenario("spatial-ucdr-uncertain")
    return ad.run(), plain.run()


def test_adaptive_mb_removes_the_steady_y_error(spatial_mb):
    """Figs. 7.11/7.12: plant m + 10 %, b + 1 %.  Without adaptation y stays ~7 cm low; Prop. 4 removes the y
    error (below a fifth of the plain law's) and m^ ends within 2 % of the plant's 2.2 kg."""
    ta, tp = spatial_mb
    ya, yp = abs(ta.q[-1, 1] - ta.target[1]), abs(tp.q[-1, 1] - tp.target[1])
    assert yp > 0.05 and ya < yp / 5
    assert abs(ta.z[-1, 3] - 2.2) < 0.02 * 2.2
    assert tp.z[-1, 3] == 2.0 and tp.z[-1, 4] == 3.0  # no adaptation in the plain run
    assert all(e["ok"] for e in ta.metrics["expectations"].values())
    assert ta.z_names == ("nu1", "nu2", "nu3", "m_hat", "b_hat")


def test_adaptive_mb_storage_is_non_increasing_where_the_proof_holds():
    """(6.25), the law's storage with the plant's m, b.  With the plant = the controller's parameters (so q' = M^-1 p
    is exact) and kappa = 0, the m~, b~ and nu terms cancel exactly: (6.25) never increases although m^, b^ move
    (this fixes the signs of m^', b^' and of the nu filter).  With the study's kappa = 0.05, which violates the
    sufficient condition (6.23), the cross term makes it rise in the transient (by ~5e-3 against a fall of ~50)."""
    base = ["plant.params.m=2.0", "plant.params.b=3.0", "simulation.t_final=60"]
    tr = load_scenario("spatial-ucdr-adaptive", [*base, "controller.kappa=0"]).run()
    assert tr.metrics["stop_reason"] == "completed"
    assert np.max(np.diff(tr.Hd)) <= 1e-9 and tr.Hd[-1] < tr.Hd[0] - 40.0
    assert np.ptp(tr.z[:, 3]) > 0.3 and np.ptp(tr.z[:, 4]) > 1e-3  # the estimates did move
    tk = load_scenario("spatial-ucdr-adaptive", base).run()
    inc = np.max(np.diff(tk.Hd))
    assert 0.0 < inc < 1e-3 * (tk.Hd[0] - tk.Hd[-1])


def test_adaptive_mb_storage_non_increasing_under_the_studys_mismatch():
    """(6.25) on the study's plant (m + 10 %, b + 1 %), kappa = 0 (the cross term needs (6.23)): the law is fed
    q and p^ = M(q; 2 kg) q', the storage reads the plant's m, b, and it rises by no more than the integrator's
    error bound (with the law fed the plant's p it rose by 7.1e-3 between samples)."""
    sc = load_scenario("spatial-ucdr-adaptive", ["controller.kappa=0", "simulation.t_final=60"])
    tr = sc.run()
    assert tr.metrics["stop_reason"] == "completed"
    bound = _integrator_bound(sc.controller, tr, sc.model.param_values(sc.plant[1]))
    assert bound < 1e-5
    assert float(np.max(np.diff(tr.Hd))) <= bound and tr.metrics["Hd_max_increase"] <= bound
    assert np.ptp(tr.z[:, 3]) > 0.1 and tr.Hd[-1] < tr.Hd[0] - 40.0  # m^ moved, the storage fell


# ---------------------------------------------------------------------------------- Prop. 5: robust

@pytest.fixture(scope="module")
def spidercam_runs():
    sc = load_scenario("spidercam-robust")
    return sc, sc.run()


def _d_sq(sc, t):
    f = sc.disturbances[0]
    return np.array([float(np.sum(f(tt) ** 2)) for tt in t])


def test_robust_law_against_the_spidercam_disturbance(spidercam_runs):
    sc, tr = spidercam_runs
    assert all(e["ok"] for e in tr.metrics["expectations"].values()), tr.metrics["expectations"]
    assert tr.monitor_names == ("yd_sq",)
    # (6.28): sup |d| = sqrt(2) at t = 0 and K = 1.5 I meets lambda_min(K) >= sup |d|
    assert np.sqrt(_d_sq(sc, [0.0])[0]) == pytest.approx(np.sqrt(2.0))
    assert np.min(np.linalg.eigvalsh(sc.controller.program.params["K"])) >= np.sqrt(2.0)


def test_l2_gain_check_6_29_on_the_plain_and_the_robust_law(spidercam_runs):
    """(6.29): Hd(T) - Hd(0) + (lambda_min Kv - k) int |y|^2 <= int |d|^2 / (4k); int |d|^2 = 1.644 (section 5)."""
    sc, tr = spidercam_runs
    t = np.linspace(0.0, 400.0, 400001)
    assert float(np.trapezoid(_d_sq(sc, t), t)) == pytest.approx(0.5 + np.pi / 4 + 1 / 3 + 1 / 40, abs=3e-3)
    # the unsaturated loop: the inequality is about the law, not the Prop. 2 saturation
    ctrl = Controller(sc.controller.program)
    tr = compile_closed_loop(ctrl, matched=sc.disturbance_exprs[0]).run(sc.config["simulation"]["q0"], None, 30.0,
                                                                         samples=6001)
    res = l2_gain_check(tr.t, tr.Hd, tr.monitor("yd_sq"), _d_sq(sc, tr.t), Kv_min=5.0)
    assert res["ok"] and res["lhs"] < res["rhs"]
    # the robust part only removes energy: the same inequality holds with room to spare
    assert res["rhs"] - res["lhs"] > 0.0


def test_robust_law_without_disturbance_keeps_hd_non_increasing():
    """Without d, Hd' = -y^T Kv y - y^T K tanh(y/eps) <= 0 (y = G^T Md^-1 p): the smoothed sign term only dissipates
    (planar UCDR, Fig. 7.2 design, unsaturated)."""
    sc = load_scenario("planar-ucdr", ['controller.law="robust"', "controller.K=2.0", "controller.eps=0.1"])
    ctrl = Controller(sc.controller.program)
    tr = _run(ctrl, sc.config["simulation"]["q0"], 10.0)
    assert tr.metrics["Hd_max_increase"] <= 1e-10 and tr.Hd[-1] < tr.Hd[0]
    assert tr.metrics["final_error"] < 1e-2


def test_robust_law_with_a_disturbance_it_was_not_tuned_for():
    """d = 0.8 + 0.6 sin(2t) on every cable (|d| up to 2.8 > lambda_min K = 1.5, and not square integrable):
    (6.28) does not apply; the loop stays bounded near q* (ultimate bound), and the sign term shrinks the offset
    the persistent disturbance leaves under the plain law."""
    over = ['disturbance.matched=["0.8 + 0.6*sin(2*t)", "0.8 + 0.6*sin(2*t)", "0.8 + 0.6*sin(2*t)", '
            '"0.8 + 0.6*sin(2*t)"]', "simulation.t_final=30"]
    sc = load_scenario("spidercam-robust", over)
    tr = sc.run()
    assert tr.metrics["stop_reason"] == "completed"
    err = np.linalg.norm(tr.q - tr.target, axis=1)
    assert np.max(err[tr.t > 20]) < 0.5
    plain = _with_params(sc.controller, K=np.zeros((4, 4)))
    tp = compile_closed_loop(plain, matched=sc.disturbance_exprs[0]).run(sc.config["simulation"]["q0"], None, 30.0)
    ep = np.linalg.norm(tp.q - tp.target, axis=1)
    assert np.max(err[tr.t > 20]) < np.max(ep[tp.t > 20])


# ------------------------------------------------------------------------ Prop. 7: gravity-free

@pytest.fixture(scope="module")
def pendubot7():
    sc = load_scenario("pendubot-prop7")
    return sc, sc.run()


def test_gravity_free_pendubot_converges_with_md_positive_definite(pendubot7):
    sc, tr = pendubot7
    assert all(e["ok"] for e in tr.metrics["expectations"].values()), tr.metrics["expectations"]
    assert np.min(tr.monitor("Md_min_eig")) > 0.0
    # the Lyapunov function of Prop. 7 (Hd + the path integral, carried as z) never increases
    assert np.max(np.diff(tr.Hd)) <= 1e-8


def test_gravity_free_law_never_contains_the_gravity_term(pendubot7):
    """u_Prop7 - u_IDA = -(grad_q1 V(q) - grad_q1 V(q*)) at every state; at q* = (pi, 0), grad_q1 V(q*) = 0."""
    sc, _ = pendubot7
    plain = IDAPBCController(sc.compiled, sc.bounds)
    rng = np.random.default_rng(12)
    c4, c5, g = 3.0, 1.0, 9.81
    for _ in range(5):
        q = np.array([np.pi, 0.0]) + rng.uniform(-0.5, 0.5, 2)
        p = rng.uniform(-1, 1, 2)
        du = sc.controller.unsaturated(q, p, [0.0]) - plain.unsaturated(q, p)
        grav = c4 * g * np.sin(q[0]) + c5 * g * np.sin(q[0] + q[1])
        assert du[0] == pytest.approx(-grav, abs=1e-9)


def test_prop7_condition_6_36_and_integrability(pendubot7):
    sc, _ = pendubot7
    c = prop7_condition(sc.design)
    assert c["ok"] and min(np.real(c["eigenvalues"])) > 0
    # the integral term of the Lyapunov function is path dependent here (F is not curl free: report, not hide)
    assert abs(c["curl_at_target"][0][1]) > 1.0
    # with d(grad_q1 V)/dq at (pi, 0) = [-(c4 + c5) g, -c5 g] (section 3.10)
    model = sc.model
    gq1 = sp.Matrix(model.grad_V)[0].subs(dict(zip(model.parameter_symbols, model.param_values(), strict=True)))
    J = [float(sp.diff(gq1, v).subs(dict(zip(model.coordinates, (np.pi, 0.0), strict=True)))) for v in model.coordinates]
    assert J == pytest.approx([-4.0 * 9.81, -9.81])


# ------------------------------------------------------------------------------- sliding mode

@pytest.fixture(scope="module")
def planar_smc():
    sc = load_scenario("planar-ucdr-smc")
    return sc, sc.run()


def test_planar_sliding_mode_converges_in_the_g_convention(planar_smc):
    """(7.5) with u = -(printed): at rest at q* it gives the static tensions (positive); the printed convention
    gives their negatives (cables would push).  The closed loop converges; 1/2 s^T D s decreases up to the
    boundary layer of tanh."""
    sc, tr = planar_smc
    assert all(e["ok"] for e in tr.metrics["expectations"].values()), tr.metrics["expectations"]
    q = sc.compiled.target
    u = sc.controller.unsaturated(q, np.zeros(3))
    ustar = IDAPBCController(sc.compiled).unsaturated(q, np.zeros(3))
    assert np.all(u > 0) and np.allclose(u, ustar, atol=1e-9)
    s = np.sqrt(2 * tr.Hd)
    assert s[-1] < 1e-3 * s[0]


def test_planar_sliding_mode_kappa_has_the_factor_a(planar_smc):
    """f = g_theta [g_x; g_y]^-1 e1 equals -a G1/G3 (REF's G_perp = [a G1, a G2, G3]): kappa = |f gamma x'|."""
    sc, _ = planar_smc
    model = sc.model
    vals = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    rng = np.random.default_rng(3)
    x, y, th = model.coordinates
    G = sp.Matrix(model.G).subs(vals)
    perp = G[:, 0].cross(G[:, 1]).T  # annihilates G
    for _ in range(3):
        pt = dict(zip(model.coordinates, (3.0 + rng.uniform(-1, 1), -3.5 + rng.uniform(-1, 1), rng.uniform(-.3, .3)),
                      strict=True))
        Gn = np.array(G.subs(pt), dtype=float)
        f = Gn[2] @ np.linalg.solve(Gn[:2], [1.0, 0.0])
        pn = np.array(perp.subs(pt), dtype=float).ravel()
        assert f == pytest.approx(-pn[0] / pn[2], rel=1e-9)
        v = np.array([0.7, 0.0, 0.0])  # p with x' = 0.35 (m = 2)
        kap = sc.controller.monitors(0.0, [pt[x], pt[y], pt[th]], v)["kappa"]
        assert kap == pytest.approx(abs(f * 3.0 * 0.35), rel=1e-9)


@pytest.fixture(scope="module")
def spatial_smc():
    sc = load_scenario("spatial-ucdr-smc")
    return sc, sc.run()


def test_spatial_sliding_mode_with_the_corrected_surface(spatial_smc):
    sc, tr = spatial_smc
    assert all(e["ok"] for e in tr.metrics["expectations"].values()), tr.metrics["expectations"]
    assert float(np.max(np.diff(tr.Hd))) < 5e-3  # between the 0.01 s samples (the metric is over the steps)
    assert abs(tr.q[-1, 2]) < 0.5 * abs(tr.q[0, 2])  # the z swing is damped (slowly)
    assert np.all(tr.u > 0)


def test_spatial_sliding_mode_printed_surface_is_unstable(spatial_smc):
    """(7.12) as printed, nu = +Gamma (X - X*): the surface s = 0 then means X' = +Gamma (X - X*), which diverges."""
    sc, _ = spatial_smc
    printed = _with_params(sc.controller, Gamma=-sc.controller.program.params["Gamma"])
    tr = _run(printed, [1.45, -2.45, 0.0], 3.0)
    assert np.linalg.norm(tr.q[-1, :2] - tr.target[:2]) > 10 * np.linalg.norm(tr.q[0, :2] - tr.target[:2])


# ------------------------------------------------------------------------------ PD comparators

def test_joint_space_pd_is_theorem1_and_its_storage_decreases():
    sc = load_scenario("aras-ucdr-joint")
    full = sc.run()
    assert all(e["ok"] for e in full.metrics["expectations"].values()), full.metrics["expectations"]
    tr = _run(sc.controller, sc.config["simulation"]["q0"], 25.0)  # leg 1 in continuous time, no noise
    assert tr.metrics["Hd_max_increase"] <= 1e-9 and tr.Hd[-1] < tr.Hd[0]
    assert 1e-3 < tr.metrics["final_error"] < 0.02  # slow (IDA-PBC, aras-ucdr: 3.1e-4 at 25 s)
    q = sc.compiled.target
    u = sc.controller.unsaturated(q, np.zeros(3))
    assert np.allclose(u, IDAPBCController(sc.compiled).unsaturated(q, np.zeros(3)), atol=1e-8)
    # l' = -G^T q': a cable lengthening at 0.1 m/s pulls Kd * 0.1 harder
    G = np.array(sp.Matrix(sc.model.G).subs({**dict(zip(sc.model.coordinates, q, strict=True)),
                                             **dict(zip(sc.model.parameter_symbols, sc.model.param_values(),
                                                        strict=True))}), dtype=float)
    qd = np.linalg.lstsq(-G.T, [0.1, 0.0], rcond=None)[0]
    p = np.diag([1.6, 1.6, 0.03]) @ qd
    assert sc.controller.unsaturated(q, p) - u == pytest.approx([10.0 * 0.1, 0.0], abs=1e-8)


def test_pd_gravity_on_x_y_leaves_theta_swinging():
    """Figs. 7.26/7.27: x, y converge, theta is an undamped pendulum in continuous time (the thesis: oscillatory in
    simulation); with the 100 Hz hold of the scenario its swing grows and the bar turns over."""
    sc = load_scenario("aras-ucdr-pdgc")
    full = sc.run()
    assert all(e["ok"] for e in full.metrics["expectations"].values()), full.metrics["expectations"]
    assert np.max(np.abs(full.q[-1, :2] - full.target[:2])) < 1e-2 and np.max(np.abs(full.q[:, 2])) > np.pi
    tr = _run(sc.controller, sc.config["simulation"]["q0"], 25.0)
    late = tr.t > 20.0
    assert np.max(np.abs(tr.q[late, :2] - tr.target[:2])) < 1e-4
    th = tr.q[late, 2] - tr.target[2]
    assert np.max(th) - np.min(th) > 0.2  # still swinging after 20 s


# ----------------------------------------------------------------------------- side-by-side comparison

def test_compare_runs_the_planar_comparison(capsys):
    """``idapbc compare``: one row per run, same plant and start, the laws' metrics side by side (Sec. 7.1.1)."""
    import json

    from idapbc.cli import main

    assert main(["compare", "planar-ucdr", "planar-ucdr-observer", "planar-ucdr-smc", "--set", "simulation.t_final=8",
                 "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["law"] for r in rows] == ["ida-pbc", "observer", "smc-planar"]
    assert all(r["same_plant_and_start"] and r["t_final"] == 8.0 for r in rows)
    ida, obs, smc = rows
    assert set(ida["error"]) == {"x", "y", "theta"} and set(ida["u_min"]) == {"T1", "T2"}
    # IDA-PBC settles first (4.96 s, section 5); the comparators are slower at 8 s
    assert ida["final_error"] < obs["final_error"] and ida["final_error"] < smc["final_error"]
    assert ida["energy"] > 0 and smc["chattering"] > 0 and ida["bound_active_s"] == 0.0
    assert main(["compare", "planar-ucdr", "aras-ucdr-joint", "--set", "simulation.t_final=1"]) == 0
    assert "differ in plant or start" in capsys.readouterr().out


def test_planar_sliding_surface_needs_the_error(planar_smc):
    """(7.5) prints s = X' + Gamma X' (no error): with X* = 0 the surface drives (y, theta) to (0, 0), the anchors'
    height, away from q*; with X - X* (as implemented) it converges (test above)."""
    sc, _ = planar_smc
    printed = _with_params(sc.controller, qstar=np.zeros(3))
    tr = _run(printed, sc.config["simulation"]["q0"], 2.0)
    e0, e1 = (np.linalg.norm(tr.q[k, 1:] - tr.target[1:]) for k in (0, -1))
    assert e1 > e0


def test_second_derivative_of_ln_cosh_in_6_15():
    """(6.15) prints (1 + tanh^2 f*) where d^2/dy^2 ln cosh f = (1 - tanh^2 f) f_y^2 + tanh(f) f_yy (sech^2)."""
    y = sp.Symbol("y", real=True)
    f = sp.Function("f")(y)
    lhs = sp.diff(sp.log(sp.cosh(f)), y, 2)
    rhs = (1 - sp.tanh(f) ** 2) * sp.diff(f, y) ** 2 + sp.tanh(f) * sp.diff(f, y, 2)
    assert sp.simplify((lhs - rhs).rewrite(sp.exp)) == 0
    wrong = (1 + sp.tanh(f) ** 2) * sp.diff(f, y) ** 2 + sp.tanh(f) * sp.diff(f, y, 2)
    assert sp.simplify((lhs - wrong).rewrite(sp.exp)) != 0


def test_adaptive_mb_compensates_gravity_once_and_the_printed_sign_diverges():
    """(6.19) as printed (grad V^ - grad Vd^ with grad Vd^ = grad phi^) would hold 2 m^ g at q*; the implemented
    -G^+ diag(1, 1, 1/beta) grad phi^ holds m g.  The printed sign of mu in (6.21) drives m^ to its upper bound and
    the mass far above y*."""
    sc = load_scenario("spatial-ucdr-adaptive")
    q = sc.compiled.target
    model = sc.model
    u = sc.controller.unsaturated(q, np.zeros(3), [0.0, 0.0, 0.0, 2.0, 3.0])
    G = np.array(sp.Matrix(model.G).subs({**dict(zip(model.coordinates, q, strict=True)),
                                          **dict(zip(model.parameter_symbols, model.param_values(), strict=True))}),
                 dtype=float)
    assert G @ u == pytest.approx([0.0, 2.0 * 9.81, 0.0], abs=1e-9)
    printed = _with_params(sc.controller, gamma1=np.array(-0.1))
    tr = _run(printed, sc.config["simulation"]["q0"], 300.0, {"m": 2.2, "b": 3.03})
    assert tr.z[-1, 3] == pytest.approx(4.0) and tr.q[-1, 1] - q[1] > 0.3
