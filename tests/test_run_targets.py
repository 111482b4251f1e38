"""What ``idapbc run NAME`` runs, and what a name means (issue 23, set-up).

``run`` takes what ``design`` takes: a built-in scenario, a scenario file, a catalog model name or a model file
(``[system]``, ``[robot]``), the last two with the design ``idapbc design`` makes and documented simulation
defaults.  A name is a file only when it names a regular file: the ``--out planar-ucdr`` directory of an earlier run
does not hide the built-in scenario, a directory is reported as a directory, and a file that shares a built-in's name
is used with a one-line note saying so.
"""

import json
import shutil
from pathlib import Path

import pytest

import idapbc._io
from idapbc.cli import main
from idapbc.scenarios import run_target

from ._helpers import SLIDER3

README_DESIGN = ["--set", "design.target=[0,0,0]", "--set", "design.a=[1,2]", "--set", "design.b=[0,0]",
                 "--set", "design.a_const=0.5", "--set", "design.Vd=k/2*(1 - cos(q2)) + (q1**2 + q3**2)/2"]


def _cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_run_a_catalog_model_with_the_design_of_idapbc_design(capsys):
    code, out, err = _cli(capsys, "run", "inertia-wheel-pendulum", "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["scenario"] == rep["model"] == "inertia-wheel-pendulum" and rep["stop_reason"] == "completed"
    assert rep["ok"] is True and rep["final_error"] < 1e-3 and rep["expectations"] == {}
    assert all(c["ok"] for c in rep["certificate"].values())
    # the defaults: q0 = q* + 5 % of the domain's width (domain (-0.8, 0.8) x (-3, 3), q* = 0), 20 s
    sc = run_target("inertia-wheel-pendulum", None)
    assert sc.config["simulation"] == {"t_final": 20.0, "q0": [pytest.approx(0.08), pytest.approx(0.3)]}
    assert sc.config["design"] == {"method": "catalog"}
    assert "catalog model 'inertia-wheel-pendulum'" in sc.source and "q0 = q* + 5%" in sc.source


def test_run_a_system_file_exits_2_without_a_design_and_runs_with_the_readme_one(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("slider3.toml").write_text(SLIDER3)
    code, out, err = _cli(capsys, "run", "slider3.toml")
    assert code == 2 and "unknown table" not in err
    assert err.count("\n") == 1 and 'method = "kinetic" needs a full target q*' in err  # the message 'design' gives
    assert "--set 'design.target=[0, 0, 0]'" in err  # and how to fix it
    code, out, err = _cli(capsys, "run", "slider3.toml", *README_DESIGN, "--set", "simulation.q0=[0.2,0.1,-0.1]", "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["scenario"] == "slider3" and rep["stop_reason"] == "completed" and rep["target"] == [0, 0, 0]
    assert rep["certificate"]["kinetic_matching (2.16)"]["ok"]
    # an [expected] limit set on the command line counts as in a scenario: missed, exit 1
    code, out, err = _cli(capsys, "run", "slider3.toml", *README_DESIGN, "--set", "expected.final_error_max=1e-9")
    assert code == 1 and "expected final_error_max 1e-09: NOT MET" in out and "model file 'slider3.toml'" in out


def test_run_of_a_name_that_is_nothing_lists_scenarios_and_models(capsys):
    code, out, err = _cli(capsys, "run", "no-such-thing")
    assert code == 2 and "no scenario or model named 'no-such-thing'" in err and "inertia-wheel-pendulum" in err


def test_an_out_directory_named_like_the_scenario_does_not_hide_it(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(capsys, "run", "planar-ucdr", "--out", "planar-ucdr")
    assert code == 0, err
    assert Path("planar-ucdr").is_dir()
    for argv in (["run", "planar-ucdr", "--json"], ["design", "planar-ucdr", "--json"],
                 ["export", "planar-ucdr", "--lang", "c", "--out", "law"],
                 ["workspace", "planar-ucdr", "--resolution", "5", "--out", "ws"],
                 ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3.9:4.1:2", "--no-progress"]):
        code, out, err = _cli(capsys, *argv)
        assert code == 0, f"{argv}: {err}"
        assert "does not exist" not in err and "note:" not in err  # a directory is not a file: nothing to choose
    assert json.loads(main(["run", "planar-ucdr", "--json"]) == 0 and capsys.readouterr().out)["scenario"] == "planar-ucdr"


@pytest.mark.parametrize("verb", ["run", "design", "bounds", "workspace"])
def test_a_directory_is_reported_as_a_directory(verb, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("results").mkdir()
    extra = ["--out", "ws"] if verb == "workspace" else []
    for name in (str(tmp_path), "results"):
        code, out, err = _cli(capsys, verb, name, *extra)
        assert code == 2
        assert f"{name!r} is a directory, not a" in err and "does not exist" not in err, err
    code, out, err = _cli(capsys, verb, "missing.toml", *extra)
    assert code == 2 and "'missing.toml' does not exist" in err


def test_a_file_named_like_a_built_in_is_used_with_a_note(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(idapbc._io, "_NOTED", set())
    text = (Path(idapbc.__file__).parent / "scenarios" / "data" / "ball-beam.toml").read_text()
    Path("planar-ucdr").write_text(text.replace('name = "ball-beam"', 'name = "my-ball-beam"', 1))
    shutil.copy("planar-ucdr", "ball-beam.toml")
    code, out, err = _cli(capsys, "run", "planar-ucdr", "--json")
    assert code == 0, err
    assert json.loads(out)["scenario"] == "my-ball-beam"
    notes = [line for line in err.splitlines() if "note:" in line]
    assert notes == [f"idapbc: note: 'planar-ucdr' is the file {Path('planar-ucdr').resolve()}, not the built-in scenario "
                     "'planar-ucdr' (to use the built-in one, run from a directory without that file)"]
    code, out, err = _cli(capsys, "design", "planar-ucdr")  # once per process
    assert code == 0 and "note:" not in err
    code, out, err = _cli(capsys, "run", "ball-beam.toml", "--json")  # a .toml path is a file, no built-in to confuse
    assert code == 0 and "note:" not in err


PH_FILE = """
[port-hamiltonian]
name = "my-maglev"
states = ["x1", "x2", "x3"]
parameters = { k = 0.1, m = 0.1, g = 9.81, r = 1.0 }
J = [["0", "0", "0"], ["0", "0", "1"], ["0", "-1", "0"]]
R = [["r", "0", "0"], ["0", "0", "0"], ["0", "0", "0"]]
H = "(1 - x2)*x1**2/(2*k) + x3**2/(2*m) + m*g*x2"
g = ["1", "0", "0"]
"""


@pytest.mark.parametrize("verb", ["run", "design"])
def test_a_port_hamiltonian_model_file_is_pointed_at_a_scenario_file(verb, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("ph.toml").write_text(PH_FILE)
    code, out, err = _cli(capsys, verb, "ph.toml")
    assert code == 2 and err.count("\n") == 1 and "internal error" not in err  # was an AttributeError for design
    assert 'a [port-hamiltonian] model is designed and run from a scenario file: [model] file = "ph.toml"' in err


@pytest.mark.parametrize("name", ["aras-ucdr-damped", "spatial-ucdr-damped"])
def test_every_listed_cable_model_gets_a_design(name, capsys):
    """A catalog model without a scenario and without a registered design (the damped cable robots, m < n) gets
    Theorem 1 at the equilibrium nearest its domain's centre: certified, and its run keeps the cables taut."""
    sc = run_target(name, None)
    d = sc.design
    assert d.method.startswith("theorem1"), d.method
    q = [float(v) for v in d.target]
    from idapbc.model import equilibrium_tools

    tools = equilibrium_tools(sc.model)
    assert tools.residual(q) < 1e-9  # an equilibrium
    assert min(tools.static_inputs(q)) > 0  # taut at rest
    assert any("nearest the centre" in n for n in d.notes)
    code, out, err = _cli(capsys, "run", name, "--set", "simulation.t_final=2", "--json")
    res = json.loads(out)
    assert code == 0, err
    assert res["ok"] and all(c["ok"] for c in res["certificate"].values())
    assert min(res["min_input"]) > 0 and res["stop_reason"] == "completed"
