"""Certificates: the checks that make a design trustworthy.

A check passes only when its condition holds: the matching residuals (2.16),
(2.17) are proved identically zero (or, past the symbolic time budget, are
below tolerance at many seeded points in high precision, marked as such) *and*
evaluate below 1e-9 at seeded random configurations and momenta; Md > 0;
grad Vd(q*) = 0; Hess Vd(q*) > 0; q* is an equilibrium (3.12); Kv > 0.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mpmath
import numpy as np
import sympy as sp

from idapbc.design._design import Design
from idapbc.errors import CertificateError
from idapbc.expr import ZeroProof, prove_zero

__all__ = ["Certificate", "Check", "certify"]

TOL = 1e-9


@dataclass(frozen=True)
class Check:
    """One certificate condition: ``ok``, the worst ``residual`` and how it was established."""

    name: str
    ok: bool
    residual: float
    method: str
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        res = self.residual if np.isfinite(self.residual) else None
        return {"ok": bool(self.ok), "residual": res, "method": self.method, "detail": self.detail}


@dataclass(frozen=True)
class Certificate:
    """The result of :func:`certify`: every check with its residual and method."""

    design_method: str
    checks: tuple[Check, ...]
    seed: int
    points: int
    seconds: float

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def __getitem__(self, name: str) -> Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check named {name!r}; checks are {[c.name for c in self.checks]}")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {c.name: c.to_dict() for c in self.checks}

    def summary(self) -> str:
        lines = [f"certificate ({'all ok' if self.ok else 'FAILED'}; {self.points} seeded points, seed {self.seed}, {self.seconds:.2f} s)"]
        for c in self.checks:
            lines.append(f"  [{'ok' if c.ok else 'FAIL'}] {c.name}: residual {c.residual:.2e} ({c.method})")
        return "\n".join(lines)

    def raise_for_failure(self) -> None:
        bad = [c for c in self.checks if not c.ok]
        if bad:
            raise CertificateError(
                [f"{c.name} failed: residual {c.residual:.3g}. {c.detail}" for c in bad],
                header=f"design {self.design_method!r} is not certified ({len(bad)} failed checks)",
            )


def _short(expr: Any, limit: int = 400) -> str:
    text = sp.sstr(expr)
    return text if len(text) <= limit else text[:limit] + " ..."


class _Evaluator:
    """High-precision evaluation of expressions in (q, p) at seeded points."""

    def __init__(self, design: Design, seed: int, points: int, dps: int) -> None:
        model = design.model
        self.model = model
        self.dps = dps
        self.args = list(model.coordinates) + list(model.momenta) + list(model.parameters)
        self.pvals = [mpmath.mpf(v) for v in model.parameters.values()]
        rng = np.random.default_rng(seed)
        self.qs = model.sample_configurations(points, seed=seed)
        self.ps = rng.normal(size=(points, model.n))
        self.q_star = design.target

    def values(self, expr: sp.MatrixBase, at: Sequence[Sequence[float]] | None = None, with_p: bool = True) -> np.ndarray:
        f = sp.lambdify(self.args, expr, modules="mpmath")
        out = []
        with mpmath.workdps(self.dps):
            if at is None:
                pts = [(q, p if with_p else np.zeros(self.model.n)) for q, p in zip(self.qs, self.ps, strict=True)]
            else:
                pts = [(q, np.zeros(self.model.n)) for q in at]
            for q, p in pts:
                vals = [mpmath.mpf(float(v)) for v in q] + [mpmath.mpf(float(v)) for v in p] + self.pvals
                try:
                    res = f(*vals)
                except (ZeroDivisionError, ValueError):
                    continue
                arr = np.array(sp.Matrix(res).tolist() if not isinstance(res, mpmath.matrix) else res.tolist(), dtype=object).reshape(-1)
                out.append([complex(v) for v in arr])
        return np.array(out, dtype=complex)


def _matching_check(name: str, residual: sp.MatrixBase, ev: _Evaluator, budget: float, structural: tuple[str, ZeroProof] | None) -> Check:
    vals = ev.values(residual)
    worst = float(np.max(np.abs(vals))) if vals.size else float("inf")
    numeric_ok = vals.shape[0] > 0 and worst < TOL
    proof = prove_zero(residual, budget=budget)
    method = f"symbolic ({proof.method})"
    if not proof.proved and structural is not None and structural[1].proved:
        why = "direct simplification exceeded its budget" if proof.budget_exceeded else "direct simplification did not reach 0"
        proof, method = structural[1], f"structural: {structural[0]} ({structural[1].method}; {why})"
    if proof.proved:
        ok = numeric_ok
        detail = "" if ok else f"the residual simplifies to 0 but evaluates to {worst:.3g} at a sample point: {_short(residual)}"
    elif numeric_ok:
        reason = "symbolic budget exceeded" if proof.budget_exceeded else "symbolic simplification did not reach 0"
        ok, method = True, f"numeric only ({reason}): {vals.shape[0]} seeded points at {ev.dps} digits"
        detail = "not proved symbolically"
    else:
        ok = False
        detail = f"residual = {_short(residual)}"
    return Check(name, ok, worst, method, detail)


def certify(design: Design, *, seed: int = 0, points: int = 24, budget: float = 20.0, dps: int = 30,
            raise_on_failure: bool = True) -> Certificate:
    """Check a design; raise :class:`CertificateError` naming each failed condition.

    Parameters
    ----------
    design : Design
    seed, points : int
        Seeded random configurations (from the model's domain) and momenta.
    budget : float
        Seconds allowed for each symbolic simplification.
    dps : int
        Decimal digits of the numeric cross-check.
    raise_on_failure : bool
        If false, return the failed certificate instead of raising.

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import potential_shaping
    >>> d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    >>> certify(d).ok
    True
    """
    start = time.perf_counter()
    model = design.model
    ev = _Evaluator(design, seed, points, dps)
    checks: list[Check] = []

    # (2.16) kinetic energy matching ------------------------------------------------
    kin = design.kinetic_residual()
    structural_kin = None
    if design.Md_equals_M and all(e == 0 for e in design.J2):
        structural_kin = ("Md = M and J2 = 0, so every term of (2.16) cancels", ZeroProof("zero", "by construction"))
    checks.append(_matching_check("kinetic_matching (2.16)", kin, ev, budget, structural_kin))

    # (2.17) potential energy matching ----------------------------------------------
    pot = design.potential_residual()
    structural_pot = None
    th1 = design.structure.get("theorem1")
    if th1 is not None and design.Md_equals_M:
        funcs, phi, F = th1["functions"], th1["phi"], th1["symbols"]
        rebuilt = sp.expand(design.Vd - model.V - phi.subs(dict(zip(F, funcs, strict=True))))
        hom = sp.Matrix(model.G_perp) * sp.Matrix(funcs).jacobian(sp.Matrix(model.coordinates)).T
        proof = prove_zero(hom, budget=budget) if rebuilt == 0 else ZeroProof("unknown", "Vd - V is not phi(f)")
        structural_pot = ("Theorem 1, Md = M, Vd - V = phi(f) and G_perp grad f_i = 0", proof)
    checks.append(_matching_check("potential_matching (2.17)", pot, ev, budget, structural_pot))

    # Md > 0 -----------------------------------------------------------------------
    Md = sp.Matrix(design.Md)
    if Md.free_symbols <= set(model.parameters):
        at = [design.target]
        where = "constant Md"
    else:
        at = [design.target, *ev.qs]
        where = f"sampled at q* and {len(ev.qs)} configurations"
    mins = []
    for vals in ev.values(Md, at=at):
        mat = np.real(vals).reshape(model.n, model.n)
        mins.append(float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[0]))
    lam = min(mins) if mins else float("nan")
    checks.append(Check("Md_positive_definite", bool(lam > 0), lam, f"smallest eigenvalue, {where}",
                        "" if lam > 0 else "Md must be positive definite: change the design's Md"))

    # grad Vd(q*) = 0 ------------------------------------------------------------
    g = np.abs(ev.values(design.grad_Vd, at=[design.target]))
    gmax = float(np.max(g)) if g.size else float("inf")
    checks.append(Check("grad_Vd_zero_at_target", gmax < TOL, gmax, f"|grad Vd(q*)|_inf at {dps} digits",
                        "" if gmax < TOL else f"q* is not a critical point of Vd: grad Vd(q*) = {np.real(g).ravel().tolist()}"))

    # Hess Vd(q*) > 0 -------------------------------------------------------------
    Hm = np.real(ev.values(design.hess_Vd, at=[design.target])).reshape(model.n, model.n)
    eig = np.linalg.eigvalsh(0.5 * (Hm + Hm.T))
    checks.append(Check("hess_Vd_positive_definite", bool(eig[0] > 0), float(eig[0]), "smallest eigenvalue of Hess Vd(q*)",
                        "" if eig[0] > 0 else f"Vd has no strict minimum at q*: eigenvalues {np.round(eig, 6).tolist()}; increase the gains k"))

    # Proposition 1 (4.26), underactuation degree one ------------------------------------
    if model.underactuation == 1:
        from idapbc.design._kinetic import proposition1

        p1 = proposition1(model, design.Md, design.target)
        checks.append(Check("proposition1 (4.26)", p1.ok, p1.value, "G_perp Md M^-1 d(G_perp grad V)/dq at q*",
                            "" if p1.ok else p1.reason()))

    # q* equilibrium (3.12) -------------------------------------------------------------
    eq = np.abs(ev.values(model.equilibrium_condition, at=[design.target]))
    emax = float(np.max(eq)) if eq.size else float("inf")
    checks.append(Check("target_is_equilibrium (3.12)", emax < TOL, emax, "|G_perp grad V(q*)|",
                        "" if emax < TOL else "q* is not on the equilibrium manifold G_perp grad V = 0"))

    # Kv > 0 ---------------------------------------------------------------------
    kv = float(np.linalg.eigvalsh(design.Kv)[0])
    checks.append(Check("Kv_positive_definite", kv > 0, kv, "smallest eigenvalue of Kv"))

    cert = Certificate(design.method, tuple(checks), seed, points, time.perf_counter() - start)
    if raise_on_failure:
        cert.raise_for_failure()
    return cert
