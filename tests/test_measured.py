"""Under plant/controller mismatch every route feeds the law what a real controller measures: q and
p^ = M_controller(q) q' = M_controller(q) M_plant(q)^-1 p; with the plant equal to the controller nothing changes."""

import numpy as np
import pytest
import sympy as sp

from idapbc.control import IDAPBCController
from idapbc.design import potential_shaping
from idapbc.model import get_model
from idapbc.numeric import compile_design
from idapbc.sim import SimOptions, compile_closed_loop, linearize_closed_loop, simulate

PLANT = {"m": 2.3, "I": 0.2}  # the controller believes m = 2, I = 1/6


@pytest.fixture(scope="module")
def planar():
    model = get_model("planar-ucdr")
    d = potential_shaping(model, [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    ctrl = IDAPBCController(compile_design(d))
    return model, ctrl, compile_closed_loop(ctrl)


def _p_hat(model, q, p, plant=PLANT):
    """p^ by hand from the model's symbolic M: M(q; controller) M(q; plant)^-1 p."""
    M = sp.lambdify([*model.coordinates, *model.parameter_symbols], model.M, "numpy")
    Mc = np.array(M(*q, *model.param_values()), dtype=float)
    Mp = np.array(M(*q, *model.param_values(plant)), dtype=float)
    return Mc @ np.linalg.solve(Mp, p)


def _law_inputs_seen(model, ctrl, tr):
    """The largest gap between the recorded unsaturated input and the law at (q, p^) or at (q, p)."""
    gap_hat = gap_true = 0.0
    for k in range(0, len(tr.t), 25):
        q, p = tr.q[k], tr.p[k]
        u = tr.u_unsat[k]
        scale = max(1.0, float(np.max(np.abs(u))))
        gap_hat = max(gap_hat, float(np.max(np.abs(u - ctrl.unsaturated(q, _p_hat(model, q, p))))) / scale)
        gap_true = max(gap_true, float(np.max(np.abs(u - ctrl.unsaturated(q, p)))) / scale)
    return gap_hat, gap_true


@pytest.mark.parametrize("route", ["native", "native-held", "scipy"])
def test_the_law_is_fed_the_measured_momentum(planar, route):
    model, ctrl, loop = planar
    q0, T = [3.6, -2.4, 0.1], 3.0
    if route == "scipy":
        tr = simulate(ctrl, q0, T, plant_params=PLANT, options=SimOptions(backend="scipy"))
    else:
        tr = loop.run(q0, None, T, plant_params=PLANT, control_rate=30.0 if route == "native-held" else None)
    assert tr.metrics["stop_reason"] == "completed"
    if route == "native-held":  # the input held over (0.5, 0.533] was computed at t = 0.5 from (q, p^) there
        k, j = int(np.argmin(np.abs(tr.t - 0.5))), int(np.argmin(np.abs(tr.t - 0.51)))
        q, p = tr.q[k], tr.p[k]
        assert np.allclose(tr.u[j], ctrl(0.0, q, _p_hat(model, q, p)), rtol=1e-10, atol=1e-10)
        assert not np.allclose(tr.u[j], ctrl(0.0, q, p), rtol=1e-4, atol=1e-4)
        return
    gap_hat, gap_true = _law_inputs_seen(model, ctrl, tr)
    assert gap_hat < 1e-12  # the recorded input is the law at (q, p^) up to rounding
    assert gap_true > 1e-3  # and visibly not the law at the plant's p


def test_native_and_scipy_agree_under_mismatch(planar):
    """Two implementations of p^ (generated code, NumPy): the same trajectory to the integrators' tolerance."""
    _, ctrl, loop = planar
    tr = loop.run([3.6, -2.4, 0.1], None, 3.0, plant_params=PLANT, rtol=1e-11, atol=1e-13)
    ref = simulate(ctrl, [3.6, -2.4, 0.1], 3.0, plant_params=PLANT, options=SimOptions(backend="scipy", method="RK45", rtol=1e-11, atol=1e-13))
    assert np.max(np.abs(np.c_[tr.q, tr.p] - np.c_[ref.q, ref.p])) < 1e-8
    assert np.max(np.abs(tr.u - ref.u)) < 1e-7


def test_a_plant_equal_to_the_controller_changes_nothing(planar):
    """plant_params equal to the controller's values: the lean right-hand side, bit for bit the run without them."""
    model, _, loop = planar
    a = loop.run([3.6, -2.4, 0.1], None, 2.0)
    b = loop.run([3.6, -2.4, 0.1], None, 2.0, plant_params=dict(model.params))
    assert np.array_equal(np.c_[a.q, a.p, a.u, a.Hd], np.c_[b.q, b.p, b.u, b.Hd]) and a.metrics == b.metrics


def test_linearisation_under_mismatch_feeds_the_law_p_hat(planar):
    """A plant with another inertia (the same equilibrium): the linearised loop is the Jacobian of the plant driven by
    the law at (q, p^); by hand from the product's pieces, with p^ formed here."""
    model, ctrl, _ = planar
    inertia = {"I": PLANT["I"]}
    lin = linearize_closed_loop(ctrl, plant_params=inertia)
    plant = ctrl.compiled.model
    th = model.param_values(inertia)
    n = model.n
    x0 = np.r_[ctrl.target, np.zeros(n)]

    def f(x):
        q, p = x[:n], x[n:]
        _, v, gH, G, R = plant.momentum_gradient(q, p, th)
        return np.r_[v, -gH - R @ v + G @ ctrl.unsaturated(q, _p_hat(model, q, p, inertia))]

    A = np.column_stack([(f(x0 + h) - f(x0 - h)) / 2e-6 for h in 1e-6 * np.eye(2 * n)])
    assert np.allclose(lin.A, A, rtol=1e-6, atol=1e-6)
    assert not np.allclose(linearize_closed_loop(ctrl).A, A, rtol=1e-3, atol=1e-3)  # the plant does matter


def test_mode_switches_see_the_measured_momentum(planar):
    """A law with a mode switch (Remark 7's two-phase law on the planar UCDR, whose M depends on m and I): the
    switch margin and the jump are evaluated at (q, p^) by the native loop (generated _switch, _jump) and by the
    SciPy route (its own p^): both switch at the same instant, and the inputs are the law's at (q, p^)."""
    model, _, _ = planar
    d = potential_shaping(model, [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    # phase 1: T1 holds y, T2 pulls x towards x* (saturated PD); the switch when |x - x*|, |y - y*|, |x'|, |y'| < 0.5
    params = {"coordinates": ["y", "x"], "theta": [6.0, 6.0], "kp": [2.0, 2.0], "kd": [2.0, 2.0],
              "switch_q": {"x": 0.5, "y": 0.5}, "switch_v": {"x": 0.5, "y": 0.5}, "H_switch": 1e6}
    ctrl = IDAPBCController(compile_design(d), law="two-phase", params=params)
    q0, T = [3.2, -2.6, 0.1], 3.0
    tr = compile_closed_loop(ctrl).run(q0, None, T, plant_params=PLANT, rtol=1e-10, atol=1e-12)
    ref = simulate(ctrl, q0, T, plant_params=PLANT, options=SimOptions(backend="scipy", method="RK45", rtol=1e-10, atol=1e-12))
    t_sw, t_ref = tr.z[-1, 1], ref.z[-1, 1]
    assert tr.z[-1, 0] == 1.0 and ref.z[-1, 0] == 1.0 and 0.0 < t_sw < T  # the switch fired, on both routes
    assert abs(t_sw - t_ref) < 1e-6
    for traj in (tr, ref):
        for k in range(0, len(traj.t), 50):
            q, p, z = traj.q[k], traj.p[k], traj.z[k]
            assert np.allclose(traj.u_unsat[k], ctrl.unsaturated(q, _p_hat(model, q, p), z), rtol=1e-10, atol=1e-10)
