"""idapbc reproduce: the registry of Chapter 7, verdicts, the self-contained report; idapbc errata (issue 13)."""

import json
import re

import pytest

import idapbc.reproduce as rep
from idapbc import errata
from idapbc.cli import main
from idapbc.errors import ScenarioError
from idapbc.reproduce import Study, law_available, load_studies, run_studies, select_studies


def test_registry_covers_fig_3_2_and_every_figure_of_chapter_7_once():
    figs = [s.figure for s in load_studies()]
    assert figs == ["3.2"] + [f"7.{i}" for i in range(1, 31)]
    assert {s.anchor for s in load_studies()} >= {"fig-3-2", "fig-7-1", "fig-7-30"}
    for s in load_studies():  # every check names its source of truth: a value, or an earlier study
        for c in s.checks:
            assert c.ref is None or figs.index(c.ref) < figs.index(s.figure)
    with pytest.raises(ScenarioError, match="not in the registry"):
        select_studies(["7.99"])


def test_law_availability_follows_the_scenario_loader():
    assert law_available("ida-pbc") == (True, "")
    ok, why = law_available("no-such-law-xyz")
    assert not ok and why


def test_studies_whose_law_is_not_built_are_listed_with_the_reason(tmp_path):
    pending = [s for s in load_studies() if s.missing or not law_available(s.law)[0]]
    # every registered law is built (Chapters 5-7); a study of an unknown law or a missing design still says why
    unbuilt = Study(figure="9.8", section="x", caption="c", claim="c", law="no-such-law-xyz", law_ref="(9.9)",
                    scenario="ball-beam")
    missing = Study(figure="9.7", section="x", caption="c", claim="c", missing="a design of [999]", scenario="ball-beam")
    results = run_studies([*pending, unbuilt, missing], tmp_path, progress=False)
    for r in results:
        assert r.verdict == "not reproduced"
        assert (r.study.law in r.reason and "not built yet" in r.reason) or r.study.missing in r.reason


def test_a_failed_study_is_reported_and_the_others_still_run(tmp_path, capsys, monkeypatch):
    bad = Study(figure="9.9", section="x", caption="broken", claim="c", scenario="ball-beam", set=("simulation.q0=[1.0]",))
    good = select_studies(["7.15"])[0]
    monkeypatch.setattr(rep, "select_studies", lambda only: [bad, good])
    code = main(["reproduce", "--out", str(tmp_path), "--json", "--no-progress"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1
    assert [r["verdict"] for r in out] == ["failed", "not applicable"]  # Fig. 7.15 is a drawing
    assert "simulation.q0" in out[0]["reason"]
    page = (tmp_path / "report.html").read_text()
    assert 'id="fig-9-9"' in page and "failed" in page and 'id="fig-7-15"' in page


def test_reproduce_two_studies_writes_a_self_contained_report(tmp_path, capsys):
    code = main(["reproduce", "--only", "7.16,7.17", "--out", str(tmp_path), "--json", "--no-progress"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert [r["figure"] for r in out] == ["7.16", "7.17"]
    for r in out:
        assert set(r) >= {"figure", "scenario", "verdict", "metrics"}
    bb, vtol = out
    assert vtol["verdict"] == "reproduced" and vtol["scenario"] == "vtol-two-phase"  # Remark 7 (Chapter 5 laws)
    # Ball and beam (REFERENCE.md): max |u| = 9.86 < 15 and max |p| = 1.637 hold; the printed c_p = 2 does not,
    # because (5.7) lacks the factor 2 (c_p = 2.83): the verdict says so and cites the erratum.
    assert bb["verdict"] == "differs"
    rows = {c["metric"]: c for c in bb["checks"]}
    assert rows["max_abs_requested_input"]["ok"] and 9.8 < rows["max_abs_requested_input"]["measured"] < 9.9
    assert rows["max_p_norm"]["ok"] and rows["c_p_margin_at_0.06"]["ok"]
    assert rows["c_p_at_0.06"]["ok"] is False and rows["c_p_at_0.06"]["erratum"] == "eq-5.7"
    assert 2.8 < rows["c_p_at_0.06"]["measured"] < 2.87
    page = (tmp_path / "report.html").read_text()
    assert 'id="fig-7-16"' in page and 'id="fig-7-17"' in page and 'id="summary"' in page and 'id="closing"' in page
    assert page.count("data:image/png;base64,") >= 4
    assert not re.search(r"(src|href)=\"(https?:)?//", page)  # nothing fetched from the network
    assert 'id="erratum-eq-5.7"' in page and "certificate (all ok" in page
    assert (tmp_path / "fig-7-16" / "q.png").is_file()
    assert json.loads((tmp_path / "report.json").read_text())[0]["figure"] == "7.16"


def test_cross_study_check_without_its_reference_is_inconclusive_never_reproduced(tmp_path):
    """Fig. 7.8 alone: its two z checks compare with Figs. 7.6/7.7, which are not run.  No check fails, but the study
    is "inconclusive" (was "reproduced" with zero evaluated checks): the reason names what was not measured and why."""
    (r,) = run_studies(select_studies(["7.8"]), tmp_path, progress=False, animations=False)
    rows = [c for c in r.checks if c["metric"] == "tail_ratio_z"]
    assert rows and all(c["ok"] is None and "not run" in c["verdict"] for c in rows)
    assert r.verdict == "inconclusive", (r.verdict, r.reason)
    assert "not measured" in r.reason and "Fig. 7.6 not run" in r.reason
    assert (tmp_path / "fig-7-8" / "geometry.png").is_file() and not (tmp_path / "fig-7-8" / "animation.gif").exists()


def test_errata_are_data_and_printable(capsys):
    ids = [e.id for e in errata.ERRATA]
    assert len(ids) == len(set(ids))
    assert {e.status for e in errata.ERRATA} <= set(errata.STATUSES)
    assert errata.get("eq-5.7").status == "confirmed" and "2 Hd(t0)" in errata.get("eq-5.7").correct
    assert errata.get("eq-7.12-nu").status == "confirmed" and errata.get("eq-7.12-nu").confidence
    assert errata.get("prop4-beta").status == "unverified" and not errata.get("prop4-beta").tests
    with pytest.raises(KeyError, match="no erratum"):
        errata.get("nope")
    figures = {s.figure for s in load_studies()}
    assert all(f in figures for e in errata.ERRATA for f in e.figures)
    assert main(["errata", "--json", "--status", "unverified"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed and all(e["status"] == "unverified" for e in listed)
    assert main(["errata", "--figure", "7.9"]) == 0
    assert "eq-7.11" in capsys.readouterr().out
    assert main(["errata", "--figure", "7.3"]) == 0
    out = capsys.readouterr().out
    assert "[eq-7.5-sign]" in out and "tests/test_laws_ch6.py::test_planar_sliding_mode_converges_in_the_g_convention" in out


def test_metrics_on_a_known_trajectory():
    import numpy as np

    from idapbc.reproduce._metrics import measure
    from idapbc.sim import Trajectory

    t = np.linspace(0.0, 10.0, 101)
    x = np.where(t <= 5.0, 1.0 + np.exp(-t), 3.0 + 0.5 * np.cos(t))  # leg 1 ends where leg 2 starts
    q = np.c_[x, np.zeros_like(t)]
    legs = [{"target": [1.0, 0.0], "t_start": 0.0, "settling_time": 2.0}, {"target": [3.0, 0.0], "t_start": 5.0, "settling_time": None}]
    tr = Trajectory(t=t, q=q, p=np.zeros_like(q), u=np.c_[t - 1.0, 25.0 + 0 * t], u_unsat=np.c_[t - 1.0, 25.0 + 0 * t],
                    Hd=np.exp(-t), lengths=np.zeros((101, 0)), target=[3.0, 0.0], coordinate_names=("x", "y"),
                    input_names=("Fx", "Fy"), metrics={"legs": legs, "settling_time": None})
    assert measure("leg1_final_error", tr, {}) == pytest.approx(np.exp(-5.0))
    # measured on the leg's samples (2 % band of |q(t0) - q*|, relative to the leg's start): exp(-t) <= 0.02 from 4.0 s
    assert measure("leg1_settling_time", tr, {}) == pytest.approx(4.0) and measure("leg2_settling_time", tr, {}) is None
    from idapbc.reproduce._metrics import measurement

    assert measurement("leg2_settling_time", tr, {}).at_least == pytest.approx(5.0)  # not settled in its 5 s: censored
    tail = (t >= 9.0)
    assert measure("tail_amplitude_x", tr, {}) == pytest.approx(np.max(np.abs(0.5 * np.cos(t[tail]))))
    assert measure("min_input", tr, {}) == -1.0 and measure("min_input_first_1s", tr, {}) == -1.0
    assert measure("bounds_exceeded:-3,22:3,28", tr, {}) == 1.0  # Fx reaches 9 > 3
    assert measure("bounds_exceeded:-3,22:10,28", tr, {}) == 0.0
    assert measure("c_p_at_0.5", tr, {}) == pytest.approx(np.sqrt(2 * (1 - np.exp(-10.0)) / 0.5))
    with pytest.raises(ScenarioError, match="unknown metric"):
        measure("nonsense", tr, {})
    with pytest.raises(ScenarioError, match="leg 3"):
        measure("leg3_final_error", tr, {})


def test_a_law_the_runner_does_not_apply_is_not_reported_as_its_run(tmp_path):
    (study,) = select_studies(["7.27"])
    assert law_available(study.law)[0]  # the loader accepts pd-gravity ...
    (r,) = run_studies([study], tmp_path, progress=False, animations=False)
    if r.verdict == "not reproduced":  # ... but multi-leg runs do not apply it yet: say so, never show IDA-PBC's run
        assert "applied `ida-pbc`" in r.reason and not r.checks
    else:  # once legs take the law, the run is the law's
        assert r.verdict in ("reproduced", "differs") and r.checks


@pytest.mark.parametrize("figure", ["7.17", "7.18"])
def test_a_study_whose_design_is_unproved_is_failed_not_not_reproduced(figure, tmp_path, capsys, monkeypatch):
    """Issue 22: Figs. 7.17 and 7.18 were "not reproduced" (exit 0) when their proof ran out of time.  Their law is
    built, so an unproved design is a failure (exit 1), with the certificate's reason: here the time guard
    (--time-limit, passed before the first proof: unproved every time) and a work budget too small (--budget)."""
    monkeypatch.setenv("IDAPBC_CACHE_DIR", str(tmp_path / "cache"))  # a certificate proved earlier would be read back
    for option, reason in ((["--time-limit", "1e-9"], "time, not the mathematics"),
                           (["--budget", "100"], "work budget of 100 term operations")):
        code = main(["reproduce", "--only", figure, "--out", str(tmp_path / "out"), "--no-animations", "--no-progress",
                     "--json", *option])
        study = json.loads(capsys.readouterr().out)[0]
        assert code == 1 and study["verdict"] == "failed", study
        assert study["reason"].startswith("the design is not certified") and reason in study["reason"]
