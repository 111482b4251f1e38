"""Robot files: a user's robot runs end to end; malformed files name file, key and expectation."""

import json

import numpy as np
import pytest

from idapbc.cli import main
from idapbc.errors import ModelError
from idapbc.model import get_model, load_model_file, load_robot

ARAS = """
[robot]
kind = "planar-rigid"
mass = 1.6
inertia = 0.03
gravity = [0.0, -9.81]
damping = [0.05, 0.05, 0.01]
[robot.parameters]
b = 1.49
[[cable]]
anchor = [0.0, 0.0]
attachment = [-0.24, 0.0]
[[cable]]
anchor = ["b", 0.0]
attachment = [0.24, 0.0]
"""

SCENARIO = """
[scenario]
name = "my-robot"
[model]
file = "robot.toml"
[design]
method = "theorem1"
target = [0.6, -0.9, "null"]
gains = { k = 20.0 }
Kv = 10.0
[bounds]
lower = 0.5
upper = 30.0
[simulation]
q0 = [0.73, -1.04, 0.0]
t_final = 12.0
"""


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_robot_file_matches_the_preset(tmp_path):
    model = load_model_file(write(tmp_path, "robot.toml", ARAS))
    preset = get_model("aras-ucdr")
    assert model.n == 3 and model.m == 2 and model.has_damping
    q = [0.6, -0.9, -0.3]
    import sympy as sp

    f1 = sp.lambdify(list(model.coordinates) + list(model.parameters), model.outputs["cable_lengths"])
    f2 = sp.lambdify(list(preset.coordinates) + list(preset.parameters), preset.outputs["cable_lengths"])
    assert np.allclose(np.asarray(f1(*q, *model.param_values()), dtype=float),
                       np.asarray(f2(*q, *preset.param_values()), dtype=float))
    assert model.params == {"b": 1.49}


def test_user_robot_runs_end_to_end(tmp_path, capsys):
    write(tmp_path, "robot.toml", ARAS)
    scen = write(tmp_path, "my-scenario.toml", SCENARIO)
    code = main(["run", str(scen), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rep = json.loads(out)
    assert rep["final_error"] < 1e-3
    assert rep["min_tension"] >= 0.5 and len(rep["final_lengths"]) == 2
    assert all(c["ok"] for c in rep["certificate"].values())


def test_workspace_cli(tmp_path, capsys):
    robot = write(tmp_path, "robot.toml", ARAS)
    code = main(["workspace", str(robot), "--out", str(tmp_path / "ws"), "--range", "x=0.1:1.4", "--range", "y=-1.5:-0.2",
                 "--resolution", "9", "--lower", "0.5", "--upper", "20", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rep = json.loads(out)
    assert rep["grid_points"] == 81 and 0 < rep["feasible"] <= rep["equilibria"] <= 81
    assert len(rep["grid"]) == 81 and rep["solved"] == ["theta"]
    for name in ("workspace.png", "equilibrium_manifold.png", "workspace.csv"):
        assert (tmp_path / "ws" / name).stat().st_size > 0
    assert (tmp_path / "ws" / "workspace.csv").read_text().startswith("x,y,theta,T1,T2,feasible")
    code = main(["workspace", "spidercam", "--out", str(tmp_path / "ws2"), "--axes", "x,q"])
    assert code == 2 and "unknown coordinate 'q'" in capsys.readouterr().err
    code = main(["workspace", "no-such-model", "--out", str(tmp_path / "ws3")])
    assert code == 2 and "neither a catalog model" in capsys.readouterr().err


BAD = [
    ("[robot]\nkind = 'planar-rigid'\nmass = 1.0\ninertia = 0.1\ngravity = [0.0, -9.81]\ncolour = 'red'\n"
     "[[cable]]\nanchor = [0.0, 0.0]\nattachment = [-0.2, 0.0]\n", ["unknown key(s) ['robot.colour']"]),
    ("[robot]\nkind = 'planar-point'\nmass = 1.0\ngravity = [0.0, -9.81, 0.0]\n[[cable]]\nanchor = [0.0, 0.0, 1.0]\n",
     ["robot.gravity: has 3 entries, expected 2", "cable[1].anchor: has 3 entries, expected 2"]),
    ("[robot]\nkind = 'spatial-point'\nmass = 0.0\ngravity = [0.0, 0.0, -9.81]\n[[cable]]\nanchor = [1.0, 0.0, 2.0]\n"
     "[[cable]]\nanchor = [1.0, 0.0, 2.0]\n", ["robot.mass: must be positive", "coincident anchors"]),
    ("[robot]\nkind = 'spatial-rigid'\nmass = 1.0\ninertia = [0.1, -0.2, 0.1]\ngravity = [0.0, 0.0, -9.81]\n"
     "[[cable]]\nanchor = [1.0, 0.0, 2.0]\n", ["robot.inertia: moments must be positive", "cable[1].attachment is missing"]),
    ("[robot]\nkind = 'planar-rigid'\nmass = 1.0\ninertia = -1\ngravity = [0.0, -9.81]\ndamping = [0.1]\n"
     "[[cable]]\nanchor = [0.0, 0.0]\nattachment = [-0.2, 0.0]\nlength = 2.0\n",
     ["robot.inertia: must be positive", "robot.damping: has 1 entries, expected 3", "unknown key(s) ['cable[1].length']"]),
    ("[robot]\nkind = 'hexapod'\nmass = 1.0\n", ["robot.kind: expected one of"]),
    ("[robot]\nkind = 'planar-point'\nmass = 1.0\ngravity = [0.0, -9.81]\n", ["no [[cable]] tables"]),
    ("[robot]\nkind = 'planar-point'\nmass = 'm*'\ngravity = [0.0, -9.81]\n[[cable]]\nanchor = ['__import__(1)', 0.0]\n",
     ["robot.mass", "cable[1].anchor[0]"]),
    ("[robot]\nkind = 'planar-point'\nmass = 1.0\ninertia = 0.2\ngravity = [0.0, -9.81]\n[[cable]]\nanchor = [0.0, 0.0]\n"
     "attachment = [0.1, 0.0]\n", ["takes no inertia", "cable[1].attachment: kind 'planar-point' is a point mass"]),
]


@pytest.mark.parametrize("text, messages", BAD)
def test_robot_file_errors_name_file_key_and_expectation(tmp_path, text, messages):
    path = write(tmp_path, "bad.toml", text)
    with pytest.raises(ModelError) as exc:
        load_robot(path)
    msg = str(exc.value)
    for m in messages:
        assert m in msg, msg
    assert str(path) in msg


def test_robot_file_formulas_use_parameters(tmp_path):
    text = ("[robot]\nkind = 'planar-point'\nmass = 'm'\ngravity = [0.0, '-g']\n[robot.parameters]\nm = 2.0\ng = 9.81\nw = 3.0\n"
            "[[cable]]\nanchor = [0.0, 0.0]\n[[cable]]\nanchor = ['w', '0.5*w - 1.5']\n")
    model = load_model_file(write(tmp_path, "r.toml", text))
    assert model.params == {"m": 2.0, "g": 9.81, "w": 3.0}
    assert model.with_params(m=3.0).params["m"] == 3.0


def test_scenario_with_missing_robot_file(tmp_path, capsys):
    scen = write(tmp_path, "s.toml", SCENARIO)
    code = main(["run", str(scen)])
    assert code == 2 and "robot.toml" in capsys.readouterr().err
