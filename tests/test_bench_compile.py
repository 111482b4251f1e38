"""benchmarks/bench_compile.py on one scenario (the full run over the catalog is the benchmark itself)."""

import json
import sys

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_compile")


def test_one_scenario_with_repeats_prints_the_least_and_every_time(bench, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["bench_compile.py", "--only", "vtol", "--repeat", "2", "--json"])
    bench.main()
    report = json.loads(capsys.readouterr().out)
    row = report["scenarios"]["vtol"]
    assert len(row["cold_all_s"]) == 2 and row["cold_s"] == min(row["cold_all_s"]) > 0
    assert len(row["cached_all_s"]) == 2 and row["cached_s"] == min(row["cached_all_s"]) > 0
    assert row["backend"] == "llvm" and report["repeat"] == 2
    assert report["median_cold_s"] == row["cold_s"] and report["median_cold_every_s"] >= row["cold_s"]


def test_a_repeat_below_one_is_refused(bench, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["bench_compile.py", "--repeat", "0"])
    with pytest.raises(SystemExit) as exc:
        bench.main()
    assert exc.value.code == 2
