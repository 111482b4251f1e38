"""The generated control law does not depend on the process: fresh interpreters (empty cache, different hash
seeds) design and generate code for the same scenarios, and the C sources are byte for byte the same.

Regression: J2's cosmetic ``simplify`` ran under a 0.3 s wall-clock budget (``cancel`` under 0.5 s), so the
acrobot's law had one form on an idle machine and another on a loaded one (likewise the pendubot's).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

SCENARIOS = ("acrobot", "pendubot", "spatial-ucdr-md")  # J2 by (4.14) in each; the last a cable robot

_CHILD = textwrap.dedent(
    """
    import hashlib, json, pathlib, sys, tempfile
    from idapbc.interop import export_c
    from idapbc.scenarios import load_scenario
    out = {}
    for name in sys.argv[1:]:
        d = pathlib.Path(tempfile.mkdtemp())
        export_c(load_scenario(name), d)
        out[name] = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir()) if p.is_file()}
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_generated_code_identical_across_processes(tmp_path):
    procs = []
    for k, seed in enumerate(("1", "2", "3")):
        cache = tmp_path / f"cache{k}"
        cache.mkdir()
        env = {**os.environ, "IDAPBC_CACHE_DIR": str(cache), "PYTHONHASHSEED": seed, "PYTHONWARNINGS": "ignore"}
        procs.append(subprocess.Popen([sys.executable, "-c", _CHILD, *SCENARIOS], env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True))
    results = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
        results.append(json.loads(out.strip().splitlines()[-1]))
    for name in SCENARIOS:
        assert results[0][name], f"{name}: no code generated"
        for other in results[1:]:
            assert other[name] == results[0][name], f"{name}: generated code differs between processes"
