"""Every built-in mechanical scenario: the compiled loop (numba DOPRI5) takes SciPy RK45's steps and ends in the
same state (issue 5: each compiled integrator tested against the SciPy reference on the catalog scenarios)."""

import numpy as np
import pytest

from idapbc.control import IDAPBCController
from idapbc.numeric import compile_design
from idapbc.scenarios import list_scenarios, load_scenario
from idapbc.sim import compile_closed_loop, simulate

_PH = {"maglev", "mems-switch", "food-chain"}  # general port-Hamiltonian systems: their own integrator (simulate_ph)
_SLOW_DESIGN = {"cart-pole", "spidercam"}  # design/compile of several seconds: one shorter run is enough
# Kp = 1100 with the plain law saturated at 0 / 60 N: the dense outputs of different steps differ by up to 8e-3 N
# between samples (the final states agree to 2e-8)
_STIFF_SATURATED = {"aras-cam-theorem4"}


@pytest.mark.parametrize("name", [s for s in list_scenarios() if s not in _PH])
def test_native_equals_scipy_rk45_on_the_scenario(name):
    sc = load_scenario(name)
    cfg = sc.config
    sim, plant = cfg.get("simulation", {}), cfg.get("plant", {})
    ctrl = IDAPBCController(compile_design(sc.design), sc.bounds)  # the certificate is tested elsewhere
    matched, unmatched = sc.disturbance_exprs
    loop = compile_closed_loop(ctrl, matched=matched, unmatched=unmatched)
    q0 = np.asarray(sim["q0"] if "q0" in sim else sim["legs"][0].get("q0", sim["q0"]), dtype=float)
    p0 = np.asarray(sim.get("p0", np.zeros(q0.size)), dtype=float)
    T = 1.0 if name in _SLOW_DESIGN else 3.0
    params = plant.get("params") or None
    tr = loop.run(q0, p0, T, plant_params=params, method="dopri5")
    fm, fu = sc.disturbances
    ref = simulate(ctrl, q0, p0, T, plant_params=params, method="RK45", rtol=1e-8, atol=1e-10, matched=fm, unmatched=fu)
    assert tr.metrics["stop_reason"] == "completed"
    saturated = bool(np.any(tr.u != tr.u_unsat))
    scale = max(1.0, float(np.max(np.abs(np.r_[ref.q[-1], ref.p[-1]]))))
    diff = np.max(np.abs(np.r_[tr.q[-1], tr.p[-1]] - np.r_[ref.q[-1], ref.p[-1]]))
    if saturated:  # a kink in the input: last-digit differences change an accept/reject, not the result
        assert diff < 1e-7 * scale, diff
    else:
        assert tr.stats["rhs_evaluations"] == ref.stats["rhs_evaluations"]
        assert diff < 1e-8 * scale, diff
    tol = 1e-2 if name in _STIFF_SATURATED else 1e-5 if saturated else 1e-7  # with different steps the dense outputs differ by the interpolation error
    assert np.allclose(tr.u, ref.u, rtol=tol, atol=tol)
