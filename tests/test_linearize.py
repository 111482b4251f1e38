"""Linearised closed loops (idapbc.sim.linearize_closed_loop) and the retuned benchmark scenarios."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from idapbc.control import IDAPBCController
from idapbc.design import benchmark_design, potential_shaping
from idapbc.errors import SimulationError
from idapbc.model import get_model
from idapbc.numeric import compile_design
from idapbc.scenarios import load_scenario
from idapbc.sim import linearize_closed_loop


def _numeric(model, expr, q):
    args = list(model.coordinates) + list(model.parameters)
    return np.asarray(sp.lambdify(args, expr, modules="numpy")(*q, *model.param_values()), dtype=float)


def test_linearization_equals_analytic_form():
    """At (q*, 0): A = [[0, M^-1], [-Md M^-1 Hess Vd, -G Kv G^T Md^-1]] (J2 p-linear drops out; no natural damping)."""
    d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    m = d.model
    lin = linearize_closed_loop(IDAPBCController(compile_design(d)))
    q = np.array(d.target)
    M, Md, H, G = (_numeric(m, e, q) for e in (m.M, d.Md, d.hess_Vd, m.G))
    Mi, Mdi = np.linalg.inv(M), np.linalg.inv(Md)
    A = np.block([[np.zeros((3, 3)), Mi], [-Md @ Mi @ H, -G @ d.Kv @ G.T @ Mdi]])
    assert np.allclose(lin.A, A, atol=1e-6 * np.abs(A).max())
    assert lin.hurwitz and lin.uncontrollable.size == 0 and lin.residual < 1e-9
    assert lin.slowest == lin.eigenvalues[0] and lin.eigenvalues.real.max() == lin.slowest.real
    assert lin.summary()["slowest_real"] == pytest.approx(np.linalg.eigvals(A).real.max(), abs=1e-6)


@settings(max_examples=5)
@given(k=st.floats(0.05, 2.0), kv=st.floats(0.2, 20.0))
def test_linearization_property_gains(k, kv):
    """For any gains: A matches the analytic form, and the slowest mode is damped (Theorem 1 design, no uncontrollable mode)."""
    d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=k, Kv=kv)
    m = d.model
    lin = linearize_closed_loop(IDAPBCController(compile_design(d)))
    q = np.array(d.target)
    M, H, G = (_numeric(m, e, q) for e in (m.M, d.hess_Vd, m.G))
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), Mi], [-H, -G @ d.Kv @ G.T @ Mi]])  # Md = M
    assert np.allclose(lin.A, A, atol=1e-5 * np.abs(A).max())
    assert lin.hurwitz and lin.uncontrollable.size == 0


def test_not_an_equilibrium_is_reported():
    d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    cd = compile_design(d)
    with pytest.raises(SimulationError, match="not an equilibrium"):
        linearize_closed_loop(IDAPBCController(cd), plant_params={"m": 2.5})


@pytest.mark.parametrize(("variant", "gains"), [("md", None), ("total", None), ("total", {"mbar": 0.4})])
def test_spatial_ucdr_out_of_plane_swing_is_uncontrollable(variant, gains):
    """At z* = 0 the plant's z-mode z'' = -(T1/l1 + T2/l2) z / m is uncontrollable (PBH): no feedback damps it linearly."""
    m = get_model("spatial-ucdr", {"b": 3.0, "m": 3.0})
    d = benchmark_design(m, variant, gains=gains)
    lin = linearize_closed_loop(IDAPBCController(compile_design(d)))
    q = np.array(d.target)
    lengths = _numeric(m, sp.Matrix(m.outputs["cable_lengths"]), q).ravel()
    omega = np.sqrt(np.sum(lin.u_star / lengths) / 3.0)
    assert omega == pytest.approx(1.98091, abs=1e-4)
    assert np.allclose(np.sort(lin.uncontrollable.imag), [-omega, omega], atol=1e-6)
    assert np.allclose(lin.uncontrollable.real, 0.0, atol=1e-9)
    assert not lin.hurwitz and abs(lin.slowest.real) < 1e-8 and abs(abs(lin.slowest.imag) - omega) < 1e-6
    assert lin.eigenvalues[2].real < -0.4  # every other mode (x, y) is damped


@pytest.mark.parametrize("name", ["pendubot", "acrobot"])
def test_retuned_scenarios_linearization_and_convergence(name):
    sc = load_scenario(name)
    lin = linearize_closed_loop(sc.controller)
    assert lin.hurwitz
    traj = sc.run()
    # independent check of the slowest eigenvalue: the simulated state decays as exp(Re(lambda_slowest) t) once
    # the loop is linear (a least-squares slope of log |x(t)| over 30-80 % of the run; the slowest mode is
    # oscillatory, Im ~ 0.25, so the slope agrees to a few per cent, not digits)
    x = np.hstack([traj.q - traj.target, traj.p])
    t, err = traj.t, np.linalg.norm(x, axis=1)
    window = (t > 0.3 * t[-1]) & (t < 0.8 * t[-1])
    slope = np.polyfit(t[window], np.log(err[window]), 1)[0]
    assert slope == pytest.approx(lin.slowest.real, rel=0.1)
    assert traj.metrics["final_error"] < 1e-3
    assert all(e["ok"] for e in traj.metrics["expectations"].values())
    assert traj.metrics["Hd_max_increase"] < 1e-9 * max(1.0, abs(traj.Hd[0]))
