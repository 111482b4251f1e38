"""Shared pieces of the tests: a benchmark script (or another test module) loaded as a module, and the slider3
system file of the certificate and benchmark tests."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]

# a 3-DOF slider with two inputs, written as a [system] file (tests/test_kinetic.py builds the same model in Python)
SLIDER3 = """
[system]
name = "slider3"
coordinates = ["q1", "q2", "q3"]
parameters = { k = 2.0 }
M = [["1", "0", "0"], ["0", "1", "0"], ["0", "0", "1 + q2**2"]]
V = "k*(1 - cos(q2))"
G = [["1", "0"], ["0", "0"], ["0", "1"]]
domain = [[-1, 1], [-1, 1], [-1, 1]]
"""


def load_module(path: Path, name: str | None = None) -> ModuleType:
    """The Python file at ``path`` as a module (benchmark scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name or path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_benchmark(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module."""
    return load_module(ROOT / "benchmarks" / f"{name}.py")
