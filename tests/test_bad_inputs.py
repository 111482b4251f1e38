"""Issue 14: every input of the issue is answered with one line and an honest exit status, never a traceback or a hang.

Exit statuses: 0 completed and every expectation met, 1 the run stopped early or an expectation failed,
2 bad input or a rejected design, 130 Ctrl-C.  ``--json`` prints JSON in every case (strict: no NaN/Infinity).
"""

import json
import os
import stat

import pytest

from idapbc.cli import main

SYSTEM = """
[system]
coordinates = ["q1", "q2"]
parameters = { m = 1.0, l = 0.5, g = 9.81 }
M = [["m*l**2 + 1", "m*l*cos(q2)"], ["m*l*cos(q2)", "m*l**2"]]
V = "{V}"
G = [["1"], ["0"]]
"""

POINT2 = """
[robot]
kind = "planar-point"
mass = 1.0
gravity = [0.0, -9.81]
[[cable]]
anchor = [0.0, 0.0]
[[cable]]
anchor = [2.0, 0.0]
"""

POINT2_SCENARIO = """
[model]
file = "point2.toml"
[design]
method = "theorem1"
target = [1.0, -1.0]
gains = { k = 5.0 }
Kv = 3.0
[bounds]
lower = 1.0
upper = 200.0
[simulation]
q0 = [1.2, -1.3]
t_final = 20.0
"""


def _strict_json(text):
    def reject(c):
        raise AssertionError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=reject)


def _error(capsys, argv, status=2):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == status, err
    assert "Traceback" not in err and "Traceback" not in out
    return out, err


def _system(tmp_path, V):
    f = tmp_path / "sys.toml"
    f.write_text(SYSTEM.replace("{V}", V))
    return str(f)


# ---------------------------------------------------------------------------------------------- files

def test_binary_file(capsys, tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(bytes(range(256)) * 8)
    _, err = _error(capsys, ["run", str(f)])
    assert "is a binary file" in err


def test_not_utf8_file(capsys, tmp_path):
    f = tmp_path / "latin.toml"
    f.write_bytes("[scenario]\nname = 'caf\xe9'\n".encode("latin-1"))
    _, err = _error(capsys, ["run", str(f)])
    assert "is not UTF-8 text" in err


def test_deeply_nested_toml(capsys, tmp_path):
    f = tmp_path / "deep.toml"
    f.write_text('[model]\nname = "planar-ucdr"\n[design]\ntarget = ' + "[" * 100_000 + "]" * 100_000 + "\n")
    _, err = _error(capsys, ["run", str(f)])
    assert "nested more than 32 deep" in err


def test_deeply_nested_set_value(capsys):
    out, err = _error(capsys, ["run", "planar-ucdr", "--json", "--set", "design.target=" + "[" * 50_000 + "]" * 50_000])
    assert "nested more than 32 levels" in err
    assert _strict_json(out)["kind"] == "ScenarioError"


# ---------------------------------------------------------------------------------------------- formulas

@pytest.mark.parametrize(("V", "message"), [
    ("+".join(["q1*q2"] * 200_000), "more than the 20,000 allowed"),
    ("-" * 100_000 + "q1", "more than the 20,000 allowed"),
    ("-" * 150 + "q1", "more than the 100 allowed"),
    ("9**9**9**9", "more than the 1000 allowed"),
    ("q1**(10**10**10)", "digits, more than the 1000 allowed"),
    ("q1**5000", "larger in magnitude than the 1000 allowed"),
    ("1/0", "not finite"),
])
def test_formula_budgets(capsys, tmp_path, V, message):
    _, err = _error(capsys, ["design", _system(tmp_path, V), "--set", "design.target=[0,0]", "--set", "design.Vd=q1**2"])
    assert message in err and "system.V" in err


def test_formula_budgets_in_set_values(capsys):
    _, err = _error(capsys, ["run", "planar-ucdr", "--set", 'disturbance.matched=["t**(10**10**10)", "0"]'])
    assert "disturbance.matched[0]" in err and "digits, more than the 1000 allowed" in err


# ---------------------------------------------------------------------------------------------- sizes

def test_huge_horizon_is_refused_before_allocating(capsys):
    out, err = _error(capsys, ["run", "planar-ucdr", "--json", "--set", "simulation.t_final=1e9"])
    rep = _strict_json(out)
    assert rep["kind"] == "ResourceError" and "100,000,000,001 trajectory samples" in rep["error"]
    assert "shorten simulation.t_final" in err


def test_huge_sweep_grid_is_refused(capsys):
    _, err = _error(capsys, ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3:5:1000000000"])
    assert "more than the 10,000,000 runs allowed" in err
    _, err = _error(capsys, ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3:5:5000",
                             "--vary", "simulation.q0[1]=-3:-2:5000"])
    assert "25,000,000 runs" in err


@pytest.mark.parametrize(("args", "message"), [
    (["--resolution", "0"], "--resolution 0: expected 2 to 1000"),
    (["--resolution", "100000"], "--resolution 100000: expected 2 to 1000"),
    (["--lower", "10", "--upper", "1"], "--upper 1 must be above --lower 10"),
    (["--lower", "-1"], "a cable can only pull"),
])
def test_workspace_requests(capsys, tmp_path, args, message):
    _, err = _error(capsys, ["workspace", "planar-ucdr", "--out", str(tmp_path / "ws"), *args])
    assert message in err


# ---------------------------------------------------------------------------------------------- physics

def test_target_at_an_anchor(capfd, tmp_path):
    (tmp_path / "point2.toml").write_text(POINT2)
    sc = tmp_path / "sc.toml"
    sc.write_text(POINT2_SCENARIO)
    assert main(["run", str(sc), "--set", "design.target=[0.0,0.0]"]) == 2
    out, err = capfd.readouterr()  # file-descriptor capture: LAPACK's own prints would show here
    assert "G is not defined at the target" in err and "at an anchor" in err
    assert "DLASCL" not in out + err and "Traceback" not in err


def test_target_outside_the_anchors_span_is_not_certified(capsys, tmp_path):
    (tmp_path / "point2.toml").write_text(POINT2)
    sc = tmp_path / "sc.toml"
    sc.write_text(POINT2_SCENARIO)
    _, err = _error(capsys, ["run", str(sc), "--set", "design.target=[3.0,-1.0]"])
    # at (3, -1) cable 1 (anchor (0,0)) would push: G u = grad V gives T1 = -15.511 (exact statics, below)
    assert "static_tensions_feasible" in err and "cable 1 (T1) would have to push: tension -15.511" in err
    assert "short of the lower bound 1 by 16.511" in err and "Theorem 1 constant c1" in err


def test_static_tension_values(tmp_path):
    """The tensions of the check against hand statics: cables to (0,0) and (2,0), mass 1, at (3, -1)."""
    import numpy as np

    from idapbc.design import certify, theorem1_design
    from idapbc.model import load_model_file

    (tmp_path / "point2.toml").write_text(POINT2)
    model = load_model_file(tmp_path / "point2.toml")
    cert = certify(theorem1_design(model, [3.0, -1.0], gains=5.0, Kv=3.0), raise_on_failure=False, tension_bounds=(1.0, 200.0))
    e1, e2 = np.array([3.0, -1.0]) / np.hypot(3, 1), np.array([1.0, -1.0]) / np.hypot(1, 1)  # unit vectors anchor -> mass
    t = np.linalg.solve(np.column_stack([-e1, -e2]), [0.0, 9.81])  # cable forces pull towards the anchors
    assert t[0] < 0
    assert f"T1 = {t[0]:.6g}" in cert["static_tensions_feasible"].method
    assert cert["static_tensions_feasible"].residual == pytest.approx(t[0] - 1.0)


@pytest.mark.parametrize(("value", "message"), [
    ("0", "M is not positive definite"), ("-2", "M is not positive definite"),
    ("nan", "'nan' is not a finite number"), ('"2.0"', "write it without quotes"),
])
def test_plant_parameters(capsys, value, message):
    _, err = _error(capsys, ["run", "planar-ucdr", "--set", f"plant.params.m={value}"])
    assert message in err


def test_pde_design_ends_with_its_time_budget(capsys, tmp_path):
    f = tmp_path / "dpc.toml"
    f.write_text("""
[system]
coordinates = ["x", "a", "b"]
parameters = { M0 = 1.0, m1 = 0.5, m2 = 0.5, l1 = 0.5, l2 = 0.5, g = 9.81 }
M = [["M0 + m1 + m2", "(m1 + m2)*l1*cos(a)", "m2*l2*cos(b)"],
     ["(m1 + m2)*l1*cos(a)", "(m1 + m2)*l1**2", "m2*l1*l2*cos(a - b)"],
     ["m2*l2*cos(b)", "m2*l1*l2*cos(a - b)", "m2*l2**2"]]
V = "(m1 + m2)*g*l1*cos(a) + m2*g*l2*cos(b)"
G = [["1"], ["0"], ["0"]]
domain = [[-1, 1], [-0.5, 0.5], [-0.5, 0.5]]
""")
    sc = tmp_path / "sc.toml"
    sc.write_text('[model]\nfile = "dpc.toml"\n[design]\nmethod = "pde"\ntarget = [0.0, 0.0, 0.0]\ntime_budget = 2.0\n'
                  "[simulation]\nq0 = [0.1, 0.1, 0.1]\n")
    _, err = _error(capsys, ["run", str(sc)])
    assert "time budget 2 s" in err  # the progress line
    assert "found within 2 s (design.time_budget)" in err


# ---------------------------------------------------------------------------------------------- exit statuses

def test_run_that_stops_early_exits_1_and_says_why(capsys):
    box = "simulation.box=[[3.9,4.1],[-2.1,-1.9],[-0.2,0.2]]"
    code = main(["run", "planar-ucdr", "--set", box, "--set", "simulation.t_final=5"])
    out, _ = capsys.readouterr()
    assert code == 1
    assert "stop reason: left_box at t = " in out and "result: FAILED (stopped: left_box" in out
    code = main(["run", "planar-ucdr", "--json", "--set", box, "--set", "simulation.t_final=5"])
    rep = _strict_json(capsys.readouterr().out)
    assert code == 1 and rep["stop_reason"] == "left_box" and rep["ok"] is False


def test_completed_run_with_unmet_settling_time_has_null_not_nan(capsys):
    code = main(["run", "planar-ucdr", "--json", "--set", "simulation.t_final=1"])
    rep = _strict_json(capsys.readouterr().out)
    assert code == 1 and rep["settling_time"] is None and rep["stop_reason"] == "completed"


def test_rejected_design_exits_2_with_json(capsys):
    out, err = _error(capsys, ["design", "pendubot", "--json", "--set", "design.variant=A.4"])
    rep = _strict_json(out)
    assert rep["kind"] == "DesignError" and "every phi" in rep["error"]


def test_ctrl_c_exits_130_with_one_line(capsys, monkeypatch):
    import idapbc.cli._main as cli

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "load_scenario", interrupted)
    assert main(["run", "planar-ucdr"]) == 130
    assert capsys.readouterr().err == "idapbc: interrupted\n"
    assert main(["run", "planar-ucdr", "--json"]) == 130
    assert _strict_json(capsys.readouterr().out) == {"error": "interrupted", "kind": "KeyboardInterrupt"}


def test_unexpected_exception_is_one_line_and_debug_shows_traceback(capsys, monkeypatch):
    import idapbc.cli._main as cli

    def broken(*a, **k):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(cli, "load_scenario", broken)
    monkeypatch.delenv("IDAPBC_DEBUG", raising=False)
    _, err = _error(capsys, ["run", "planar-ucdr"])
    assert err.count("\n") == 1 and "internal error (ZeroDivisionError: float division by zero)" in err
    assert "IDAPBC_DEBUG=1" in err
    monkeypatch.setenv("IDAPBC_DEBUG", "1")
    assert main(["run", "planar-ucdr"]) == 2
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_parquet_without_pyarrow(capsys, monkeypatch):
    import idapbc.scenarios._sweep as sw

    monkeypatch.setattr(sw, "default_format", lambda: "csv")  # as without pyarrow
    _, err = _error(capsys, ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3.9:4.1:2", "--format", "parquet"])
    assert "--format parquet needs pyarrow" in err and "--format csv" in err


def test_roa_tolerance_must_be_positive(capsys):
    _, err = _error(capsys, ["roa", "planar-ucdr", "--grid", "x=3:5:2", "--tol", "-1"])
    assert "--tol -1" in err


def test_out_is_checked_before_any_computation(capsys, tmp_path, monkeypatch):
    import idapbc.cli._main as cli

    def must_not_run(*a, **k):
        raise AssertionError("the scenario was loaded before --out was checked")

    monkeypatch.setattr(cli, "load_scenario", must_not_run)
    f = tmp_path / "file"
    f.write_text("")
    _, err = _error(capsys, ["run", "planar-ucdr", "--out", str(f)])
    assert "exists and is not a directory" in err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        if os.access(ro, os.W_OK):  # running as root: permissions do not bind; a path under a file cannot be made
            target = str(f / "sub")
        else:
            target = str(ro / "out")
        _, err = _error(capsys, ["run", "planar-ucdr", "--out", target])
        assert "cannot write there" in err
    finally:
        ro.chmod(stat.S_IRWXU)


def test_result_files_follow_the_umask(tmp_path):
    from idapbc.sim import atomic_write_bytes

    old = os.umask(0o022)
    try:
        path = atomic_write_bytes(tmp_path / "r.json", lambda fh: fh.write(b"{}"))
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o077)
        path = atomic_write_bytes(tmp_path / "s.json", lambda fh: fh.write(b"{}"))
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_unwritable_cache_directory_compiles_elsewhere(capsys, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("IDAPBC_CACHE_DIR", str(blocker / "cache"))  # cannot be created: not even root can
    assert main(["run", "planar-ucdr", "--json", "--set", "simulation.t_final=20"]) == 0
    rep = _strict_json(capsys.readouterr().out)
    assert rep["stats"]["integrator"].startswith("numba") and rep["final_error"] < 1e-3


@pytest.mark.parametrize(("grid", "message"), [
    (["x=2:6:100000", "y=-5:-1:100000"], "10,000,000,000 runs"),
    (["simulation.q0[7]=2:6:3"], "the index must be 0 to 2"),
    (["simulation.q0[a]=2:6:3"], "the index must be 0 to 2"),
    (["x=1:2"], "--grid 'x=1:2': expected name=start:stop:count"),  # in --grid's words, not --vary's
    (["x=1:2:0"], "count must be at least 1"),
])
def test_roa_grid_is_checked_before_it_is_built(capsys, grid, message):
    _, err = _error(capsys, ["roa", "planar-ucdr", *sum([["--grid", g] for g in grid], [])])
    assert message in err
