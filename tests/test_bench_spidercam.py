"""benchmarks/bench_spidercam.py runs (on the small planar scenario) and prints its stage table and targets as JSON."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_spidercam.py"


def test_stage_table_is_json_with_targets():
    out = subprocess.run([sys.executable, str(SCRIPT), "--json", "--scenario", "planar-ucdr", "--cli", "0"],
                         capture_output=True, text=True, check=True, timeout=600)
    data = json.loads(out.stdout)
    cold, warm = data["stages"]["this"]["cold"], data["stages"]["this"]["warm"]
    for stage in ("model_s", "design_s", "certificate_s", "codegen_cse_s", "printing_s", "backend_compile_s",
                  "kernel_load_s", "native_loop_s"):
        assert cold[stage] >= 0.0 and warm[stage] >= 0.0
    assert not cold["certificate_cached"] and warm["certificate_cached"]  # proved once, then read from the cache
    assert warm["codegen_cse_s"] == 0.0 and warm["printing_s"] == 0.0  # the generated module is cached
    assert cold["codegen_cse_s"] > 0.0
    targets = data["targets"]
    assert set(targets) >= {"cold issue10_compile_s", "warm issue10_compile_s", "warm design_certificate_compile_s"}
    assert all(set(t) >= {"value", "target", "ok"} for t in targets.values())
