"""Laws declare themselves (``idapbc.control.law``): the scenario schema, the law names, the parameter check and
``compare`` across laws all follow from the declarations."""

import json

import pytest
import sympy as sp

from idapbc.cli import main
from idapbc.control import LAWS, law, law_names
from idapbc.control import Param as P
from idapbc.errors import ScenarioError
from idapbc.numeric import ControllerProgram, LawOutput
from idapbc.scenarios import compare, load_scenario
from idapbc.scenarios._config import choices, section_keys

NEW = "test-gravity-damping"


# a law that is not IDA-PBC: u = (G^T G)^-1 G^T (grad V - c q'), no design; its storage the kinetic energy
def gravity_damping_law(ctx):
    T = ctx.terms(with_design=False)
    G, gV, v, n, m = T["G"], T["gV"], ctx.velocity(), ctx.n, ctx.m
    c = ctx.param("damping")[0, 0]
    GtG = sp.Matrix(m, m, lambda a, b: ctx.prog.let(sum(G[i, a] * G[i, b] for i in range(n)), "G"))
    rhs = [ctx.prog.let(sum(G[i, a] * (gV[i] - c * v[i]) for i in range(n)), "r") for a in range(m)]
    return LawOutput(u=list(ctx.prog.lu_solve(GtG, rhs)), shared={"v": v})


def kinetic_storage(ctx):
    return sp.Rational(1, 2) * sum(p * v for p, v in zip(ctx.p, ctx.velocity(), strict=True))


def build_gravity_damping(basis, params):
    return ControllerProgram(NEW, basis.model, basis.target, gravity_damping_law,
                             params={"damping": float(params.get("damping", 1.0))}, description="gravity + damping")


@pytest.fixture
def new_law():
    """The law above, declared for one test (LAWS is left as it was)."""
    law(NEW, P("damping", "positive", "1", 1.0, "> 0"), needs_design=False, storage=kinetic_storage,
        summary="gravity compensation with damping")(build_gravity_damping)
    yield LAWS[NEW]
    del LAWS[NEW]


def test_a_new_law_is_in_the_schema_and_runs(new_law, tmp_path):
    assert NEW in law_names() and NEW in choices("controller.law")
    assert section_keys("controller")["damping"] == "positive"
    path = tmp_path / "new-law.toml"
    path.write_text('[model]\nname = "planar-ucdr"\n[design]\ntarget = [4.0, -2.0, 0.0]\n'  # no method: no design
                    f'[controller]\nlaw = "{NEW}"\ndamping = 5.0\n'
                    '[simulation]\nq0 = [4.05, -2.0, 0.0]\nt_final = 0.5\n')
    sc = load_scenario(path)
    tr = sc.run()
    assert tr.metrics["certificate"] is None and tr.meta["certificate_status"].startswith("none")
    assert sc.controller.program.storage is kinetic_storage and sc.controller.law == NEW
    assert tr.t[-1] == pytest.approx(0.5) and tr.metrics["stop_reason"] in (None, "completed")
    with pytest.raises(ScenarioError, match=r"\['A'\]; it takes damping \(1, > 0, default 1.0\)$"):
        _ = load_scenario(path, ["controller.A=3"]).controller


def test_unknown_law_parameter_lists_the_declared_ones(new_law):
    assert "damping" not in section_keys("scenario")
    with pytest.raises(ScenarioError) as exc:
        _ = load_scenario("planar-ucdr", ["controller.A=10"]).controller
    assert len(exc.value.problems) == 1
    assert exc.value.problems[0] == ("controller: law 'ida-pbc' has no parameter(s) ['A']; it takes "
                                     "Kv (m x m, symmetric, default the design's Kv)")


def test_unknown_law_parameter_is_exit_2_with_one_line(capsys):
    assert main(["run", "planar-ucdr", "--set", "controller.K=1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law 'ida-pbc' has no parameter(s) ['K']; it takes Kv" in err[0]


def test_every_declared_law_is_named_and_its_parameters_are_keys():
    keys = section_keys("controller")
    for spec in LAWS.values():
        assert spec.build is not None and spec.summary
        assert all(keys[p.name] == p.kind for p in spec.params)
    assert not LAWS["joint-pd"].needs_design and not LAWS["smc-planar"].needs_design and LAWS["observer"].needs_design


def test_compare_across_laws_gives_each_run_its_own_parameters(capsys, tmp_path):
    """planar-ucdr-observer sets A and nu0 (observer parameters); the robust run takes K and eps instead, ida-pbc
    neither (before, every run got A and failed)."""
    code = main(["compare", "planar-ucdr-observer", "--json", "--set", "simulation.t_final=0.5",
                 "--set", "controller.law=observer", "--set", "controller.law=ida-pbc",
                 "--set", "controller.law=robust", "--set", "controller.K=1.5", "--set", "controller.eps=0.05"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rows = json.loads(out)
    rows = rows["runs"] if isinstance(rows, dict) else rows
    assert [r["law"] for r in rows] == ["observer", "ida-pbc", "robust"]
    assert all(r["t_final"] == pytest.approx(0.5) for r in rows)


def test_compare_with_a_parameter_no_compared_law_takes_fails():
    with pytest.raises(ScenarioError, match=r"has no parameter\(s\) \['gamma'\]"):
        compare(["planar-ucdr"], ["simulation.t_final=0.5", "controller.law=ida-pbc", "controller.law=observer",
                                  "controller.A=10", "controller.gamma=1"])
