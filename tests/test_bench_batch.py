"""benchmarks/bench_batch.py on tiny batches (the full run, against the baseline commit, is the benchmark itself)."""

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_batch")


def test_quick_run_prints_one_json_object(bench, capsys):
    assert bench.main(["--quick", "--baseline", "none"]) == 0
    report = json.loads(capsys.readouterr().out)
    runs = report["runs"]
    assert set(runs) == {"planar B=64 T=2.0", "planar B=128 T=2.0", "planar-nominal B=64 T=2.0"}
    for key, row in runs.items():
        assert row["B"] == int(key.split("B=")[1].split()[0]) and row["runs_per_s"] > 0 and row["cpu_us_per_run"] > 0
        assert row["rhs_evaluations_mean"] > 12  # at least one DOP853 step per run
        assert "ratio" not in row  # no baseline asked for
        assert row["identical_metrics_lanes"] is True and row["ratio_lanes"] > 0  # lanes against one run at a time
    assert report["planar_20s_runs_per_s_best"] is None or report["planar_20s_runs_per_s_best"] > 0
    assert report["identical_metrics"] is True and report["ratio_lanes_min"] <= report["ratio_lanes_max"]


def test_bad_inputs_exit_2(bench, capsys):
    assert bench.main(["--quick", "--baseline", "no-such-revision-xyz"]) == 2
    assert "not a commit" in capsys.readouterr().err
    assert bench.main(["--rounds", "0"]) == 2
    assert bench.main(["--sizes"]) == 2
