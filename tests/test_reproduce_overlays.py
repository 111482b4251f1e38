"""idapbc reproduce: the printed law beside the corrected one, compared runs in the same axes, units, the table of
contents, progress lines, and worker processes that do not change a result (issue 26)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from idapbc.errors import ScenarioError
from idapbc.reproduce import Study, load_studies, run_studies, select_studies, write_report
from idapbc.reproduce._registry import _study
from idapbc.reproduce._run import _jobs_of


def _base(**kw):
    return {"figure": "9.1", "section": "x", "caption": "c", "claim": "c", "scenario": "ball-beam", **kw}


def test_registry_overlays_are_validated():
    with pytest.raises(ScenarioError, match="needs set"):
        _study(_base(overlay=[{"label": "p", "kind": "printed"}]), "t")
    with pytest.raises(ScenarioError, match="needs figure"):
        _study(_base(overlay=[{"label": "c", "kind": "compared"}]), "t")
    with pytest.raises(ScenarioError, match="kind"):
        _study(_base(overlay=[{"label": "c", "kind": "other", "figure": "7.2"}]), "t")
    with pytest.raises(ScenarioError, match="no erratum"):
        _study(_base(overlay=[{"label": "p", "kind": "printed", "set": ["a=1"], "erratum": "no-such"}]), "t")
    s = _study(_base(overlay=[{"label": "p", "kind": "printed", "cannot_run": "why"}]), "t")
    assert s.overlay[0].cannot_run == "why"


def test_every_modified_study_shows_its_printed_form_or_says_why_not():
    """A study with a corrected/substituted law that has a printed form lists it (run, or why it cannot run);
    the comparison studies of the thesis overlay the compared runs."""
    by = {s.figure: s for s in load_studies()}
    for fig in ("7.3", "7.10", "7.12", "7.18", "7.19", "7.20", "7.21", "7.24", "7.25", "7.30"):
        printed = [o for o in by[fig].overlay if o.kind == "printed"]
        assert printed and all(o.set or o.cannot_run for o in printed), fig
        assert all(o.erratum for o in printed), fig
    assert [o.set for o in by["7.30"].overlay if o.set] == [('controller.ju="optimal"',)]
    assert [o.set for o in by["7.20"].overlay if o.set] == [('controller.ju="optimal"',)]
    compared = {fig: {o.figure for o in by[fig].overlay if o.kind == "compared"} for fig in by}
    assert compared["7.17"] == {"7.18"} and compared["7.18"] == {"7.17"}  # the VTOL controllers
    assert compared["7.26"] == {"7.22"} and compared["7.28"] == {"7.22"}  # PD, joint space vs IDA-PBC on ARAS
    assert compared["7.3"] == {"7.2"} and compared["7.10"] == {"7.9"}  # SMC vs IDA-PBC
    assert compared["7.11"] == {"7.12"} and compared["7.12"] == {"7.11"}


def test_jobs_group_the_studies_that_share_a_run():
    groups = _jobs_of(select_studies(["7.13", "7.14", "7.15", "7.22", "7.23", "7.30"]))
    assert [[s.figure for s in g] for g in groups] == [["7.13", "7.14"], ["7.15"], ["7.22", "7.23"], ["7.30"]]


def test_fig_7_30_printed_law_beside_the_corrected_one(tmp_path, capsys):
    """Theorem 4 as run (ju = "minimal") reproduces Fig. 7.30; the printed J_u* in full stops 0.189 m short of q*:
    both verdicts, the erratum, the overlay in the same axes; the exact-sgn form says why it is not run."""
    (res,) = run_studies(select_studies(["7.30"]), tmp_path, animations=False, jobs=1)
    assert "reproduce [ 1/1] Fig. 7.30" in capsys.readouterr().err  # a progress line per study
    assert res.verdict == "reproduced"
    run, cannot = res.overlays
    assert run["verdict"] == "differs" and run["erratum"] == "ju-optimal-stall"
    assert run["metrics"]["final_error"] == pytest.approx(0.189, abs=5e-4)
    bad = [c for c in run["checks"] if c["ok"] is False]
    assert [c["metric"] for c in bad] == ["final_error"] and "modified" not in run["reason"]
    assert cannot["verdict"] == "cannot run" and "max_steps" in cannot["reason"]
    assert {"printed overlay: q", "printed overlay: u"} <= set(res.images)
    assert all(p.is_file() for p in res.images.values())
    units = {c["metric"]: c["unit"] for c in res.checks}
    assert units == {"min_requested_input": "N", "max_requested_input": "N", "final_error": "m"}
    page = write_report([res], tmp_path / "report.html").read_text()
    assert "side by side" in page and "ju-optimal-stall" in page and 'id="erratum-ju-optimal-stall"' in page
    assert '<span class="unit">m</span>' in page and '<nav class="toc"' in page and 'href="#top"' in page
    data = json.loads((tmp_path / "report.json").read_text())[0]
    assert data["overlays"][0]["verdict"] == "differs"


def test_worker_processes_give_the_serial_results(tmp_path):
    """Parallel and serial runs agree on every verdict, reason, check (ref checks included: 7.7 against 7.6, 7.8
    against 7.6 and 7.7, evaluated after every study ran) and metric; compared runs are drawn in both."""
    figs = ["7.6", "7.7", "7.8", "7.15", "7.17", "7.18"]
    keys = ("verdict", "reason", "checks", "metrics", "overlays", "parameters")
    par = run_studies(select_studies(figs), tmp_path / "par", animations=False, progress=False, jobs=2)
    ser = run_studies(select_studies(figs), tmp_path / "ser", animations=False, progress=False, jobs=1)
    assert [r.study.figure for r in par] == figs
    for a, b in zip(par, ser, strict=True):
        da, db = a.to_dict(), b.to_dict()
        assert {k: da[k] for k in keys} == {k: db[k] for k in keys}, a.study.figure
    by = {r.study.figure: r for r in par}
    refs = [c for c in by["7.8"].checks if "reference" in c]
    assert len(refs) == 2 and all(c["reference"] is not None for c in refs)
    assert {"compared overlay: q", "compared overlay: u"} <= set(by["7.17"].images)


def test_a_compared_study_not_run_is_said_so(tmp_path):
    (res,) = run_studies(select_studies(["7.17"]), tmp_path, animations=False, progress=False, jobs=1)
    assert res.overlays[0]["figure"] == "7.18" and not any("overlay" in k for k in res.images)
    page = write_report([res], tmp_path / "r.html").read_text()
    assert "not run in this invocation" in page


def test_overlay_kinds_are_data_only():
    s = Study(figure="9.2", section="x", caption="c", claim="c", scenario="ball-beam")
    assert s.overlay == ()


def test_bench_reproduce_prints_per_study_seconds_and_agrees_with_serial():
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "benchmarks/bench_reproduce.py", "--only", "7.15,7.16", "--no-animations",
                          "--jobs", "2", "--compare-serial"], cwd=root, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    assert out["jobs"] == 2 and set(out["studies"]) == {"7.15", "7.16"} and out["serial"]["identical"] is True
    assert out["studies"]["7.15"]["verdict"] == "not applicable" and out["total_seconds"] > 0 and out["cpu_seconds"] > 0
    assert res.stderr.count("reproduce [") == 4  # a progress line per study, parallel and serial
