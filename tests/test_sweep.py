"""Sweeps (grid, Monte Carlo, resume, Dask) and regions of attraction."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from idapbc.cli import main
from idapbc.errors import ScenarioError
from idapbc.scenarios import load_scenario, sweep
from idapbc.scenarios._roa import level_set_estimate, region_of_attraction
from idapbc.scenarios._sweep import parse_sample, parse_vary, sweep_runs

VARY = ["simulation.q0[0]=3.8:4.2:3", "simulation.q0[1]=-2.2:-1.8:2"]
SAMPLE = ["plant.params.m=normal(2.0,0.02)"]
SET = ["simulation.t_final=6", "simulation.samples=61"]


def same(a, b):
    """Equal tables (NaN equals NaN: a run that did not settle has settling_time NaN)."""
    return a.keys() == b.keys() and all(
        np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=np.asarray(a[k]).dtype.kind == "f") for k in a)


def test_parse_and_run_table():
    assert parse_vary("simulation.q0[1]=-3:-1:5")[1].tolist() == [-3.0, -2.5, -2.0, -1.5, -1.0]
    assert parse_sample("plant.params.m=uniform(1.5,2.5)") == ("plant.params.m", "uniform", 1.5, 2.5)
    keys, rows = sweep_runs([parse_vary(v) for v in VARY], [parse_sample(s) for s in SAMPLE], samples=4, seed=3)
    assert keys == ["simulation.q0[0]", "simulation.q0[1]", "plant.params.m"] and rows.shape == (24, 3)
    _, again = sweep_runs([parse_vary(v) for v in VARY], [parse_sample(s) for s in SAMPLE], samples=4, seed=3)
    assert np.array_equal(rows, again)
    for bad, msg in [("simulation.q0[1]=1:2", "start:stop:count"), ("q0=1:2:3", "scenario key"),
                     ("plant.params.m=normal(1,-1)", "sigma")]:
        with pytest.raises(ScenarioError, match=msg):
            (parse_sample if "normal" in bad else parse_vary)(bad)


def test_sweep_in_process_resume_and_formats(tmp_path):
    out = tmp_path / "sw"
    first = sweep("planar-ucdr", vary=VARY, sample=SAMPLE, samples=2, seed=5, overrides=SET, out=out, chunk_size=4)
    assert first["runs"] == 12 and first["chunks"] == 3 and first["resumed_chunks"] == 0
    assert set(first) >= {"runs", "converged", "wall_s", "setup_s", "throughput_per_s", "metrics"}
    # the runs' rate: the time of building (or loading) the scenario's loop before the first chunk set apart
    assert 0.0 <= first["setup_s"] < first["wall_s"]
    assert first["throughput_per_s"] == pytest.approx(first["computed_runs"] / (first["wall_s"] - first["setup_s"]))
    assert set(first["metrics"]["final_error"]) == {"min", "median", "max"}
    table = pq.read_table(out / "results.parquet").to_pydict()
    assert table["run"] == list(range(12)) and len(table["plant.params.m"]) == 12
    # interrupted sweep: one chunk lost, resumed from the others with identical results
    (out / "chunks" / "chunk-00001.parquet").unlink()
    again = sweep("planar-ucdr", vary=VARY, sample=SAMPLE, samples=2, seed=5, overrides=SET, out=out, chunk_size=4)
    assert again["resumed_chunks"] == 2 and again["computed_runs"] == 4
    assert same(pq.read_table(out / "results.parquet").to_pydict(), table)
    with pytest.raises(ScenarioError, match="different sweep"):
        sweep("planar-ucdr", vary=VARY, seed=6, overrides=SET, out=out, chunk_size=4)
    csv = sweep("planar-ucdr", vary=VARY, sample=SAMPLE, samples=2, seed=5, overrides=SET, out=tmp_path / "c",
                fmt="csv", chunk_size=5)
    text = (tmp_path / "c" / "results.csv").read_text().splitlines()
    assert len(text) == 13 and text[0].startswith("run,simulation.q0[0]")
    assert csv["metrics"]["final_error"] == first["metrics"]["final_error"]  # chunking does not change results


def test_sweep_structural_key_builds_its_own_design():
    s = sweep("planar-ucdr", vary=["design.gains.k3=0.1:0.2:2", "simulation.q0[0]=3.9:4.1:2"], overrides=SET)
    assert s["runs"] == 4 and s["stop_reasons"] == {"completed": 4}


def test_sweep_cli_json(capsys, tmp_path):
    code = main(["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3.9:4.1:2", "--sample",
                 "plant.params.m=uniform(1.95,2.05)", "--samples", "2", "--seed", "1", "--json", "--no-progress",
                 *sum([["--set", s] for s in SET], []), "--out", str(tmp_path / "o"), "--format", "csv"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rep = json.loads(out)
    assert rep["runs"] == 4 and rep["throughput_per_s"] > 0
    assert main(["sweep", "planar-ucdr", "--vary", "simulation.q9=1:2:3"]) == 2
    assert "simulation.q9: unknown key" in capsys.readouterr().err
    assert main(["sweep", "planar-ucdr", "--vary", "plant.params.mass=1:2:3"]) == 2
    assert "unknown parameter 'mass'" in capsys.readouterr().err


def test_sweep_on_a_local_dask_cluster_gives_identical_results(tmp_path):
    kw = dict(vary=VARY, sample=SAMPLE, samples=1, seed=2, overrides=SET + ["simulation.control_rate=50",
                                                                          "simulation.noise=0.001"], chunk_size=2)
    local = sweep("planar-ucdr", out=tmp_path / "a", **kw)
    dask = sweep("planar-ucdr", out=tmp_path / "b", workers=2, **kw)
    assert dask["runs"] == local["runs"] == 6
    a = pq.read_table(tmp_path / "a" / "results.parquet").to_pydict()
    b = pq.read_table(tmp_path / "b" / "results.parquet").to_pydict()
    assert same(a, b)


def test_level_set_estimate_of_a_bowl():
    x = np.linspace(-1, 1, 21)
    X, Y = np.meshgrid(x, x, indexing="ij")
    c, comp = level_set_estimate(X**2 + Y**2, (10, 10))
    assert c == pytest.approx(1.0)
    assert np.array_equal(comp, X**2 + Y**2 < 1.0)


def test_roa_cli_writes_table_plot_and_summary(capsys, tmp_path):
    code = main(["roa", "planar-ucdr", "--grid", "x=3.0:5.0:5", "--grid", "y=-4.0:-2.0:5", "--set", "simulation.t_final=15",
                 "--out", str(tmp_path), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rep = json.loads(out)
    assert rep["points"] == 25 and rep["converged"] >= rep["estimate_points_converged"]
    assert rep["estimate_contained"] in (True, None)
    for name in ("roa.parquet", "roa.json", "roa.png"):
        assert (tmp_path / name).stat().st_size > 0
    roa = region_of_attraction(load_scenario("planar-ucdr", ["simulation.t_final=15"]), ["x=3.0:5.0:5", "y=-4.0:-2.0:5"])
    assert roa.summary() == rep


def test_sweep_on_an_existing_scheduler_address(tmp_path):
    from dask.distributed import Client, LocalCluster

    from idapbc.scenarios._loop_cache import loop_cache_info

    kw = dict(vary=["simulation.q0[0]=3.9:4.1:3"], overrides=SET, chunk_size=1)
    sweep("planar-ucdr", out=tmp_path / "a", **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = sweep("planar-ucdr", out=tmp_path / "b", scheduler=cluster.scheduler_address, **kw)
        with Client(cluster) as client:  # each worker built its loop once and kept it between its chunks
            infos = list(client.run(loop_cache_info).values())
    assert all(i["builds"] <= 1 for i in infos) and sum(i["builds"] + i["hits"] for i in infos) == 3
    assert sum(i["hits"] for i in infos) >= 1
    assert remote["runs"] == 3 and remote["chunks"] == 3
    assert same(pq.read_table(tmp_path / "a" / "results.parquet").to_pydict(),
                pq.read_table(tmp_path / "b" / "results.parquet").to_pydict())
    with pytest.raises(ScenarioError, match="not both"):
        sweep("planar-ucdr", scheduler=cluster.scheduler_address, workers=2, **kw)


def test_sweep_survives_a_lost_worker(tmp_path):
    import os

    def kill_one_worker(client):
        workers = sorted(client.scheduler_info()["workers"])
        try:
            client.run(lambda: os._exit(1), workers=workers[:1])  # the nanny restarts it; its chunks are redone
        except Exception:  # noqa: BLE001 - the killed worker cannot answer
            pass

    kw = dict(vary=["simulation.q0[0]=3.9:4.1:4"], overrides=SET, chunk_size=1)
    sweep("planar-ucdr", out=tmp_path / "a", **kw)
    lost = sweep("planar-ucdr", out=tmp_path / "b", workers=2, submit_hook=kill_one_worker, **kw)
    assert lost["runs"] == 4
    assert same(pq.read_table(tmp_path / "a" / "results.parquet").to_pydict(),
                pq.read_table(tmp_path / "b" / "results.parquet").to_pydict())


def test_sweep_converged_tol_is_an_option_and_printed(capsys, tmp_path):
    """Issue 14: the convergence threshold is --converged-tol (default expected.final_error_max), in the summary;
    the summary names the table format actually written."""
    args = ["sweep", "planar-ucdr", "--vary", "simulation.q0[0]=3.9:4.1:2", "--no-progress",
            *sum([["--set", s] for s in SET], [])]
    assert main([*args, "--out", str(tmp_path / "a"), "--format", "csv"]) == 0
    out = capsys.readouterr().out
    assert "(|q(T) - q*| <= 0.001)" in out and f"wrote {tmp_path / 'a'}/results.csv, summary.json" in out
    assert (tmp_path / "a" / "results.csv").is_file()
    assert main([*args, "--converged-tol", "1e-12", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    # 6 s runs settle to ~1e-3, not to 1e-12: none converged by the tighter threshold, and it is reported
    assert rep["converged_tol"] == 1e-12 and rep["converged"] == 0 and rep["runs"] == 2
    assert main([*args, "--converged-tol", "-1"]) == 2
    assert "--converged-tol -1" in capsys.readouterr().err


# issue 15: one compiled loop per process, chunks sized by the sweep, columnar tables


def _table(out):
    return pq.read_table(out / "results.parquet").to_pydict()


def test_sweep_rows_equal_a_batch_and_single_runs(tmp_path):
    """Every row of a sweep is the run a batch of simulate (and a single DOP853 run) gives for the same parameters."""
    from idapbc.scenarios._sweep import table_columns
    from idapbc.sim import METRICS, SimOptions, simulate

    sample = ["simulation.q0[0]=uniform(3.7,4.3)", "simulation.q0[1]=uniform(-2.3,-1.7)", "plant.params.m=normal(2.0,0.05)"]
    s = sweep("planar-ucdr", sample=sample, samples=40, seed=7, overrides=SET, out=tmp_path, chunk_size=16)
    assert s["runs"] == 40 and s["chunks"] == 3
    table = _table(tmp_path)
    keys, rows = sweep_runs([], [parse_sample(x) for x in sample], samples=40, seed=7)
    assert list(table) == table_columns(keys) and table["run"] == list(range(40))
    assert np.array_equal(np.column_stack([table[k] for k in keys]), rows)
    sc = load_scenario("planar-ucdr", SET)
    q0 = np.tile(np.array(sc.config["simulation"]["q0"]), (40, 1))
    q0[:, :2] = rows[:, :2]
    res = simulate(sc.native, q0, 6.0, plant_params={"m": rows[:, 2]}, options=SimOptions(samples=61))
    for m in METRICS:
        if m != "status":
            assert np.array_equal(table[m], res.metrics[m], equal_nan=True), m
    assert table["stop_reason"] == res.stop_reasons and table["converged"] == res.converged.tolist()
    for i in (0, 17, 39):
        one = sc.native.run(q0[i], None, 6.0, plant_params={"m": rows[i, 2]}, method="dop853", samples=61)
        assert table["final_error"][i] == one.metrics["final_error"] and table["stop_reason"][i] == one.metrics["stop_reason"]
        # lanes and the scalar loop: the same functions of the same library in the same order, bit for bit
        assert table["Hd_initial"][i] == one.metrics["Hd_initial"]


def test_one_compiled_loop_per_process_and_structure():
    """Chunks, sweeps and regions of attraction of one scenario structure share one loop; [simulation] keys
    (here t_final, a non-batched key) do not make a new one; a design key does, once per value."""
    from idapbc.scenarios._loop_cache import clear_loop_cache, loop_cache_info, structural_identity

    clear_loop_cache()
    kw = dict(vary=["simulation.t_final=4:6:2", "simulation.q0[0]=3.9:4.1:5"], overrides=SET, chunk_size=2)
    first = sweep("planar-ucdr", **kw)
    assert first["chunks"] == 5 and first["runs"] == 10
    assert loop_cache_info()["builds"] == 1
    sweep("planar-ucdr", **kw)
    region_of_attraction(load_scenario("planar-ucdr", ["simulation.t_final=4"]), ["x=3.9:4.1:2"])
    info = loop_cache_info()
    assert info["builds"] == 1 and info["hits"] >= 3  # one request per group of runs: t_final 4 and 6, twice, and the roa
    sweep("planar-ucdr", vary=["design.gains.k3=0.1:0.2:2"], overrides=SET, chunk_size=1)
    assert loop_cache_info()["builds"] == 2  # k3 = 0.1 is the scenario's own value: only k3 = 0.2 is new
    a, b = load_scenario("planar-ucdr", SET), load_scenario("planar-ucdr", ["design.gains.k3=0.2"])
    assert structural_identity(a) == structural_identity(load_scenario("planar-ucdr", ["plant.params.m=2.5"]))
    assert structural_identity(a) != structural_identity(b)


def test_chunks_run_together_in_process_resume_and_progress(tmp_path, capsys):
    out = tmp_path / "sw"
    kw = dict(vary=["simulation.q0[0]=3.8:4.2:5", "simulation.q0[1]=-2.2:-1.8:2"], overrides=SET, out=out)
    first = sweep("planar-ucdr", chunk_size=2, progress=True, **kw)
    err = capsys.readouterr().err
    assert "sweep" in err and "5/5" in err and "chunk" in err
    table = _table(out)
    for lost in (0, 2, 4):  # pending chunks that are not neighbours run in one batch and split back
        (out / "chunks" / f"chunk-{lost:05d}.parquet").unlink()
    again = sweep("planar-ucdr", **kw)  # no chunk size: the directory's (2), not the default
    assert again["chunks"] == 5 and again["resumed_chunks"] == 2 and again["computed_runs"] == 6
    assert same(_table(out), table) and again["metrics"] == first["metrics"]
    one = sweep("planar-ucdr", vary=kw["vary"], overrides=SET)  # default chunking: one chunk
    assert one["chunks"] == 1 and one["metrics"] == first["metrics"]


def test_slow_batches_are_one_chunk_each(monkeypatch, tmp_path):
    """A batch holds about BATCH_SECONDS of work at the measured rate: with none, every chunk is its own batch
    (the progress bar moves chunk by chunk), with the same results."""
    import idapbc.scenarios._sweep as sw

    calls = []
    run = sw.run_chunk
    monkeypatch.setattr(sw, "run_chunk", lambda spec: calls.append(len(spec["index"])) or run(spec))
    kw = dict(vary=["simulation.q0[0]=3.8:4.2:5"], overrides=SET, chunk_size=2)
    sweep("planar-ucdr", **kw)  # the loop is built (when this test runs alone, the build slows the first batch)
    calls.clear()
    fast = sweep("planar-ucdr", **kw)
    assert calls == [2, 3]  # the first chunk alone, then the rest together
    calls.clear()
    monkeypatch.setattr(sw, "BATCH_SECONDS", 0.0)
    slow = sweep("planar-ucdr", **kw)
    assert calls == [2, 2, 1] and slow["metrics"] == fast["metrics"] and slow["chunks"] == 3


def test_auto_chunk_size_is_sized_by_the_sweep():
    from idapbc.scenarios._sweep import auto_chunk_size

    assert [auto_chunk_size(n) for n in (1, 4000, 8192, 20_000, 10**6)] == [256, 256, 512, 1024, 4096]
    with pytest.raises(ScenarioError, match="positive integer"):
        sweep("planar-ucdr", vary=["simulation.q0[0]=3.9:4.1:2"], chunk_size=0)


def test_columnar_tables_encode_as_the_row_writer_did():
    """CSV fields are repr() of floats and str() of the rest, as the per-row writer wrote them; both formats
    decode back to the same columns."""
    from idapbc.scenarios._sweep import _decode, encode_table

    table = {"run": np.array([0, 1, 2, 3], dtype=np.int64),
             "x": np.array([0.1, -0.0, 1e-5, 1e16]), "converged": np.array([True, False, True, False]),
             "stop_reason": np.array(["completed", "left_box", "completed", "cable_slack"], dtype=object),
             "settling_time": np.array([np.nan, np.inf, 2.5, 1 / 3])}
    rows = [[table[c][i].item() if isinstance(table[c][i], np.generic) else table[c][i] for c in table] for i in range(4)]
    expected = "run,x,converged,stop_reason,settling_time\n" + "".join(
        ",".join(repr(v) if isinstance(v, float) else str(v) for v in row) + "\n" for row in rows)
    assert encode_table(table, "csv").decode() == expected
    assert encode_table({k: v.tolist() for k, v in table.items()}, "csv").decode() == expected  # lists too
    for fmt in ("csv", "parquet"):
        back = _decode(encode_table(table, fmt), fmt)
        assert list(back) == list(table) and same(back, table) and back["run"].dtype == np.int64


def test_level_set_estimate_equals_the_priority_flood():
    from idapbc.scenarios._roa import _flood_levels

    rng = np.random.default_rng(11)
    for shape in [(9,), (7, 6), (4, 5, 3), (1, 6), (8, 8)]:
        for plateau in (False, True):
            v = rng.normal(size=shape)
            v = np.round(v * 2) / 2 if plateau else v
            target = tuple(int(rng.integers(0, s)) for s in shape)
            c, comp = level_set_estimate(v, target)
            assert c == _flood_levels(v)[target]
            if v[target] < c:
                assert comp[target] and not np.any(comp & (v >= c))
            else:
                assert not comp.any()
    v = np.ones((5, 5))
    v[1, 1] = np.nan  # NaN values: the flood decides
    assert level_set_estimate(v, (2, 2))[0] == 1.0
