"""The SciPy reference and the native loop agree on the realism options (issue 5 item 2).

Zero-order hold with seeded noise, leaving a box, a slack cable and a
non-finite state: same stop reason, same stop time, same final state, on the
catalog scenario planar-ucdr (through ``load_scenario(...).controller`` and
``.native``); bad options give the same errors in both routes.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import TIGHT, cross_route_bound, rounding_bound
from idapbc.errors import SimulationError
from idapbc.scenarios import load_scenario
from idapbc.sim import STATUS, SimOptions, simulate
from idapbc.sim._realism import STOP_REASONS, realism_problems

BOX = [[3.5, 5.0], [-5.0, 0.0], [-1.0, 1.0]]  # planar-ucdr goes from x = 4 to x* = 3: it leaves x >= 3.5


@pytest.fixture(scope="module")
def planar():
    return load_scenario("planar-ucdr")


@pytest.fixture(scope="module")
def tight():
    """planar-ucdr with a lower bound on cable 1 that the unsaturated law crosses at t ~ 0.043 s."""
    return load_scenario("planar-ucdr", ["bounds.lower=[14.3,1.0]"])


def both(sc, t_final, method="DOP853", **opts):
    q0 = sc.config["simulation"]["q0"]
    native = sc.native.run(q0, None, t_final, **opts)
    ref = simulate(sc.controller, q0, t_final, options=SimOptions(backend="scipy", method=method, **opts))
    return native, ref


def assert_agree(native, ref, reason, tight):
    """Same stop reason; stop time, final state and recorded inputs within the two runs' global errors, each against
    its own route at TIGHT (``tight``: the pair from ``both(..., **TIGHT)``), plus the rounding of the tight runs
    (tests/_helpers.py: the tolerances of cross-path comparisons); the output grid to the rounding of one time."""
    a, b = tight
    assert native.metrics["stop_reason"] == reason and ref.metrics["stop_reason"] == reason
    assert a.metrics["stop_reason"] == reason and b.metrics["stop_reason"] == reason
    n = a.stats["rhs_evaluations"] + b.stats["rhs_evaluations"]
    k = min(len(native.t), len(ref.t), len(a.t), len(b.t))
    for f in (lambda r: r.t[-1:], lambda r: np.r_[r.q[-1], r.p[-1]], lambda r: r.u[:k]):
        bound = cross_route_bound(np.max(np.abs(f(native) - f(a))), np.max(np.abs(f(ref) - f(b))), n,
                                  np.max(np.abs(f(b))))
        assert np.max(np.abs(f(native) - f(ref))) <= bound, (np.max(np.abs(f(native) - f(ref))), bound)
    k = min(len(native.t), len(ref.t))  # the same output grid before the stop
    assert np.max(np.abs(native.t[:k - 1] - ref.t[:k - 1]), initial=0.0) <= rounding_bound(1, native.t[-1])


def test_stop_reasons_are_the_native_status_codes():
    assert STOP_REASONS == STATUS


def test_zero_order_hold_with_noise_agrees(planar):
    opts = dict(control_rate=50.0, noise=1e-3, seed=3)
    native, ref = both(planar, 3.0, **opts)
    assert_agree(native, ref, "completed", both(planar, 3.0, **opts, **TIGHT))
    clean = simulate(planar.controller, planar.config["simulation"]["q0"], 3.0, options=SimOptions(backend="scipy", control_rate=50.0))
    held = simulate(planar.controller, planar.config["simulation"]["q0"], 3.0, options=SimOptions(backend="scipy"))
    # the noise and the hold both matter at this tolerance, so the agreement above is not trivial
    assert np.max(np.abs(clean.q[-1] - ref.q[-1])) > 1e-5 and np.max(np.abs(held.q[-1] - clean.q[-1])) > 1e-5
    # the held input is piecewise constant on the 20 ms grid
    u = ref.u[(ref.t > 0.0) & (ref.t <= 0.02)]
    assert np.all(u == u[0]) and ref.meta["control_rate"] == 50.0
    other = simulate(planar.controller, planar.config["simulation"]["q0"], 1.0, options=SimOptions(backend="scipy", control_rate=50.0, noise=1e-3, seed=4))
    assert not np.allclose(other.q[-1], ref.q[ref.t <= 1.0][-1], atol=1e-9, rtol=0)  # another seed, other noise


@pytest.mark.parametrize("opts", [{}, {"control_rate": 20.0, "noise": 0.01, "seed": 1}], ids=["continuous", "zoh-noise"])
def test_box_exit_agrees(planar, opts):
    native, ref = both(planar, 3.0, box=BOX, **opts)
    assert_agree(native, ref, "left_box", both(planar, 3.0, box=BOX, **opts, **TIGHT))
    assert ref.q[-1, 0] == pytest.approx(3.5, abs=1e-9)  # stopped on the face of the box
    assert 0.7 < ref.t[-1] < 0.8


def test_slack_cable_stop_agrees(tight):
    native, ref = both(tight, 3.0, saturate=False)
    assert_agree(native, ref, "cable_slack", both(tight, 3.0, saturate=False, **TIGHT))
    assert ref.u[-1, 0] == pytest.approx(14.3, abs=1e-6)  # located where tension 1 reaches its lower bound
    assert 0.04 < ref.t[-1] < 0.05
    # with a hold the (constant) held tension is checked at the sample instants: the stop is on the grid
    hold = dict(saturate=False, control_rate=100.0, noise=1e-3, seed=5)
    native, ref = both(tight, 3.0, **hold)
    assert_agree(native, ref, "cable_slack", both(tight, 3.0, **hold, **TIGHT))
    assert ref.t[-1] == pytest.approx(0.05, abs=1e-12)
    # saturated, the same bounds are enforced and the run completes
    sat = simulate(tight.controller, tight.config["simulation"]["q0"], 1.0, options=SimOptions(backend="scipy"))
    assert sat.metrics["stop_reason"] == "completed" and sat.u[:, 0].min() >= 14.3 - 1e-12


def test_non_finite_state_stops_both():
    sc = load_scenario("planar-ucdr", ['disturbance.matched=["sqrt(1 - t)", "0"]'])  # NaN for t > 1
    q0 = sc.config["simulation"]["q0"]
    native = sc.native.run(q0, None, 2.0, method="dopri5")
    ref = simulate(sc.controller, q0, 2.0, matched=sc.disturbances[0], options=SimOptions(backend="scipy", method="RK45"))
    tight = (sc.native.run(q0, None, 2.0, method="dopri5", **TIGHT),
             simulate(sc.controller, q0, 2.0, matched=sc.disturbances[0], options=SimOptions(backend="scipy", method="RK45", **TIGHT)))
    # RK45 takes the native loop's steps: both keep the samples up to the last good step, then that step
    assert_agree(native, ref, "non_finite", tight)
    assert 0.99 < ref.t[-1] < 1.0 and ref.t[-2] == pytest.approx(0.99) and np.all(np.isfinite(ref.q))


BAD = [
    ({"control_rate": -5.0}, "control_rate must be a positive number of samples per second, got -5.0"),
    ({"noise": 0.01}, "measurement noise needs sampled-data control: set control_rate (samples per second)"),
    ({"box": [[0.0, 1.0], [0.0, 1.0]]}, "box must be 3 pairs [low, high] with low < high"),
    ({"box": [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]}, "box must be 3 pairs [low, high] with low < high"),
    ({"noise": [0.1, 0.1]}, "noise (one standard deviation per q and p entry) has 2 entries, expected 1 or 6"),
    ({"noise": -0.1, "control_rate": 10.0}, "noise standard deviations must be >= 0"),
]


@pytest.mark.parametrize(("opts", "message"), BAD)
def test_bad_options_same_errors(planar, opts, message):
    q0 = planar.config["simulation"]["q0"]
    with pytest.raises(SimulationError) as native:
        planar.native.run(q0, None, 1.0, **opts)
    with pytest.raises(SimulationError) as ref:
        simulate(planar.controller, q0, 1.0, options=SimOptions(backend="scipy", **opts))
    assert native.value.problems == ref.value.problems
    assert any(p.startswith(message) for p in ref.value.problems)


def test_all_problems_at_once(planar):
    _, problems = realism_problems(planar.model, [1.0, 1.0], 1.0, -1.0, [0.1], -2, [[0, 1]], True)
    assert len(problems) == 4  # rate, noise length, box, seed
    with pytest.raises(SimulationError, match="cannot simulate"):
        simulate(planar.controller, [4.0, -2.0, 0.0], 1.0, options=SimOptions(backend="scipy", control_rate=0.0, box="x", rtol=-1.0))


def test_scenario_scipy_route_passes_the_options():
    sets = ["simulation.t_final=2", "simulation.control_rate=50", "simulation.noise=0.001", "simulation.seed=3",
            f"simulation.box={BOX}"]
    ref = load_scenario("planar-ucdr", sets + ["simulation.integrator=scipy"]).run()
    native = load_scenario("planar-ucdr", sets + ["simulation.integrator=numba"]).run()
    assert ref.stats["integrator"] == "scipy-DOP853" and native.stats["integrator"] == "numba-dop853"
    tight = [f"simulation.rtol={TIGHT['rtol']}", f"simulation.atol={TIGHT['atol']}"]
    assert_agree(native, ref, "left_box", [load_scenario("planar-ucdr", sets + tight + [f"simulation.integrator={i}"]).run()
                                           for i in ("numba", "scipy")])


@settings(max_examples=8)
@given(rate=st.floats(5.0, 200.0), sigma=st.sampled_from([0.0, 1e-3, 2e-2]), seed=st.integers(0, 2**31),
       t_final=st.floats(0.05, 0.6))
def test_property_zoh_runs_agree(planar, rate, sigma, seed, t_final):
    """Any rate (sample instants off the output grid too), noise level, seed and horizon: the same run."""
    opts = dict(control_rate=rate, noise=sigma or None, seed=seed, samples=31)
    native, ref = both(planar, t_final, **opts)
    assert_agree(native, ref, "completed", both(planar, t_final, **opts, **TIGHT))
    assert np.array_equal(native.t, ref.t)


@pytest.mark.parametrize("force", ["1/(1-t)", "tan(1.5707963267948966*t)"])
def test_step_size_below_float_spacing_stops_both_routes(force):
    """A force that blows up at t = 1: both integrators stop with step_too_small at the last accepted step."""
    sets = [f'disturbance.unmatched=["{force}","0","0"]', "simulation.t_final=2", 'simulation.method="RK45"']
    native = load_scenario("planar-ucdr", sets).run()
    ref = load_scenario("planar-ucdr", [*sets, 'simulation.integrator="scipy"']).run()
    assert native.metrics["stop_reason"] == ref.metrics["stop_reason"] == "step_too_small"
    assert 1 - 1e-12 < native.t[-1] < 1.0 and abs(native.t[-1] - ref.t[-1]) < 1e-13
    assert np.max(np.abs(native.q[-1] - ref.q[-1])) < 1e-9
