"""Equilibria of mechanical models: G_perp grad V = 0 (3.12), solved numerically.

The residual used everywhere is the part of grad V that the inputs cannot
balance, ``|(I - G G^+) grad V(q)|`` (a force / torque, independent of how
G_perp is scaled); the inputs that hold an equilibrium are ``u = G^+ grad V``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from idapbc._cache import Memo
from idapbc.errors import EquilibriumError
from idapbc.model._mechanical import MechanicalModel

__all__ = ["EquilibriumTools", "equilibrium_tools"]


@dataclass(frozen=True, eq=False)
class EquilibriumTools:
    """Numeric grad V, G for one model and one parameter set."""

    model: MechanicalModel
    params: np.ndarray
    # the lambdified functions, made at their first use: key "grad_V" or "G"
    _fns: Memo = field(default_factory=Memo, init=False, repr=False, compare=False)

    def _f(self, name: str):  # noqa: ANN202
        def make():  # noqa: ANN202
            expr = self.model.grad_V if name == "grad_V" else self.model.G
            return sp.lambdify(list(self.model.coordinates) + list(self.model.parameters), expr, modules="numpy", cse=True)

        return self._fns.get_or_compute(name, make)

    def grad_V(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._f("grad_V")(*q, *self.params), dtype=float).reshape(-1)

    def G(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._f("G")(*q, *self.params), dtype=float).reshape(self.model.n, self.model.m)

    def static_inputs(self, q: Sequence[float]) -> np.ndarray:
        """Inputs that hold ``q`` at rest: least-squares solution of G u = grad V (NaN where G is undefined)."""
        with np.errstate(all="ignore"):
            G, gV = self.G(q), self.grad_V(q)
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(gV))):  # LAPACK would print to stdout and fail
            return np.full(self.model.m, np.nan)
        u, *_ = np.linalg.lstsq(G, gV, rcond=None)
        return u

    def residual_vector(self, q: Sequence[float]) -> np.ndarray:
        with np.errstate(all="ignore"):
            G, gV = self.G(q), self.grad_V(q)
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(gV))):  # e.g. at an anchor, where a cable has length 0
            return np.full(self.model.n, np.nan)
        u, *_ = np.linalg.lstsq(G, gV, rcond=None)
        return gV - G @ u

    def residual(self, q: Sequence[float]) -> float:
        """``|(I - G G^+) grad V(q)|``: zero exactly at equilibria."""
        with np.errstate(all="ignore"):
            r = self.residual_vector(q)
        return float(np.linalg.norm(r)) if np.all(np.isfinite(r)) else float("inf")

    # -------------------------------------------------------------- solving
    def complete(self, partial: Sequence[float | None], *, tol: float = 1e-9) -> np.ndarray:
        """Fill the ``None`` coordinates of ``partial`` so that q is an equilibrium.

        Several starts are tried; among the solutions, those whose static
        inputs are admissible (non-negative tensions for cable robots) come
        first, then the one nearest to the model's reference (smallest free
        coordinates).  Raises :class:`EquilibriumError` when none exists.
        """
        model = self.model
        free = [i for i, v in enumerate(partial) if v is None]
        names = [model.coordinate_names[i] for i in free]
        if len(partial) != model.n:
            raise EquilibriumError(f"target has {len(partial)} entries, expected {model.n} ({list(model.coordinate_names)})")
        if len(free) > model.underactuation:
            raise EquilibriumError(
                f"target leaves {len(free)} coordinates {names} to be solved, but the equilibrium condition "
                f"G_perp grad V = 0 gives only n - m = {model.underactuation} equations: fix more coordinates"
            )
        base = np.array([0.0 if v is None else float(v) for v in partial])
        if not free:
            return base

        def fun(z: np.ndarray) -> np.ndarray:
            q = base.copy()
            q[free] = z
            with np.errstate(all="ignore"):
                r = self.residual_vector(q)
            return np.where(np.isfinite(r), r, 1e6)

        rng = np.random.default_rng(0)
        lo = np.array([model.domain[i][0] for i in free])
        hi = np.array([model.domain[i][1] for i in free])
        starts = [0.5 * (lo + hi)] + [lo + (hi - lo) * rng.random(len(free)) for _ in range(24)]
        found: list[np.ndarray] = []
        from scipy import optimize  # here: a slow import that a run from cached models does not need

        for z0 in starts:
            sol = optimize.least_squares(fun, z0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
            q = base.copy()
            q[free] = sol.x
            if self.residual(q) < tol and not any(np.allclose(q, f, atol=1e-7) for f in found):
                found.append(q)
        if not found:
            raise EquilibriumError(
                f"no equilibrium found with {dict(zip(model.coordinate_names, partial, strict=True))}: "
                f"G_perp grad V = 0 has no solution for {names} near the model's domain; choose other fixed coordinates"
            )

        def rank(q: np.ndarray) -> tuple[int, float]:
            u = self.static_inputs(q)
            bad = int(model.input_kind == "tension" and np.any(u < 0))
            return (bad, float(np.linalg.norm(q[free] - 0.5 * (lo + hi))))

        return min(found, key=rank)

    def nearest(self, q0: Sequence[float]) -> np.ndarray:
        """The equilibrium nearest to ``q0`` (minimize ``|q - q0|^2`` on the manifold)."""
        import itertools

        q0 = np.asarray(q0, dtype=float)
        n, k = self.model.n, self.model.underactuation
        candidates: list[np.ndarray] = []
        for free in itertools.combinations(range(n), k):
            partial: list[float | None] = [None if i in free else float(v) for i, v in enumerate(q0)]
            try:
                candidates.append(self.complete(partial))
            except EquilibriumError:
                continue
        best = min(candidates, key=lambda q: float(np.linalg.norm(q - q0))) if candidates else q0
        from scipy import optimize

        cons = {"type": "eq", "fun": lambda q: self.residual_vector(q)}
        sol = optimize.minimize(lambda q: float(np.sum((q - q0) ** 2)), best, constraints=[cons], method="SLSQP",
                                options={"ftol": 1e-14, "maxiter": 200})
        if self.residual(sol.x) < 1e-8 and np.linalg.norm(sol.x - q0) <= np.linalg.norm(best - q0) + 1e-12:
            return np.asarray(sol.x)
        return best

    def check(self, q: Sequence[float], *, tol: float = 1e-8) -> None:
        """Raise :class:`EquilibriumError` (with distance and nearest point) if q is off the manifold."""
        res = self.residual(q)
        if res <= tol:
            return
        near = self.nearest(q)
        names = self.model.coordinate_names
        fmt = lambda v: "(" + ", ".join(f"{n}={x:.6g}" for n, x in zip(names, v, strict=True)) + ")"  # noqa: E731
        raise EquilibriumError(
            f"target {fmt(q)} is not an equilibrium of {self.model.name!r}: the inputs cannot balance "
            f"{res:.4g} of grad V there (|(I - G G^+) grad V|, tolerance {tol:g}); the nearest equilibrium is "
            f"{fmt(near)} at distance {np.linalg.norm(near - np.asarray(q)):.4g}. Use it, or leave "
            f"{self.model.underactuation} coordinate(s) null to have them solved"
        )


def equilibrium_tools(model: MechanicalModel, params: Mapping[str, float] | None = None) -> EquilibriumTools:
    """Numeric equilibrium helpers for ``model``.

    Parameters
    ----------
    model : MechanicalModel
    params : mapping, optional
        Parameter overrides (defaults are the model's).
    """
    return EquilibriumTools(model, model.param_values(params))
