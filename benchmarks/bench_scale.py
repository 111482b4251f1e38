"""Benchmarks of the compiled closed loop (issue 5); prints one JSON object.

Parts (``--part a b c d``, default all):

a. one planar 20 s run (rtol 1e-8): idapbc's compiled loop versus the same
   closed loop (the NumPy IDA-PBC law + plant) in python-control
   (``nlsys`` + ``input_output_response``, optional ``bench`` extra) and in
   SciPy ``solve_ivp`` (RK45 = the same method, and DOP853), in the same run;
b. batch throughput: planar 20 s trajectories per second on all cores, with
   the native DOPRI5 and DOP853 integrators on the same batch in the same run
   (the ratio; DOP853 is the batch default);
c. cost versus batch size, horizon and number of cables (point masses on 2 to
   8 cables from ``CableRobot``; more cables than coordinates use the
   closed-form tension distribution);
d. design + certificate + compile time for every built-in scenario's model and
   design, cold (fresh cache directory, new process) and cached (second process),
   with the llvmlite backend (the default) and, as the baseline in the same run,
   numba compiling the same generated functions (``IDAPBC_NATIVE_BACKEND=numba``).

Run: ``.venv/bin/python benchmarks/bench_scale.py [--part a b] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def _planar():
    from idapbc import load_scenario

    sc = load_scenario("planar-ucdr")
    _ = sc.native
    return sc


def part_a(repeat: int) -> dict:
    from scipy.integrate import solve_ivp

    from idapbc import SimOptions, simulate

    sc = _planar()
    loop, ctrl = sc.native, sc.controller
    q0 = np.array([4.0, -2.0, 0.0])
    kern, total = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        tr = loop.run(q0, None, 20.0)
        total.append(time.perf_counter() - t0)
        kern.append(tr.stats["integration_s"])
    plant = ctrl.compiled.model
    theta = plant.model.param_values()

    def rhs(t, x):
        q, p = x[:3], x[3:]
        u = ctrl(t, q, p)
        _, v, gH, G, R = plant.momentum_gradient(q, p, theta)
        return np.concatenate([v, -gH - R @ v + G @ u])

    t_eval = np.linspace(0, 20, 2001)
    x0 = np.r_[q0, np.zeros(3)]
    scipy_rk45, scipy_dop = [], []
    for _ in range(max(1, repeat // 5)):
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (0, 20), x0, method="RK45", rtol=1e-8, atol=1e-10, t_eval=t_eval)
        scipy_rk45.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate(ctrl, q0, 20.0, options=SimOptions(backend="scipy", method="DOP853"))
        scipy_dop.append(time.perf_counter() - t0)
    lean = [loop.run(q0, None, 20.0, samples=2).stats["integration_s"] for _ in range(repeat)]
    out = {
        "idapbc_kernel_s_median_no_outputs": statistics.median(lean),
        "idapbc_kernel_s_median": statistics.median(kern),
        "idapbc_run_s_median": statistics.median(total),
        "rhs_evaluations": tr.stats["rhs_evaluations"],
        "scipy_rk45_same_rhs_s": statistics.median(scipy_rk45),
        "scipy_dop853_simulate_s": statistics.median(scipy_dop),
        "final_state_difference_vs_scipy_rk45": float(np.max(np.abs(sol.y[:, -1] - np.r_[tr.q[-1], tr.p[-1]]))),
    }
    out["ratio_scipy_rk45_over_idapbc_run"] = out["scipy_rk45_same_rhs_s"] / out["idapbc_run_s_median"]
    out["ratio_scipy_rk45_over_idapbc_kernel"] = out["scipy_rk45_same_rhs_s"] / out["idapbc_kernel_s_median"]
    try:
        import control as ct
    except ImportError:
        out["python_control"] = "not installed (pip install 'idapbc[bench]')"
        return out
    sys_ = ct.nlsys(lambda t, x, u, params: rhs(t, x), None, states=6, inputs=0, outputs=6, name="planar")
    pc = []
    for _ in range(max(1, repeat // 10)):
        t0 = time.perf_counter()
        resp = ct.input_output_response(sys_, t_eval, 0, x0, solve_ivp_method="RK45",
                                        solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
        pc.append(time.perf_counter() - t0)
    out["python_control_s"] = statistics.median(pc)
    out["python_control_version"] = ct.__version__
    out["ratio_python_control_over_idapbc_run"] = out["python_control_s"] / out["idapbc_run_s_median"]
    # the compiled part alone, with the same 2001 output samples (and u, Hd, lengths at each) / with none
    out["ratio_python_control_over_idapbc_kernel"] = out["python_control_s"] / out["idapbc_kernel_s_median"]
    out["ratio_python_control_over_idapbc_kernel_no_outputs"] = (out["python_control_s"]
                                                                 / out["idapbc_kernel_s_median_no_outputs"])
    out["final_state_difference_vs_python_control"] = float(np.max(np.abs(resp.states[:, -1] - np.r_[tr.q[-1], tr.p[-1]])))
    return out


def _batch(loop, B: int, t_final: float, seed: int = 0, method: str | None = None, result: bool = False):
    from idapbc import SimOptions, simulate

    rng = np.random.default_rng(seed)
    q0 = np.array([4.0, -2.0, 0.0]) + rng.normal(0, 0.2, (B, 3))
    res = simulate(loop, q0, t_final, options=SimOptions(chunk_size=4096, native_method=method))
    assert res.converged.mean() > 0.9 or t_final < 20
    return res if result else res.wall_s


def part_b(rounds: int = 2) -> dict:
    """The same 10,000 runs with each native integrator, alternating (best of ``rounds``: the machine may be shared)."""
    import numba

    from idapbc.sim._options import BATCH_METHOD

    sc = _planar()
    methods = ("dopri5", "dop853")
    for method in methods:
        _batch(sc.native, 64, 20.0, method=method)  # compile / load the parallel kernel
    walls: dict[str, list[float]] = {m: [] for m in methods}
    runs = {}
    for _ in range(rounds):
        for method in methods:
            runs[method] = _batch(sc.native, 10_000, 20.0, seed=1, method=method, result=True)
            walls[method].append(runs[method].wall_s)
    out: dict = {"batch_runs": 10_000, "t_final": 20.0, "rtol": 1e-8, "default_method": BATCH_METHOD,
                 "threads": numba.get_num_threads(), "cores": os.cpu_count()}
    for method in methods:
        wall = min(walls[method])
        out[method] = {"wall_s": wall, "trajectories_per_s": 10_000 / wall, "wall_s_all": walls[method],
                       "rhs_evaluations_mean": float(np.mean(runs[method].metrics["rhs_evaluations"])),
                       "converged": float(runs[method].converged.mean())}
    out["wall_s"] = out[BATCH_METHOD]["wall_s"]
    out["trajectories_per_s"] = out[BATCH_METHOD]["trajectories_per_s"]
    out["ratio_dop853_over_dopri5_throughput"] = out["dop853"]["trajectories_per_s"] / out["dopri5"]["trajectories_per_s"]
    out["final_error_max_difference"] = float(np.nanmax(np.abs(runs["dop853"].metrics["final_error"]
                                                                - runs["dopri5"].metrics["final_error"])))
    return out


def _robot(kind: str, k: int):
    """A point mass on k cables: anchors around the target (k = 2 spatial: the underactuated spatial UCDR)."""
    import sympy as sp

    from idapbc.model import CableRobot

    m, g = sp.symbols("m g", positive=True)
    if kind == "spatial-point":
        if k == 2:
            anchors, target = [(0, 0, 0), (3, 0, 0)], [1.5, -2.0, 0.0]
        else:
            target = [0.0, 0.0, 0.0]
            anchors = [(3 * np.cos(2 * np.pi * i / k), 2.5 if (i % 2 == 0 or k == 3) else -1.5, 3 * np.sin(2 * np.pi * i / k))
                       for i in range(k)]
        return CableRobot(kind=kind, anchors=anchors, attachments=None, mass=m, gravity=(0, -g, 0),
                          parameters={"m": 3.0, "g": 9.81}, name=f"point-{k}").model(), target
    if k == 2:
        anchors = [(-2.0, 2.0), (2.0, 2.0)]
    else:
        anchors = [(3 * np.cos(np.pi / 2 + 2 * np.pi * (i + 0.5) / k), 3 * np.sin(np.pi / 2 + 2 * np.pi * (i + 0.5) / k))
                   for i in range(k)]
    return CableRobot(kind=kind, anchors=anchors, attachments=None, mass=m, gravity=(0, -g),
                      parameters={"m": 2.0, "g": 9.81}, name=f"planar-point-{k}").model(), [0.0, 0.0]


def part_c() -> dict:
    from idapbc import IDAPBCController, InputBounds, compile_closed_loop, compile_design, potential_shaping

    sc = _planar()
    loop = sc.native
    _batch(loop, 64, 20.0)
    sizes = {B: _batch(loop, B, 20.0) for B in (500, 1000, 2000, 4000)}
    horizons = {T: _batch(loop, 1000, T) for T in (5.0, 10.0, 20.0, 40.0)}
    cables = {}
    for kind in ("planar-point", "spatial-point"):
        for k in range(2, 9):
            model, target = _robot(kind, k)
            d = potential_shaping(model, target, gains=2.0, Kv=3.0)
            bounds = InputBounds.create(k, [1.0] * k, [200.0] * k, input_kind="tension")
            t0 = time.perf_counter()
            lp = compile_closed_loop(IDAPBCController(compile_design(d), bounds))
            compile_s = time.perf_counter() - t0
            q0 = np.asarray(target) + 0.2
            tr = lp.run(q0, None, 20.0)
            ts = [lp.run(q0, None, 20.0, samples=2).stats["integration_s"] for _ in range(20)]
            evals = tr.stats["rhs_evaluations"]
            cables[f"{kind}-{k}"] = {"cables": k, "n": model.n, "kernel_s": min(ts), "rhs_evaluations": evals,
                                     "ns_per_rhs": min(ts) / evals * 1e9, "compile_s": compile_s,
                                     "stop_reason": tr.metrics["stop_reason"], "final_error": tr.metrics["final_error"],
                                     "min_tension": float(tr.u.min())}
    growth = {}
    for kind in ("planar-point", "spatial-point"):
        # one code path: more cables than coordinates (the tension distribution); k <= n solve G^T G instead
        rows = [v for key, v in cables.items() if key.startswith(f"{kind}-") and v["n"] < v["cables"]]
        ks = np.array([v["cables"] for v in rows], dtype=float)
        cost = np.array([v["ns_per_rhs"] for v in rows])
        slope, icpt = np.polyfit(ks, cost, 1)
        growth[kind] = {"cables": ks.astype(int).tolist(), "ns_per_rhs_per_cable": slope, "ns_per_rhs_intercept": icpt,
                        "log_log_exponent": float(np.polyfit(np.log(ks), np.log(cost), 1)[0])}
    return {"batch_size_s": sizes, "per_run_ms_vs_batch": {B: w / B * 1e3 for B, w in sizes.items()},
            "horizon_s_1000_runs": horizons, "cost_vs_cables": cables, "cable_growth": growth,
            "note": "k > n cables use the closed-form tension distribution (control/_redundant.py) in the kernel"}


_D_CODE = r"""
import json, sys, time
t0 = time.perf_counter()
import idapbc.sim._kernel  # the generic kernel: compiled once per installation, then loaded from numba's cache
from idapbc.scenarios import list_scenarios, load_scenario
from idapbc.control import IDAPBCController
out = {"import_s": time.perf_counter() - t0, "scenarios": {}}
for name in list_scenarios():
    t0 = time.perf_counter()
    sc = load_scenario(name)
    try:
        model = sc.model
        t1 = time.perf_counter()
        _ = sc.certificate
        ctrl = sc.controller
    except Exception as exc:  # port-Hamiltonian scenarios have no mechanical model / IDA-PBC controller
        out["scenarios"][name] = f"skipped: {type(exc).__name__}"
        continue
    if not isinstance(ctrl, IDAPBCController):
        out["scenarios"][name] = "skipped: not a mechanical IDA-PBC loop"
        continue
    t2 = time.perf_counter()
    _ = sc.native
    t3 = time.perf_counter()
    tm = sc.timings
    out["scenarios"][name] = {"model_s": t1 - t0, "design_s": tm.get("design_s", 0.0), "certify_s": tm.get("certify_s", 0.0),
                              "compile_design_s": t2 - t1 - tm.get("design_s", 0.0) - tm.get("certify_s", 0.0),
                              "compile_native_s": t3 - t2, "n": model.n, "m": model.m, "backend": sc.native.backend}
print(json.dumps(out))
"""


def _compile_runs(backend: str) -> dict:
    """Cold and cached compile times of every scenario with one backend (fresh cache directory, two processes)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, IDAPBC_CACHE_DIR=cache, IDAPBC_NATIVE_BACKEND=backend)
        runs = []
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", _D_CODE], capture_output=True, text=True, env=env, check=True)
            runs.append(json.loads(res.stdout))
    table = {}
    for name, cold in runs[0]["scenarios"].items():
        hot = runs[1]["scenarios"].get(name)
        if not isinstance(cold, dict) or not isinstance(hot, dict):
            table[name] = cold
            continue
        table[name] = {"n": cold["n"], "m": cold["m"], "backend": cold["backend"],
                       "cold": {k: round(v, 3) for k, v in cold.items() if k.endswith("_s")},
                       "cached": {k: round(v, 3) for k, v in hot.items() if k.endswith("_s")},
                       "cold_compile_s": round(cold["compile_design_s"] + cold["compile_native_s"], 3),
                       "cached_compile_s": round(hot["compile_design_s"] + hot["compile_native_s"], 3)}
    timed = [v for v in table.values() if isinstance(v, dict)]
    return {"import_s": {"cold": runs[0]["import_s"], "cached": runs[1]["import_s"]}, "scenarios": table,
            "cold_compile_s_max": max(v["cold_compile_s"] for v in timed),
            "cold_compile_s_median": statistics.median(v["cold_compile_s"] for v in timed),
            "cached_compile_s_max": max(v["cached_compile_s"] for v in timed),
            "cached_compile_s_median": statistics.median(v["cached_compile_s"] for v in timed)}


def part_d() -> dict:
    llvm, numba = _compile_runs("llvm"), _compile_runs("numba")
    ratios = {}
    for name, row in llvm["scenarios"].items():
        base = numba["scenarios"].get(name)
        if isinstance(row, dict) and isinstance(base, dict):
            ratios[name] = {"cold_numba_over_llvm": round(base["cold_compile_s"] / max(row["cold_compile_s"], 1e-9), 2),
                            "cached_numba_over_llvm": round(base["cached_compile_s"] / max(row["cached_compile_s"], 1e-9), 2)}
    return {"llvm": llvm, "numba_baseline": numba, "ratios": ratios,
            "note": "compile = compile_design (NumPy functions, generated at first use) + native (code generation + "
                    "llvmlite or numba); a fresh cache directory per backend; the generic kernel is compiled once "
                    "per installation"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", nargs="*", default=["a", "b", "c", "d"], choices=["a", "b", "c", "d"])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    out: dict = {"benchmark": "idapbc compiled closed loops (issue 5)", "cores": os.cpu_count()}
    if "a" in args.part:
        out["a_single_planar_20s"] = part_a(args.repeat)
    if "b" in args.part:
        out["b_batch_throughput"] = part_b()
    if "c" in args.part:
        out["c_scaling"] = part_c()
    if "d" in args.part:
        out["d_compile_times"] = part_d()
    print(json.dumps(out, indent=2, default=str))


if __name__ == "__main__":
    main()
