"""benchmarks/bench_scale.py runs its smallest part (a: one planar 20 s run against SciPy RK45 and python-control on
the same closed loop, one repeat) and prints one JSON object whose loops agree."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_scale.py"


def test_part_a_one_repeat_prints_json_and_the_same_final_state():
    res = subprocess.run([sys.executable, str(SCRIPT), "--part", "a", "--repeat", "1"], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout)
    assert set(out) == {"benchmark", "cores", "a_single_planar_20s"}  # only the part asked for
    a = out["a_single_planar_20s"]
    assert a["rhs_evaluations"] > 100 and 0 < a["idapbc_kernel_s_median"] <= a["idapbc_run_s_median"]
    assert a["final_state_difference_vs_scipy_rk45"] < 1e-6  # the same closed loop, integrated twice
    assert a["ratio_scipy_rk45_over_idapbc_run"] > 1  # the compiled loop beats Python callbacks (about 100x)
    if "python_control_s" in a:  # the optional 'bench' extra
        assert a["final_state_difference_vs_python_control"] < 1e-6 and a["ratio_python_control_over_idapbc_run"] > 1


def test_an_unknown_part_is_refused_with_status_2():
    res = subprocess.run([sys.executable, str(SCRIPT), "--part", "e"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "invalid choice" in res.stderr
