"""The one compile step: SymPy -> NumPy callables (common-subexpression elimination).

Nothing downstream of this module touches SymPy.  Argument order of every
compiled function: ``f(q, p, theta)`` with ``q``, ``p`` arrays of length n in
``model.coordinates`` order and ``theta`` the parameter values in
``model.parameter_symbols`` order (see :meth:`MechanicalModel.param_values`).
Matrices are never inverted symbolically: the closed loop solves linear
systems with the compiled ``M``, ``Md`` and ``G`` at run time.

The NumPy functions are generated at their first call (:class:`_Deferred`):
the native closed loop (:mod:`idapbc.sim`) generates its own code from the
design's expressions and never calls them, so building it does not pay for
SymPy's printing of expressions it will not use (costly for a large model).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design import Design
from idapbc.model import MechanicalModel

__all__ = ["CompiledDesign", "CompiledModel", "compile_design", "compile_model"]


class _Deferred:
    """``sympy.lambdify(args, make(), ...)``, generated at the first call (thread-safe) and reused after."""

    def __init__(self, args: list[sp.Symbol], make: Callable[[], Any], cse: bool = True) -> None:
        self._args, self._make, self._cse = args, make, cse
        self._fn: Callable[..., Any] | None = None
        self._lock = threading.Lock()

    def __call__(self, *values: Any) -> Any:
        fn = self._fn
        if fn is None:
            with self._lock:
                if self._fn is None:
                    self._fn = sp.lambdify(self._args, self._make(), modules="numpy", cse=self._cse)
                fn = self._fn
        return fn(*values)


def _gradient_stack(mat: sp.MatrixBase, coords: tuple[sp.Symbol, ...]) -> list[sp.Matrix]:
    return [sp.Matrix(mat).diff(c) for c in coords]


@dataclass(frozen=True, eq=False)
class CompiledModel:
    """Numeric M, dM/dq_k, grad V, G, R and outputs of a model.

    ``terms(q, theta) -> (M, dM, gradV, G, R)`` with ``dM`` of shape (n, n, n)
    (``dM[k] = dM/dq_k``); ``V(q, theta)``; ``outputs[name](q, theta)``.
    """

    model: MechanicalModel
    M_constant: bool
    _terms: Callable[..., list[np.ndarray]]
    _V: Callable[..., float]
    _outputs: dict[str, Callable[..., np.ndarray]]
    seconds: float

    def terms(self, q: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self.model.n
        res = self._terms(*q, *theta)
        M = np.asarray(res[0], dtype=float)
        dM = np.zeros((n, n, n)) if self.M_constant else np.array([np.asarray(r, dtype=float) for r in res[5:5 + n]])
        return (M, dM, np.asarray(res[1], dtype=float).reshape(n), np.asarray(res[2], dtype=float).reshape(n, -1),
                np.asarray(res[3], dtype=float))

    def V(self, q: np.ndarray, theta: np.ndarray) -> float:
        return float(self._V(*q, *theta))

    def output(self, name: str, q: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return np.asarray(self._outputs[name](*q, *theta), dtype=float).reshape(-1)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self._outputs)

    def momentum_gradient(self, q: np.ndarray, p: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(M, v = M^-1 p, grad_q H, G, R)`` at one state."""
        M, dM, gV, G, R = self.terms(q, theta)
        v = np.linalg.solve(M, p)
        gH = gV - 0.5 * np.einsum("i,kij,j->k", v, dM, v) if not self.M_constant else gV
        return M, v, gH, G, R


def compile_model(model: MechanicalModel) -> CompiledModel:
    """Compile a model's numeric terms (see :class:`CompiledModel` for the argument order)."""
    start = time.perf_counter()
    args = list(model.coordinates) + list(model.parameters)
    M_constant = not (set(model.M.free_symbols) & set(model.coordinates))

    def exprs() -> list[sp.Basic]:
        out: list[sp.Basic] = [sp.Matrix(model.M), sp.Matrix(model.grad_V), sp.Matrix(model.G), sp.Matrix(model.R),
                               sp.Integer(0)]
        return out + ([] if M_constant else _gradient_stack(model.M, model.coordinates))

    terms = _Deferred(args, exprs)
    V = _Deferred(args, lambda: model.V, cse=False)
    outputs = {k: _Deferred(args, lambda v=v: v) for k, v in model.outputs.items()}
    return CompiledModel(model, M_constant, terms, V, outputs, time.perf_counter() - start)


@dataclass(frozen=True, eq=False)
class CompiledDesign:
    """Numeric Md, dMd/dq_k, grad Vd, Vd and J2 of a design, plus its compiled model.

    ``terms(q, p, theta) -> (Md, dMd, gradVd, J2)``; ``Vd(q, theta)``.
    ``theta`` defaults to the design model's parameter values (the
    controller's belief), available as ``theta``.
    """

    design: Design
    model: CompiledModel
    Md_constant: bool
    Md_equals_M: bool
    J2_zero: bool
    theta: np.ndarray
    Kv: np.ndarray
    target: np.ndarray
    _terms: Callable[..., list[np.ndarray]]
    _Vd: Callable[..., float]
    seconds: float

    def terms(self, q: np.ndarray, p: np.ndarray, theta: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        th = self.theta if theta is None else theta
        n = self.design.model.n
        res = self._terms(*q, *p, *th)
        Md = np.asarray(res[0], dtype=float)
        gVd = np.asarray(res[1], dtype=float).reshape(n)
        J2 = np.zeros((n, n)) if self.J2_zero else np.asarray(res[2], dtype=float)
        dMd = np.zeros((n, n, n)) if self.Md_constant else np.array([np.asarray(r, dtype=float) for r in res[3:3 + n]])
        return Md, dMd, gVd, J2

    def Vd(self, q: np.ndarray, theta: np.ndarray | None = None) -> float:
        th = self.theta if theta is None else theta
        return float(self._Vd(*q, *th))

    def Hd(self, q: np.ndarray, p: np.ndarray) -> float:
        Md = self.terms(q, p)[0]
        return 0.5 * float(p @ np.linalg.solve(Md, p)) + self.Vd(q)


def compile_design(design: Design, compiled_model: CompiledModel | None = None) -> CompiledDesign:
    """Compile a (certified) design; see :class:`CompiledDesign` for the argument order.

    Parameters
    ----------
    design : Design
    compiled_model : CompiledModel, optional
        Reuse an already compiled model of ``design.model``.
    """
    start = time.perf_counter()
    model = design.model
    cm = compiled_model or compile_model(model)
    args = list(model.coordinates) + list(model.momenta) + list(model.parameters)
    Md_constant = not (set(design.Md.free_symbols) & set(model.coordinates))
    J2_zero = all(e == 0 for e in design.J2)

    def exprs() -> list[sp.Basic]:
        out: list[sp.Basic] = [sp.Matrix(design.Md), sp.Matrix(design.grad_Vd), sp.Matrix(design.J2)]
        return out + ([] if Md_constant else _gradient_stack(design.Md, model.coordinates))

    terms = _Deferred(args, exprs)
    Vd = _Deferred(list(model.coordinates) + list(model.parameters), lambda: design.Vd, cse=False)
    return CompiledDesign(design, cm, Md_constant, design.Md_equals_M, J2_zero, model.param_values(), np.array(design.Kv),
                          np.array(design.target), terms, Vd, time.perf_counter() - start)
