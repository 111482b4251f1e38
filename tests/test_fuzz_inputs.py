"""The 2,000-input profile of benchmarks/fuzz_inputs.py (the 100,000-input run is the benchmark itself)."""

import random

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def fuzz():
    return load_benchmark("fuzz_inputs")


def test_generator_is_seeded(fuzz, tmp_path):
    a = [fuzz.generate(random.Random(3), tmp_path, i)[:2] for i in range(50)]
    b = [fuzz.generate(random.Random(3), tmp_path, i)[:2] for i in range(50)]
    assert a == b


def test_2000_inputs_no_traceback_no_hang(fuzz):
    # the guard only detects hangs (an input still running after 60 s); it is not a performance assertion
    report = fuzz.run(2000, seed=14, guard=60.0)
    assert report["crashes"] == 0, report["crash_examples"]
    assert report["hangs"] == 0, report["hang_examples"]
    assert sum(report["targets"].values()) == 2000 and set(report["targets"]) == {"formula", "set", "file"}
    # every target both accepts and refuses inputs: the generator reaches past the first check
    for target in ("formula", "set", "file"):
        assert report["outcomes"].get(f"{target}:accepted", 0) > 0
        assert report["outcomes"].get(f"{target}:refused", 0) > 0
