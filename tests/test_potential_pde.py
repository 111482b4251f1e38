"""The potential-energy PDE (2.17) solved from the model alone: (4.5)/(4.10), (4.11), (4.13); method "pde"."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from idapbc.design import certify, pde_potential_design
from idapbc.errors import DesignError
from idapbc.model import MechanicalModel, get_model
from idapbc.pde import potential_pde, solve_potential_pde
from idapbc.scenarios import load_scenario


def _rank(funcs, variables, params, seed=0):
    J = sp.lambdify([*variables, *params], sp.Matrix(funcs).jacobian(sp.Matrix(variables)), modules="numpy")
    rng = np.random.default_rng(seed)
    best = 0
    for _ in range(4):
        A = np.asarray(J(*rng.uniform(0.3, 1.7, len(variables)), *rng.uniform(0.5, 2.0, len(params))), dtype=float)
        sv = np.linalg.svd(A, compute_uv=False)
        best = max(best, int(np.sum(sv > 1e-8 * max(1.0, sv[0]))))
    return best


@pytest.fixture(scope="module")
def planar_bare():
    """The planar robot's M, V, G only: no invariants, so nothing of Theorem 1 is available."""
    p = get_model("planar-ucdr")
    return MechanicalModel("planar-bare", p.coordinates, p.M, p.V, p.G, parameters=p.parameters, domain=p.domain)


def test_planar_pde_is_4_5(planar_bare):
    """The PDE built from the model equals (4.5) (with the corrected G_perp of REFERENCE.md)."""
    x, y, th = planar_bare.coordinates
    a, b, m, g = (sp.Symbol(n, real=True, positive=True) for n in ("a", "b", "m", "g"))
    s, c = sp.sin(th), sp.cos(th)
    G1 = a * (2 * c * y**2 - 2 * s * x * y + b * y * s - a * b * s**2)
    G2 = a * (-2 * x * y * c + b * y * c + a * b * s * c + 2 * x**2 * s - 2 * b * x * s)
    G3 = 2 * a * x * s - 2 * a * y * c + b * y - a * b * s
    pde = potential_pde(planar_bare)
    row = list(pde.P.row(0))
    ratio = sp.cancel(row[2] / G3)
    assert ratio.free_symbols <= {a, b, m, g}
    for got, want in zip(row, (G1, G2, G3), strict=True):
        assert sp.expand(got - ratio * want) == 0
    assert sp.expand(pde.R[0] - ratio * m * g * G2) == 0


def test_planar_solution_from_the_model_alone_gives_chi_psi(planar_bare):
    """(4.10): Vd = m g y + phi(chi, psi), found without Theorem 1 or the model's invariants."""
    assert planar_bare.invariants == {}
    x, y, th = planar_bare.coordinates
    a, b, m, g = (sp.Symbol(n, real=True, positive=True) for n in ("a", "b", "m", "g"))
    sol = solve_potential_pde(planar_bare)
    assert sol.complete and len(sol.first_integrals) == 2
    assert sp.expand(sol.particular.expr - m * g * y) == 0
    chi = (2 * a * sp.cos(th) - b) * x + 2 * a * sp.sin(th) * y - a * b * sp.cos(th)
    psi = x**2 + y**2 - b * x - a * b * sp.cos(th)
    q, params = [x, y, th], [a, b]
    assert _rank(sol.integrals, q, params) == 2
    assert _rank([chi, psi, *sol.integrals], q, params) == 2  # the returned ones are functions of chi and psi
    for cert in sol.first_integrals:
        assert cert.route == "ansatz" and cert.numeric_residual < 1e-20


def test_spatial_4_11():
    s = get_model("spatial-ucdr")
    x, y, z = s.coordinates
    m, g = sp.Symbol("m", real=True, positive=True), sp.Symbol("g", real=True, positive=True)
    sol = solve_potential_pde(s)
    assert sp.expand(sol.particular.expr - m * g * y) == 0
    assert sorted(map(sp.srepr, sol.integrals)) == sorted(map(sp.srepr, [x, y**2 + z**2]))


def test_spatial_4_13_with_mbar():
    """Md = diag(m, m, mbar): (2.17) gives -m g z = -z Vd_y + (mbar/m) y Vd_z and Vd = m g y + phi(x, y^2 + (m/mbar) z^2)."""
    s = get_model("spatial-ucdr")
    x, y, z = s.coordinates
    m, g, b = (sp.Symbol(n, real=True, positive=True) for n in ("m", "g", "b"))
    mbar = sp.Symbol("mbar", positive=True)
    pde = potential_pde(s, sp.diag(m, m, mbar))
    row = list(pde.P.row(0))
    scale = sp.cancel(row[1] / (-z))
    assert sp.cancel(row[2] / scale - mbar / m * y) == 0
    assert sp.cancel(pde.R[0] / scale + m * g * z) == 0
    sol = solve_potential_pde(s, sp.diag(m, m, mbar))
    assert sp.expand(sol.particular.expr - m * g * y) == 0
    assert len(sol.integrals) == 2 and x in sol.integrals
    other = next(f for f in sol.integrals if f != x)
    assert sp.cancel(other / other.coeff(y**2) - (y**2 + m / mbar * z**2)) == 0


def test_pde_design_planar_is_certified_and_converges():
    sc = load_scenario("planar-ucdr", ["design.method=pde", 'design.gains={"k": 0.1}', "simulation.t_final=12"])
    assert sc.design.method == "pde"
    assert sc.certificate.ok
    traj = sc.run()
    assert traj.metrics["final_error"] < 1e-2
    assert traj.metrics["min_tension"] > 0


def test_pde_design_spatial_total_energy_md():
    s = get_model("spatial-ucdr")
    d = pde_potential_design(s, [1.5, -2.0, 0.0], Md=[3.0, 3.0, 0.4], gains=[1.0, 1.0], Kv=3.0)
    cert = certify(d)
    assert cert.ok
    assert cert["potential_matching (2.17)"].method.startswith("symbolic")


def test_pde_design_rejects_bad_gains():
    with pytest.raises(DesignError, match="gains has 3 entries"):
        pde_potential_design(get_model("spatial-ucdr"), [1.5, -2.0, 0.0], gains=[1.0, 1.0, 1.0])
