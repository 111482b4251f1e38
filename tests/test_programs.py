"""Controllers as programs: stateful laws (observer of Prop. 3), a law that is not IDA-PBC (PD with gravity
compensation), projection of the controller state, one source for the native loop and the Python route."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import TIGHT, assert_routes_agree, states
from idapbc import load_scenario
from idapbc.control import Controller, IDAPBCController, InputBounds
from idapbc.design import certify, potential_shaping
from idapbc.errors import DesignError, ScenarioError
from idapbc.model import CableRobot, get_model
from idapbc.numeric import ControllerProgram, LawOutput, Switch, compile_design
from idapbc.sim import SimOptions, Trajectory, compile_closed_loop, simulate


@pytest.fixture(scope="module")
def observer():
    sc = load_scenario("planar-ucdr-observer")
    return sc, sc.native


def test_observer_scenario_converges_with_hd_new_non_increasing(observer):
    """Fig. 7.4: Prop. 3 converges; Hd_new = Hd + nu^T nu / 2 never increases (6.5); nu returns to 0."""
    sc, _ = observer
    tr = sc.run()
    m = tr.metrics
    assert m["stop_reason"] == "completed" and m["final_error"] < 1e-3
    assert all(e["ok"] for e in m["expectations"].values())
    assert np.all(np.diff(tr.Hd) <= 1e-9) and m["Hd_max_increase"] <= 1e-9
    assert tr.z_names == ("nu_x", "nu_y", "nu_theta") and tr.z.shape == (tr.t.size, 3)
    assert np.max(np.abs(tr.z[0])) == 0.0 and np.max(np.abs(tr.z[-1])) < 1e-3 < np.max(np.abs(tr.z))
    # the storage is the design's Hd plus nu^T nu / 2 (the monitor "Hd" is the design's)
    assert np.allclose(tr.Hd, tr.monitor("Hd") + 0.5 * np.sum(tr.z ** 2, axis=1), rtol=0, atol=1e-9)
    assert np.allclose(tr.monitor("nu_norm"), np.linalg.norm(tr.z, axis=1), atol=1e-12)


def test_observer_damping_is_not_the_plain_law(observer):
    """The observer law differs from (2.15) away from rest and equals it at rest with nu = 0."""
    sc, _ = observer
    plain = IDAPBCController(sc.compiled, sc.bounds)
    obs = sc.controller
    q, p = np.array([3.5, -3.0, 0.1]), np.array([0.4, -0.2, 0.05])
    assert not np.allclose(plain(0.0, q, p), obs(0.0, q, p, np.zeros(3)))
    assert np.allclose(plain(0.0, q, np.zeros(3)), obs(0.0, q, np.zeros(3), np.zeros(3)), atol=1e-12)
    # nu' = -A nu + G Kv G^T Md^-1 p (Md = M here, A = 10 I, Kv = 3 I)
    _, zdot = obs.evaluate(0.0, q, p, [0.1, 0.2, 0.3])
    M, v, _, G, _ = sc.compiled.model.momentum_gradient(q, p, sc.model.param_values())
    assert np.allclose(zdot, -10.0 * np.array([0.1, 0.2, 0.3]) + G @ (3.0 * (G.T @ np.linalg.solve(M, p))), atol=1e-12)


def test_stateful_law_native_equals_scipy(observer):
    sc, loop = observer
    tr = loop.run([4.0, -2.0, 0.0], None, 8.0, z0=[0.05, -0.02, 0.01])
    ref = simulate(sc.controller, np.r_[[4.0, -2.0, 0.0], np.zeros(len([4.0, -2.0, 0.0])), [0.05, -0.02, 0.01]], 8.0, options=SimOptions(backend="scipy", method="DOP853"))
    assert np.c_[tr.q, tr.p, tr.z].shape == np.c_[ref.q, ref.p, ref.z].shape
    # each route's global error against itself at TIGHT, plus rounding (tests/_helpers.py)
    assert_routes_agree(tr, ref, loop.run([4.0, -2.0, 0.0], None, 8.0, z0=[0.05, -0.02, 0.01], **TIGHT),
                        simulate(sc.controller, np.r_[[4.0, -2.0, 0.0], np.zeros(len([4.0, -2.0, 0.0])), [0.05, -0.02, 0.01]], 8.0, options=SimOptions(backend="scipy", method="DOP853", **TIGHT)),
                        lambda r: np.c_[r.q, r.p, r.z], lambda r: r.u, lambda r: r.Hd, lambda r: r.monitors)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-0.5, 0.5), min_size=9, max_size=9))
def test_compiled_law_equals_python_law(observer, x):
    sc, loop = observer
    q = np.array([3.5, -3.0, 0.0]) + np.array(x[:3])
    p, z = np.array(x[3:6]), np.array(x[6:])
    uu, u, hd = loop.law(q, p, z=z)
    assert np.allclose(uu, sc.controller.unsaturated(q, p, z), rtol=1e-12, atol=1e-12)
    assert np.allclose(u, sc.controller(0.0, q, p, z), rtol=1e-12, atol=1e-12)
    assert hd == pytest.approx(sc.controller.storage(q, p, z), rel=1e-12, abs=1e-12)


def test_trajectory_with_controller_state_saves_and_loads(observer, tmp_path):
    sc, loop = observer
    tr = loop.run([4.0, -2.0, 0.0], None, 2.0)
    back = Trajectory.load(tr.save(tmp_path / "obs.npz"))
    assert back.equals(tr) and back.z_names == tr.z_names and back.monitor_names == ("Hd", "nu_norm")


def test_batch_runs_carry_the_controller_state(observer):
    _, loop = observer
    x0 = np.array([[4.0, -2.0, 0.0, 0.0, 0.0, 0.0], [3.5, -3.0, 0.1, 0.0, 0.0, 0.0]])
    met, traj = loop.run_batch(x0, np.tile(loop.model.param_values(), (2, 1)), 40.0, keep=3)
    assert traj is not None and traj.shape == (2, 3, 9)
    assert np.all(met[:, 2] < 1e-3)  # final_error
    with pytest.raises(Exception, match="shape"):
        loop.run_batch(np.zeros((2, 5)), np.tile(loop.model.param_values(), (2, 1)), 1.0)


def test_observer_needs_a_positive_definite_a():
    with pytest.raises(ScenarioError, match="positive definite"):
        _ = load_scenario("planar-ucdr-observer", ["controller.A=-1.0"]).controller
    with pytest.raises(ScenarioError, match="no parameter"):
        _ = load_scenario("planar-ucdr", ["controller.A=2.0"]).controller
    with pytest.raises(ScenarioError, match="not one of"):
        load_scenario("planar-ucdr", ['controller.law="sliding"'])


# ---------------------------------------------------------------- a law that is not IDA-PBC

def _point_robot():
    m, g = sp.symbols("m g", positive=True)
    return CableRobot(kind="planar-point", anchors=[(0, 0), (4, 0)], attachments=None, mass=m, gravity=(0, -g),
                      parameters={"m": 2.0, "g": 9.81}, name="point-2").model()


def test_pd_with_gravity_compensation_runs_through_the_same_pipeline():
    """A fully actuated point under two cables: PD + gravity compensation converges, its energy-like storage
    (kinetic energy + 1/2 e^T Kp e) is non-increasing, and the native loop equals the Python route."""
    model = _point_robot()
    d = potential_shaping(model, [2.0, -2.0], gains=1.0, Kv=1.0)
    assert certify(d).ok
    ctrl = IDAPBCController(compile_design(d), InputBounds.create(2, 0.0, 200.0, input_kind="tension"), law="pd-gravity",
                            params={"Kp": 20.0, "Kd": [8.0, 8.0], "coordinates": ["x", "y"]})
    assert ctrl.law == "pd-gravity" and ctrl.program.design is None
    # gravity compensation: at rest at the target the input holds the weight (G u = grad V)
    u = ctrl(0.0, [2.0, -2.0], [0.0, 0.0])
    G = np.array(sp.Matrix(model.G).subs({**dict(zip(model.coordinates, (2.0, -2.0), strict=True)),
                                          **dict(zip(model.parameter_symbols, model.param_values(), strict=True))}),
                 dtype=float)
    assert np.allclose(G @ u, [0.0, 2.0 * 9.81], atol=1e-10)
    loop = compile_closed_loop(ctrl)
    tr = loop.run([1.0, -1.0], None, 10.0)
    ref = simulate(ctrl, [1.0, -1.0], 10.0, options=SimOptions(backend="scipy", method="DOP853"))
    assert tr.metrics["final_error"] < 1e-4 and tr.metrics["stop_reason"] == "completed"
    assert_routes_agree(tr, ref, loop.run([1.0, -1.0], None, 10.0, **TIGHT),
                        simulate(ctrl, [1.0, -1.0], 10.0, options=SimOptions(backend="scipy", method="DOP853", **TIGHT)), states)
    assert tr.metrics["Hd_max_increase"] <= 1e-9


def test_pd_gravity_needs_its_gains():
    d = potential_shaping(_point_robot(), [2.0, -2.0], gains=1.0, Kv=1.0)
    with pytest.raises(DesignError, match="needs Kp"):
        IDAPBCController(compile_design(d), law="pd-gravity", params={"Kd": 1.0})
    with pytest.raises(DesignError, match="distinct names"):
        IDAPBCController(compile_design(d), law="pd-gravity", params={"Kp": 1.0, "Kd": 1.0, "coordinates": ["w"]})


# ---------------------------------------------------------------- projection of the controller state

def ramp_law(ctx):
    """u = 0 and an integrator z' = c (c = params['c']) projected onto [0, 0.5] (a test law)."""
    c = ctx.param("c")[0, 0]
    return LawOutput(u=[sp.Integer(0)] * ctx.m, zdot=[c])


@pytest.mark.parametrize("c", [1.0, -1.0])
def test_projection_clamps_the_state_and_zeroes_the_outward_rate(c):
    model = get_model("ball-beam")
    prog = ControllerProgram("ramp", model, np.zeros(model.n), ramp_law, z_names=("s",), z0=[0.25],
                             z_box=[[0.0, 0.5]], params={"c": c})
    ctrl = Controller(prog)
    q0 = [0.0, 0.0]
    tr = compile_closed_loop(ctrl).run(q0, None, 2.0)
    ref = simulate(ctrl, q0, 2.0, options=SimOptions(backend="scipy", method="DOP853"))
    edge = 0.5 if c > 0 else 0.0
    for run in (tr, ref):
        assert np.all(run.z >= -1e-12) and np.all(run.z <= 0.5 + 1e-12)
        assert run.z[-1, 0] == pytest.approx(edge, abs=1e-9)
        hit = np.argmax(np.isclose(run.z[:, 0], edge, atol=1e-9))
        assert run.t[hit] == pytest.approx(0.25, abs=0.02)  # |c| = 1 from 0.25
    assert ctrl.evaluate(0.0, q0, [0.0, 0.0], [edge])[1][0] == 0.0  # at the boundary, outward: zero rate
    assert ctrl.evaluate(0.0, q0, [0.0, 0.0], [0.25])[1][0] == c


# ---------------------------------------------------------------- discrete modes switched by a located event

def boost_law(ctx):
    """IDA-PBC whose damping is tripled once Hd has dropped below params['Hth'] (a mode z in {0, 1})."""
    from idapbc.control._laws import _damping, _es_force, _shaped
    from idapbc.numeric import default_storage

    r, w, _, shared = _es_force(ctx)
    mode = ctx.z[0]
    damp = _damping(ctx, ctx.param("Kv"), w)
    out = _shaped(ctx, r, [(1 + 2 * mode) * d for d in damp])
    out.zdot = [sp.Integer(0)]
    out.shared = shared
    out.switches = [Switch(default_storage(ctx) - ctx.param("Hth")[0, 0], {0: sp.Integer(1)})]
    return out


@pytest.fixture(scope="module")
def boost():
    sc = load_scenario("planar-ucdr")
    d = sc.design
    prog = ControllerProgram("boost", d.model, sc.compiled.target, boost_law, design=d, z_names=("mode",), z0=[0.0],
                             params={"Kv": 3.0 * np.eye(2), "Hth": -66.0}, switches=1)
    ctrl = Controller(prog, sc.bounds, compiled=sc.compiled)
    return sc, ctrl, compile_closed_loop(ctrl)


def test_mode_switch_is_located_and_both_integrators_agree(boost):
    sc, ctrl, loop = boost
    tr = loop.run([4.0, -2.0, 0.0], None, 12.0)
    ref = simulate(ctrl, [4.0, -2.0, 0.0], 12.0, options=SimOptions(backend="scipy", method="DOP853"))
    for run in (tr, ref):
        mode = run.z[:, 0]
        assert set(np.unique(mode)) == {0.0, 1.0} and np.all(np.diff(mode) >= 0)  # one switch, 0 -> 1
        k = int(np.argmax(mode > 0.5))
        assert run.Hd[k - 1] >= -66.0 - 1e-9 and run.Hd[k] < -66.0 + 0.05  # it switched where Hd crossed -66
        assert run.metrics["stop_reason"] == "completed"
    assert np.array_equal(tr.z[:, 0], ref.z[:, 0])  # the same samples on each side of the switch
    assert_routes_agree(tr, ref, loop.run([4.0, -2.0, 0.0], None, 12.0, **TIGHT),
                        simulate(ctrl, [4.0, -2.0, 0.0], 12.0, options=SimOptions(backend="scipy", method="DOP853", **TIGHT)), states)
    plain = compile_closed_loop(IDAPBCController(sc.compiled, sc.bounds)).run([4.0, -2.0, 0.0], None, 12.0)
    k = int(np.argmax(tr.z[:, 0] > 0.5))
    assert np.allclose(tr.q[:k], plain.q[:k], atol=1e-7)  # identical to the plain law before the switch
    assert not np.allclose(tr.q[-1], plain.q[-1], atol=1e-6)  # and not after it


def test_switch_margins_and_jump_from_python(boost):
    _, ctrl, _ = boost
    x = np.r_[4.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    g = ctrl.switch_margins(0.0, x)
    assert g.shape == (1,) and g[0] == pytest.approx(ctrl.storage(x[:3], x[3:6], x[6:]) + 66.0)
    assert ctrl.jump(0.0, x, [1.0])[-1] == 1.0 and ctrl.jump(0.0, x, [0.0])[-1] == 0.0


# ---------------------------------------------------------------- the printer every backend starts from

@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=6, max_size=6), st.floats(0.3, 2.0), st.floats(0.3, 2.0))
def test_printed_python_computes_the_expression(k, a, b):
    """Squares printed as products, floats with every bit: the printed code evaluates to the expression, also
    where a power sits in a denominator (x/y**2 must not become x/y*y)."""
    import math

    from idapbc.numeric._program import Printer

    x, y = sp.symbols("x y", real=True)
    e = (x ** k[0] * y ** k[1] + sp.Rational(k[2], 3) * sp.cos(x) ** k[3] / (x + y) ** k[4]
         + sp.Float(1 / 1.5) * (x - y) ** 2 / y ** k[5])
    text = Printer().doprint(e)
    value = eval(text, {"math": math, "x": a, "y": b})  # noqa: S307  (our own printed code)
    assert value == pytest.approx(float(e.subs({x: a, y: b})), rel=1e-12, abs=1e-12)


def test_legs_run_the_scenarios_law_and_carry_its_state():
    sc = load_scenario("aras-ucdr", ['controller.law="observer"', "controller.A=10.0"])
    legs = sc.config["simulation"]["legs"]
    short = [dict(leg, t_final=3.0) for leg in legs]
    tr = load_scenario("aras-ucdr", ['controller.law="observer"', "controller.A=10.0",
                                     f"simulation.legs={__import__('json').dumps(short)}"]).run()
    assert tr.meta["law"] == "observer" and tr.z_names == ("nu_x", "nu_y", "nu_theta")
    assert len(tr.metrics["legs"]) == len(legs)
    k = int(np.searchsorted(tr.t, 3.0))
    assert np.max(np.abs(tr.z[k + 1] - tr.z[k])) < 0.05 < np.max(np.abs(tr.z))  # no reset of nu at the junction


def test_a_batch_takes_and_keeps_the_controller_state(observer):
    _, loop = observer
    q0 = np.array([[4.0, -2.0, 0.0], [3.5, -3.0, 0.1]])
    x0 = np.concatenate([q0, np.zeros((2, 3)), [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]]], axis=1)
    res = simulate(loop, x0, 2.0, options=SimOptions(keep=2))
    assert res.layout.z_names == ("nu_x", "nu_y", "nu_theta") and res.trajectories.shape == (2, 2, 9)
    assert res.trajectories[1, 0, 6] == pytest.approx(0.2) and res.trajectories[0, 0, 6] == 0.0
    with pytest.raises(Exception, match="x0 has shape"):
        simulate(loop, np.c_[q0, np.zeros((2, 4))], 1.0)


def test_printed_tanh_does_not_overflow():
    import math

    from idapbc.numeric._program import Printer

    x = sp.Symbol("x", real=True)
    text = Printer().doprint(sp.tanh(x))
    for v in (-1e6, -400.0, -1.0, 0.0, 0.3, 400.0, 1e6):
        assert eval(text, {"math": math, "x": v}) == pytest.approx(math.tanh(v), abs=3e-16)  # noqa: S307
