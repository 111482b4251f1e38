"""Closed loops of the benchmark scenarios; ball-and-beam reference values (REFERENCE.md)."""

import json

import numpy as np
import pytest

from _helpers import SLIDER3
from idapbc.cli import main
from idapbc.control import IDAPBCController
from idapbc.design import benchmark_design
from idapbc.model import get_model, load_model_file
from idapbc.numeric import compile_design
from idapbc.scenarios import load_scenario
from idapbc.sim import SimOptions, simulate


def _ball_beam_run(damping: bool):
    m = get_model("ball-beam")
    if not damping:
        m = m.with_params(r1=0.0, r2=0.0)
    cd = compile_design(benchmark_design(m))
    traj = simulate(IDAPBCController(cd), np.r_[[0.5, -0.1], [0.1, 0.0]], 30.0, options=SimOptions(backend="scipy", samples=6001))
    pt = np.array([np.linalg.solve(cd.terms(q, p)[0], p) for q, p in zip(traj.q, traj.p, strict=True)])
    return traj, pt


@pytest.mark.parametrize("damping", [True, False])
def test_ball_beam_reference_values(damping):
    traj, pt = _ball_beam_run(damping)
    assert traj.Hd[0] == pytest.approx(0.2415, abs=5e-5)
    assert np.abs(traj.u).max() == pytest.approx(9.86, abs=5e-3)
    assert np.abs(traj.u[0]).max() == pytest.approx(np.abs(traj.u).max())  # at t = 0
    assert np.linalg.norm(traj.p, axis=1).max() == pytest.approx(1.637 if damping else 1.693, abs=1e-3)
    assert np.linalg.norm(pt, axis=1).max() == pytest.approx(0.290 if damping else 0.365, abs=1e-3)
    assert np.all(np.diff(traj.Hd) <= 1e-9)
    if damping:
        assert np.linalg.norm(traj.q[-1]) < 1e-3


@pytest.mark.parametrize(("name", "variant"), [("ball-beam", None), ("pendubot", None), ("spatial-ucdr", "md"),
                                             ("spidercrane-2d", None)])
def test_controller_equals_2_15(name, variant):
    """The compiled law equals (2.15) built symbolically; with natural damping absorbed in J2 the R terms cancel."""
    import sympy as sp

    d = benchmark_design(get_model(name), variant)
    m = d.model
    ctrl = IDAPBCController(compile_design(d))
    J2_plain = sp.Matrix(d.J2) + sp.Matrix(m.R * m.M_inv * d.Md - d.Md * m.M_inv * m.R) / 2
    p = sp.Matrix(m.momenta)
    gradH = sp.Matrix([sp.diff(m.H, c) for c in m.coordinates])
    Mdi = sp.Matrix(d.Md).inv()
    Hd = (p.T * Mdi * p)[0, 0] / 2 + d.Vd
    gradHd = sp.Matrix([sp.diff(Hd, c) for c in m.coordinates])
    G = sp.Matrix(m.G)
    u_es = (G.T * G).inv() * G.T * (gradH - d.Md * m.M_inv * gradHd + J2_plain * Mdi * p)
    u = u_es - sp.Matrix(d.Kv) * G.T * Mdi * p
    f = sp.lambdify([*m.coordinates, *p, *m.parameters], u, modules="numpy")
    rng = np.random.default_rng(3)
    for qv in m.sample_configurations(4, seed=5):
        pv = rng.normal(size=m.n)
        ref = np.asarray(f(*qv, *pv, *m.param_values()), dtype=float).ravel()
        assert np.allclose(ctrl.unsaturated(qv, pv), ref, rtol=1e-9, atol=1e-9)


def _run_and_check_energy(name, t_final, limit):
    sc = load_scenario(name, [f"simulation.t_final={t_final}", "simulation.rtol=1e-7", "simulation.atol=1e-9"])
    traj = sc.run()
    e0 = np.linalg.norm(traj.q[0] - np.array(sc.design.target))
    assert traj.metrics["final_error"] < limit < e0
    assert traj.metrics["Hd_max_increase"] < 1e-6 * max(1.0, abs(traj.Hd[0]))
    assert traj.Hd[-1] < traj.Hd[0]


@pytest.mark.parametrize(("name", "t_final", "limit"), [
    ("spatial-ucdr-total", 40.0, 0.15), ("spatial-ucdr-total-04", 40.0, 0.2), ("spatial-ucdr-md", 40.0, 0.3)])
def test_spatial_ucdr_error_shrinks_below_limit_and_Hd_decreases(name, t_final, limit):
    """Not convergence: the out-of-plane swing z is uncontrollable at first order (test_linearize.py), so in 40 s
    the error only falls below ``limit`` (from its start value) while Hd decreases."""
    _run_and_check_energy(name, t_final, limit)


@pytest.mark.parametrize(("name", "t_final", "limit"), [
    ("pendubot", 30.0, 1e-3), ("vtol", 120.0, 5e-3), ("spidercrane-2d", 60.0, 1e-3)])
def test_scenarios_converge(name, t_final, limit):
    _run_and_check_energy(name, t_final, limit)


SYSTEM = SLIDER3


def test_system_file_kinetic_scenario_and_cli(tmp_path, capsys):
    f = tmp_path / "slider3.toml"
    f.write_text(SYSTEM)
    model = load_model_file(f)
    assert model.n == 3 and model.underactuation == 1
    sc_file = tmp_path / "sc.toml"
    sc_file.write_text(f"""
[model]
file = "{f.name}"
[design]
method = "kinetic"
target = [0.0, 0.0, 0.0]
a = [1.0, 2.0]
b = [0.0, 0.0]
a_const = 0.5
Vd = "k/2*(1 - cos(q2)) + (q1**2 + q3**2)/2"
Kv = 1.0
[simulation]
q0 = [0.3, 0.4, -0.2]
t_final = 30.0
""")
    sc = load_scenario(sc_file)
    assert sc.certificate.ok
    traj = sc.run()
    # the actuated coordinates converge and Hd never increases; the slider q2 is only weakly coupled (J2 is
    # quadratic in the momenta near rest), so its oscillation decays slowly
    assert np.abs(traj.q[-1][[0, 2]]).max() < 0.05
    assert traj.metrics["Hd_max_increase"] < 1e-8 and traj.Hd[-1] < traj.Hd[0]
    code = main(["design", str(f), "--json", "--set", "design.target=[0,0,0]", "--set", "design.a=[1,2]",
                 "--set", "design.b=[0,0]", "--set", "design.a_const=0.5",
                 "--set", "design.Vd=k/2*(1 - cos(q2)) + (q1**2 + q3**2)/2"])
    rep = json.loads(capsys.readouterr().out)
    assert code == 0 and rep["certificate"]["ok"]
    assert rep["G_perp"] in ("Matrix([[0, 1, 0]])", "Matrix([[0, -1, 0]])")
    assert any("case 2" in r for r in rep["route"])


def test_cli_design_ball_beam_and_a4(capsys):
    assert main(["design", "ball-beam"]) == 0
    out = capsys.readouterr().out
    assert "G_perp = Matrix([[1, 0]])" in out and "(2.17) row 1" in out and "certificate: all ok" in out
    assert main(["design", "pendubot", "--set", "design.variant=A.4"]) == 2
    err = capsys.readouterr().err
    assert "identically zero" in err and "every phi" in err
