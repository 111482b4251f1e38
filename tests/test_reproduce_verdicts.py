"""Issue 26: verdicts of idapbc reproduce that can fail.  Each kind of wrong verdict the report used to give has a
test here that makes it fail: a diverging run whose saturated tensions stay in bounds, an unmeasured check, a
saturated input that the law requested outside the limits, a runaway rotation read as an oscillation; expectations
come from the thesis, REFERENCE.md or physics (never from the run), every parameter is shown."""

import numpy as np
import pytest

from idapbc.errors import ScenarioError
from idapbc.reproduce import Check, Study, StudyResult, load_studies, run_studies, select_studies, write_report
from idapbc.reproduce._metrics import measure, measurement
from idapbc.reproduce._registry import SOURCES, _study
from idapbc.reproduce._run import _compare_censored, _verdict
from idapbc.sim import Trajectory


def _traj(t, q, u, u_unsat, target, names=("x", "theta"), legs=None):
    n = q.shape[1]
    return Trajectory(t=t, q=q, p=np.zeros_like(q), u=u, u_unsat=u_unsat, Hd=np.exp(-t), lengths=np.zeros((t.size, 0)),
                      target=target, coordinate_names=names[:n], input_names=tuple(f"T{i + 1}" for i in range(u.shape[1])),
                      metrics={"legs": legs or [], "settling_time": None})


def test_a_saturated_input_requested_outside_the_limits_fails_the_tension_check():
    """The applied input is clipped to [0.5, 20]; the law asked for -30 .. 45.  The applied metrics cannot see it, the
    requested ones (the registry's tension checks) do."""
    t = np.linspace(0.0, 10.0, 201)
    req = np.c_[10 + 35 * np.sin(t), 10 - 40 * np.sin(t)]
    applied = np.clip(req, 0.5, 20.0)
    tr = _traj(t, np.c_[np.exp(-t), 0 * t], applied, req, [0.0, 0.0])
    assert measure("min_input", tr, {}) == pytest.approx(0.5) and measure("max_input", tr, {}) == pytest.approx(20.0)
    assert measure("bounds_exceeded:0.5,0.5:20,20", tr, {}) == 0.0
    assert measure("requested_bounds_exceeded:0.5,0.5:20,20", tr, {}) == 1.0
    assert measure("min_requested_input", tr, {}) < -25 and measure("max_requested_input", tr, {}) > 45
    assert measure("max_abs_requested_input", tr, {}) > 45 > measure("max_abs_input", tr, {})
    study = Study(figure="9.1", section="x", caption="c", claim="c", scenario="none", checks=(
        Check("tensions >= 0.5 N (requested)", "min_requested_input", ">=", 0.5, source="thesis L2474"),))
    from idapbc.reproduce._run import _evaluate

    res = StudyResult(study=study, verdict="failed")
    res.checks = _evaluate(study, {"min_requested_input": measurement("min_requested_input", tr, {})}, {})
    _verdict(res)
    assert res.verdict == "differs" and "min_requested_input >= 0.5" in res.reason and "measured -" in res.reason


def test_a_runaway_rotation_is_not_an_oscillation():
    t = np.linspace(0.0, 25.0, 1001)
    spin = _traj(t, np.c_[0 * t, -12.0 * t], np.ones((t.size, 2)), np.ones((t.size, 2)), [0.0, 0.0])
    swing = _traj(t, np.c_[0 * t, 0.3 * np.sin(2 * t)], np.ones((t.size, 2)), np.ones((t.size, 2)), [0.0, 0.0])
    # amplitude alone passes both ...
    assert measure("tail_amplitude_theta", spin, {}) > 0.05 and measure("tail_amplitude_theta", swing, {}) > 0.05
    # ... returns through the centre and a bounded excursion tell them apart
    assert measure("sign_changes_theta", spin, {}) == 0.0 and measure("max_abs_error_theta", spin, {}) > np.pi
    assert measure("sign_changes_theta", swing, {}) >= 4 and measure("max_abs_error_theta", swing, {}) < np.pi
    (fig726,) = select_studies(["7.26"])
    metrics = {c.metric for c in fig726.checks}
    assert {"leg2_sign_changes_theta", "leg2_max_abs_error_theta", "leg2_tail_amplitude_theta"} <= metrics


def test_an_unsettled_run_is_censored_and_decides_only_what_it_can():
    t = np.linspace(0.0, 25.0, 501)
    tr = _traj(t, np.c_[np.cos(t), 0 * t], np.ones((t.size, 2)), np.ones((t.size, 2)), [0.0, 0.0])
    m = measurement("settling_time", tr, {})
    assert m.value is None and m.at_least == pytest.approx(25.0) and "not settled" in m.why
    assert _compare_censored("between", 25.0, [12.0, 24.0]) is False  # "about 18 s": a run unsettled at 25 s differs
    assert _compare_censored("<=", 25.0, 30.0) is None  # not decided: inconclusive
    assert _compare_censored(">", 25.0, 10.0) is True


def test_unmeasured_or_missing_checks_are_never_reproduced():
    study = Study(figure="9.2", section="x", caption="c", claim="c", scenario="none")
    res = StudyResult(study=study, verdict="failed")
    _verdict(res)  # zero evaluated checks
    assert res.verdict == "inconclusive" and "no check was evaluated" in res.reason
    res.checks = [{"text": "a", "thesis": "a <= 1", "measured": 0.5, "ok": True, "verdict": "holds"},
                  {"text": "b", "thesis": "b <= 1", "measured": None, "ok": None, "verdict": "not measured",
                   "unmeasured": "the run has no cable lengths"}]
    _verdict(res)
    assert res.verdict == "inconclusive" and "the run has no cable lengths" in res.reason
    res.checks[0].update(ok=False, verdict="differs", measured=2.0)
    _verdict(res)
    assert res.verdict == "differs" and "measured 2" in res.reason and "not measured: b" in res.reason


def test_an_unmeasurable_check_gives_inconclusive(tmp_path):
    """Ball and beam has no cable lengths and no design.target_lengths: the check cannot be measured, and says why."""
    study = Study(figure="9.3", section="x", caption="c", claim="c", scenario="ball-beam", checks=(
        Check("the state converges", "final_error", "<=", 1e-2, source="REFERENCE.md"),
        Check("cable lengths converge", "final_lengths_error", "<=", 5e-3, source="thesis L2333")))
    (r,) = run_studies([study], tmp_path, progress=False, animations=False)
    assert r.verdict == "inconclusive", (r.verdict, r.reason)
    assert r.checks[0]["ok"] is True and r.checks[1]["ok"] is None
    assert "design.target_lengths" in r.reason


def test_a_diverging_run_is_not_reproduced_although_its_saturated_tensions_stay_in_bounds(tmp_path):
    """Fig. 7.29 with Kp = -50: the joint-PD run diverges; the applied (saturated) tensions stay in [0.5, 20] N, which
    the old check (applied min_input >= 0.5) reported as "reproduced".  The applied-tension check still holds (it
    cannot fail under saturation); the convergence check it is paired with fails."""
    (base,) = select_studies(["7.29"])
    study = Study(**{**base.__dict__, "set": (*base.set, "controller.Kp=-50")})
    (r,) = run_studies([study], tmp_path, progress=False, animations=False)
    assert r.verdict == "differs", (r.verdict, r.reason)
    assert r.metrics["min_input"] >= 0.5 - 1e-9 and r.metrics["max_input"] <= 20.0 + 1e-9  # applied: in bounds
    assert r.metrics["min_requested_input"] < 0.5 or r.metrics["max_requested_input"] > 20.0
    rows = {c["metric"]: c for c in r.checks}
    assert rows["bounds_exceeded:0.5,0.5:20,20"]["ok"] is True and "applied" in rows["bounds_exceeded:0.5,0.5:20,20"]["text"]
    assert rows["final_error"]["ok"] is False and rows["final_error"]["measured"] > 1.0


def test_fig_7_3_differs_with_its_reason_and_erratum(tmp_path):
    (r,) = run_studies(select_studies(["7.3"]), tmp_path, progress=False, animations=False)
    assert r.verdict == "differs"
    assert "eq-7.5-sign" in r.reason and "u = -T" in r.reason and "modified" in r.reason
    row = next(c for c in r.checks if c["metric"] == "min_requested_input")
    assert row["ok"] is False and row["erratum"] == "eq-7.5-sign" and row["source"].startswith("thesis L2166")


def test_every_parameter_the_run_used_is_shown_and_the_chosen_ones_are_marked(tmp_path):
    """Fig. 7.20 (Theorem 3): the [controller] values appear; ju and delta are not in the thesis, u_min/u_max are."""
    (r,) = run_studies(select_studies(["7.20"]), tmp_path, progress=False, animations=False)
    rows = {p["key"]: p for p in r.parameters}
    assert rows["controller.ju"]["value"] == '"minimal"' and rows["controller.ju"]["given"] is False
    assert rows["controller.delta"]["given"] is False
    assert rows["controller.u_min"]["given"] is True and rows["controller.law"]["value"] == '"theorem3"'
    assert r.verdict == "differs" and "expected.input_min" in {c["metric"] for c in r.checks}  # the thesis's limits
    page = write_report([r], tmp_path / "report.html").read_text()
    assert "controller.ju" in page and "not in the thesis" in page and "thesis L2430" in page
    assert 'id="verdict-counts"' in page and "0 reproduced, 1 differs, 0 inconclusive, 0 not applicable" in page


def test_every_check_value_has_a_source_and_the_loader_requires_one():
    for s in load_studies():
        for c in s.checks:
            assert c.ref is not None or c.source.startswith(SOURCES), (s.figure, c.text)
    raw = {"figure": "9.4", "section": "x", "caption": "c", "claim": "c", "scenario": "ball-beam",
           "check": [{"text": "t", "metric": "final_error", "op": "<=", "value": 0.1}]}
    with pytest.raises(ScenarioError, match="needs source"):
        _study(raw, "study 9.4")


def test_tension_and_effort_checks_name_the_input_they_measure():
    """A check on the applied (saturated) input says so and is paired with a convergence check of the same study."""
    for s in load_studies():
        for c in s.checks:
            if "requested" in c.metric:
                assert "requested" in c.text, (s.figure, c.text)
            elif c.metric.split(":")[0].removeprefix("leg1_").removeprefix("leg2_") in (
                    "min_input", "max_input", "max_abs_input", "bounds_exceeded") or c.metric.startswith("min_input_first"):
                assert "applied" in c.text, (s.figure, c.text)
                assert any(o.metric.endswith("final_error") for o in s.checks), s.figure


def test_every_expected_value_of_the_studies_scenarios_has_a_source():
    from idapbc.scenarios import load_scenario

    names = sorted({s.scenario for s in load_studies() if s.scenario})
    for name in names:
        exp = load_scenario(name).config.get("expected", {})
        sources = exp.get("source", {})
        for key in exp:
            if key == "source":
                continue
            assert str(sources.get(key, "")).startswith(SOURCES), (name, key, sources.get(key))
    exp = load_scenario("spidercrane-theorem3").config["expected"]  # the thesis's limits (L2430), not the run's extremes
    assert exp["input_min"] == [-3.0, 22.0] and exp["input_max"] == [3.0, 28.0]
    assert "L2430" in exp["source"]["input_min"]
