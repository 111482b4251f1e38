"""benchmarks/bench_identity.py on one scenario (the oracle over the whole catalog is the benchmark itself)."""

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_identity")


def test_a_record_compares_equal_to_a_second_run_and_a_changed_bit_is_reported(bench, tmp_path, capsys):
    first = tmp_path / "first.json"
    assert bench.main(["--only", "planar-point-3", "--out", str(first)]) == 0
    record = json.loads(first.read_text())["scenarios"]["planar-point-3"]
    assert set(record) == {"run", "batch_lanes", "batch_scalar", "batch_plant", "batch_options", "export_c"}
    assert all("error" not in record[k] for k in record), record
    assert record["batch_lanes"]["metrics"] == record["batch_scalar"]["metrics"]  # lanes: the same numbers
    assert bench.main(["--only", "planar-point-3", "--compare", str(first)]) == 0
    capsys.readouterr()

    changed = json.loads(first.read_text())
    metrics = changed["scenarios"]["planar-point-3"]["run"]["metrics"]
    metrics["Hd_final"] = float.fromhex(metrics["Hd_final"]).__add__(1e-12).hex()
    second = tmp_path / "changed.json"
    second.write_text(json.dumps(changed))
    assert bench.main(["--only", "planar-point-3", "--compare", str(second)]) == 1
    assert "/planar-point-3/run/metrics/Hd_final:" in capsys.readouterr().out


def test_differences_name_each_path():
    bench = load_benchmark("bench_identity")
    old = {"a": {"x": [1, 2], "y": "0x1p+0"}, "gone": 1}
    new = {"a": {"x": [1, 3], "y": "0x1p+0"}, "new": 2}
    assert bench.differences(old, new) == ["/a/x[1]: 2 -> 3", "/gone: only in the old file", "/new: only in the new file"]
    assert bench.exact({"v": 0.1, "n": None, "i": 3}) == {"i": 3, "n": None, "v": (0.1).hex()}
