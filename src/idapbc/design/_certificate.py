"""Certificates: the checks that make a design trustworthy.

A check passes only when its condition holds: the matching residuals (2.16),
(2.17) are proved identically zero (or, past the symbolic time budget, are
below tolerance at many seeded points in high precision, marked as such) *and*
evaluate below 1e-9 at seeded random configurations and momenta; Md > 0;
grad Vd(q*) = 0; Hess Vd(q*) > 0; q* is an equilibrium (3.12); Kv > 0.

A design whose constants were computed from the model's parameter values
(``design.structure["exact_parameters"] = True``, e.g. the cart-pole of
Sec. 4.3) satisfies (2.16), (2.17) only at those values: its residuals are
proved with the exact (rational) parameter values substituted.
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
        self.seed = seed
        self.args = list(model.coordinates) + list(model.momenta) + list(model.parameters)
        self.pvals = [mpmath.mpf(v) for v in model.parameters.values()]
        rng = np.random.default_rng(seed)
        self.qs = model.sample_configurations(points, seed=seed)
        self.ps = rng.normal(size=(points, model.n))
        self.q_star = design.target

    def values(self, expr: sp.MatrixBase, at: Sequence[Sequence[float]] | None = None, extra: int = 0,
               with_p: bool = True) -> np.ndarray:
        """Entries of ``expr`` at the seeded (q, p) points, at ``at`` (with p = 0), or at ``extra`` new points."""
        f = sp.lambdify(self.args, expr, modules="mpmath", cse=True)
        out = []
        with mpmath.workdps(self.dps):
            if extra:
                rng = np.random.default_rng(self.seed + 1)
                qs = self.model.sample_configurations(extra, seed=self.seed + 1)
                pts = list(zip(qs, rng.normal(size=(extra, self.model.n)), strict=True))
            elif at is None:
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


def _projected_values(ev: _Evaluator, bracket: sp.MatrixBase, at: Sequence[Sequence[float]] | None = None,
                      with_p: bool = True) -> np.ndarray:
    """``(I - G G^+) x`` at the sample points, in high precision: zero iff ``G_perp x = 0``.

    Used instead of ``G_perp x`` when a symbolic ``G_perp`` is too large to
    build (e.g. a 6-DOF rigid body on four cables).
    """
    model = ev.model
    n, m = model.n, model.m
    if m >= n:  # G has full row rank (checked at model construction): G G^+ = I
        pts = len(at) if at is not None else len(ev.qs)
        return np.zeros((pts, n), dtype=complex)
    both = sp.Matrix.vstack(sp.Matrix(bracket).reshape(n, 1), sp.Matrix(model.G).reshape(n * m, 1))
    vals = ev.values(both, at=at, with_p=with_p)
    out = []
    with mpmath.workdps(ev.dps):
        for row in vals:
            x = mpmath.matrix([mpmath.mpf(v.real) for v in row[:n]])
            G = mpmath.matrix(n, m)
            for i in range(n):
                for j in range(m):
                    G[i, j] = mpmath.mpf(row[n + i * m + j].real)
            Gt = G.T
            coef = mpmath.lu_solve(Gt * G, Gt * x)
            r = x - G * coef
            out.append([complex(r[i]) for i in range(n)])
    return np.array(out, dtype=complex)


def _matching_check(name: str, residual: sp.MatrixBase, ev: _Evaluator, budget: float, structural: tuple[str, ZeroProof] | None,
                    projected: bool = False, prefer_structural: bool = False, exact: dict[sp.Symbol, sp.Expr] | None = None) -> Check:
    vals = _projected_values(ev, residual) if projected else ev.values(residual)
    worst = float(np.max(np.abs(vals))) if vals.size else float("inf")
    numeric_ok = vals.shape[0] > 0 and worst < TOL
    if vals.shape[0] > 0 and worst > 1e3 * TOL:  # clearly nonzero: no simplification can make it vanish
        proof = ZeroProof("unknown", "numerically nonzero")
        structural = None
    elif projected:  # no symbolic G_perp: only a structural proof can apply
        proof = ZeroProof("unknown", "G_perp not formed symbolically (projected residual)")
    elif prefer_structural and structural is not None and structural[1].proved:
        proof = ZeroProof("unknown", "structural proof preferred (design.structure['prefer_structural'])")
    else:
        proof = prove_zero(residual.subs(exact) if exact else residual, budget=budget)
    method = f"symbolic ({proof.method}{', at the exact parameter values' if exact else ''})"
    if not proof.proved and structural is not None and structural[1].proved:
        why = ("G has full row rank" if ev.model.m >= ev.model.n else
               "G_perp too large to form; numeric check uses (I - G G^+)" if projected else
               "preferred over direct simplification" if prefer_structural else
               "direct simplification exceeded its budget" if proof.budget_exceeded else "direct simplification did not reach 0")
        proof, method = structural[1], f"structural: {structural[0]} ({structural[1].method}; {why})"
    if proof.proved:
        ok = numeric_ok
        detail = "" if ok else f"the residual simplifies to 0 but evaluates to {worst:.3g} at a sample point: {_short(residual)}"
    elif numeric_ok:
        # No proof: rest on many more seeded points, and say so.
        more = ev.values(residual, extra=4 * len(ev.qs))
        worst = max(worst, float(np.max(np.abs(more)))) if more.size else float("inf")
        reason = "symbolic budget exceeded" if proof.budget_exceeded else "symbolic simplification did not reach 0"
        ok = bool(more.size) and worst < TOL
        method = f"numeric only ({reason}): {vals.shape[0] + more.shape[0]} seeded points at {ev.dps} digits"
        detail = "not proved symbolically" if ok else f"residual = {_short(residual)}"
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
        Seconds allowed for each direct symbolic simplification of a residual
        (the much smaller structural lemmas, e.g. ``G_perp grad f_i = 0`` for
        Theorem 1, get at least 5 s).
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

    # Projected mode: residuals G_perp x are checked as (I - G G^+) x, and a
    # structural proof that grad f_i = -(column i of G) replaces G_perp grad f_i = 0.
    projected = design.structure.get("residuals") == "projected" or model.m >= model.n
    prop6 = design.structure.get("prop6")

    # (2.16) kinetic energy matching ------------------------------------------------
    kin = design.kinetic_bracket() if projected else design.kinetic_residual()
    structural_kin = None
    if design.Md_equals_M and all(e == 0 for e in design.J2):
        structural_kin = ("Md = M and J2 = 0, so every term of (2.16) cancels", ZeroProof("zero", "by construction"))
    prefer = bool(design.structure.get("prefer_structural", False))
    # designs valid at the model's parameter values only (constants computed from them): prove there, exactly
    exact = ({s: sp.nsimplify(v, rational=True) for s, v in model.parameters.items()}
             if design.structure.get("exact_parameters") else None)
    checks.append(_matching_check("kinetic_matching (2.16)", kin, ev, budget, structural_kin, projected, prefer, exact))

    # (2.17) potential energy matching (Prop. 6: only its homogeneous part) ----------
    if prop6 is not None:
        pot = design.homogeneous_bracket() if projected else sp.Matrix(model.G_perp) * design.homogeneous_bracket()
    else:
        pot = design.potential_bracket() if projected else design.potential_residual()
    structural_pot = None
    th1 = design.structure.get("theorem1")
    if th1 is not None and design.Md_equals_M:
        funcs, phi, F = th1["functions"], th1["phi"], th1["symbols"]
        base = 0 if prop6 is not None else model.V
        rebuilt = sp.expand(design.Vd - base - phi.subs(dict(zip(F, funcs, strict=True))))
        Jt = sp.Matrix(funcs).jacobian(sp.Matrix(model.coordinates)).T
        if rebuilt != 0:
            proof = ZeroProof("unknown", "Vd - V is not phi(f)")
        else:
            # Cable lengths: grad l_i is literally -(column i of G), and G_perp G = 0 by construction.
            proof = prove_zero(Jt + sp.Matrix(model.G), budget=max(budget, 5.0)) if Jt.shape == model.G.shape else ZeroProof("unknown", "")
            lengths = proof.proved
            if not lengths and not projected:
                proof = prove_zero(sp.Matrix(model.G_perp) * Jt, budget=max(budget, 5.0))
        structural_pot = ("Theorem 1, Md = M, Vd - V = phi(f) and G_perp grad f_i = 0"
                          + (" (grad f_i = -G e_i)" if proof.proved and lengths else ""), proof)
    if model.m >= model.n:
        trivial = ("fully actuated: G has full row rank, so G_perp is empty", ZeroProof("zero", "trivial"))
        structural_pot = trivial
        if not checks[-1].method.startswith("structural"):
            checks[-1] = _matching_check("kinetic_matching (2.16)", kin, ev, budget, trivial, projected, prefer)
    pot_name = "homogeneous_matching G_perp grad Vd = 0 (Prop. 6)" if prop6 is not None else "potential_matching (2.17)"
    checks.append(_matching_check(pot_name, pot, ev, budget, structural_pot, projected, prefer, exact))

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

    # Hess Vd(q*) > 0, or for Prop. 6 the test (6.30) on Vn ------------------------------
    if prop6 is not None:
        checks.append(prop6(design))
    else:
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
    if projected:
        eq = np.abs(_projected_values(ev, model.grad_V, at=[design.target]))
    else:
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
