"""benchmarks/bench_backend.py on a few calls (the figures themselves are the benchmark's)."""

import json

from _helpers import load_benchmark


def test_quick_run_agrees_and_prints_json(capsys):
    bench = load_benchmark("bench_backend")
    assert bench.main(["--only", "planar-ucdr", "--calls", "2000", "--repeat", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (row,) = report["rows"]
    assert report["all_agree"] and row["agree"] and row["segments"] == 1
    for key in ("ours_compile_s", "symengine_compile_s", "ours_ns_per_call", "symengine_ns_per_call", "copy_only_ns_per_call"):
        assert row[key] > 0


def test_more_cables_than_coordinates_split_at_the_distribution(capsys):
    bench = load_benchmark("bench_backend")
    import idapbc

    loop = idapbc.load_scenario("planar-point-3").native  # n = 2, m = 3
    mod = loop.module
    args, segments, dist_args = bench._symengine_segments(loop.path.read_text(), 2 * mod.N + mod.NZ, mod.LAYOUT["size"])
    assert len(segments) == 2 and dist_args is not None and len(dist_args) == 8
    assert {a for (a, _), _ in segments[-1]} == {"dx", "w"}


def test_bad_inputs_exit_2(capsys):
    bench = load_benchmark("bench_backend")
    assert bench.main(["--calls", "0"]) == 2
    assert bench.main(["--only", "no-such-robot"]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert bench.main(["--only", "planar-point-3", "--calls", "2000", "--repeat", "1", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["rows"]
    assert row["agree"] and row["segments"] == 2
