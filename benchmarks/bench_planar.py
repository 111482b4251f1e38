"""Benchmark: planar UCDR default study (design, certificate, compile, one 20 s run).

Prints one JSON object. The baseline, in the same run, is the textbook route:
the whole closed-loop right-hand side written as one SymPy expression
(symbolic (G^T G)^-1 via adjugate / determinant) and lambdified *without* CSE, then
integrated by the same ``solve_ivp`` method and tolerances.
Run: ``.venv/bin/python benchmarks/bench_planar.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from idapbc import IDAPBCController, SimOptions, certify, compile_design, get_model, potential_shaping, simulate


def baseline_rhs(design):
    model = design.model
    q, p = model.coordinates, sp.Matrix(model.momenta)
    G = sp.Matrix(model.G)
    v = sp.Matrix(model.M_inv) * p
    gdiff = sp.Matrix(model.grad_V) - sp.Matrix(design.grad_Vd)
    GtG = G.T * G
    # explicit adjugate / determinant: Matrix.inv() simplifies and can hang on these sqrt entries
    u = GtG.adjugate(method="berkowitz") * G.T * gdiff / GtG.det(method="berkowitz") - sp.Matrix(design.Kv) * G.T * v
    pdot = -sp.Matrix(model.grad_V) + G * u
    rhs = sp.Matrix.vstack(v, pdot)
    f = sp.lambdify(list(q) + list(model.momenta) + list(model.parameters), list(rhs), modules="numpy", cse=False)
    theta = model.param_values()
    return lambda t, x: np.array(f(*x, *theta), dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    t0 = time.perf_counter()
    model = get_model("planar-ucdr")
    t_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    design = potential_shaping(model, [3.0, -3.5, None], invariants="chi_psi", gains=0.1, Kv=3.0)
    t_design = time.perf_counter() - t0
    t0 = time.perf_counter()
    certify(design)
    t_cert = time.perf_counter() - t0
    t0 = time.perf_counter()
    cd = compile_design(design)
    t_compile = time.perf_counter() - t0
    ctrl = IDAPBCController(cd)
    q0 = np.array([4.0, -2.0, 0.0])
    ours, ours_int = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        tr = simulate(ctrl, q0, 20.0, options=SimOptions(backend="scipy", method="DOP853", rtol=1e-8, atol=1e-10))
        ours.append(time.perf_counter() - t0)
        ours_int.append(tr.stats["integration_s"])
    t0 = time.perf_counter()
    f = baseline_rhs(design)
    t_base_build = time.perf_counter() - t0
    base = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0, 20.0), np.concatenate([q0, np.zeros(3)]), method="DOP853", rtol=1e-8, atol=1e-10,
                        t_eval=np.linspace(0, 20, 2001))
        base.append(time.perf_counter() - t0)
    diff = float(np.max(np.abs(sol.y[:3, -1] - tr.q[-1])))
    out = {
        "benchmark": "planar-ucdr 20 s, DOP853 rtol 1e-8",
        "model_build_s": t_model,
        "design_s": t_design,
        "certify_s": t_cert,
        "compile_s": t_compile,
        "design_certify_compile_s": t_design + t_cert + t_compile,
        "simulate_total_s_median": statistics.median(ours),
        "simulate_integration_s_median": statistics.median(ours_int),
        "rhs_evaluations": tr.stats["rhs_evaluations"],
        "baseline_build_s": t_base_build,
        "baseline_integration_s_median": statistics.median(base),
        "ratio_baseline_over_idapbc_integration": statistics.median(base) / statistics.median(ours_int),
        "final_state_difference": diff,
        "final_error": tr.metrics["final_error"],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
