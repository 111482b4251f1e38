"""Compile a port-Hamiltonian design: SymPy -> NumPy callables (CSE).

Argument order of every compiled function: ``f(x, theta)`` with ``x`` the
states in ``model.states`` order and ``theta`` the parameter values in
``model.parameter_symbols`` order (:meth:`PortHamiltonianModel.param_values`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp

from idapbc.design import PHDesign

__all__ = ["CompiledPHDesign", "compile_ph_design"]


@dataclass(frozen=True, eq=False)
class CompiledPHDesign:
    """Numeric drift ``f``, input map ``g``, control law (2.5) ``u`` and ``Hd`` of a design."""

    design: PHDesign
    _plant: Callable[..., list[np.ndarray]]
    _u: Callable[..., np.ndarray]
    _Hd: Callable[..., float]
    seconds: float

    @property
    def target(self) -> np.ndarray:
        return np.array(self.design.target)

    @cached_property
    def theta(self) -> np.ndarray:
        """The controller's parameter values (the design model's defaults)."""
        return self.design.model.param_values()

    def plant(self, x: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(f(x), g(x))`` of the plant (A.1) with parameter values ``theta``."""
        n = self.design.model.n
        f, g = self._plant(*x, *theta)
        return np.asarray(f, dtype=float).reshape(n), np.asarray(g, dtype=float).reshape(n, -1)

    def u(self, x: np.ndarray) -> np.ndarray:
        """The control law (2.5) with the controller's (design) parameter values."""
        return np.asarray(self._u(*x, *self.theta), dtype=float).reshape(-1)

    def Hd(self, x: np.ndarray) -> float:
        return float(self._Hd(*x, *self.theta))


def compile_ph_design(design: PHDesign) -> CompiledPHDesign:
    """Lambdify (with CSE) the plant ``f, g``, the control law (2.5) and ``Hd``."""
    start = time.perf_counter()
    model = design.model
    args = list(model.states) + list(model.parameters)
    plant = sp.lambdify(args, [sp.Matrix(model.f), sp.Matrix(model.g)], modules="numpy", cse=True)
    u = sp.lambdify(args, sp.Matrix(design.control_law), modules="numpy", cse=True)
    Hd = sp.lambdify(args, design.Hd, modules="numpy", cse=True)
    return CompiledPHDesign(design, plant, u, Hd, time.perf_counter() - start)
