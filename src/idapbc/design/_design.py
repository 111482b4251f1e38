"""The design value and its matching equations (2.16), (2.17)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import DesignError
from idapbc.expr import ProofLimits, fast_hessian, prove_zero, rename_unevaluated
from idapbc.model import MechanicalModel

__all__ = ["Design", "as_gain_matrix", "compose"]


def compose(phi: sp.Expr, symbols: Sequence[sp.Symbol], funcs: Sequence[sp.Expr]) -> sp.Expr:
    """``phi.subs(F_i -> f_i)`` for a separable shaping function ``phi = sum_i c_i S(F_i - d_i)``, without SymPy's
    re-evaluation of every function node (its assumption queries on a large ``ln cosh`` argument took 0.3-0.7 s
    for the spidercam; the result is the same expression).  Each term is renamed unevaluated and the sum is
    evaluated; a term where evaluation could change the form (an even function whose argument could extract a
    minus sign) goes through ``subs``."""
    sub = dict(zip(symbols, funcs, strict=True))
    terms = []
    for term in sp.Add.make_args(phi):
        new = rename_unevaluated(term, sub)
        if any(f.args[0].could_extract_minus_sign() for f in new.atoms(sp.cosh, sp.cos)):
            new = term.subs(sub)
        terms.append(new)
    return sp.Add(*terms)


def as_gain_matrix(value: Any, size: int, name: str = "Kv") -> np.ndarray:
    """A number (times identity), a list of diagonal entries or a full matrix."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        mat = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        if arr.size != size:
            raise DesignError(f"{name} has {arr.size} diagonal entries, expected {size} (one per input)")
        mat = np.diag(arr)
    elif arr.shape == (size, size):
        mat = arr
    else:
        raise DesignError(f"{name} has shape {arr.shape}, expected a number, {size} numbers or a {size}x{size} matrix")
    if not np.all(np.isfinite(mat)):
        raise DesignError(f"{name} has non-finite entries: {mat.tolist()}")
    if not np.allclose(mat, mat.T):
        raise DesignError(f"{name} must be symmetric, got {mat.tolist()}")
    if np.linalg.eigvalsh(mat)[0] <= 0:
        raise DesignError(f"{name} must be positive definite, its eigenvalues are {np.linalg.eigvalsh(mat).tolist()}")
    mat = mat.copy()
    mat.setflags(write=False)
    return mat


@dataclass(frozen=True, eq=False)
class Design:
    """A frozen IDA-PBC design: ``Hd = 1/2 p^T Md^-1 p + Vd`` (2.10) with ``J2, Kv``.

    Parameters
    ----------
    model : MechanicalModel
        The controller's model (its parameter defaults are the controller's).
    target : sequence of float
        The desired equilibrium ``q*``.
    Md : n x n matrix in q
    Vd : expression in q
    J2 : n x n skew-symmetric matrix in (q, p), zero by default
    Kv : m x m positive definite (number, diagonal or matrix)
    method : str
        How it was obtained (``"potential"``, ``"theorem1"``, ...).
    structure : mapping, optional
        Facts a certificate may use, e.g. ``{"theorem1": (f, phi, F)}``:
        ``Vd - V = phi(F)`` at ``F = f(q)`` with ``G_perp grad f_i = 0``.
    constants : mapping str -> float
        Constants fixed by the design (e.g. ``alpha``, ``beta`` of (7.4)).
    notes : sequence of str
    """

    model: MechanicalModel
    target: tuple[float, ...]
    Md: sp.ImmutableMatrix
    Vd: sp.Expr
    J2: sp.ImmutableMatrix | None = None
    Kv: Any = 1.0
    method: str = "user"
    structure: Mapping[str, Any] = field(default_factory=dict)
    constants: Mapping[str, float] = field(default_factory=dict)
    notes: Sequence[str] = ()

    def __post_init__(self) -> None:
        model = self.model
        n = model.n
        problems: list[str] = []
        target = tuple(float(v) for v in self.target)
        if len(target) != n:
            problems.append(f"target has {len(target)} entries, expected {n} ({list(model.coordinate_names)})")
        elif not all(np.isfinite(target)):
            problems.append(f"target {target} has non-finite entries")
        Md = sp.ImmutableMatrix(self.Md)
        if Md.shape != (n, n):
            problems.append(f"Md has shape {Md.shape}, expected {n}x{n}")
        elif any(sp.expand(e) != 0 for e in Md - Md.T):
            problems.append("Md is not symmetric")
        J2 = sp.ImmutableMatrix(self.J2) if self.J2 is not None else sp.ImmutableMatrix(sp.zeros(n, n))
        if J2.shape != (n, n):
            problems.append(f"J2 has shape {J2.shape}, expected {n}x{n}")
        elif any(sp.expand(e) != 0 for e in J2 + J2.T):
            problems.append("J2 is not skew-symmetric (J2 + J2^T != 0)")
        Vd = sp.sympify(self.Vd)
        allowed = set(model.coordinates) | set(model.parameters) | set(model.momenta)
        for label, obj in (("Md", Md), ("Vd", Vd), ("J2", J2)):
            extra = {s for s in obj.free_symbols if s not in allowed}
            if extra:
                problems.append(f"{label} uses unknown symbols {sorted(s.name for s in extra)}")
        if set(model.momenta) & (Md.free_symbols | Vd.free_symbols):
            problems.append("Md and Vd must not depend on the momenta p")
        try:
            Kv = as_gain_matrix(self.Kv, model.m, "Kv")
        except DesignError as exc:
            problems.extend(exc.problems)
            Kv = None
        if problems:
            raise DesignError(problems, header=f"design for {model.name!r} is invalid ({len(problems)} problems)")
        set_ = object.__setattr__
        set_(self, "target", target)
        set_(self, "Md", Md)
        set_(self, "J2", J2)
        set_(self, "Vd", Vd)
        set_(self, "Kv", Kv)
        set_(self, "structure", dict(self.structure))
        set_(self, "constants", {k: float(v) for k, v in self.constants.items()})
        set_(self, "notes", tuple(self.notes))

    # ------------------------------------------------------------------ notebooks
    def __repr__(self) -> str:  # one line: model, method, target (the expressions are in _repr_html_ and describe())
        from idapbc._display import short_numbers

        md = "M" if self.Md == self.model.M else ("constant" if not self.Md.free_symbols else "q-dependent")
        j2 = "" if self.J2.is_zero_matrix else ", J2 != 0"
        return (f"Design(model={self.model.name!r}, method={self.method!r}, n={self.model.n}, m={self.model.m}, "
                f"target={short_numbers(self.target)}, Md={md}{j2})")

    def _repr_html_(self) -> str:
        from idapbc._display import html_table, latex_cell, short_numbers

        kv = np.asarray(self.Kv)
        kv_text = f"{kv[0, 0]:g} I" if np.allclose(kv, kv[0, 0] * np.eye(kv.shape[0])) else short_numbers(kv.ravel(), limit=9)
        rows = [("model", self.model.name), ("method", self.method), ("n, m", f"{self.model.n}, {self.model.m}"),
                ("target q*", short_numbers(self.target)), ("Md", latex_cell(sp.latex(self.Md))),
                ("Vd", latex_cell(sp.latex(self.Vd))), ("J2", latex_cell(sp.latex(self.J2))), ("Kv", kv_text)]
        if self.constants:
            rows.append(("constants", ", ".join(f"{k} = {v:.6g}" for k, v in self.constants.items())))
        return html_table("Design", rows, raw=("Md", "Vd", "J2"))

    # ------------------------------------------------------------------ derived
    @cached_property
    def Md_inv(self) -> sp.ImmutableMatrix:
        Md = sp.Matrix(self.Md)
        if Md == sp.Matrix(self.model.M):
            return self.model.M_inv
        if Md.is_diagonal():
            return sp.ImmutableMatrix(sp.diag(*[1 / Md[i, i] for i in range(self.model.n)]))
        # adj(Md) / det(Md): SymPy's Md.inv() first verifies det != 0 with det.equals(0), an unbounded simplify
        # that can dominate a certificate; the exact zero test here is counted (prove_zero's work budget, no simplify)
        det = Md.det(method="berkowitz")
        if det == 0 or prove_zero(det, budget=None, limits=ProofLimits(simplify_ops=0)).proved:
            raise ValueError("Matrix det == 0; not invertible.")
        return sp.ImmutableMatrix((Md.adjugate(method="berkowitz") / det).applyfunc(sp.cancel))

    @cached_property
    def Md_equals_M(self) -> bool:
        return all(sp.expand(e) == 0 for e in self.Md - self.model.M)

    @cached_property
    def Hd(self) -> sp.Expr:
        """Desired Hamiltonian (2.10)."""
        p = sp.Matrix(self.model.momenta)
        return sp.Rational(1, 2) * (p.T * self.Md_inv * p)[0, 0] + self.Vd

    @cached_property
    def grad_Vd(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([sp.diff(self.Vd, c) for c in self.model.coordinates])

    @cached_property
    def hess_Vd(self) -> sp.ImmutableMatrix:
        """The Hessian of Vd, differentiated from Vd itself (symengine): no design supplies its own."""
        return fast_hessian(self.Vd, self.model.coordinates)

    def kinetic_bracket(self) -> sp.ImmutableMatrix:
        """The vector in braces of (2.16) (with damping): (2.16) holds iff it lies in the range of G."""
        model = self.model
        q, p = model.coordinates, sp.Matrix(model.momenta)
        Mi, Mdi = sp.Matrix(model.M_inv), sp.Matrix(self.Md_inv)
        kin = (p.T * Mi * p)[0, 0]
        kind = (p.T * Mdi * p)[0, 0]
        g1 = sp.Matrix([sp.diff(kin, c) for c in q])
        g2 = sp.Matrix([sp.diff(kind, c) for c in q])
        expr = g1 - sp.Matrix(self.Md) * Mi * g2 + 2 * sp.Matrix(self.J2) * Mdi * p
        if model.has_damping:
            R = sp.Matrix(model.R)
            expr += (R * Mi - sp.Matrix(self.Md) * Mi * R * Mdi) * p
        return sp.ImmutableMatrix(expr)

    def kinetic_residual(self) -> sp.ImmutableMatrix:
        """Left side of (2.16), plus the natural-damping term of (2.19)-(2.20).

        ``G_perp { grad(p^T M^-1 p) - Md M^-1 grad(p^T Md^-1 p) + 2 J2 Md^-1 p
        + (R M^-1 - Md M^-1 R Md^-1) p }``; the last term is zero without
        natural damping and whenever ``Md = M``.
        """
        return sp.ImmutableMatrix(sp.Matrix(self.model.G_perp) * self.kinetic_bracket())

    def potential_bracket(self) -> sp.ImmutableMatrix:
        """``grad V - Md M^-1 grad Vd``: (2.17) holds iff it lies in the range of G."""
        model = self.model
        return sp.ImmutableMatrix(sp.Matrix(model.grad_V) - sp.Matrix(self.Md) * sp.Matrix(model.M_inv) * sp.Matrix(self.grad_Vd))

    def homogeneous_bracket(self) -> sp.ImmutableMatrix:
        """``Md M^-1 grad Vd``: the homogeneous PDE ``G_perp Md M^-1 grad Vd = 0`` (Prop. 6)."""
        return sp.ImmutableMatrix(sp.Matrix(self.Md) * sp.Matrix(self.model.M_inv) * sp.Matrix(self.grad_Vd))

    def potential_residual(self) -> sp.ImmutableMatrix:
        """Left side of (2.17): ``G_perp { grad V - Md M^-1 grad Vd }``."""
        return sp.ImmutableMatrix(sp.Matrix(self.model.G_perp) * self.potential_bracket())

    def describe(self) -> str:
        lines = [
            f"design {self.method!r} for {self.model.name}",
            f"  target q* = {dict(zip(self.model.coordinate_names, np.round(self.target, 6).tolist(), strict=True))}",
            f"  Md = {'M' if self.Md_equals_M else sp.sstr(self.Md)}",
            f"  Vd = {sp.sstr(self.Vd)}",
            f"  J2 = {'0' if all(e == 0 for e in self.J2) else sp.sstr(self.J2)}",
            f"  Kv = {np.array2string(self.Kv, precision=4)}",
        ]
        if self.constants:
            lines.append("  constants: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.constants.items()))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)
