import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from idapbc.control import IDAPBCController, InputBounds
from idapbc.design import certify, potential_shaping
from idapbc.errors import BoundsError, SimulationError
from idapbc.numeric import compile_design
from idapbc.sim import SimOptions, Trajectory, simulate


@pytest.fixture(scope="module")
def loop(planar):
    d = potential_shaping(planar, [3.0, -3.5, None], invariants="chi_psi", gains=0.1, Kv=3.0)
    certify(d)
    return compile_design(d)


def test_compiled_equals_sympy_source(planar, loop):
    d = loop.design
    rng = np.random.default_rng(3)
    args = list(planar.coordinates) + list(planar.parameters)
    gVd = sp.lambdify(args, d.grad_Vd)
    for _ in range(5):
        q = rng.uniform([1, -5, -0.5], [7, -1, 0.5])
        ref = np.array(gVd(*q, *loop.theta), dtype=float).ravel()
        assert np.allclose(loop.terms(q, np.zeros(3))[2], ref, rtol=1e-12, atol=1e-12)
        assert loop.Vd(q) == pytest.approx(float(d.Vd.subs(dict(zip(args, [*q, *loop.theta], strict=True)))), rel=1e-12)


def test_controller_holds_equilibrium_with_static_tensions(planar, loop):
    from idapbc.model import equilibrium_tools

    ctrl = IDAPBCController(loop)
    q = loop.target
    u = ctrl(0.0, q, np.zeros(3))
    assert np.allclose(u, equilibrium_tools(planar).static_inputs(q), rtol=1e-10)


def test_control_law_matches_2_15_symbolically(planar, loop):
    """u = (G^T G)^-1 G^T (grad_q H - grad_q Hd) - Kv G^T M^-1 p for Md = M, J2 = 0."""
    d = loop.design
    G = sp.Matrix(planar.G)
    Hd = d.Hd
    gq = sp.Matrix([sp.diff(planar.H - Hd, c) for c in planar.coordinates])
    gp = sp.Matrix([sp.diff(Hd, s) for s in planar.momenta])
    args = list(planar.coordinates) + list(planar.momenta) + list(planar.parameters)
    f = sp.lambdify(args, [G, gq, gp])
    ctrl = IDAPBCController(loop)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform([2, -5, -0.4], [6, -2, 0.4])
        pv = rng.normal(size=3)
        Gn, gqn, gpn = (np.array(v, dtype=float) for v in f(*q, *pv, *loop.theta))
        u_ref = np.linalg.solve(Gn.T @ Gn, Gn.T @ gqn.ravel()) - loop.Kv @ Gn.T @ gpn.ravel()
        assert np.allclose(ctrl(0.0, q, pv), u_ref, rtol=1e-10, atol=1e-10)


def test_closed_loop_converges_with_positive_tensions(loop):
    traj = simulate(IDAPBCController(loop), [4.0, -2.0, 0.0], 20.0, options=SimOptions(backend="scipy"))
    assert traj.metrics["final_error"] < 1e-3
    assert traj.metrics["min_tension"] > 0
    assert traj.metrics["settling_time"] is not None and traj.metrics["settling_time"] < 20
    assert traj.lengths.shape == (len(traj.t), 2)


@settings(max_examples=8)
@given(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3), st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_Hd_non_increasing(loop, dq, p0):
    """Prop. (2.8): dHd/dt = -grad_p Hd^T G Kv G^T grad_p Hd <= 0 (no bounds, no disturbance)."""
    q0 = loop.target + np.array(dq)
    traj = simulate(IDAPBCController(loop), np.r_[q0, p0], 8.0, options=SimOptions(backend="scipy", rtol=1e-10, atol=1e-12, samples=401))
    assert np.max(np.diff(traj.Hd)) < 1e-7 * max(1.0, abs(traj.Hd[0]))


def test_saturation_keeps_inputs_in_bounds(loop):
    bounds = InputBounds.create(2, [10.0, 10.0], [16.0, 16.0], input_kind="tension")
    traj = simulate(IDAPBCController(loop, bounds), [4.0, -2.0, 0.0], 20.0, options=SimOptions(backend="scipy"))
    assert traj.u.min() >= 10.0 - 1e-12 and traj.u.max() <= 16.0 + 1e-12
    assert traj.u_unsat.min() < 10.0 or traj.u_unsat.max() > 16.0  # the bounds were active
    assert traj.metrics["final_error"] < 1e-2


def test_negative_tension_bound_rejected():
    with pytest.raises(BoundsError, match="cable can only pull"):
        InputBounds.create(2, [-1.0, 0.5], [10.0, 10.0], input_kind="tension")
    with pytest.raises(BoundsError, match="exceeds upper"):
        InputBounds.create(2, [5.0, 0.5], [1.0, 10.0], input_kind="tension")
    with pytest.raises(BoundsError, match="expected 1 or 2"):
        InputBounds.create(2, [1.0, 1.0, 1.0], None)


def test_plant_mismatch_changes_result(loop):
    ctrl = IDAPBCController(loop)
    nominal = simulate(ctrl, [4.0, -2.0, 0.0], 20.0, options=SimOptions(backend="scipy"))
    heavy = simulate(ctrl, [4.0, -2.0, 0.0], 20.0, plant_params={"m": 2.2}, options=SimOptions(backend="scipy"))
    assert heavy.meta["plant_params"]["m"] == 2.2
    assert heavy.metrics["final_error"] > 10 * nominal.metrics["final_error"]
    assert heavy.q[-1, 1] < nominal.q[-1, 1]  # the heavier body hangs lower


def test_trajectory_roundtrip_is_lossless(loop, tmp_path):
    traj = simulate(IDAPBCController(loop), [4.0, -2.0, 0.0], 2.0, options=SimOptions(backend="scipy"))
    path = traj.save(tmp_path / "run.npz")
    back = Trajectory.load(path)
    assert back.equals(traj)
    assert not list(tmp_path.glob(".*tmp"))


def test_simulation_input_errors(loop):
    ctrl = IDAPBCController(loop)
    scipy = SimOptions(backend="scipy")
    with pytest.raises(SimulationError, match=r"x0 has 4 entries, expected 3 \(q0\), 6 \(q0, p0\)"):
        simulate(ctrl, [1.0, 2.0, 0.0, 0.0], 1.0, options=scipy)
    with pytest.raises(SimulationError) as err:
        simulate(ctrl, [1.0, 2.0, np.nan], -1.0, options=scipy.replace(method="Euler"))
    text = str(err.value)
    assert "must be finite" in text and "t_final must be positive" in text and "method 'Euler'" in text
    with pytest.raises(SimulationError, match="batch"):
        simulate(ctrl, [[1.0, 2.0, 0.0]], 1.0, options=scipy)
    with pytest.raises(SimulationError, match="backend must be one of"):
        simulate(ctrl, [1.0, 2.0, 0.0], 1.0, options=SimOptions(backend="euler"))
