"""Issue 23, "messages that are wrong or missing": each input gets one line naming the problem and the fix, and its exit status.

Exit statuses: 0 done and every expectation met, 1 ran but an expectation failed or stopped early, 2 bad input.
"""

import json

import pytest

from idapbc.cli import main


def _run(capsys, argv, status=2):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == status, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    return out, err


@pytest.mark.parametrize(("argv", "needle"), [
    (["run", "cart-pole", "--json", "--bogus"], "unrecognized arguments: --bogus"),
    (["export", "cart-pole", "--lang", "f", "--out", "x", "--json"], "invalid choice: 'f'"),
    (["run", "--json"], "required: scenario"),
    (["sweep", "cart-pole", "--samples", "x", "--json"], "--samples: invalid int value: 'x'"),
])
def test_json_on_argparse_errors(capsys, argv, needle):
    out, err = _run(capsys, argv)
    doc = json.loads(out)
    assert doc["kind"] == "UsageError" and needle in doc["error"] and "--help" in doc["error"]
    assert needle in err  # argparse's own usage and message still go to stderr


def test_argparse_error_without_json_leaves_stdout_empty(capsys):
    out, _ = _run(capsys, ["run", "cart-pole", "--bogus"])
    assert out == ""


def test_t_final_overflow_is_a_limit_error(capsys):
    from idapbc.errors import ScenarioError
    from idapbc.scenarios import load_scenario

    _, err = _run(capsys, ["run", "cart-pole", "--set", "simulation.t_final=1e308"])
    assert "simulation.t_final: 1e+308 s is longer than the 1e+09 s limit" in err and "internal error" not in err
    with pytest.raises(ScenarioError, match="1e\\+09 s limit"):
        load_scenario("cart-pole", ["simulation.t_final=1e308"]).run()


def test_crossed_bounds_say_lower_above_upper(capsys):
    _, err = _run(capsys, ["run", "planar-point-3", "--set", "bounds.lower=[50,50,50]", "--set", "bounds.upper=[10,10,10]"])
    assert "bounds.lower > bounds.upper for T1 (50 > 10), T2 (50 > 10), T3 (50 > 10)" in err
    assert "statically feasible workspace" not in err and len(err.strip().splitlines()) == 1


def test_crossed_bounds_in_the_certificate():
    from idapbc.design import certify
    from idapbc.scenarios import load_scenario

    cert = certify(load_scenario("planar-point-3").design, tension_bounds=([50, 50, 50], [10, 10, 10]), raise_on_failure=False)
    (bad,) = [c for c in cert.checks if not c.ok]
    assert "the tension bounds are crossed, lower > upper" in bad.detail


@pytest.mark.parametrize("value", ["[nan,-2,0]", "[NaN,-2,0]", "[0,-inf,0]"])
def test_nan_in_a_vector_is_named(capsys, value):
    _, err = _run(capsys, ["run", "planar-point-3", "--set", f"simulation.q0={value}"])
    assert "is not a finite number (NaN and infinities are not allowed)" in err and "expected a list of numbers" not in err


def test_animate_frames_limit_and_gif_suffix(capsys, tmp_path):
    out, err = _run(capsys, ["animate", "cart-pole", "--out", str(tmp_path / "a.gif"), "--frames", "100000"])
    assert "100000 frames is more than the 1000 allowed" in err
    _, err = _run(capsys, ["animate", "cart-pole", "--out", str(tmp_path / "a.txt")])
    assert "animate writes a GIF; give a file name ending in .gif, e.g. --out a.gif" in err
    assert not (tmp_path / "a.txt").exists() and not (tmp_path / "a.gif").exists()


def test_animate_api_requires_gif(tmp_path):
    from idapbc.sim import Trajectory
    from idapbc.viz import animate

    with pytest.raises(ValueError, match="should end in .gif"):
        animate(Trajectory.__new__(Trajectory), tmp_path / "a.txt")


def test_errata_unknown_figure_and_no_match(capsys):
    _, err = _run(capsys, ["errata", "--figure", "9.9"])
    assert "errata --figure 9.9: the thesis has no such figure" in err and "7.30" in err
    out, _ = _run(capsys, ["errata", "--status", "unverified", "--figure", "7.9"], status=0)
    assert out.startswith("no errata match status unverified and Fig. 7.9")
    out, _ = _run(capsys, ["errata", "--figure", "7.27", "--json"], status=0)  # a figure no erratum names
    assert json.loads(out) == []
    out, _ = _run(capsys, ["errata", "--figure", "Fig. 7.9"], status=0)
    assert "eq-4.14" in out or "confirmed" in out


def test_sweep_workers_zero(capsys):
    from idapbc.errors import ScenarioError
    from idapbc.scenarios import sweep

    _, err = _run(capsys, ["sweep", "cart-pole", "--workers", "0", "--samples", "2"])
    assert "expected at least 1 worker process, got 0; omit --workers to run in this process" in err
    with pytest.raises(ScenarioError, match="expected at least 1 worker process"):
        sweep("cart-pole", workers=0)


def test_failed_command_leaves_no_empty_out_folder(capsys, tmp_path):
    _run(capsys, ["run", "no-such-scenario", "--out", str(tmp_path / "new" / "deeper")])
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "mine").mkdir()  # a folder that was there before stays
    _run(capsys, ["run", "no-such-scenario", "--out", str(tmp_path / "mine")])
    assert (tmp_path / "mine").is_dir()


def test_load_scenario_with_a_string_override():
    from idapbc.errors import ScenarioError
    from idapbc.scenarios import load_scenario

    with pytest.raises(ScenarioError, match=r"got the string 'a=b'; write \['a=b'\]"):
        load_scenario("cart-pole", "a=b")


def test_a_batch_of_the_wrong_width_is_one_x0_problem():
    import numpy as np

    from idapbc.errors import SimulationError
    from idapbc.scenarios import load_scenario
    from idapbc.sim import simulate

    loop = load_scenario("cart-pole").native
    with pytest.raises(SimulationError) as info:
        simulate(loop, np.zeros((3, 3)), 1.0)
    assert [p.split(" has")[0] for p in info.value.problems] == ["x0"]


def test_workspace_on_a_non_cable_model_says_why_and_what(capsys, tmp_path):
    _, err = _run(capsys, ["workspace", "cart-pole", "--out", str(tmp_path / "ws")])
    assert "cart-pole has 2 coordinates ['q1', 'q2'] and 1 (n - m) of them, ['q2'], are solved" in err
    assert "such as a cable robot (planar-ucdr, spatial-ucdr)" in err
    _, err = _run(capsys, ["workspace", "planar-ucdr", "--axes", "x,theta", "--out", str(tmp_path / "ws")])
    assert "overlap; choose two axes among ['x', 'y'] (e.g. --axes x,y)" in err
    assert not (tmp_path / "ws").exists()


def test_roa_without_grid_suggests_the_scenarios_coordinates(capsys):
    _, err = _run(capsys, ["roa", "acrobot"])
    assert "--grid needs at least one coordinate of acrobot ['q1', 'q2'], e.g. --grid q1=" in err and "x=" not in err


def test_roa_1d_grid_writes_a_picture(capsys, tmp_path):
    _run(capsys, ["roa", "planar-ucdr", "--grid", "x=3.5:4.5:3", "--set", "simulation.t_final=5", "--out", str(tmp_path),
                  "--format", "csv"], status=0)
    assert (tmp_path / "roa.png").stat().st_size > 1000


def test_ctrl_c_during_a_sweep_says_rerun_resumes_and_it_does(capsys, monkeypatch, tmp_path):
    import idapbc.scenarios._sweep as sw

    real = sw.atomic_write_bytes

    def write_then_interrupt(path, fill):  # Ctrl-C right after the first chunk is on disk
        real(path, fill)
        if path.parent.name == "chunks":
            raise KeyboardInterrupt

    argv = ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3.5:4.5:12", "--chunk-size", "4", "--set",
            "simulation.t_final=2", "--out", str(tmp_path / "sw"), "--format", "csv", "--no-progress", "--json"]
    monkeypatch.setattr(sw, "atomic_write_bytes", write_then_interrupt)
    out, err = _run(capsys, argv, status=130)
    assert err == f"idapbc: interrupted; 1 finished chunk kept in {tmp_path / 'sw'}: rerun the same command (same --out) to resume from them\n"
    assert json.loads(out)["kind"] == "KeyboardInterrupt"
    monkeypatch.setattr(sw, "atomic_write_bytes", real)
    out, _ = _run(capsys, argv, status=0)
    summary = json.loads(out)
    assert summary["resumed_chunks"] == 1 and summary["chunks"] == 3 and summary["runs"] == 12


def test_target_off_the_workspace_names_the_tensions_first(capsys):
    _, err = _run(capsys, ["run", "planar-point-3", "--set", "design.target=[1.0,2.0]"])
    lines = err.strip().splitlines()
    assert lines[1].startswith("  - static_tensions_feasible failed") and "outside the statically feasible workspace" in lines[1]
    assert lines[2].startswith("  - hess_Vd_positive_definite failed") and lines[2].endswith(
        "(fix static_tensions_feasible first: it can cause this)")


def test_export_a_scenario_with_legs_exports_one_leg(capsys, tmp_path):
    out, _ = _run(capsys, ["export", "aras-ucdr", "--lang", "c", "--out", str(tmp_path / "l0")], status=0)
    assert "the controller of leg 0 of 2 (--leg N for another)" in out
    out, _ = _run(capsys, ["export", "aras-ucdr", "--lang", "c", "--out", str(tmp_path / "l1"), "--leg", "1", "--json"], status=0)
    assert json.loads(out)["leg"] == 1
    assert (tmp_path / "l0" / "idapbc_law.c").read_text() != (tmp_path / "l1" / "idapbc_law.c").read_text()
    _, err = _run(capsys, ["export", "aras-ucdr", "--lang", "c", "--out", str(tmp_path / "l9"), "--leg", "9"])
    assert "--leg 9: scenario 'aras-ucdr' has 2 legs, numbered 0 to 1" in err
    _, err = _run(capsys, ["export", "cart-pole", "--lang", "c", "--out", str(tmp_path / "cp"), "--leg", "0"])
    assert "has no simulation.legs; drop --leg" in err


def test_proposition1_failure_comes_before_the_gain_hint():
    import dataclasses

    from idapbc.design import Check
    from idapbc.errors import CertificateError
    from idapbc.scenarios import load_scenario

    cert = load_scenario("cart-pole").certificate
    bad = dataclasses.replace(cert, checks=[
        Check("hess_Vd_positive_definite", False, -1.0, "exact", "Vd has no strict minimum at q*; increase the gains k or change Vd"),
        Check("proposition1 (4.26)", False, -1.0, "interval", "Proposition 1 (4.26) fails: ... change Md")])
    with pytest.raises(CertificateError) as info:
        bad.raise_for_failure()
    first, second = info.value.problems
    assert first.startswith("proposition1 (4.26) failed") and second.endswith("(fix proposition1 (4.26) first: it can cause this)")
