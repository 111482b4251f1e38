"""Kinetic-energy PDE (2.16): J2 (4.14), Proposition 1 (4.26), the procedure of Sec. 4.3, benchmark designs."""

import numpy as np
import pytest
import sympy as sp

from idapbc.design import (
    Design,
    benchmark_design,
    certify,
    kinetic_procedure,
    pendubot_A4,
    pendubot_A4_defects,
    proposition1,
    sida_to_J2,
    solve_J2,
)
from idapbc.design._benchmarks import spatial_alphas, spatial_Md
from idapbc.errors import DesignError
from idapbc.expr import prove_zero
from idapbc.model import MechanicalModel, get_model


def _slider3() -> MechanicalModel:
    """A system the thesis does not treat: a slider q2 (unactuated) on an arm whose inertia grows with q2."""
    q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
    k = sp.Symbol("k", real=True)
    return MechanicalModel("slider3", (q1, q2, q3), sp.diag(1, 1, 1 + q2**2), k * (1 - sp.cos(q2)),
                           sp.Matrix([[1, 0], [0, 0], [0, 1]]), parameters={"k": 2.0},
                           domain=((-1, 1), (-1, 1), (-1, 1)))


def test_kinetic_procedure_new_system_certified():
    m = _slider3()
    res = kinetic_procedure(m, [0.0, 0.0, 0.0], a=[1, 2], b=[0, 0], a_const=sp.Rational(1, 2))
    assert res.case == 2 and res.k == 1
    assert res.Md == sp.ImmutableMatrix(sp.diag(1, 2, sp.Rational(1, 2)))
    assert any(e != 0 for e in res.J2)  # dM^-1/dq2 != 0: J2 is needed even for a constant Md
    q1, q2, q3 = m.coordinates
    # (2.17): Md22 dVd/dq2 = k sin q2 with Md22 = 1/a = 2 -> Vd = k/2 (1 - cos q2) + phi(q1, q3)
    Vd = sp.Symbol("k", real=True) / 2 * (1 - sp.cos(q2)) + (q1**2 + q3**2) / 2
    cert = certify(Design(m, [0, 0, 0], res.Md, Vd, J2=res.J2, Kv=1.0))
    assert cert.ok and "symbolic" in cert["kinetic_matching (2.16)"].method


def test_kinetic_procedure_case1_ode_solution():
    """Case 1 on a 2-DOF system with M depending on the unactuated coordinate only: (4.40) solves (2.16)."""
    q1, q2 = sp.symbols("q1 q2", real=True)
    m = MechanicalModel("arm", (q1, q2), sp.diag(1, 2 + q1**2), sp.sin(q2) * q1 * 9.81, sp.Matrix([[0], [1]]),
                        domain=((-1, 1), (-0.5, 0.5)))
    res = kinetic_procedure(m, [0.0, 0.0], a=[1], b=[-1])
    assert res.case == 1
    d = Design(m, [0, 0], res.Md, 0, J2=res.J2)
    assert prove_zero(d.kinetic_residual(), budget=30).proved


def test_proposition1_failure_reported_before_any_pde():
    """Cart-pole with b1 = 0: (4.26) < 0 is found from gamma (4.31) alone, before the ODE (4.39) is set up."""
    with pytest.raises(DesignError, match=r"Proposition 1 \(4.26\) fails.*before|Proposition 1 \(4.26\) fails"):
        kinetic_procedure(get_model("cart-pole"), [0.0, 0.0], a=[1], b=[0])
    vt = get_model("vtol")
    assert not proposition1(vt, vt.M, [0, 0, 0]).ok  # Md = M cannot stabilize the VTOL (B.2)


def test_solve_J2_ball_beam_reproduces_reference_j():
    m = get_model("ball-beam")
    q1 = m.coordinates[0]
    L = next(s for s in m.parameters if s.name == "L")
    s = L**2 + q1**2
    Md = sp.Matrix([[sp.sqrt(2) * sp.sqrt(s), s], [s, sp.sqrt(2) * s ** sp.Rational(3, 2)]])
    sol = solve_J2(m, Md)
    assert sol.ok
    assert sp.simplify(sol.alphas[0][1] + s * q1) == 0 and sol.alphas[0][0] == 0  # j = -(L^2 + q1^2) q1 p~2


def test_spatial_md_alphas_7_10_and_det():
    m = get_model("spatial-ucdr")
    k1, k2 = sp.Integer(2), sp.Rational(1, 2)
    Md = spatial_Md(m, k1, k2)
    x, y, z = m.coordinates
    mass = next(s for s in m.parameters if s.name == "m")
    assert sp.simplify(Md.det() - mass * (2 * k1 * k2 + k1 * z**2 + k2 * y**2) / 2) == 0
    from idapbc.design import J2_from_alphas

    J2 = J2_from_alphas(m, Md, spatial_alphas(m, k1, k2))
    assert prove_zero(Design(m, [1.5, -2.5, 0], Md, mass * 9.81 * y, J2=J2).kinetic_residual(), budget=30).proved
    assert solve_J2(m, Md).ok  # the solver finds (some) alphas too
    # the formula as printed before (4.14) (sum gamma_i dMd^-1/dq_i) is wrong: with Md = M and J2 = 0 (2.16) holds,
    # but (7.9) with J2 = 0 does not
    assert not prove_zero(Design(m, [1.5, -2.5, 0], Md, 0).kinetic_residual(), budget=5).proved


BENCHMARKS = [("ball-beam", None), ("pendubot", None), ("inertia-wheel-pendulum", None), ("vtol", None),
              ("spidercrane-2d", None), ("spatial-ucdr", "total"), ("spatial-ucdr", "md")]


@pytest.mark.parametrize(("name", "variant"), BENCHMARKS)
def test_benchmark_designs_certified(name, variant):
    d = benchmark_design(get_model(name), variant)
    cert = certify(d)
    assert cert.ok
    assert proposition1(d.model, d.Md, d.target).ok


def test_spatial_total_mbar_04_certified():
    assert certify(benchmark_design(get_model("spatial-ucdr"), "total", gains={"mbar": 0.4})).ok


def test_spatial_md_corrected_a_bound():
    with pytest.raises(DesignError, match=r"\|a\| < 1.*\|y\*\| > 1.839"):
        benchmark_design(get_model("spatial-ucdr"), "md", target=[1.5, -1.5, 0.0])


def test_acrobot_constant_lambda_limits_reported():
    with pytest.raises(DesignError, match="requires c5 > c4.*l1 > lc2.*every physical acrobot"):
        benchmark_design(get_model("acrobot"))
    d = benchmark_design(get_model("acrobot").with_params(c4=1.0, c5=2.0))
    assert certify(d).ok


def test_pendubot_A4_rejected_with_reasons():
    m = get_model("pendubot")
    d = pendubot_A4(m)
    cert = certify(d, raise_on_failure=False, points=8)
    assert cert["kinetic_matching (2.16)"].ok  # the kinetic PDE of A.4 does hold ...
    assert not cert["hess_Vd_positive_definite"].ok
    assert not cert["proposition1 (4.26)"].ok and "identically zero" in cert["proposition1 (4.26)"].detail
    # ... but (4.26) is identically zero and Vd never has a minimum, whatever phi
    reasons = pendubot_A4_defects(m)
    assert any("identically zero" in r for r in reasons)
    assert any("det Hess Vd(pi, 0) = -c5**2*g**2" in r and "every phi" in r for r in reasons)
    with pytest.raises(DesignError, match="A.4 rejected"):
        benchmark_design(m, "A.4")


def test_cart_pole_case1_design_certified_and_converges():
    from idapbc.control import IDAPBCController
    from idapbc.numeric import compile_design
    from idapbc.sim import SimOptions, simulate

    d = benchmark_design(get_model("cart-pole"))
    cert = certify(d, budget=None, points=12)  # no work limit: the test checks the proof, not the budget
    assert cert.ok
    # proved exactly at the model's (rational) parameter values, where the design's constants were computed
    for name in ("kinetic_matching (2.16)", "potential_matching (2.17)"):
        assert cert[name].method == "symbolic (algebraic reduction, at the exact parameter values)"
    assert d.notes[0].startswith("Sec. 4.3 case 1")
    traj = simulate(IDAPBCController(compile_design(d)), np.r_[[0.3, 0.2], [0.0, 0.0]], 30.0, options=SimOptions(backend="scipy"))
    assert traj.metrics["final_error"] < 1e-3 and traj.metrics["Hd_max_increase"] < 1e-8


def test_sida_cart_pole_4_49_to_4_50():
    cp = get_model("cart-pole")
    q1, q2 = cp.coordinates
    p1, p2 = cp.momenta
    mp, l = (next(s for s in cp.parameters if s.name == n) for n in ("mp", "l"))
    G = sp.Matrix([[1], [mp * l * sp.cos(q2)]])  # after partial feedback linearization (Sec. 4.4.2)
    c = sp.Symbol("c", real=True)
    m = MechanicalModel("cart-pole-pfl", cp.coordinates, cp.M, cp.V, G, parameters={**cp.params, "c": 0.7}, domain=cp.domain)
    Md = sp.Matrix([[3, 1], [1, 2]])
    Lp = sp.Matrix([[0, -2 * c * sp.sin(q2) * p2], [c * sp.sin(q2) * p2, c * sp.sin(q2) * p1]])
    res = sida_to_J2(m, Md, Md * Lp * Md / 2 - G * 3 * G.T)
    # (4.50): J2new = [[0, -2a sin q2 p2], [2a sin q2 p2, 0]] with 2a = c = k_a k_u k_k/(m l^3)
    assert sp.simplify(res.S - sp.Matrix([[0, -c * sp.sin(q2) * p2], [c * sp.sin(q2) * p2, 0]])) == sp.zeros(2, 2)
    assert np.allclose(res.Kv, [[3.0]])
    with pytest.raises(DesignError, match="not lossless"):
        sida_to_J2(m, Md, sp.Matrix([[p1, 0], [0, 0]]))
    with pytest.raises(DesignError, match="damps unactuated directions"):
        sida_to_J2(m, Md, sp.Matrix([[0, 0], [0, -1]]))


def test_sida_ball_beam_skew_first_term():
    m = get_model("ball-beam")
    d = benchmark_design(m)
    q1 = m.coordinates[0]
    p1, p2 = m.momenta
    X = q1 * p1 + q1 * p2
    Md = sp.Matrix(d.Md)
    R, Mi = sp.Matrix(m.R), sp.Matrix(m.M_inv)
    G = sp.Matrix(m.G)
    Lam = -Md * sp.Matrix([[0, X], [-X, 0]]) * Md / 2 - (R * Mi * Md + Md * Mi * R) / 2 - G * 5 * G.T
    res = sida_to_J2(m, Md, Lam)
    assert np.allclose(res.Kv, [[5.0]])
    assert sp.simplify(res.J2 + Md * sp.Matrix([[0, X], [-X, 0]]) * Md / 2) == sp.zeros(2, 2)
