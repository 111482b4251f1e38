"""The native DOP853 integrator (idapbc.sim._kernel, method="dop853") against SciPy's DOP853 and the native DOPRI5."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import TIGHT, cross_route_bound, rounding_bound, run_scale
from idapbc.control import IDAPBCController, InputBounds
from idapbc.design import certify, potential_shaping
from idapbc.errors import IdapbcError
from idapbc.model import CableRobot, get_model
from idapbc.numeric import compile_design
from idapbc.scenarios import load_scenario
from idapbc.sim import SimOptions, compile_closed_loop, simulate

TOL = {"rtol": 1e-8, "atol": 1e-10}


@pytest.fixture(scope="module")
def planar():
    ctrl = load_scenario("planar-ucdr").controller
    return ctrl, compile_closed_loop(ctrl)


@pytest.fixture(scope="module")
def spatial():
    d = potential_shaping(get_model("spatial-ucdr"), [1.5, -2.0, 0.0], gains=1.0, Kv=2.0)
    ctrl = IDAPBCController(compile_design(d), InputBounds.create(2, [0.5, 0.5], [80.0, 80.0], input_kind="tension"))
    return ctrl, compile_closed_loop(ctrl)


@pytest.fixture(scope="module")
def redundant():
    """A point mass on three cables in the plane (m = 3 > n = 2): the tension distribution is in the loop."""
    m, g = sp.symbols("m g", positive=True)
    model = CableRobot(kind="planar-point", anchors=[(0, 0), (4, 0), (2, 1.0)], attachments=None, mass=m,
                       gravity=(0, -g), parameters={"m": 2.0, "g": 9.81}, name="planar-point-3").model()
    d = potential_shaping(model, [2.0, -2.0], gains=2.0, Kv=3.0)
    assert certify(d).ok
    ctrl = IDAPBCController(compile_design(d), InputBounds.create(3, [1.0] * 3, [80.0] * 3, input_kind="tension"))
    return ctrl, compile_closed_loop(ctrl)


def _x(tr):
    return np.c_[tr.q, tr.p]


def _same_as_scipy(ctrl, loop, q0, p0, t_final, **kw):
    tr = loop.run(q0, p0, t_final, method="dop853", **TOL, **kw)
    x0 = q0 if p0 is None else np.r_[q0, p0]
    ref = simulate(ctrl, x0, t_final, options=SimOptions(backend="scipy", method="DOP853", **TOL, **kw))
    assert tr.metrics["stop_reason"] == ref.metrics["stop_reason"]
    assert tr.stats["integrator"] == "numba-dop853" and tr.meta["method"] == "DOP8(5,3) numba"
    n = ref.stats["rhs_evaluations"]
    assert tr.stats["rhs_evaluations"] == n  # the same steps and lazy dense outputs
    assert np.array_equal(tr.t, ref.t)
    # the same steps: rounding alone separates the routes (tests/_helpers.py), at every dense-output sample too; the
    # right-hand side's terms are forces of the input's size (tensions of 17 N against states of 2 on the redundant
    # robot, whose two routes distribute the tensions with different linear algebra), so they set the scale too
    assert np.max(np.abs(_x(tr) - _x(ref))) <= rounding_bound(n, run_scale(ref))
    assert np.max(np.abs(tr.u - ref.u)) <= rounding_bound(n, np.max(np.abs(ref.u)))
    assert np.max(np.abs(tr.Hd - ref.Hd)) <= rounding_bound(n, np.max(np.abs(ref.Hd)))
    return tr, ref


def _methods_agree(loop, q0, t_final, **kw):
    """DOP853 and DOPRI5 on one loop: where they stop and the state there agree to their global errors, each against
    its own method at TIGHT, plus the rounding of the two tight runs (tests/_helpers.py)."""
    eight, five = (loop.run(q0, None, t_final, method=m, **TOL, **kw) for m in ("dop853", "dopri5"))
    e8, e5 = (loop.run(q0, None, t_final, method=m, **TIGHT, **kw) for m in ("dop853", "dopri5"))
    assert five.stats["integrator"] == "numba-dopri5" and eight.stats["integrator"] == "numba-dop853"
    n = e8.stats["rhs_evaluations"] + e5.stats["rhs_evaluations"]
    for f in (lambda r: r.t[-1:], lambda r: _x(r)[-1]):
        bound = cross_route_bound(np.max(np.abs(f(eight) - f(e8))), np.max(np.abs(f(five) - f(e5))), n,
                                  np.max(np.abs(f(e8))))
        assert np.max(np.abs(f(eight) - f(five))) <= bound, (np.max(np.abs(f(eight) - f(five))), bound)
    return eight, five


def test_planar_equals_scipy_dop853(planar):
    ctrl, loop = planar
    tr, _ = _same_as_scipy(ctrl, loop, [4.0, -2.0, 0.0], None, 20.0)
    assert tr.metrics["final_error"] < 1e-3
    # fewer evaluations than DOPRI5 at the same tolerance, for a final state at least as close to an exact one
    five = loop.run([4.0, -2.0, 0.0], None, 20.0, method="dopri5", **TOL)
    exact = loop.run([4.0, -2.0, 0.0], None, 20.0, method="dop853", rtol=1e-13, atol=1e-15)
    assert five.stats["integrator"] == "numba-dopri5"
    assert tr.stats["rhs_evaluations"] < 0.7 * five.stats["rhs_evaluations"]
    assert np.max(np.abs(_x(tr)[-1] - _x(exact)[-1])) <= np.max(np.abs(_x(five)[-1] - _x(exact)[-1]))


def test_planar_without_samples_evaluates_no_dense_output(planar):
    # two samples (t = 0 and t_final): only the last step is interpolated, 3 extra evaluations in all
    ctrl, loop = planar
    tr, _ = _same_as_scipy(ctrl, loop, [4.0, -2.0, 0.0], None, 20.0, samples=2)
    dense = loop.run([4.0, -2.0, 0.0], None, 20.0, method="dop853", samples=2001)
    assert (tr.stats["rhs_evaluations"] - 2 - 3) % 12 == 0
    assert dense.stats["steps"] == tr.stats["steps"]  # samples never change the steps ...
    extra = dense.stats["rhs_evaluations"] - tr.stats["rhs_evaluations"]
    assert extra > 0 and extra % 3 == 0 and extra // 3 < tr.stats["steps"]  # ... only which steps are interpolated


def test_planar_mismatch_equals_scipy(planar):
    ctrl, loop = planar
    tr = loop.run([4.2, -2.5, 0.1], None, 8.0, plant_params={"m": 2.2, "I": 0.2}, method="dop853", **TOL)
    ref = simulate(ctrl, [4.2, -2.5, 0.1], 8.0, plant=ctrl.compiled.model, plant_params={"m": 2.2, "I": 0.2}, options=SimOptions(backend="scipy", method="DOP853", **TOL))
    n = ref.stats["rhs_evaluations"]
    assert tr.stats["rhs_evaluations"] == n and np.max(np.abs(_x(tr) - _x(ref))) <= rounding_bound(n, run_scale(ref))


def test_spatial_equals_scipy_dop853(spatial):
    ctrl, loop = spatial
    tr, _ = _same_as_scipy(ctrl, loop, [1.2, -1.6, 0.3], [0.1, 0.0, -0.2], 10.0)
    assert tr.metrics["stop_reason"] == "completed"


def test_redundant_robot_equals_scipy_dop853(redundant):
    ctrl, loop = redundant
    tr, _ = _same_as_scipy(ctrl, loop, [1.0, -1.0], None, 15.0)
    assert tr.metrics["final_error"] < 1e-3
    assert np.all(tr.u_unsat >= 1.0 - 1e-9) and np.all(tr.u_unsat <= 80.0 + 1e-9)


@settings(max_examples=8, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3), st.floats(1.0, 4.0))
def test_random_starts_take_scipys_steps(planar, dq, t_final):
    ctrl, loop = planar
    q0 = np.array([4.0, -2.0, 0.0]) + np.array(dq)
    _same_as_scipy(ctrl, loop, q0, None, t_final, samples=51)


def test_box_event_agrees_with_dopri5_and_scipy(planar):
    ctrl, loop = planar
    box = [[3.9, 4.5], [-2.3, -1.0], [-1.0, 1.0]]
    tr, five = _methods_agree(loop, [4.0, -2.0, 0.0], 20.0, box=box)
    ref = simulate(ctrl, [4.0, -2.0, 0.0], 20.0, options=SimOptions(backend="scipy", box=box, method="DOP853", **TOL))
    assert tr.metrics["stop_reason"] == five.metrics["stop_reason"] == ref.metrics["stop_reason"] == "left_box"
    b = np.array(box)
    assert abs(np.min(np.minimum(tr.q[-1] - b[:, 0], b[:, 1] - tr.q[-1]))) < 1e-8  # located on the interpolant
    n = ref.stats["rhs_evaluations"]
    assert tr.stats["rhs_evaluations"] == n  # SciPy's steps: rounding apart, also where the event is located
    assert abs(tr.t[-1] - ref.t[-1]) <= rounding_bound(n, tr.t[-1])
    assert np.max(np.abs(_x(tr)[-1] - _x(ref)[-1])) <= rounding_bound(n, run_scale(ref))


def test_slack_event_agrees_with_dopri5(planar):
    ctrl, loop = planar
    slack = compile_closed_loop(IDAPBCController(ctrl.compiled, InputBounds.create(2, [15.0, 1.0], [60.0, 60.0],
                                                                                   input_kind="tension")))
    assert slack.module is loop.module  # bounds are run-time inputs: the same compiled module
    tr, five = _methods_agree(slack, [5.5, -1.2, 0.4], 10.0, saturate=False)
    assert tr.metrics["stop_reason"] == five.metrics["stop_reason"] == "cable_slack"
    assert abs(tr.u[-1, 0] - 15.0) < 1e-6 and 0.1 < tr.t[-1] < 10.0


@pytest.mark.parametrize("noise, seed", [(None, None), (0.01, 3)])
def test_zero_order_hold_agrees_with_dopri5(planar, noise, seed):
    _, loop = planar
    kw = {"control_rate": 20.0, "noise": noise, "seed": seed, "samples": 301}
    tr, five = _methods_agree(loop, [4.0, -2.0, 0.0], 3.0, **kw)
    assert tr.metrics["stop_reason"] == "completed"
    assert np.array_equal(tr.u[(tr.t > 0.0) & (tr.t < 0.049)], five.u[(five.t > 0.0) & (five.t < 0.049)])
    seg = (tr.t > 0.01) & (tr.t < 0.049)
    assert np.ptp(tr.u[seg], axis=0).max() == 0.0  # the applied input is held between sample instants
    again = loop.run([4.0, -2.0, 0.0], None, 3.0, method="dop853", **kw)
    assert np.array_equal(tr.q, again.q)


def test_non_finite_state_stops_both_integrators_alike(planar):
    ctrl, _ = planar
    t = sp.Symbol("t", real=True)
    loop = compile_closed_loop(ctrl, unmatched=[0, 0, sp.sqrt(1 - t / 2) / 20])  # NaN past t = 2
    tr = loop.run([4.0, -2.0, 0.0], None, 4.0, method="dop853")
    five = loop.run([4.0, -2.0, 0.0], None, 4.0)
    assert tr.metrics["stop_reason"] == five.metrics["stop_reason"] == "non_finite"
    assert 1.5 < tr.t[-1] <= 2.0 and 1.5 < five.t[-1] <= 2.0 and np.all(np.isfinite(tr.q))


def test_batch_equals_single_runs(planar):
    _, loop = planar
    rng = np.random.default_rng(2)
    q0 = np.array([4.0, -2.0, 0.0]) + rng.normal(0, 0.15, (5, 3))
    masses = 2.0 + rng.normal(0, 0.05, 5)
    batch = SimOptions(keep=4, samples=601)
    a = simulate(loop, q0, 6.0, plant_params={"m": masses}, options=batch.replace(chunk_size=2, native_method="dop853"))
    b = simulate(loop, q0, 6.0, plant_params={"m": masses}, options=batch)  # the default
    assert all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics)
    five = simulate(loop, q0, 6.0, plant_params={"m": masses}, options=batch.replace(native_method="dopri5"))
    assert np.all(a.metrics["rhs_evaluations"] < five.metrics["rhs_evaluations"])
    # DOP853 against DOPRI5 in lanes: each one's global error against its own method at TIGHT, plus rounding
    e8, e5 = (simulate(loop, q0, 6.0, plant_params={"m": masses}, options=batch.replace(native_method=m, **TIGHT))
              for m in ("dop853", "dopri5"))
    n = int(np.sum(e8.metrics["rhs_evaluations"]) + np.sum(e5.metrics["rhs_evaluations"]))
    bound = cross_route_bound(np.max(np.abs(a.trajectories - e8.trajectories)),
                              np.max(np.abs(five.trajectories - e5.trajectories)), n, np.max(np.abs(e8.trajectories)))
    assert np.max(np.abs(a.trajectories - five.trajectories)) <= bound
    for i in (0, 4):
        one = loop.run(q0[i], None, 6.0, plant_params={"m": masses[i]}, samples=601, method="dop853")
        # the batch takes the same steps; its metrics come from the steps, so only kept samples need dense stages
        assert a.metrics["rhs_evaluations"][i] < one.stats["rhs_evaluations"]
        assert a.metrics["samples"][i] == one.stats["steps"] + 1
        # lanes and the scalar loop: the same functions of the same library in the same order, bit for bit
        assert np.array_equal(a.trajectories[i, -1], _x(one)[-1])
        assert a.metrics["final_error"][i] == one.metrics["final_error"]
        assert a.metrics["Hd_initial"][i] == float(one.Hd[0]) and a.metrics["Hd_final"][i] == float(one.Hd[-1])


def test_scenario_key_selects_the_native_integrator():
    sets = ["simulation.t_final=3", "simulation.native_method=dop853"]
    tr = load_scenario("planar-ucdr", sets).run()
    ref = load_scenario("planar-ucdr", ["simulation.t_final=3", "simulation.integrator=scipy"]).run()  # DOP853
    assert tr.stats["integrator"] == "numba-dop853" and ref.stats["integrator"] == "scipy-DOP853"
    n = ref.stats["rhs_evaluations"]
    assert tr.stats["rhs_evaluations"] == n and np.max(np.abs(_x(tr) - _x(ref))) <= rounding_bound(n, run_scale(ref))
    # without native_method the native twin of simulation.method (DOP853 here; RK45 runs as dopri5)
    assert load_scenario("planar-ucdr", ["simulation.t_final=3"]).run().stats["integrator"] == "numba-dop853"
    rk45 = ["simulation.t_final=3", "simulation.method=RK45"]
    assert load_scenario("planar-ucdr", rk45).run().stats["integrator"] == "numba-dopri5"
    with pytest.raises(IdapbcError, match="native_method"):
        load_scenario("planar-ucdr", ["simulation.native_method=rk4"]).run()


def test_unknown_method_is_reported_with_the_other_problems(planar):
    _, loop = planar
    with pytest.raises(IdapbcError) as err:
        loop.run([4.0, -2.0, 0.0], None, -1.0, method="rk4")
    assert "dopri5" in str(err.value) and "dop853" in str(err.value) and "t_final" in str(err.value)
    with pytest.raises(IdapbcError, match="dop853"):
        simulate(loop, [[4.0, -2.0, 0.0]], 1.0, options=SimOptions(native_method="DOP853"))


def test_kernel_is_called_without_per_call_function_resolution(planar):
    import pickle

    from idapbc.sim import _kernel

    _, loop = planar
    assert _kernel.entry(_kernel.run_one) is not _kernel.run_one  # the compiled entry point (no argument typing)
    fns = loop._functions()
    assert loop.backend == "llvm" and loop._functions() is fns  # rhs, observe, lengths: sim/_llvm.py
    # rhs, observe, lengths (llvm), distribute (the kernel's), switch, jump (llvm), the number of mode switches
    assert [type(f).__name__ for f in fns] == ["Address"] * 3 + ["FunctionValue"] + ["Address"] * 2 + ["int"]
    again = pickle.loads(pickle.dumps(fns[3]))  # re-resolved, not a copied address
    assert again.__wrapper_address__() == fns[3].__wrapper_address__()
    rhs = pickle.loads(pickle.dumps(fns[0]))  # reloaded from the cached object code
    assert rhs.__wrapper_address__() != 0 and rhs.signature() == fns[0].signature()


def test_the_kernels_tableaux_are_scipys_bit_for_bit():
    """The kernel reads copies (sim/_tableaux.py, so that loading it does not import scipy.integrate)."""
    from scipy.integrate import RK45
    from scipy.integrate._ivp import dop853_coefficients as ref

    from idapbc.sim import _tableaux as tab

    for name in ("A", "B", "C", "E3", "E5", "D"):
        assert np.array_equal(getattr(tab, name), getattr(ref, name)) and getattr(tab, name).dtype == np.float64
    assert (tab.N_STAGES, tab.N_STAGES_EXTENDED, tab.INTERPOLATOR_POWER) == (ref.N_STAGES, ref.N_STAGES_EXTENDED,
                                                                           ref.INTERPOLATOR_POWER)
    assert np.array_equal(tab.RK45_P, RK45.P)
