"""``idapbc tune`` (issue 25, item 4): design by specification.

Fast checks of the specification parsing and the search's determinism; the planar study (``tune planar-ucdr
--inputs 1:60``) is checked against a dense simulated sample of its invariant set with saturation off.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from idapbc.cli._main import main
from idapbc.errors import ScenarioError
from idapbc.scenarios import load_scenario
from idapbc.scenarios._tune import GainRange, _leg_box, _lhs, free_gains, parse_gain_ranges, parse_limits, parse_region


def test_limits_region_and_gain_ranges_parse_or_name_the_problem():
    assert parse_limits("1:60", 2, ["T1", "T2"]) == ([1.0, 1.0], [60.0, 60.0])
    assert parse_limits("1:60, 2:50", 2, ["T1", "T2"]) == ([1.0, 2.0], [60.0, 50.0])
    for bad, words in [("60:1", "must be below"), ("1:60,1:60,1:60", "one LO:HI for every input"), ("a:b", "finite"), ("1-60", "LO:HI")]:
        with pytest.raises(ScenarioError, match=words):
            parse_limits(bad, 2, ["T1", "T2"])
    names = ["x", "y", "theta"]
    assert parse_region(["x=3.5:4.5,y=-2.5:-1.5"], names, [4.0, -2.0, 0.0]) == [(3.5, 4.5), (-2.5, -1.5), (0.0, 0.0)]
    assert parse_region([], names, [4.0, -2.0, 0.0]) is None
    with pytest.raises(ScenarioError, match="unknown coordinate 'z'"):
        parse_region(["z=0:1"], names, [4.0, -2.0, 0.0])
    sc = load_scenario("planar-ucdr")
    assert [(g.key, g.value, g.lo, g.hi) for g in free_gains(sc)] == [
        ("design.gains.k3", 0.1, 0.01, 0.4),
        ("design.gains.k4", 0.1, 0.01, 0.4),
        ("design.Kv", 3.0, 0.3, 12.0),
    ]
    got = parse_gain_ranges(["Kv=0.5:2", "design.gains.k3=0.05:0.2"], sc)
    assert [(g.key, g.lo, g.hi) for g in got] == [("design.Kv", 0.5, 2.0), ("design.gains.k3", 0.05, 0.2)]
    with pytest.raises(ScenarioError, match="not one of the scenario's gains"):
        parse_gain_ranges(["kq=1:2"], sc)
    with pytest.raises(ScenarioError, match="LO < HI"):
        parse_gain_ranges(["Kv=2:1"], sc)


def test_region_per_leg_syntax():
    """``COORD=LO:HI`` applies to every leg (other coordinates at the leg's own start), ``COORD@K=LO:HI`` to leg K."""
    names = ["x", "y", "theta"]
    legs = [[0.73, -1.04, 0.0], [0.58, -0.914, -0.394]]
    got = parse_region(["x=0.5:0.6", "y@1=-1:-0.9"], names, legs[0], legs)
    assert got == {"legs": [[(0.5, 0.6), (-1.04, -1.04), (0.0, 0.0)], [(0.5, 0.6), (-1.0, -0.9), (-0.394, -0.394)]]}
    assert parse_region(["theta@0=-0.1:0.1"], names, legs[0], legs) == {"legs": [[(0.73, 0.73), (-1.04, -1.04), (-0.1, 0.1)], None]}
    assert parse_region(["x@1=0:1", "x=2:3"], names, legs[0], legs)["legs"][1][0] == (0.0, 1.0)  # a leg's own item wins
    for bad, words in [(["x@2=0:1"], "legs 0 to 1"), (["x@a=0:1"], "LEG must be a leg number"), (["x=1:0"], "LO <= HI")]:
        with pytest.raises(ScenarioError, match=words):
            parse_region(bad, names, legs[0], legs)
    with pytest.raises(ScenarioError, match="no legs"):
        parse_region(["x@1=0:1"], names, legs[0])
    assert (
        _leg_box(None, 1) is None
        and _leg_box([(0.0, 1.0)], 3) == [(0.0, 1.0)]
        and _leg_box({"legs": [None, [(1.0, 2.0)]]}, 1) == [(1.0, 2.0)]
    )


@pytest.mark.slow
def test_region_applies_to_the_leg_it_names():
    """aras-ucdr (two legs): ``--region x@1=0.55:0.6`` raises leg 1's set level (its own start, leg 0's target at
    rest: 1.744) to the region's (1.995) and leaves leg 0's (2.045, from simulation.q0) alone (one screened
    candidate, the scenario's gains)."""
    from idapbc.scenarios._bounds_study import _legs
    from idapbc.scenarios._tune import evaluate_candidate

    base = load_scenario("aras-ucdr")
    starts = [s[0][0] for _, s, _ in _legs(base)]
    spec = dict(scenario="aras-ucdr", overrides=[], gains={}, lower=[0.5, 0.5], upper=[20.0, 20.0], seed=0, samples=100, stage="screen")
    own = evaluate_candidate(dict(spec, region=None))
    boxed = evaluate_candidate(dict(spec, region=parse_region(["x@1=0.55:0.6"], list(base.model.coordinate_names), starts[0], starts)))
    assert own["ok"] and boxed["ok"]
    assert own["set_levels"][0] == pytest.approx(boxed["set_levels"][0]) == pytest.approx(2.0448, abs=1e-3)
    assert own["set_levels"][1] == pytest.approx(1.7440, abs=1e-3) and boxed["set_levels"][1] == pytest.approx(1.9954, abs=1e-3)


def test_gain_scale_and_latin_hypercube():
    g = GainRange("design.Kv", 3.0, 0.3, 12.0)
    assert g.log and g.at(0.0) == pytest.approx(0.3) and g.at(1.0) == pytest.approx(12.0)
    assert g.at(0.5) == pytest.approx(np.sqrt(0.3 * 12.0))  # geometric midpoint
    assert g.unit(g.at(0.3)) == pytest.approx(0.3)
    a = _lhs(3, 10, np.random.default_rng(4))
    b = _lhs(3, 10, np.random.default_rng(4))
    assert np.array_equal(a, b)  # seeded
    for j in range(3):  # one point in each of the 10 strata of every coordinate
        assert sorted(np.floor(a[:, j] * 10).astype(int).tolist()) == list(range(10))


def test_bad_input_exits_2_with_one_line(capsys):
    assert main(["tune", "planar-ucdr", "--inputs", "60:1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "LO = 60 must be below HI = 1" in err[0]
    assert main(["tune", "planar-ucdr-smc", "--inputs", "1:60", "--quiet", "--json"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert "is not the IDA-PBC law" in out["error"]


@pytest.mark.slow
def test_the_search_gives_the_same_answer_in_process_and_on_dask():
    """Screen only (--verify 0: exit 1, nothing verified), 2 candidates: the same candidates, rates and sampled
    ranges in this process and on a one-worker Dask cluster (results are read in submission order)."""
    from dask.distributed import LocalCluster

    from idapbc.scenarios import tune

    kw = dict(gains=["Kv=0.5:2"], budget=2, verify=0, samples=400, seed=3)
    local = tune("planar-ucdr", "1:60", **kw)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = tune("planar-ucdr", "1:60", scheduler=cluster.scheduler_address, **kw)

    def key(res):
        return [(c["gains"], c.get("rate"), c.get("sampled"), c.get("ok")) for c in res["candidates"]]

    assert len(local["candidates"]) == 2 and all(c["ok"] for c in local["candidates"])
    assert key(local) == key(remote)
    assert local["candidates"][0]["gains"] == {"design.Kv": 3.0}  # the scenario's own gains come first
    assert not local["found"] and local["verified"] == 0


def _dense_unsaturated_extremes(config, base_dir, starts):
    """Simulate the tuned scenario from each start with saturation off; the unsaturated inputs' extremes."""
    from idapbc.scenarios import Scenario

    first = Scenario(name="tuned", source="tuned.toml", config=config, base_dir=base_dir)
    lo, hi = np.inf, -np.inf
    for q0, p0 in starts:
        cfg = json.loads(json.dumps(config))
        cfg["simulation"].update(q0=[float(v) for v in q0], p0=[float(v) for v in p0], saturate=False)
        sc = Scenario(name="tuned", source="tuned.toml", config=cfg, base_dir=base_dir)
        sc.preset(
            **{
                k: first.built(k)
                for k in ("model", "design", "certificate", "compiled", "controller", "native")
                if first.built(k) is not None
            }
        )
        traj = sc.run()
        assert traj.metrics["stop_reason"] == "completed"
        u = traj.u_unsat
        lo, hi = np.minimum(lo, u.min(axis=0)), np.maximum(hi, u.max(axis=0))
        _ = first.controller  # the first run built the pieces the next ones share
    return lo, hi


def _check_found(res, lower, upper, samples, seed=1):
    """The chosen gains are certified, their guaranteed range fits, and runs from a dense seeded sample of the
    invariant set (q and p, half on the momentum ellipsoid) with saturation off keep every input inside it."""
    from idapbc.scenarios import Scenario
    from idapbc.scenarios._tune import _region_starts, _sample_set

    assert res["found"], res["verifications"]
    ch = res["chosen"]
    assert ch["proved"] and ch["fits"] and all(s in ("certified", "region-certified") for s in ch["certificate"])
    for (a, b), lo, hi in zip(ch["guaranteed"], lower, upper, strict=True):
        assert lo <= a <= b <= hi
    sc = Scenario(name="tuned", source="tuned.toml", config=res["config"])
    sim = res["config"]["simulation"]
    starts = [(sim["q0"], sim.get("p0", [0.0] * len(sim["q0"])))]
    if isinstance(res["region"], list):  # a --region box: the set through its starts, as tune bounded it
        starts = _region_starts({"region": res["region"]}, sc.design, starts, 0)
    Q, P = _sample_set(sc.design, starts, samples, seed)
    assert Q.shape[0] == samples
    u_lo, u_hi = _dense_unsaturated_extremes(res["config"], None, list(zip(Q, P, strict=True)))
    g = np.array(ch["guaranteed"], dtype=float)
    assert np.all(u_lo >= g[:, 0]) and np.all(u_hi <= g[:, 1])  # the enclosure holds along the runs
    assert np.all(u_lo >= np.asarray(lower)) and np.all(u_hi <= np.asarray(upper))
    return u_lo, u_hi


@pytest.mark.slow
def test_tune_ball_beam_finds_faster_gains_that_keep_the_torque_in_bounds(tmp_path, capsys):
    """ball-beam, |torque| <= 20 from the scenario's start: the CLI exits 0 and writes tuned.toml, tradeoff.png and
    tune.json; the chosen gains are faster than the scenario's (kp = Kv = 5: rate 0.274 1/s) and 40 runs from
    the invariant set with saturation off keep the torque inside the guaranteed range and the limits."""
    out = tmp_path / "t"
    assert main(["tune", "ball-beam", "--inputs=-20:20", "--candidates", "6", "--verify", "1", "--quiet", "--json", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {p.name for p in out.iterdir()} == {"tuned.toml", "tradeoff.png", "tune.json"}
    thesis = res["thesis"]["screen"]
    assert thesis["gains"] == {"design.gains.kp": 5.0, "design.Kv": 5.0} and thesis["rate"] == pytest.approx(0.2737, abs=1e-3)
    assert res["chosen"]["rate"] > thesis["rate"]
    from idapbc.scenarios import load_scenario as load

    tuned = load(out / "tuned.toml")
    assert tuned.config["design"]["Kv"] == pytest.approx(res["chosen"]["gains"]["design.Kv"])
    res["config"] = dict(tuned.config)
    _check_found(res, [-20.0], [20.0], samples=40)


@pytest.mark.slow
def test_tune_planar_ucdr_fits_1_to_60_newton_from_the_study_region():
    """The issue's 'done when': certified gains whose guaranteed tensions fit [1, 60] N from the planar study's
    region (the set of Hd through the study's start (4, -2, 0) at rest), checked by simulating a dense sample of it
    with saturation off.  The thesis's gains (k3 = k4 = 0.1, Kv = 3) are verified too and do not fit (T2's
    guaranteed lower end is about -11 N).  The search space is one a user would state (gains a few times below the
    thesis's); the full default search (48 candidates, 6 verified) finds k3 = 0.047, k4 = 0.041, Kv = 0.90 with
    guaranteed [4.17, 27.85] x [1.68, 24.29] N."""
    from idapbc.scenarios import tune

    res = tune("planar-ucdr", "1:60", gains=["k3=0.02:0.08,k4=0.02:0.08,Kv=0.5:1.5"], budget=8, verify=2, seed=0)
    thesis = res["thesis"]["verify"]
    assert thesis["proved"] and not thesis["fits"] and thesis["guaranteed"][1][0] < 0.0
    _check_found(res, [1.0, 1.0], [60.0, 60.0], samples=60)


@pytest.mark.slow
def test_tune_planar_ucdr_from_a_region_near_the_target_is_certified_and_simulation_agrees():
    """``tune planar-ucdr --inputs 1:60 --region x=2.7:3.3,y=-3.8:-3.2`` (12 candidates, 3 verified) chose
    k3 = 0.0939, k4 = 0.0352, Kv = 2.656 (rate 0.553 1/s; guaranteed T1 [6.59, 24.2], T2 [3.01, 21.7] N).  Those
    gains, verified again (one candidate), fit [1, 60] N, and runs from a dense sample of their invariant set with
    saturation off keep both tensions inside the guaranteed range."""
    from idapbc.scenarios import tune

    chosen = ["design.gains.k3=0.0939143", "design.gains.k4=0.0352048", "design.Kv=2.65626"]
    res = tune("planar-ucdr", "1:60", overrides=chosen, region=["x=2.7:3.3,y=-3.8:-3.2"], gains=["Kv=2.6:2.7"], budget=1, verify=1)
    assert res["chosen"] is not None and res["chosen"]["gains"] == {"design.Kv": 2.65626}
    assert res["chosen"]["rate"] == pytest.approx(0.5533, abs=1e-3)
    _check_found(res, [1.0, 1.0], [60.0, 60.0], samples=60)


def test_the_best_fitting_verified_candidate_is_chosen(monkeypatch):
    """A stand-in for the candidate evaluation (planar-ucdr's Kv the only gain): the fast gains (Kv > 3) have a
    loose enclosure, so the measured overestimate makes the search skip the scenario's own gains (Kv = 3, rate 0.3)
    and verify a slow one that fits (rate < 0.03); the scenario's gains, verified last, fit too and are faster:
    they are the answer, not the first fitting candidate."""
    import idapbc.scenarios._tune as t

    def fake(spec):
        kv = spec["gains"]["design.Kv"]
        rate = 0.3 if kv == 3.0 else (kv / 10 if kv > 3 else kv / 100)
        sampled = [[19.0, 21.0]] * 2 if kv < 3 else [[14.0, 26.0]] * 2
        out = {
            "gains": dict(spec["gains"]),
            "stage": spec["stage"],
            "ok": True,
            "rate": rate,
            "certificate": ["certified"],
            "settling_time": 10.0,
            "runs_completed": True,
            "seconds": 0.0,
        }
        if spec["stage"] == "screen":
            return out | {"sampled": sampled, "sampled_margin": float(min(a - 1.0 for a, _ in sampled))}
        g = [[8.0, 32.0]] * 2 if kv == 3.0 else ([[-20.0, 60.0]] * 2 if kv > 3 else [[17.0, 23.0]] * 2)
        margin = min(min(a - 1.0, 60.0 - b) for a, b in g)
        return out | {"proved": True, "evaluations": 1, "level": [1.0], "guaranteed": g, "margin": margin, "fits": margin >= 0}

    monkeypatch.setattr(t, "evaluate_candidate", fake)
    res = t.tune("planar-ucdr", "1:60", gains=["Kv=0.5:20"], budget=6, verify=3, seed=0)
    kvs = [v["gains"]["design.Kv"] for v in res["verifications"]]
    assert kvs[0] > 3 and kvs[1] < 3 and kvs[2] == 3.0  # loose fast one, slow fitting one, then the scenario's
    assert res["found"] and res["chosen"]["gains"] == {"design.Kv": 3.0} and res["chosen"]["rate"] == 0.3
