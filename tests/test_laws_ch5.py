"""Chapter 5 laws: theorem3 (5.41), theorem4 (5.43)-(5.46), ida-pbc-tanh and two-phase (Remark 7), and their studies."""

import numpy as np
import pytest
import sympy as sp

from _helpers import TIGHT, assert_routes_agree, states
from idapbc.bounds import kbar_scaling, optimal_ju
from idapbc.control import IDAPBCController
from idapbc.control._laws_ch5 import minimal_lambda, smoothed_uj
from idapbc.errors import IdapbcError
from idapbc.scenarios import load_scenario


def _ok(tr):
    exp = tr.metrics["expectations"]
    return all(v["ok"] for v in exp.values()), exp


@pytest.fixture(scope="module")
def aras_exact():
    return load_scenario("aras-cam-theorem4", ['controller.ju="optimal"', "controller.delta=0.0"])


def test_theorem4_check_values_at_t0(aras_exact):
    """CHAPTERS-5-7 section 5: k-bar(0) = 0.02918, sigma* = 398.88, rho' = 11.641, plain u(0) = (-366.46, -301.86, 309.71)."""
    mon = aras_exact.controller.monitors(0.0, [1.23, -0.6, 1.41], np.zeros(3))
    assert mon["kbar"] == pytest.approx(0.029183, abs=1e-5)
    assert mon["sigma"] == pytest.approx(398.878, abs=1e-2)
    assert mon["rho_prime"] == pytest.approx(11.6406, abs=1e-3)
    assert [mon[f"u_plain_{a}"] for a in (1, 2, 3)] == pytest.approx([-366.464, -301.857, 309.707], abs=1e-2)
    u = aras_exact.controller.unsaturated([1.23, -0.6, 1.41], np.zeros(3))
    assert np.all(u >= 0.5 - 1e-9) and np.all(u <= 60 + 1e-9)
    uA = _u_A(aras_exact, [1.23, -0.6, 1.41])
    assert uA == pytest.approx([32.414, 27.485, 12.141], abs=1e-3)  # static tensions (section 5)
    uB = np.array([mon[f"u_plain_{a}"] for a in (1, 2, 3)]) - uA
    assert np.allclose(u, uA + mon["kbar"] * uB, atol=1e-9)  # y_d = 0: u = u_A + kbar u_B


def test_theorem4_program_equals_kbar_scaling_at_random_states(aras_exact):
    ctrl = aras_exact.controller
    rng = np.random.default_rng(3)
    for _ in range(25):
        q = np.array([1.11, -0.72, 1.28]) + rng.uniform(-0.3, 0.3, 3)
        p = rng.normal(0, 1.0, 3) * rng.integers(0, 2)
        mon = ctrl.monitors(0.0, q, p)
        uA = np.array([mon[f"u_plain_{a}"] for a in (1, 2, 3)])
        plain = IDAPBCController(aras_exact.compiled, law="ida-pbc").unsaturated(q, p)
        assert np.allclose(uA, plain, atol=1e-8)  # u_A + u_B(1) is (2.15)
        grav = ctrl.monitors(0.0, q, np.zeros(3))
        k = kbar_scaling(_u_A(aras_exact, q), uA - _u_A(aras_exact, q), _y_d(aras_exact, q, p), [0.5] * 3, [60.0] * 3)
        assert mon["kbar"] == pytest.approx(k.kbar, abs=1e-9) and mon["sigma"] == pytest.approx(k.sigma, rel=1e-9, abs=1e-9)
        assert np.allclose(ctrl.unsaturated(q, p), k.u, atol=1e-7)
        assert grav["sigma"] >= 0


def _u_A(sc, q):
    """G^-1 (0, 0, m g) of the aras-cam at q."""
    from idapbc.model import statics

    G = statics(sc.model).G(np.asarray(q))
    return np.linalg.solve(G, np.array([0.0, 0.0, 4.5 * 9.81]))


def _y_d(sc, q, p):
    from idapbc.model import statics

    return statics(sc.model).G(np.asarray(q)).T @ (np.asarray(p) / 4.5)


def test_aras_cam_study_and_plain_law_goes_slack():
    tr = load_scenario("aras-cam-theorem4").run()
    ok, exp = _ok(tr)
    assert ok, exp
    kb = tr.monitor("kbar")
    assert kb[0] == pytest.approx(0.02918, abs=1e-4) and kb[-1] == 1.0
    sc = load_scenario("aras-cam-theorem4", ["simulation.t_final=2.0"])
    pl = sc.compiled  # the same design under the plain law
    from idapbc.sim import compile_closed_loop

    loop = compile_closed_loop(IDAPBCController(pl, sc.bounds))
    run = loop.run([1.23, -0.6, 1.41], None, 2.0, saturate=False)
    assert run.metrics["stop_reason"] == "cable_slack"  # the same gains with (5.43), k-bar = 1, J_u = 0


def test_printed_optimal_ju_stalls_away_from_the_target():
    """Finding: Theorem 3's u_J* in full cancels u_B whenever y_d is small (sigma* -> 0): the robot stops short."""
    tr = load_scenario("aras-cam-theorem4", ['controller.ju="optimal"', "simulation.t_final=6.0"]).run()
    assert tr.metrics["final_error"] > 0.05
    assert np.all(tr.u >= 0.5 - 1e-9) and np.all(tr.u <= 60 + 1e-9)


def test_another_aras_cam_start_and_target():
    tr = load_scenario("aras-cam-theorem4", ["design.target=[0.6, -1.0, 1.5]", "simulation.q0=[1.0, -0.3, 1.1]", "expected.settling_time_max=12.0",
                                             "expected.monitor_first_time_max={\"kbar\": [1.0, 10.0]}",
                                             "simulation.t_final=15.0"]).run()
    ok, exp = _ok(tr)
    assert ok, exp


def test_theorem4_rejects_a_design_against_assumption5():
    with pytest.raises(IdapbcError, match="Assumption 5"):
        _ = load_scenario("spidercrane-theorem3", ['controller.law="theorem4"']).controller


def test_theorem3_program_equals_optimal_ju():
    sc = load_scenario("spidercrane-theorem3", ['controller.ju="optimal"', "controller.delta=0.0"])
    ctrl = sc.controller
    plain = IDAPBCController(sc.compiled, law="ida-pbc")
    rng = np.random.default_rng(5)
    mid = np.array([0.0, 25.0])
    for _ in range(25):
        q = np.array([0.5, 1.0, 0.0]) + rng.uniform(-0.5, 0.5, 3)
        p = rng.normal(0, 0.5, 3)
        uI = plain.unsaturated(q, p)
        mon = ctrl.monitors(0.0, q, p)
        assert np.allclose([mon["u_I_1"], mon["u_I_2"]], uI, atol=1e-9)
        yd = _spidercrane_yd(sc, q, p)
        opt = optimal_ju(yd, mid - uI)
        assert mon["sigma"] == pytest.approx(opt.sigma, rel=1e-8, abs=1e-9)
        assert np.allclose(ctrl.unsaturated(q, p), uI + opt.u_J, atol=1e-7)


def _spidercrane_yd(sc, q, p):
    d = sc.design
    args = list(d.model.coordinates) + list(d.model.parameters)
    Md = np.asarray(sp.lambdify(args, d.Md)(*q, *d.model.param_values()), dtype=float)
    return (np.linalg.solve(Md, p))[:2]  # G = [I2; 0]


def test_spidercrane_study():
    """The run completes, converges and keeps Hd non-increasing; the thesis's limits [-3, 3] x [22, 28] (L2430, the
    scenario's [expected] input_min/input_max) are NOT met: sigma* > rho on this design (Theorem 3 does not promise it)."""
    tr = load_scenario("spidercrane-theorem3").run()
    exp = tr.metrics["expectations"]
    assert all(e["ok"] for k, e in exp.items() if k not in ("input_min", "input_max")), exp
    assert exp["input_min"]["limit"] == [-3.0, 22.0] and exp["input_max"]["limit"] == [3.0, 28.0]
    assert not exp["input_min"]["ok"] and not exp["input_max"]["ok"]
    assert exp["input_min"]["value"][0] < -3.0 and exp["input_max"]["value"][0] > 3.0


def test_smoothed_uj_is_workless_and_tends_to_the_optimum():
    rng = np.random.default_rng(7)
    for _ in range(50):
        m = int(rng.integers(2, 6))
        y, b = rng.normal(size=m), rng.normal(size=m) * 3
        uj, sig = smoothed_uj(list(y), list(b), 1e-7)
        uj = np.array([float(e) for e in uj])
        assert abs(y @ uj) < 1e-9 * max(1.0, np.abs(b).max())
        assert float(sig) == pytest.approx(optimal_ju(y, b).sigma, rel=1e-5)
        lam = float(minimal_lambda(list(-b), list(uj), 10.0, float(sig)))
        assert 0 <= lam <= 1 and np.max(np.abs(-b + lam * uj)) <= 10.0 + 1e-9


def test_vtol_two_phase_and_nonsmooth():
    tp = load_scenario("vtol-two-phase").run()
    ok, exp = _ok(tp)
    assert ok, exp
    ts = tp.monitor("t_switch")[-1]
    assert 0 < ts < 10 and np.all(tp.monitor("phase")[tp.t < ts] == 0.0) and np.all(tp.monitor("phase")[tp.t > ts] == 1.0)
    k = int(np.searchsorted(tp.t, ts))
    th, y = tp.q[k, 2], tp.q[k, 1]
    assert (th / 0.05) ** 2 + (y / 0.5) ** 2 <= 1.0 + 1e-6
    ns = load_scenario("vtol-nonsmooth").run()
    ok, exp = _ok(ns)
    assert ok, exp
    assert np.max(np.abs(ns.u[:, 0] - 9.81)) > 10 and np.max(np.abs(ns.u[:, 1])) > 10  # the limits of the two-phase run


def test_printed_optimal_ju_stalls_on_the_spidercrane_too():
    tr = load_scenario("spidercrane-theorem3", ['controller.ju="optimal"']).run()
    assert tr.metrics["final_error"] > 0.1  # stops short (max_steps near 26 s, about 0.7 from q*)
    assert tr.metrics["Hd_max_increase"] < 1e-9  # J_n is workless all the same


def test_two_phase_switch_agrees_between_integrators():
    from idapbc.sim import SimOptions, simulate

    sc = load_scenario("vtol-two-phase", ["simulation.t_final=8.0", "simulation.samples=801"])
    nat = sc.run()
    ref = simulate(sc.controller, np.r_[[20.0, -15.0, 1.3], [0.0, 0.0, 0.0]], 8.0, options=SimOptions(backend="scipy", method="DOP853", rtol=1e-9, atol=1e-11, samples=801))
    assert ref.metrics["stop_reason"] == "completed"
    # each route's global error against itself at TIGHT, plus rounding (tests/_helpers.py), the switch time too
    args = ([20.0, -15.0, 1.3], [0.0, 0.0, 0.0], 8.0)
    assert_routes_agree(nat, ref, sc.native.run(*args, method="dop853", samples=801, **TIGHT),
                        simulate(sc.controller, np.r_[args[0], args[1]], args[2],
                                 options=SimOptions(backend="scipy", method="DOP853", samples=801, **TIGHT)),
                        lambda r: r.monitor("t_switch")[-1:], states)


def test_vtol_pseudo_inverse_has_1_plus_eps_squared():
    """Erratum of section 4: G^+ = diag(1, 1/(1 + eps^2)) G^T, not 1/(1 + eps) (the law uses (G^T G)^-1 G^T)."""
    from idapbc.model import get_model

    m = get_model("vtol")
    th, eps = m.coordinates[2], [s for s in m.parameters if s.name == "epsilon"][0]
    G = sp.Matrix(m.G)
    Gp = sp.simplify((G.T * G).inv() * G.T)
    printed_fixed = sp.Matrix([[-sp.sin(th), sp.cos(th), 0],
                               [eps * sp.cos(th) / (1 + eps**2), eps * sp.sin(th) / (1 + eps**2), 1 / (1 + eps**2)]])
    assert sp.simplify(Gp - printed_fixed) == sp.zeros(2, 3)
    assert sp.simplify(Gp - printed_fixed.subs(1 + eps**2, 1 + eps)) != sp.zeros(2, 3)


@pytest.fixture(scope="module")
def vtol_split():
    """The Sec. 7.1.4 VTOL design (constant Md, M = I: Assumption 5 (2)) with the split of (5.44):
    Vdn = -(g/eps) ln(eps cos th - 0.1 eps) solves the matching (2.17) alone, Vdh = Vd - Vdn is a function of the
    first integrals z1, z2 (plus y and the same ln), so G_perp Md grad Vdh = 0."""
    from dataclasses import replace

    from idapbc.numeric import compile_design

    sc = load_scenario("vtol-nonsmooth")
    d = sc.design
    x, y, th = d.model.coordinates
    eps = [s for s in d.model.parameters if s.name == "epsilon"][0]
    g = [s for s in d.model.parameters if s.name == "g"][0]
    Vdn = -(g / eps) * sp.log(eps * sp.cos(th) - sp.Rational(1, 10) * eps)
    return sc, replace(d, structure={"theorem4": {"Vdn": Vdn}}), compile_design, Vdn


def test_theorem4_underactuated_form_544(vtol_split):
    from dataclasses import replace

    sc, d, compile_design, Vdn = vtol_split
    cd = compile_design(d)
    lims = {"u_min": [-0.19, -10.0], "u_max": [19.81, 10.0]}
    ctrl = IDAPBCController(cd, law="theorem4", params=lims)
    m = d.model
    args = list(m.coordinates) + list(m.parameters)
    pv = m.param_values()
    G = sp.Matrix(m.G)
    Gp = (G.T * G).inv() * G.T
    Md = sp.Matrix(d.Md)
    gVn = sp.Matrix([sp.diff(Vdn, s) for s in m.coordinates])
    gVh = sp.Matrix([sp.diff(d.Vd, s) for s in m.coordinates]) - gVn
    fA = sp.lambdify(args, Gp * (sp.Matrix(m.grad_V) - Md * gVn), modules="numpy")
    fB = sp.lambdify(args, Gp * Md * gVh, modules="numpy")
    fG = sp.lambdify(args, G, modules="numpy")
    Mdn = np.asarray(sp.lambdify(args, Md)(0, 0, 0, *pv), dtype=float)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform([-3, -3, -0.8], [3, 3, 0.8])
        p = rng.normal(0, 1, 3) * rng.integers(0, 2)
        Gq = np.asarray(fG(*q, *pv), dtype=float)
        yd = Gq.T @ np.linalg.solve(Mdn, p)
        uA = np.asarray(fA(*q, *pv), dtype=float).reshape(-1)
        uB = -np.asarray(fB(*q, *pv), dtype=float).reshape(-1) - yd  # Kv = I
        k = kbar_scaling(uA, uB, yd, lims["u_min"], lims["u_max"])
        mon = ctrl.monitors(0.0, q, p)
        assert mon["kbar"] == pytest.approx(k.kbar, abs=1e-9)
        assert np.allclose(ctrl.unsaturated(q, p), k.u, atol=1e-7)
        plain = IDAPBCController(cd, law="ida-pbc").unsaturated(q, p)
        assert np.allclose(uA + uB, plain, atol=1e-8)  # the split adds up to (2.15)
    bad = replace(d, structure={"theorem4": {"Vdn": 0}})
    with pytest.raises(IdapbcError, match="Vdn does not match"):
        IDAPBCController(compile_design(bad), law="theorem4", params=lims)
    with pytest.raises(IdapbcError, match="split"):
        IDAPBCController(sc.compiled, law="theorem4", params=lims)


def test_reproduce_chapter5_studies(tmp_path):
    from idapbc.reproduce import run_studies, select_studies

    res = {r.study.figure: r for r in run_studies(select_studies(["7.17", "7.18", "7.20", "7.30"]), tmp_path, progress=False)}
    assert res["7.17"].verdict == "reproduced" and res["7.30"].verdict == "reproduced"
    assert res["7.18"].verdict == "differs" and "57.2" in res["7.18"].reason  # |u| 57 at t = 0, not about 200
    assert res["7.20"].verdict == "differs" and "sigma*" in res["7.20"].reason  # sigma* > rho on this design


@pytest.mark.parametrize("name,sets", [("aras-cam-theorem4", ['controller.ju="optimal"', "controller.delta=0.0"]),
                                       ("spidercrane-theorem3", []), ("vtol-two-phase", [])])
def test_c_export_of_the_chapter5_laws(tmp_path, name, sets):
    """Piecewise / Max / Abs / sign of Theorems 3-4 and the two-phase mode print in C and compute what evaluate does."""
    from pathlib import Path

    from _helpers import load_module
    from idapbc.interop import export_c

    helpers = load_module(Path(__file__).with_name("test_export.py"), "_export_helpers")  # its C build / comparison
    build_library, compare, sample_points = helpers.build_library, helpers.compare, helpers.sample_points

    sc = load_scenario(name, sets)
    ctrl = sc.controller
    export_c(ctrl, tmp_path)
    fn, _ = build_library(tmp_path)
    z = 1.0 if name == "vtol-two-phase" else 0.0
    points = list(sample_points(ctrl, sc.config["simulation"]["q0"], 3, 0.3, 1.0, z, count=200))
    if name == "vtol-two-phase":  # both phases
        points = [(t, q, p, np.array([float(k % 2), 1.0])) for k, (t, q, p, _) in enumerate(points)]
    worst, _, _, inside = compare(ctrl, fn, points)
    assert worst <= 1e-12 and inside == len(points)
