"""benchmarks/bench_sweep.py runs on a tiny size (--quick) and prints its figures as one strict JSON object."""

import json

from _helpers import load_benchmark


def test_bench_sweep_quick(capsys):
    module = load_benchmark("bench_sweep")
    assert module.main(["--quick"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and len(report["sizes"]) == 1
    size = report["sizes"][0]
    assert size["runs"] == 60 and size["same_converged"] and size["same_final_error_statistics"]
    for key in ("sweep_cli_in_process_throughput_per_s_median", "sweep_cli_in_process_end_to_end_runs_per_s_median",
                "simulate_batch_runs_per_s_median", "ratio_sweep_to_simulate_batch_median",
                "cpu_ratio_simulate_batch_to_sweep_cli_median", "sweep_kernel_share", "subprocess_wall_s",
                "subprocess_end_to_end_runs_per_s"):
        assert size[key] > 0, key
