"""General port-Hamiltonian systems (A.1)-(A.3): models, matching PDE, certificates, the maglev scenario."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from idapbc.cli import main
from idapbc.control import PHController
from idapbc.design import certify_ph, ph_ida_design, ph_matching_pde
from idapbc.design._ph_design import PHDesign
from idapbc.errors import CertificateError, DesignError, ModelError
from idapbc.model import PortHamiltonianModel, get_ph_model, load_model_file
from idapbc.numeric import compile_ph_design
from idapbc.pde import default_basis, solve_pde
from idapbc.scenarios import PHScenario, load_scenario
from idapbc.sim import SimOptions, simulate

LSODA = SimOptions(method="LSODA")  # the port-Hamiltonian scenarios' integrator


def _sym(model, name):
    return next(s for s in model.parameters if s.name == name)


def _residual(P, R, states, Ha):
    grad = sp.Matrix([sp.diff(Ha, s) for s in states])
    return [sp.simplify(e) for e in (P * grad - sp.Matrix(R))]


# ------------------------------------------------------------------ maglev (A.1)
def _maglev_jd(alpha):
    return sp.Matrix([[0, 0, -alpha], [0, 0, 1], [alpha, -1, 0]])


def test_maglev_general_alpha_solution_and_corrected_particular():
    """(A.4) with alpha = -1/(c1 x1 + c2 x2 + c3): the homogeneous solution of (A.8) and the corrected H_a."""
    m = get_ph_model("maglev")
    x1, x2, x3 = m.states
    k = _sym(m, "k")
    c1, c2, c3 = sp.symbols("c1 c2 c3", real=True)
    P, R = ph_matching_pde(m, _maglev_jd(-1 / (c1 * x1 + c2 * x2 + c3)))
    E = sp.exp(-c2 * x1)
    sol = solve_pde(P, R, m.states, default_basis([x1], [x1, x2], 3) + [E, x1 * E, x2 * E])
    assert sol.particular is not None and sol.complete
    thesis_h = (c1 / c2 * x1 + x2 + c3 / c2 + c1 / c2**2) * E
    assert sp.simplify(sol.integrals[0] / thesis_h).free_symbols <= {c1, c2, c3}
    printed = (x1 * x2 / (c2 * k) - x2 / (c2**2 * k) - x1**2 / (2 * k) - c1 * x1**3 / (3 * c2 * k)
               - c3 * x1**2 / (2 * c2 * k) + c1 * x1**2 / (2 * c2**2 * k) - c3 * x1 / (c2**2 * k))
    corrected = printed + 2 * c3 * x1 / (c2**2 * k)  # REFERENCE.md: last term +c3 x1/(c2^2 k)
    assert _residual(P, R, m.states, corrected) == [0, 0]
    assert _residual(P, R, m.states, printed)[1] != 0
    assert _residual(P, R, m.states, sol.particular.expr) == [0, 0]


def test_maglev_design_certified_and_converges():
    m = get_ph_model("maglev")
    d = ph_ida_design(m, [None, 0.5, 0.0], _maglev_jd(2), degree=3, gains=5.0)
    assert d.target[0] == pytest.approx(np.sqrt(2 * 0.1 * 0.1 * 9.81))
    cert = certify_ph(d)
    assert cert.ok and cert["matching (2.3)"].method.startswith("symbolic")
    traj = simulate(PHController(compile_ph_design(d)), [0.4, 0.3, 0.0], 10.0, options=LSODA)
    assert traj.metrics["final_error"] < 1e-3
    assert traj.metrics["Hd_max_increase"] < 1e-9  # (2.8): Hd never increases


def test_maglev_negative_alpha_has_no_minimum():
    d = ph_ida_design(get_ph_model("maglev"), [None, 0.5, 0.0], _maglev_jd(-2), degree=3, gains=5.0)
    with pytest.raises(CertificateError, match="hess_Hd_positive_definite"):
        certify_ph(d)


def test_maglev_scenario_and_cli(capsys):
    sc = load_scenario("maglev")
    assert isinstance(sc, PHScenario)
    assert main(["run", "maglev", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["final_error"] < 1e-3
    assert all(c["ok"] for c in out["certificate"].values())
    assert out["expectations"]["final_error_max"]["ok"]


# ------------------------------------------------------------------ MEMS (A.2)
def _mems_jd(model, beta):
    x1 = model.states[0]
    alpha = beta * (x1 + _sym(model, "c0")) / x1
    return sp.Matrix([[0, 1, 0], [-1, 0, alpha], [0, -alpha, 0]])


def test_mems_corrected_a13_a15():
    """(A.12): the homogeneous solution has no x2 and the particular has beta^2 (REFERENCE.md)."""
    m = get_ph_model("mems-switch")
    x1, x2, x3 = m.states
    c0, c1 = _sym(m, "c0"), _sym(m, "c1")
    beta = sp.Symbol("beta", real=True)
    P, R = ph_matching_pde(m, _mems_jd(m, beta))
    sol = solve_pde(P, R, m.states, default_basis([x1], m.states, 2) + [sp.log(x1)])
    assert sol.complete and len(sol.integrals) == 1
    assert sp.expand(sol.integrals[0] - (beta * x1 + beta * c0 * sp.log(x1) + x3)) == 0
    a15 = -x3**2 / (2 * c0 * c1) - beta**2 * x1**2 / (2 * c0 * c1) - beta * x1 * x3 / (c0 * c1) - beta**2 * x1 / c1
    assert _residual(P, R, m.states, a15) == [0, 0]
    printed = -x3**2 / (2 * c0 * c1) - beta * x1**2 / (2 * c0 * c1) - beta * x1 * x3 / (c0 * c1) - beta * x1 / c1
    assert _residual(P, R, m.states, printed) != [0, 0]
    P1, R1 = P.subs(beta, 1), [r.subs(beta, 1) for r in R]
    assert _residual(P1, R1, m.states, printed.subs(beta, 1)) == [0, 0]  # as printed it holds only for beta = 1


def test_mems_design_certified_and_converges():
    m = get_ph_model("mems-switch")
    x1 = m.states[0]
    d = ph_ida_design(m, [0.5, 0.0, None], _mems_jd(m, sp.Rational(1, 2)),
                      basis=default_basis([x1], m.states, 2) + [sp.log(x1)], gains=1.0)
    x3_star = (1 + 0.5) * np.sqrt(2 * 0.5 * (1 + 0.25))  # (A.11)
    assert d.target[2] == pytest.approx(x3_star)
    assert certify_ph(d).ok
    traj = simulate(PHController(compile_ph_design(d)), [0.8, 0.0, 1.2], 25.0, options=LSODA)
    assert traj.metrics["final_error"] < 1e-2
    assert np.all(traj.x[:, 0] > 0)  # the physical constraint x1 > 0 holds


# ------------------------------------------------------------------ food chain (A.3)
def test_food_chain_a17_is_rejected():
    """(A.17): J1 = 0, f = -1, g = 0, Rd = I: the matching PDEs are incompatible; no design is shipped."""
    m = get_ph_model("food-chain")
    x1, x2, x3 = m.states
    Jd = sp.Matrix([[0, 0, -1], [0, 0, 0], [1, 0, 0]])
    assert list(m.f)[1] == sp.expand(-x1 * x2 - x2 + x2 * x3)  # REFERENCE.md row 2
    with pytest.raises(DesignError, match="no solution") as err:
        ph_ida_design(m, [1.0, 1.0, None], Jd, sp.eye(3))
    assert "incompatible" in str(err.value)
    Ha = x1 - x3 + x2**2 / 2 + x2**2 * (x1 - x3) / 2 - x2  # (A.17) with phi(s) = s
    printed = PHDesign(model=m, target=(1.0, 1.0, 1.0), Jd=Jd, Rd=sp.eye(3), Hd=m.H + Ha, method="A.17")
    cert = certify_ph(printed, raise_on_failure=False)
    assert not cert["matching (2.3)"].ok


# ------------------------------------------------------------------ model and files
def test_model_validation_collects_problems():
    x1, x2 = sp.symbols("x1 x2", real=True)
    with pytest.raises(ModelError) as err:
        PortHamiltonianModel("bad", (x1, x2), [[0, 1], [1, 0]], [[1, 0], [0, 1]], x1**2 + q_unknown(), [[1], [0]])
    text = str(err.value)
    assert "skew-symmetric" in text and "q" in text


def q_unknown():
    return sp.Symbol("q", real=True)


def test_model_rejects_indefinite_damping():
    x1, x2 = sp.symbols("x1 x2", real=True)
    with pytest.raises(ModelError, match="positive semi-definite"):
        PortHamiltonianModel("bad", (x1, x2), [[0, 1], [-1, 0]], [[-1, 0], [0, 1]], x1**2, [[1], [0]])


MAGLEV_FILE = """
[port-hamiltonian]
name = "my-maglev"
states = ["x1", "x2", "x3"]
parameters = { k = 0.1, m = 0.1, g = 9.81, r = 1.0 }
J = [["0", "0", "0"], ["0", "0", "1"], ["0", "-1", "0"]]
R = [["r", "0", "0"], ["0", "0", "0"], ["0", "0", "0"]]
H = "(1 - x2)*x1**2/(2*k) + x3**2/(2*m) + m*g*x2"
g = ["1", "0", "0"]
"""


def test_port_hamiltonian_file_and_scenario(tmp_path):
    path = tmp_path / "maglev.toml"
    path.write_text(MAGLEV_FILE)
    model = load_model_file(path)
    assert isinstance(model, PortHamiltonianModel) and model.name == "my-maglev"
    H_cat = get_ph_model("maglev").H
    assert sp.expand(model.H - H_cat.subs({s: sp.Symbol(s.name, real=True) for s in H_cat.free_symbols})) == 0
    scen = tmp_path / "scen.toml"
    scen.write_text("""
[model]
file = "maglev.toml"
[design]
method = "ph-ida"
Jd = [["0", "0", "-alpha"], ["0", "0", "1"], ["alpha", "-1", "0"]]
constants = { alpha = 2.0 }
target = ["null", 0.5, 0.0]
gains = 5.0
degree = 3
[simulation]
q0 = [0.4, 0.3, 0.0]
t_final = 10.0
""")
    traj = load_scenario(scen).run()
    assert traj.metrics["final_error"] < 1e-3


def test_port_hamiltonian_file_errors_name_file_key_and_text(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(MAGLEV_FILE.replace('H = "(1 - x2)', 'H = "__import__(1) + (1 - x2)'))
    with pytest.raises(ModelError) as err:
        load_model_file(path)
    text = str(err.value)
    assert "bad.toml" in text and "port-hamiltonian.H" in text and "__import__" in text and "position 0" in text


def test_food_chain_working_design_lotka_volterra():
    """Jd = J, Rd = diag(0, 0, rho): the PDE solves, Hd is the Lotka-Volterra function, the loop converges."""
    m = get_ph_model("food-chain")
    x1, x2, x3 = m.states
    basis = [x1, x2, x3, sp.log(x1), sp.log(x2), sp.log(x3)]
    d = ph_ida_design(m, [1.0, None, None], m.J, sp.diag(0, 0, 3), basis=basis, gains=0.1)
    assert d.target == pytest.approx((1.0, 1.0, 2.0))  # x2* = 1, x3* = x1* + 1
    lv = sum(x - c * sp.log(x) for x, c in zip(m.states, (1, 1, 2), strict=True))
    extra = sp.expand(d.Hd - lv)  # only the quadratic term in the first integral log(x1 x3) remains
    assert sp.simplify(sp.diff(extra, x2)) == 0
    assert sp.simplify(x1 * sp.diff(extra, x1) - x3 * sp.diff(extra, x3)) == 0
    assert certify_ph(d).ok


@pytest.mark.parametrize("name", ["food-chain", "mems-switch"])
def test_other_ph_scenarios_converge(name):
    traj = load_scenario(name).run()
    assert all(e["ok"] for e in traj.metrics["expectations"].values())
    assert traj.metrics["Hd_max_increase"] < 1e-9


def test_maglev_remark_10_state_dependent_alpha():
    """Remark 10: c1 = 0, c3 = -c2 gives alpha = 1/(c2 (1 - x2)); with exp terms in the basis the design certifies."""
    m = get_ph_model("maglev")
    x1, x2, _ = m.states
    c2 = sp.Integer(1)
    E = sp.exp(-c2 * x1)
    basis = default_basis([x1], [x1, x2], 3) + [E, x1 * E, x2 * E]
    d = ph_ida_design(m, [None, 0.5, 0.0], _maglev_jd(1 / (c2 * (1 - x2))), basis=basis, gains=5.0)
    assert any(f.has(sp.exp) for f in d.structure["functions"])
    assert certify_ph(d).ok
    traj = simulate(PHController(compile_ph_design(d)), [0.4, 0.3, 0.0], 10.0, options=LSODA)
    assert traj.metrics["final_error"] < 1e-3
