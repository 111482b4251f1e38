"""The canonical model: a mechanical port-Hamiltonian system (2.9)/(2.18).

    q' =  M(q)^-1 p
    p' = -grad_q H(q, p) - R(q) M(q)^-1 p + G(q) u,
    H  =  1/2 p^T M(q)^-1 p + V(q).

Everything downstream (designs, certificates, compiled closed loops) is built
on this one form.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import ModelError
from idapbc.expr import numpy_function
from idapbc.model._annihilator import left_annihilator

__all__ = ["MechanicalModel", "momentum_symbols"]


def momentum_symbols(coordinates: Sequence[sp.Symbol]) -> tuple[sp.Symbol, ...]:
    """Momentum symbols ``p_<name>`` conjugate to the coordinates."""
    return tuple(sp.Symbol(f"p_{c.name}", real=True) for c in coordinates)


def _as_matrix(value: Any, name: str, problems: list[str]) -> sp.ImmutableMatrix | None:
    try:
        mat = sp.ImmutableMatrix(value)
    except Exception as exc:  # noqa: BLE001 - report any malformed input
        problems.append(f"{name} is not a matrix ({type(value).__name__}: {exc})")
        return None
    return mat


@dataclass(frozen=True, eq=False)
class MechanicalModel:
    """A frozen mechanical port-Hamiltonian model (2.9), with damping (2.18).

    Parameters
    ----------
    name : str
        Catalog name or a label.
    coordinates : sequence of sympy Symbols
        Generalized coordinates ``q`` (n of them).
    M : n x n matrix
        Inertia matrix ``M(q)``, symmetric positive definite.
    V : expression
        Potential energy ``V(q)``.
    G : n x m matrix
        Input matrix ``G(q)`` of full column rank.
    R : n x n matrix, optional
        Natural damping ``R(q) >= 0`` of (2.18); zero when omitted.
    parameters : mapping Symbol or str -> float
        Named physical parameters and their default values.
    outputs : mapping str -> column matrix, optional
        Named output maps of ``q`` (for cable robots ``"cable_lengths"``).
    invariants : mapping str -> sequence of expressions, optional
        Named sets of functions ``f(q)`` with ``grad f`` in the range of ``G``
        (``G_perp grad f = 0``): homogeneous solutions of (2.17) for
        ``Md = M`` (Theorem 1).  The first set is the default for potential
        shaping.
    input_names : sequence of str, optional
    input_kind : ``"force"`` or ``"tension"``
        Tensions (cable robots) must stay non-negative.
    domain : sequence of (low, high), optional
        A box of configurations in which the model is meant to be used; sample
        configurations for validation and certificates are drawn from it.
    description : str
    units : mapping str -> str, optional
        Physical units of coordinates and inputs by name (``{"x": "m", "theta": "rad", "T1": "N"}``),
        optionally of momenta (``"p_x"``) and of energy (``"energy"``); used by plots only.
    geometry : mapping, optional
        What a picture of the system needs (cable robots: ``kind``, ``anchors``, ``attachments``); used by plots only.

    Validation happens at construction and reports every problem at once.

    Examples
    --------
    >>> import sympy as sp
    >>> q1, q2, m = sp.symbols("q1 q2 m", real=True)
    >>> model = MechanicalModel("cart", (q1, q2), sp.diag(m, m), m * 9.81 * q2,
    ...                         sp.Matrix([[1], [0]]), parameters={"m": 1.0})
    >>> model.n, model.m
    (2, 1)
    """

    name: str
    coordinates: tuple[sp.Symbol, ...]
    M: sp.ImmutableMatrix
    V: sp.Expr
    G: sp.ImmutableMatrix
    R: sp.ImmutableMatrix | None = None
    parameters: Mapping[Any, float] = field(default_factory=dict)
    outputs: Mapping[str, Any] = field(default_factory=dict)
    invariants: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    input_names: Sequence[str] | None = None
    input_kind: str = "force"
    domain: Sequence[tuple[float, float]] | None = None
    description: str = ""
    units: Mapping[str, str] = field(default_factory=dict)
    geometry: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problems: list[str] = []
        set_ = object.__setattr__
        coords = tuple(self.coordinates)
        if not all(isinstance(c, sp.Symbol) for c in coords):
            problems.append("coordinates must be sympy Symbols")
        if len(set(coords)) != len(coords):
            problems.append(f"coordinates repeat a name: {[c.name for c in coords]}")
        n = len(coords)
        if n == 0:
            problems.append("a model needs at least one coordinate")
        set_(self, "coordinates", coords)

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
        if set(params) & set(coords):
            problems.append(f"names used both as coordinate and parameter: {sorted(s.name for s in set(params) & set(coords))}")
        set_(self, "parameters", dict(params))

        M = _as_matrix(self.M, "M", problems)
        G = _as_matrix(self.G, "G", problems)
        try:
            V = sp.sympify(self.V) if isinstance(self.V, (int, float, sp.Basic)) else None
            if V is None or not isinstance(V, sp.Expr):
                raise TypeError(type(self.V).__name__)
        except Exception as exc:  # noqa: BLE001
            problems.append(f"V must be a scalar sympy expression, got {exc}")
            V = None
        R = None
        if self.R is not None:
            R = _as_matrix(self.R, "R", problems)
        if M is not None:
            if M.shape != (n, n):
                problems.append(f"M has shape {M.shape[0]}x{M.shape[1]}, expected {n}x{n} (one row and column per coordinate)")
            elif any(sp.expand(e) != 0 for e in (M - M.T)):
                bad = [(i, j) for i in range(n) for j in range(i + 1, n) if sp.expand(M[i, j] - M[j, i]) != 0]
                problems.append(f"M is not symmetric: entries {bad} differ from their transposes")
        if G is not None:
            if G.rows != n:
                problems.append(f"G has {G.rows} rows, expected {n} (one per coordinate)")
            if G.cols == 0:
                problems.append("G has no columns: the model has no input")
        if R is not None:
            if R.shape != (n, n):
                problems.append(f"R has shape {R.shape[0]}x{R.shape[1]}, expected {n}x{n}")
            elif any(sp.expand(e) != 0 for e in (R - R.T)):
                problems.append("R is not symmetric")
        outputs: dict[str, sp.ImmutableMatrix] = {}
        for key, value in dict(self.outputs).items():
            mat = _as_matrix(value, f"output {key!r}", problems)
            if mat is not None:
                outputs[key] = sp.ImmutableMatrix(mat.reshape(len(mat), 1))
        invariants: dict[str, tuple[sp.Expr, ...]] = {}
        for key, funcs in dict(self.invariants).items():
            invariants[key] = tuple(sp.sympify(f) for f in funcs)
        set_(self, "outputs", outputs)
        set_(self, "invariants", invariants)

        allowed = set(coords) | set(params)
        named: list[tuple[str, Any]] = [("M", M), ("V", V), ("G", G), ("R", R)]
        named += [(f"output {k!r}", v) for k, v in outputs.items()]
        named += [(f"invariant set {k!r}", sp.Matrix(list(v))) for k, v in invariants.items()]
        for label, obj in named:
            if obj is None:
                continue
            extra = {s for s in obj.free_symbols if s not in allowed}
            if extra:
                problems.append(
                    f"{label} uses {sorted(s.name for s in extra)}, which are neither coordinates "
                    f"{[c.name for c in coords]} nor parameters {sorted(s.name for s in params)}: "
                    "declare them as parameters with a default value"
                )
        if self.input_kind not in ("force", "tension"):
            problems.append(f"input_kind must be 'force' or 'tension', got {self.input_kind!r}")
        m_in = G.cols if G is not None else 0
        names = tuple(self.input_names) if self.input_names is not None else tuple(f"u{i + 1}" for i in range(m_in))
        if len(names) != m_in:
            problems.append(f"input_names has {len(names)} names for {m_in} inputs")
        set_(self, "input_names", names)
        if self.domain is not None:
            dom = tuple((float(lo), float(hi)) for lo, hi in self.domain)
            if len(dom) != n or any(not lo < hi for lo, hi in dom):
                problems.append(f"domain must give {n} intervals (low < high), got {dom}")
        else:
            dom = tuple((-1.0, 1.0) for _ in range(n))
        set_(self, "domain", dom)
        set_(self, "units", {str(k): str(v) for k, v in dict(self.units).items()})
        set_(self, "geometry", dict(self.geometry))

        if problems:
            raise ModelError(problems, header=f"model {self.name!r} is invalid ({len(problems)} problems)")
        assert M is not None and G is not None and V is not None
        set_(self, "M", M)
        set_(self, "G", G)
        set_(self, "V", V)
        set_(self, "R", R if R is not None else sp.ImmutableMatrix(sp.zeros(n, n)))
        self._check_numeric()

    # ------------------------------------------------------------------ numeric checks
    def sample_configurations(self, count: int, seed: int = 0) -> np.ndarray:
        """``count`` seeded configurations drawn uniformly from ``domain``."""
        rng = np.random.default_rng(seed)
        lo = np.array([d[0] for d in self.domain])
        hi = np.array([d[1] for d in self.domain])
        return lo + (hi - lo) * rng.random((count, self.n))

    def _numeric(self, expr: sp.MatrixBase | sp.Expr) -> Any:
        args = list(self.coordinates) + list(self.parameters)
        return numpy_function(args, expr)

    def _check_numeric(self, count: int = 8) -> None:
        problems: list[str] = []
        pvals = list(self.parameters.values())
        fM, fG, fR = self._numeric(self.M), self._numeric(self.G), self._numeric(self.R)
        with np.errstate(all="ignore"):
            for q in self.sample_configurations(count, seed=12345):
                where = "q = (" + ", ".join(f"{c.name}={v:.3g}" for c, v in zip(self.coordinates, q, strict=True)) + ")"
                Mq = np.asarray(fM(*q, *pvals), dtype=float)
                Gq = np.asarray(fG(*q, *pvals), dtype=float)
                Rq = np.asarray(fR(*q, *pvals), dtype=float)
                if not np.all(np.isfinite(Mq)) or not np.all(np.isfinite(Gq)):
                    continue  # outside the model's natural domain: not a defect of M or G
                eig = np.linalg.eigvalsh(0.5 * (Mq + Mq.T))
                if eig[0] <= 0:
                    problems.append(f"M is not positive definite at {where}: smallest eigenvalue {eig[0]:.4g}")
                sv = np.linalg.svd(Gq, compute_uv=False)
                if sv[-1] <= 1e-10 * max(1.0, sv[0]):
                    kind = f"full column rank {self.m}" if self.m <= self.n else f"full row rank {self.n} (redundant inputs)"
                    problems.append(f"G does not have {kind} at {where}: singular values {np.array2string(sv, precision=3)}")
                if np.all(np.isfinite(Rq)) and np.linalg.eigvalsh(0.5 * (Rq + Rq.T))[0] < -1e-12:
                    problems.append(f"R is not positive semi-definite at {where}")
                if len(problems) >= 3:
                    break
        if problems:
            raise ModelError(problems, header=f"model {self.name!r} is invalid ({len(problems)} problems)")

    # ------------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        """Number of coordinates."""
        return len(self.coordinates)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.G.cols)

    @property
    def underactuation(self) -> int:
        """Underactuation degree ``n - m`` (0 when there are at least as many inputs as coordinates)."""
        return max(self.n - self.m, 0)

    @property
    def redundancy(self) -> int:
        """Actuation redundancy ``m - n`` (e.g. more cables than degrees of freedom), else 0."""
        return max(self.m - self.n, 0)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)

    @property
    def params(self) -> dict[str, float]:
        """Parameter defaults by name."""
        return {s.name: v for s, v in self.parameters.items()}

    @property
    def parameter_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(self.parameters)

    @property
    def momenta(self) -> tuple[sp.Symbol, ...]:
        """Momentum symbols ``p`` (``p = M q'``)."""
        return momentum_symbols(self.coordinates)

    @property
    def has_damping(self) -> bool:
        return any(e != 0 for e in self.R)

    @cached_property
    def M_inv(self) -> sp.ImmutableMatrix:
        """Symbolic ``M^-1`` (cheap for constant or diagonal M)."""
        M = sp.Matrix(self.M)
        if M.is_diagonal():
            return sp.ImmutableMatrix(sp.diag(*[1 / M[i, i] for i in range(self.n)]))
        return sp.ImmutableMatrix(M.inv(method="LU").applyfunc(sp.cancel))

    @cached_property
    def H(self) -> sp.Expr:
        """Hamiltonian ``1/2 p^T M^-1 p + V`` (2.9)."""
        p = sp.Matrix(self.momenta)
        return sp.Rational(1, 2) * (p.T * self.M_inv * p)[0, 0] + self.V

    @cached_property
    def grad_V(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([sp.diff(self.V, c) for c in self.coordinates])

    @cached_property
    def G_perp(self) -> sp.ImmutableMatrix:
        """Full-row-rank left annihilator of ``G`` (``G_perp G = 0``), see (3.13).

        Empty (0 x n) when ``m >= n``: G then has full row rank (checked at
        construction) and every force is matched.
        """
        if self.m >= self.n:
            return sp.ImmutableMatrix(sp.zeros(0, self.n))
        pvals = list(self.parameters.values())
        qs = self.sample_configurations(4, seed=7)

        def sample(expr: sp.Expr) -> list[float]:
            f = self._numeric(expr)
            with np.errstate(all="ignore"):
                return [float(f(*q, *pvals)) for q in qs]

        return left_annihilator(self.G, sample=sample)

    @cached_property
    def equilibrium_condition(self) -> sp.ImmutableMatrix:
        """``G_perp grad V`` (3.12): zero exactly on the equilibrium manifold."""
        return sp.ImmutableMatrix((self.G_perp * self.grad_V).applyfunc(sp.expand))

    def vector_field(self, u: Sequence[sp.Expr] | None = None) -> sp.ImmutableMatrix:
        """Open-loop vector field ``(q', p')`` of (2.18) for input ``u``."""
        u_vec = sp.Matrix(list(u) if u is not None else sp.symbols(f"u1:{self.m + 1}"))
        p = sp.Matrix(self.momenta)
        qdot = self.M_inv * p
        grad_q = sp.Matrix([sp.diff(self.H, c) for c in self.coordinates])
        pdot = -grad_q - self.R * qdot + self.G * u_vec
        return sp.ImmutableMatrix(sp.Matrix.vstack(qdot, pdot))

    # ------------------------------------------------------------------ variants
    def with_params(self, overrides: Mapping[str, float] | None = None, **kwargs: float) -> MechanicalModel:
        """A copy with some parameter defaults replaced (unknown names are errors)."""
        changes = dict(overrides or {}, **kwargs)
        known = self.params
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ModelError(f"model {self.name!r} has no parameter(s) {unknown}; its parameters are {sorted(known)}")
        new = {s: float(changes.get(s.name, v)) for s, v in self.parameters.items()}
        return _replace(self, parameters=new)

    def param_values(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter values in ``parameter_symbols`` order, with overrides (unknown names are errors).

        Unlike :meth:`with_params`, no model is built (so the numeric checks of M and G do not rerun).
        """
        changes = dict(overrides or {})
        unknown = sorted(set(changes) - set(self.params))
        if unknown:
            raise ModelError(f"model {self.name!r} has no parameter(s) {unknown}; its parameters are {sorted(self.params)}")
        return np.array([float(changes.get(s.name, v)) for s, v in self.parameters.items()])

    def geometry_values(self) -> dict[str, Any]:
        """``geometry`` with every expression evaluated at the parameter defaults (nested lists of floats)."""
        subs = dict(self.parameters)

        def num(v: Any) -> Any:
            if isinstance(v, (list, tuple)):
                return [num(x) for x in v]
            if isinstance(v, (sp.Basic, int, float)) and not isinstance(v, bool):
                return float(sp.sympify(v).subs(subs))
            return v

        return {k: num(v) for k, v in self.geometry.items()}

    def describe(self) -> str:
        """A short human-readable summary."""
        return (
            f"{self.name}: n = {self.n} coordinates {list(self.coordinate_names)}, m = {self.m} inputs "
            f"({self.input_kind}), underactuation degree {self.underactuation}; parameters {self.params}"
        )


def _replace(model: MechanicalModel, **changes: Any) -> MechanicalModel:
    fields = {
        "name": model.name,
        "coordinates": model.coordinates,
        "M": model.M,
        "V": model.V,
        "G": model.G,
        "R": model.R,
        "parameters": model.parameters,
        "outputs": model.outputs,
        "invariants": model.invariants,
        "input_names": model.input_names,
        "input_kind": model.input_kind,
        "domain": model.domain,
        "description": model.description,
        "units": model.units,
        "geometry": model.geometry,
    }
    fields.update(changes)
    return MechanicalModel(**fields)


def symbols_of(names: Iterable[str]) -> tuple[sp.Symbol, ...]:
    return tuple(sp.Symbol(n, real=True) for n in names)
