"""Issue 14: ``idapbc design NAME`` accepts every scenario and catalog model ``idapbc list`` shows."""

import json

import pytest

from idapbc.cli import main
from idapbc.scenarios import load_scenario


@pytest.mark.parametrize("name", ["spidercam", "aras-ucdr", "planar-ucdr", "maglev", "spatial-ucdr-md", "planar-point-3",
                                  "aras-cam", "spatial-ucdr"])
def test_design_accepts_the_listed_names(capsys, name):
    code = main(["design", name, "--json"])
    out, err = capsys.readouterr()
    rep = json.loads(out)
    assert code == 0, err
    assert rep["certificate"]["ok"] and rep["certificate"]["status"] == "certified"


def test_design_of_a_scenario_is_the_design_the_scenario_uses(capsys):
    assert main(["design", "planar-ucdr", "--json", "--set", "design.target=[4.0,-2.0,null]"]) == 0
    rep = json.loads(capsys.readouterr().out)
    sc = load_scenario("planar-ucdr", ["design.target=[4.0,-2.0,null]"])
    assert rep["solution"]["target"] == pytest.approx(list(sc.design.target), abs=1e-12)
    assert rep["solution"]["Vd"] == str(sc.design.Vd)


def test_design_of_a_scenario_file(capsys, tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('[model]\nname = "ball-beam"\n[design]\nmethod = "catalog"\n[simulation]\nq0 = [0.1, 0.0]\n')
    assert main(["design", str(f)]) == 0
    assert "certificate: all ok" in capsys.readouterr().out


def test_design_of_an_unknown_name(capsys):
    assert main(["design", "no-such-thing"]) == 2
    err = capsys.readouterr().err
    assert "neither a built-in scenario" in err and "planar-ucdr" in err
