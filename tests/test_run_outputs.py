"""A run pays for what it returns (issue 15): outputs on first read, metrics from the kernel, one options value."""

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _helpers import TIGHT, assert_routes_agree, rounding_bound, run_scale, states
from idapbc.scenarios import load_scenario
from idapbc.sim import STOP_REASONS, SimOptions, StopReason, Trajectory, simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def planar():
    sc = load_scenario("planar-ucdr", ["simulation.t_final=6"])
    return sc, sc.native


def test_outputs_are_computed_on_first_read_and_equal_the_eager_ones(planar):
    sc, loop = planar
    lazy = loop.run([4.0, -2.0, 0.0], None, 6.0)
    assert lazy.deferred == ("u", "u_unsat", "Hd", "lengths", "monitors")
    copy = lazy.replace(meta={"x": 1})
    assert copy.deferred == lazy.deferred  # replace does not compute them
    # the law at each sample, one point at a time (the compiled law's own entry point)
    for k in (0, 150, len(lazy.t) - 1):
        uu, u, hd = loop.law(lazy.q[k], lazy.p[k])
        assert np.array_equal(lazy.u[k], u) and np.array_equal(lazy.u_unsat[k], uu) and lazy.Hd[k] == hd
    assert lazy.deferred == () and copy.deferred != ()
    assert np.array_equal(copy.u, lazy.u) and np.array_equal(copy.lengths, lazy.lengths)
    assert lazy.lengths.shape == (len(lazy.t), 2) and lazy.metrics["final_lengths"] == lazy.lengths[-1].tolist()
    # a zero-order hold depends on the history: its outputs are stored by the kernel at once
    held = loop.run([4.0, -2.0, 0.0], None, 1.0, control_rate=20.0)
    assert held.deferred == ()
    ref = simulate(sc.controller, [4.0, -2.0, 0.0], 1.0, options=SimOptions(backend="scipy", control_rate=20.0, method="DOP853"))
    assert_routes_agree(held, ref, loop.run([4.0, -2.0, 0.0], None, 1.0, control_rate=20.0, **TIGHT),
                        simulate(sc.controller, [4.0, -2.0, 0.0], 1.0, options=SimOptions(backend="scipy", control_rate=20.0, method="DOP853", **TIGHT)),
                        lambda r: r.u)  # tests/_helpers.py: the tolerances of cross-path comparisons


def test_a_lazy_trajectory_saves_pickles_and_compares(planar, tmp_path):
    _, loop = planar
    tr = loop.run([4.0, -2.0, 0.0], None, 2.0)
    back = pickle.loads(pickle.dumps(tr))  # the outputs function stays in its process: computed first
    assert back.deferred == () and np.array_equal(back.u, tr.u)
    tr2 = loop.run([4.0, -2.0, 0.0], None, 2.0)
    path = tr2.save(tmp_path / "run.npz")
    loaded = Trajectory.load(path)
    assert loaded.equals(tr2) and loaded.stats["integrator"] == "numba-dop853"
    with pytest.raises(ValueError, match="LAZY"):
        Trajectory(t=[0.0], q=[[0.0]], p=[[0.0]], u=Trajectory.LAZY, u_unsat=[[0.0]], Hd=[0.0], lengths=np.zeros((1, 0)),
                   target=[0.0], coordinate_names=("x",), input_names=("u",))


def test_run_metrics_come_from_the_kernel_and_equal_the_batch(planar):
    """Single runs and batches accumulate the same metrics over the same accepted steps; the final error and the
    settling time are taken on the samples, and input extremes per input."""
    _, loop = planar
    q0 = np.array([[4.0, -2.0, 0.0], [4.2, -2.3, 0.05]])
    res = simulate(loop, q0, 6.0, options=SimOptions(samples=601))
    for i in range(2):
        one = loop.run(q0[i], None, 6.0, samples=601)
        m = res.metrics
        assert m["min_input"][i] == min(one.metrics["min_input"]) and m["max_input"][i] == max(one.metrics["max_input"])
        assert m["max_abs_input"][i] == one.metrics["max_abs_input"] and m["Hd_final"][i] == one.metrics["Hd_final"]
        assert m["Hd_max_increase"][i] == one.metrics["Hd_max_increase"]
        assert one.metrics["final_error"] == pytest.approx(float(np.linalg.norm(one.q[-1] - one.target)), abs=0)
        # the extremes over the steps bracket those over the samples to the resolution of the steps
        assert np.allclose(one.metrics["min_input"], one.u.min(axis=0), atol=0.05)
        assert np.allclose(one.metrics["max_input"], one.u.max(axis=0), atol=0.05)
        err = np.linalg.norm(one.q - one.target, axis=1)
        last_out = np.nonzero(err > 0.02 * err[0])[0][-1]
        assert one.metrics["settling_time"] == one.t[last_out + 1]


def test_one_options_value_runs_every_route(planar):
    sc, loop = planar
    opts = SimOptions(samples=201, method="RK45")
    assert opts.native() == "dopri5" and SimOptions().native() == "dop853" and opts.replace(native_method="dop853").native() == "dop853"
    a = simulate(loop, [4.0, -2.0, 0.0], 2.0, options=opts)
    b = loop.run([4.0, -2.0, 0.0], None, 2.0, samples=201, method="dopri5")
    assert np.array_equal(a.q, b.q) and a.stats["integrator"] == "numba-dopri5"
    ref = simulate(sc.controller, [4.0, -2.0, 0.0], 2.0, options=opts.replace(backend="scipy"))
    n = ref.stats["rhs_evaluations"]  # SciPy's steps: rounding apart (tests/_helpers.py)
    assert ref.stats["integrator"] == "scipy-RK45" and a.stats["rhs_evaluations"] == n
    assert np.max(np.abs(ref.q - a.q)) <= rounding_bound(n, run_scale(ref))
    res = simulate(loop, np.array([[4.0, -2.0, 0.0]]), 2.0, options=opts)
    assert res.metrics["final_error"][0] == pytest.approx(a.metrics["final_error"], abs=1e-12)
    with pytest.raises(TypeError, match="options= or the keyword arguments"):
        loop.run([4.0, -2.0, 0.0], None, 2.0, rtol=1e-6, options=opts)
    assert SimOptions(noise=[0.1, 0.2]).noise == (0.1, 0.2)  # frozen: hashable
    hash(SimOptions(box=[[0, 1], [0, 1]]))
    table = {"t_final": 3.0, "q0": [1, 2, 3], "native_method": "dopri5", "control_rate": 10.0, "integrator": "scipy"}
    assert SimOptions.from_table(table) == SimOptions(native_method="dopri5", control_rate=10.0, backend="scipy")
    assert sc.sim_options == SimOptions(method="DOP853", rtol=1e-8, atol=1e-10)


def test_stop_reasons_are_an_enumeration_with_messages():
    assert [r.label for r in StopReason] == list(STOP_REASONS.values())
    assert StopReason.of("cable_slack") is StopReason.CABLE_SLACK is StopReason.of(2)
    assert all(len(r.message) > 20 for r in StopReason)
    with pytest.raises(ValueError, match="unknown stop reason"):
        StopReason.of("exploded")


def test_bench_run_quick_prints_the_ratios():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_run.py"), "--quick"], capture_output=True,
                         text=True, timeout=600, check=True)
    rep = json.loads(out.stdout)
    assert rep["idapbc"]["run_s_median"] > 0 and rep["ratio_lsoda_over_run"] > 1
    assert rep["scipy_lsoda_lambdify_cse"]["final_state_difference"] < 1e-5  # the same closed loop


def test_deferred_monitors_are_computed_on_first_read():
    sc = load_scenario("planar-ucdr-observer", ["simulation.t_final=2"])
    tr = sc.native.run([4.0, -2.0, 0.0], None, 2.0)
    assert "monitors" in tr.deferred and tr.monitor("nu_norm").shape == tr.t.shape
    assert tr.monitors.shape == (len(tr.t), len(tr.monitor_names)) and tr.deferred == ()


def test_switch_inside_a_step_is_found_by_both_integrators(capsys):
    """vtol-two-phase: the switch margin is negative only on [3.4426, ~3.465] s, shorter than a DOP853 step; the
    margins are also probed inside each step, so the native DOP853 and SciPy's switch at the same time."""
    from idapbc.cli import main

    sc = load_scenario("vtol-two-phase", ["simulation.t_final=8.0", "simulation.samples=801"])
    nat = sc.native.run([20.0, -15.0, 1.3], [0.0, 0.0, 0.0], 8.0, method="dop853", rtol=1e-9, atol=1e-11, samples=801)
    ref = simulate(sc.controller, np.r_[[20.0, -15.0, 1.3], [0.0, 0.0, 0.0]], 8.0, options=SimOptions(backend="scipy", method="DOP853", rtol=1e-9, atol=1e-11, samples=801))
    assert nat.monitor("t_switch")[-1] == pytest.approx(3.44258814, abs=1e-6)
    # each route's global error against itself at TIGHT, plus rounding (tests/_helpers.py), also for the switch time
    assert_routes_agree(nat, ref, sc.native.run([20.0, -15.0, 1.3], [0.0, 0.0, 0.0], 8.0, method="dop853", samples=801,
                                                **TIGHT),
                        simulate(sc.controller, np.r_[[20.0, -15.0, 1.3], [0.0, 0.0, 0.0]], 8.0, options=SimOptions(backend="scipy", method="DOP853", samples=801, **TIGHT)),
                        lambda r: r.monitor("t_switch")[-1:], states)
    # the text summary prints list-valued limits and the measured values
    assert main(["run", "vtol-two-phase", "--set", "simulation.t_final=8"]) in (0, 1)
    out = capsys.readouterr().out
    assert "expected input_min [-0.19, -10]:" in out and "expected monitor_max.t_switch 10: ok (measured 3.44259)" in out


def test_sweep_and_roa_refuse_a_scenario_with_legs(tmp_path, capsys):
    from idapbc.cli import main

    path = tmp_path / "legs.toml"
    text = (ROOT / "src" / "idapbc" / "scenarios" / "data" / "planar-ucdr.toml").read_text()
    path.write_text(text.replace("t_final = 20.0", 'legs = [{ t_final = 5.0, target = [3.0, -3.5, "null"] }]'))
    assert main(["sweep", str(path), "--vary", "plant.params.m=2.0:2.2:2"]) == 2
    assert main(["roa", str(path), "--grid", "x=3:5:3", "--grid", "y=-3:-2:3"]) == 2
    assert "simulation.legs is not supported" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["maglev", "mems-switch", "food-chain"])
def test_sweep_and_roa_refuse_a_port_hamiltonian_scenario_with_the_reason(name, capsys):
    from idapbc.cli import main

    assert main(["sweep", name, "--sample", "simulation.q0[0]=normal(0,0.01)", "--samples", "4", "--no-progress"]) == 2
    assert main(["roa", name, "--grid", "x=0:1:3"]) == 2
    err = capsys.readouterr().err
    assert err.count("port-Hamiltonian scenario: simulate it with idapbc run") == 2 and "internal error" not in err
