"""General port-Hamiltonian systems (A.1): x' = (J(x) - R(x)) grad H(x) + g(x) u.

The second model form of DESIGN.md, for systems that are not mechanical
(Appendix A: magnetic levitation, MEMS optical switch, food chain).  Like
:class:`~idapbc.model.MechanicalModel` it is frozen and validated at
construction (every problem reported at once): ``J = -J^T`` (symbolically),
``R = R^T`` and ``R >= 0`` and ``g`` of full column rank at sampled states.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import ModelError
from idapbc.model._annihilator import left_annihilator

__all__ = ["PortHamiltonianModel"]


@dataclass(frozen=True, eq=False)
class PortHamiltonianModel:
    """A frozen port-Hamiltonian model (A.1) / (2.1).

    Parameters
    ----------
    name : str
    states : sequence of Symbols
        ``x`` (n of them).
    J : n x n matrix
        Interconnection, skew-symmetric.
    R : n x n matrix
        Damping, symmetric positive semi-definite.
    H : expression
        Stored energy ``H(x)``.
    g : n x m matrix
        Input matrix of full column rank.
    parameters : mapping Symbol or str -> float
        Named parameters with default values.
    input_names : sequence of str, optional
    domain : sequence of (low, high), optional
        Box of states used for sampling (validation, certificates).
    description : str

    Examples
    --------
    >>> x1, x2 = sp.symbols("x1 x2", real=True)
    >>> m = PortHamiltonianModel("osc", (x1, x2), [[0, 1], [-1, 0]], [[0, 0], [0, 1]],
    ...                          (x1**2 + x2**2) / 2, [[0], [1]])
    >>> m.n, m.m
    (2, 1)
    """

    name: str
    states: tuple[sp.Symbol, ...]
    J: sp.ImmutableMatrix
    R: sp.ImmutableMatrix
    H: sp.Expr
    g: sp.ImmutableMatrix
    parameters: Mapping[Any, float] = field(default_factory=dict)
    input_names: Sequence[str] | None = None
    domain: Sequence[tuple[float, float]] | None = None
    description: str = ""

    def __post_init__(self) -> None:
        problems: list[str] = []
        set_ = object.__setattr__
        states = tuple(self.states)
        if not states or not all(isinstance(s, sp.Symbol) for s in states):
            problems.append("states must be a non-empty sequence of sympy Symbols")
        if len(set(states)) != len(states):
            problems.append(f"states repeat a name: {[s.name for s in states]}")
        n = len(states)
        params: dict[sp.Symbol, float] = {}
        for key, value in dict(self.parameters).items():
            sym = key if isinstance(key, sp.Symbol) else sp.Symbol(str(key), real=True)
            try:
                val = float(value)
            except (TypeError, ValueError):
                problems.append(f"parameter {sym.name} = {value!r} is not a number")
                continue
            if not np.isfinite(val):
                problems.append(f"parameter {sym.name} = {val} is not finite")
            params[sym] = val
        if set(params) & set(states):
            problems.append(f"names used both as state and parameter: {sorted(s.name for s in set(params) & set(states))}")
        mats: dict[str, sp.ImmutableMatrix | None] = {}
        for label in ("J", "R", "g"):
            try:
                mats[label] = sp.ImmutableMatrix(getattr(self, label))
            except Exception as exc:  # noqa: BLE001 - report any malformed input
                problems.append(f"{label} is not a matrix ({exc})")
                mats[label] = None
        J, R, g = mats["J"], mats["R"], mats["g"]
        try:
            H = sp.sympify(self.H)
            if not isinstance(H, sp.Expr):
                raise TypeError(type(self.H).__name__)
        except Exception as exc:  # noqa: BLE001
            problems.append(f"H must be a scalar sympy expression, got {exc}")
            H = None
        if J is not None:
            if J.shape != (n, n):
                problems.append(f"J has shape {J.shape[0]}x{J.shape[1]}, expected {n}x{n} (one row and column per state)")
            elif any(sp.expand(e) != 0 for e in J + J.T):
                bad = [(i, j) for i in range(n) for j in range(i, n) if sp.expand(J[i, j] + J[j, i]) != 0]
                problems.append(f"J must be skew-symmetric (J = -J^T): entries {bad} violate it")
        if R is not None:
            if R.shape != (n, n):
                problems.append(f"R has shape {R.shape[0]}x{R.shape[1]}, expected {n}x{n}")
            elif any(sp.expand(e) != 0 for e in R - R.T):
                problems.append("R must be symmetric (R = R^T)")
        if g is not None:
            if g.rows != n:
                problems.append(f"g has {g.rows} rows, expected {n} (one per state)")
            if g.cols == 0 or g.cols > n:
                problems.append(f"g has {g.cols} columns, expected between 1 and {n}")
        allowed = set(states) | set(params)
        for label, obj in (("J", J), ("R", R), ("H", H), ("g", g)):
            if obj is None:
                continue
            extra = {s for s in obj.free_symbols if s not in allowed}
            if extra:
                problems.append(f"{label} uses {sorted(s.name for s in extra)}, which are neither states "
                                f"{[s.name for s in states]} nor parameters {sorted(s.name for s in params)}: "
                                "declare them as parameters with a default value")
        m_in = g.cols if g is not None else 0
        names = tuple(self.input_names) if self.input_names is not None else tuple(f"u{i + 1}" for i in range(m_in))
        if len(names) != m_in:
            problems.append(f"input_names has {len(names)} names for {m_in} inputs")
        if self.domain is not None:
            dom = tuple((float(lo), float(hi)) for lo, hi in self.domain)
            if len(dom) != n or any(not lo < hi for lo, hi in dom):
                problems.append(f"domain must give {n} intervals (low < high), got {dom}")
        else:
            dom = tuple((-1.0, 1.0) for _ in range(n))
        if problems:
            raise ModelError(problems, header=f"port-Hamiltonian model {self.name!r} is invalid ({len(problems)} problems)")
        set_(self, "states", states)
        set_(self, "parameters", params)
        set_(self, "J", J)
        set_(self, "R", R)
        set_(self, "g", g)
        set_(self, "H", H)
        set_(self, "input_names", names)
        set_(self, "domain", dom)
        self._check_numeric()

    def sample_states(self, count: int, seed: int = 0) -> np.ndarray:
        """``count`` seeded states drawn uniformly from ``domain``."""
        rng = np.random.default_rng(seed)
        lo = np.array([d[0] for d in self.domain])
        hi = np.array([d[1] for d in self.domain])
        return lo + (hi - lo) * rng.random((count, self.n))

    def _numeric(self, expr: Any) -> Any:
        return sp.lambdify(list(self.states) + list(self.parameters), expr, modules="numpy")

    def _check_numeric(self, count: int = 8) -> None:
        problems: list[str] = []
        pvals = list(self.parameters.values())
        fR, fg = self._numeric(self.R), self._numeric(self.g)
        with np.errstate(all="ignore"):
            for x in self.sample_states(count, seed=12345):
                where = "x = (" + ", ".join(f"{s.name}={v:.3g}" for s, v in zip(self.states, x, strict=True)) + ")"
                Rx = np.asarray(fR(*x, *pvals), dtype=float)
                gx = np.asarray(fg(*x, *pvals), dtype=float)
                if not (np.all(np.isfinite(Rx)) and np.all(np.isfinite(gx))):
                    continue
                if np.linalg.eigvalsh(0.5 * (Rx + Rx.T))[0] < -1e-12:
                    problems.append(f"R is not positive semi-definite at {where}")
                sv = np.linalg.svd(gx, compute_uv=False)
                if sv[-1] <= 1e-10 * max(1.0, sv[0]):
                    problems.append(f"g does not have full column rank {self.m} at {where}")
                if len(problems) >= 3:
                    break
        if problems:
            raise ModelError(problems, header=f"port-Hamiltonian model {self.name!r} is invalid ({len(problems)} problems)")

    # ------------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def m(self) -> int:
        return int(self.g.cols)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def params(self) -> dict[str, float]:
        return {s.name: v for s, v in self.parameters.items()}

    @property
    def parameter_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(self.parameters)

    @cached_property
    def grad_H(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([sp.diff(self.H, s) for s in self.states])

    @cached_property
    def f(self) -> sp.ImmutableMatrix:
        """Drift ``f(x) = (J - R) grad H`` of (2.2)."""
        return sp.ImmutableMatrix(((self.J - self.R) * self.grad_H).applyfunc(sp.expand))

    @cached_property
    def g_perp(self) -> sp.ImmutableMatrix:
        """Full-row-rank left annihilator of ``g`` (``g_perp g = 0``)."""
        pvals = list(self.parameters.values())
        xs = self.sample_states(4, seed=7)

        def sample(expr: sp.Expr) -> list[float]:
            fn = self._numeric(expr)
            with np.errstate(all="ignore"):
                return [float(fn(*x, *pvals)) for x in xs]

        return left_annihilator(self.g, sample=sample)

    def vector_field(self, u: Sequence[sp.Expr] | None = None) -> sp.ImmutableMatrix:
        """``(J - R) grad H + g u`` (A.1)."""
        u_vec = sp.Matrix(list(u) if u is not None else sp.symbols(f"u1:{self.m + 1}"))
        return sp.ImmutableMatrix(self.f + self.g * u_vec)

    def with_params(self, overrides: Mapping[str, float] | None = None, **kwargs: float) -> PortHamiltonianModel:
        """A copy with some parameter defaults replaced (unknown names are errors)."""
        changes = dict(overrides or {}, **kwargs)
        unknown = sorted(set(changes) - set(self.params))
        if unknown:
            raise ModelError(f"model {self.name!r} has no parameter(s) {unknown}; its parameters are {sorted(self.params)}")
        new = {s: float(changes.get(s.name, v)) for s, v in self.parameters.items()}
        return PortHamiltonianModel(self.name, self.states, self.J, self.R, self.H, self.g, new, self.input_names,
                                    self.domain, self.description)

    def param_values(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter values in ``parameter_symbols`` order, with overrides."""
        model = self.with_params(overrides) if overrides else self
        return np.array([float(v) for v in model.parameters.values()])

    def describe(self) -> str:
        return (f"{self.name}: port-Hamiltonian, n = {self.n} states {list(self.state_names)}, m = {self.m} inputs; "
                f"parameters {self.params}")
