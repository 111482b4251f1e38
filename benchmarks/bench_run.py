"""Benchmark: one planar-UCDR run end to end against what a user would otherwise write (issue 15, item 6).

In one process, on the same closed loop (planar-ucdr scenario: design (7.3), saturation [1, 60], q0 = (4, -2, 0),
20 s, rtol 1e-8, atol 1e-10, 2,001 output samples):

* ``idapbc``: ``Scenario.run()`` end to end (default outputs: samples of t, q, p, z; metrics and expectations;
  u, Hd and lengths on first access), and the compiled kernel alone (``stats["integration_s"]``);
* ``python-control``: the closed loop's right-hand side from SymPy ``lambdify(cse=True)`` in an ``nlsys``,
  simulated with ``input_output_response`` (its default RK45, the same tolerances);
* ``scipy-lsoda``: the same lambdified right-hand side in ``solve_ivp(method="LSODA")``, the strongest plain-SciPy
  route (``t_eval`` = the same samples).

The lambdified closed loop is (2.18) with the law (2.15) + damping (2.19), parameters substituted, written as one
SymPy expression; the saturation to [1, 60] is left out (lambdify prints Min/Max as slow NumPy reductions, and on this
run the tensions stay in [7.4, 17.8], so the clip never acts): the strongest baseline.  Its final state is compared
with idapbc's (the same closed loop: the difference is the integrators' error).  Prints one JSON object with medians and the ratios baseline / idapbc.

Run: ``.venv/bin/python benchmarks/bench_run.py [--repeat N] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

T_FINAL = 20.0
SAMPLES = 2001


def closed_loop_rhs(scenario):  # noqa: ANN001, ANN201
    """The closed loop as one lambdified SymPy expression (cse=True): f(t, x) -> x'."""
    design = scenario.design
    model = design.model
    num = dict(zip(model.parameters, model.param_values(), strict=True))  # the parameters' values first
    q, p = list(model.coordinates), sp.Matrix(model.momenta)
    G = sp.Matrix(model.G).subs(num)
    Minv = sp.Matrix(model.M_inv).subs(num)
    Md = sp.Matrix(design.Md).subs(num)
    Mdinv = Md.inv() if not Md.free_symbols else Md.adjugate() / Md.det()
    gradV = sp.Matrix(model.grad_V).subs(num)
    gradVd = sp.Matrix(design.grad_Vd).subs(num)
    GtG = G.T * G
    Gplus = GtG.adjugate(method="berkowitz") * G.T / GtG.det(method="berkowitz")
    u = Gplus * (gradV - Md * Minv * gradVd) - sp.Matrix(design.Kv) * G.T * Mdinv * p
    H = (p.T * Minv * p)[0, 0] / 2 + sp.sympify(model.V).subs(num)
    gradH = sp.Matrix([sp.diff(H, c) for c in q])
    rhs = sp.Matrix.vstack(Minv * p, -gradH + G * u)
    f = sp.lambdify([*q, *model.momenta], list(rhs), modules="numpy", cse=True)
    return lambda t, x: np.array(f(*x), dtype=float)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=200, help="idapbc runs (baselines: repeat / 20, at least 3)")
    ap.add_argument("--quick", action="store_true", help="a few repeats (the unit test)")
    args = ap.parse_args(argv)
    repeat = 5 if args.quick else max(5, args.repeat)
    base_repeat = 1 if args.quick else max(3, repeat // 20)
    from idapbc import load_scenario

    sc = load_scenario("planar-ucdr")
    tr = sc.run()  # design, certificate, compile, kernel load: not timed
    q0 = np.array(sc.config["simulation"]["q0"], dtype=float)
    x0 = np.r_[q0, np.zeros(3)]
    runs, kernel = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        tr = sc.run()
        runs.append(time.perf_counter() - t0)
        kernel.append(tr.stats["integration_s"])
    tr.u  # noqa: B018 - the outputs on first access, timed apart
    lazy = []
    for _ in range(max(3, repeat // 10)):
        tr2 = sc.run()
        t0 = time.perf_counter()
        tr2.u  # noqa: B018
        lazy.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    f = closed_loop_rhs(sc)
    build_s = time.perf_counter() - t0
    t_eval = np.linspace(0.0, T_FINAL, SAMPLES)
    lsoda = []
    for _ in range(base_repeat):
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0.0, T_FINAL), x0, method="LSODA", rtol=1e-8, atol=1e-10, t_eval=t_eval)
        lsoda.append(time.perf_counter() - t0)
    x_end = np.r_[tr.q[-1], tr.p[-1]]
    out: dict = {
        "benchmark": "planar-ucdr 20 s, rtol 1e-8, atol 1e-10, 2001 samples (same closed loop in every route)",
        "command": "python benchmarks/bench_run.py" + (" --quick" if args.quick else f" --repeat {repeat}"),
        "idapbc": {"run_s_median": statistics.median(runs), "run_s_min": min(runs),
                   "kernel_s_median": statistics.median(kernel), "outputs_on_first_access_s": statistics.median(lazy),
                   "integrator": tr.stats["integrator"], "rhs_evaluations": tr.stats["rhs_evaluations"],
                   "repeats": repeat},
        "scipy_lsoda_lambdify_cse": {"s_median": statistics.median(lsoda), "build_s": build_s, "repeats": base_repeat,
                                     "final_state_difference": float(np.max(np.abs(sol.y[:, -1] - x_end))),
                                     "nfev": int(sol.nfev)},
    }
    run_s = out["idapbc"]["run_s_median"]
    out["ratio_lsoda_over_run"] = out["scipy_lsoda_lambdify_cse"]["s_median"] / run_s
    out["ratio_lsoda_over_kernel"] = out["scipy_lsoda_lambdify_cse"]["s_median"] / out["idapbc"]["kernel_s_median"]
    try:
        import control as ct
    except ImportError:
        out["python_control"] = "not installed (pip install 'idapbc[bench]')"
    else:
        plant = ct.nlsys(lambda t, x, u, params: f(t, x), None, states=6, inputs=0, outputs=6, name="planar-ucdr")
        pc = []
        for _ in range(base_repeat):
            t0 = time.perf_counter()
            resp = ct.input_output_response(plant, t_eval, 0, x0, solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
            pc.append(time.perf_counter() - t0)
        out["python_control"] = {"s_median": statistics.median(pc), "version": ct.__version__,
                                 "method": "RK45 (input_output_response's default)", "repeats": base_repeat,
                                 "final_state_difference": float(np.max(np.abs(resp.states[:, -1] - x_end)))}
        out["ratio_python_control_over_run"] = out["python_control"]["s_median"] / run_s
        out["ratio_python_control_over_kernel"] = out["python_control"]["s_median"] / out["idapbc"]["kernel_s_median"]
    out["targets"] = {"run_s": 0.4e-3, "ratio_python_control_over_run": 350.0, "ratio_lsoda_over_run": 90.0}
    json.dump(out, sys.stdout, indent=2, allow_nan=False)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
