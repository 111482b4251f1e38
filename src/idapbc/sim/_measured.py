"""What a real controller measures when the plant differs from the controller's model (Sec. 6.2 mismatch).

A controller measures q and q' (encoders, their rates); it has no sensor for the plant's momentum
``p = M_plant(q) q'``.  It forms the estimate ``p^ = M_controller(q) q' = M_controller(q) M_plant(q)^-1 p`` from
its own belief of the parameters, and every law is fed ``(q, p^)``.  The plant integrates its true ``(q, p)``;
the storage functions of the analysis (Hd, (6.17), (6.25): the closed loop's energy) are evaluated on the
plant's true state, the law's inputs and monitors (u, m^, Hd^, ...) on the measured one.

When the plant is the controller's model with the controller's parameters ``p^ = p`` and nothing is computed:
those runs are bit-identical to runs that never heard of mismatch.  The native loop does the same in its
generated code (``idapbc.numeric._codegen``: ``_rhs_full``, ``_switch``, ``_jump``); this module serves the
reference route and the signals computed from a trajectory after a run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from idapbc.numeric import CompiledModel

__all__ = ["measurement", "measured_states"]

Measure = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _same_structure(a: Any, b: Any) -> bool:
    return a is b or (tuple(a.coordinates) == tuple(b.coordinates) and tuple(a.parameter_symbols) == tuple(b.parameter_symbols)
                      and a.M == b.M)


def measurement(controller: Any, plant: CompiledModel | None, theta: np.ndarray) -> Measure | None:
    """``p^(q, p)`` of ``controller`` on ``plant`` with parameters ``theta``, or None when ``p^ = p`` (the plant is
    the controller's model with its parameters, or its M depends on no parameter; the generated code's rule)."""
    model = controller.program.model
    theta_c = np.asarray(model.param_values(), dtype=float)
    theta = np.asarray(theta, dtype=float)
    if plant is None or _same_structure(plant.model, model):
        if theta.shape == theta_c.shape and np.array_equal(theta, theta_c):
            return None
        if not set(model.M.free_symbols) & set(model.parameter_symbols):
            return None  # M depends on no parameter: p^ = p exactly (as in the generated code)
    cm = controller.compiled_model()
    pm = plant if plant is not None else cm

    def measure(q: np.ndarray, p: np.ndarray) -> np.ndarray:
        v = np.linalg.solve(pm.terms(q, theta)[0], p)  # q' of the plant
        return cm.terms(q, theta_c)[0] @ v

    return measure


def measured_states(measure: Measure | None, X: np.ndarray, n: int) -> np.ndarray:
    """Rows ``(q, p, z)`` of ``X`` with p replaced by the measured ``p^`` (``X`` itself when ``measure`` is None)."""
    if measure is None:
        return X
    Y = np.array(X, dtype=float)
    for k in range(Y.shape[0]):
        Y[k, n:2 * n] = measure(Y[k, :n], Y[k, n:2 * n])
    return Y
