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
    assert set(first) >= {"runs", "converged", "wall_s", "throughput_per_s", "metrics"}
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
    from dask.distributed import LocalCluster

    kw = dict(vary=["simulation.q0[0]=3.9:4.1:3"], overrides=SET, chunk_size=1)
    sweep("planar-ucdr", out=tmp_path / "a", **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = sweep("planar-ucdr", out=tmp_path / "b", scheduler=cluster.scheduler_address, **kw)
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
