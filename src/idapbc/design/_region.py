"""Region-certified matching: (2.16), (2.17) up to an enclosed residual over a stated region.

A design whose Md or Vd holds certified numeric quadratures (``structure["numeric"]``, made by
:func:`idapbc.design._family.kinetic_family_design`) carries *templates*: Md and Vd written with undefined
functions ``F_i(s)`` and, for each, the integrand ``h_i`` that ``F_i'`` should equal, the polynomial that
replaces ``F_i`` and the enclosed bound ``eps_i >= |poly_i' - h_i|`` over the region.  The matching residual of
the templates, with ``F_i' = h_i + E_i`` and ``F_i`` left as free symbols ``y_i``, is affine in the ``E_i``:

    residual = R0(q, p, y) + sum_i E_i c_i(q, p, y).

``R0`` is *proved* identically zero (for every value of the ``y_i``: the identity does not depend on the
approximation), and the coefficients ``c_i`` (with the polynomials substituted) are enclosed over the region by
interval arithmetic.  So ``|residual| <= sum_i eps_i sup |c_i|`` over the region (for (2.16), ``c_i`` is a
quadratic form ``p^T C_i p`` and the bound is ``sum_i eps_i sup ||C_i||_F`` times ``|p|^2``).  The check's
status is ``"region-certified"``: not "proved", and only over the region printed.  The realized residual is also
evaluated at seeded points of the region and must respect the bound (a check that can fail).
"""

from __future__ import annotations

import math
from typing import Any

import mpmath
import numpy as np
import sympy as sp

from idapbc.design._check import Check
from idapbc.design._design import Design
from idapbc.expr import Budget, Region, ScalarQuantity, maximize, prove_zero

__all__ = ["region_matching_checks", "region_text"]


def region_text(design: Design) -> str:
    box = design.structure["numeric"]["region"]
    return " x ".join(f"{c.name} in [{lo:g}, {hi:g}]" for c, (lo, hi) in zip(design.model.coordinates, box, strict=True))


def _sup(expr: sp.Expr, symbols: list[sp.Symbol], box: Any) -> float:
    expr = sp.sympify(expr)
    if expr == 0:
        return 0.0
    enc = maximize(ScalarQuantity(expr, symbols, "coefficient"), Region(tuple(symbols), box),
                   Budget(rel_tol=0.25, abs_tol=1e-12, max_evaluations=60_000))
    return float(enc.bound)


def _split(residual: sp.Expr, funcs: Any, params: dict) -> tuple[sp.Expr, list[sp.Expr], list[sp.Symbol]]:
    """``R0`` (in the free symbols y_i) and the coefficients ``c_i`` of the ``E_i`` (with the polynomials)."""
    E = [sp.Symbol(f"_E{i}") for i in range(len(funcs))]
    Y = [sp.Symbol(f"_y{i}") for i in range(len(funcs))]
    r = sp.sympify(residual).xreplace(params)
    dsub = {sp.Derivative(fn, fn.args[0]): sp.sympify(h) + e for (fn, h, _, _), e in zip(funcs, E, strict=True)}
    r = r.subs(dsub)
    ysub = {fn: y for (fn, _, _, _), y in zip(funcs, Y, strict=True)}
    r = r.xreplace(ysub)
    R0 = r.xreplace({e: 0 for e in E})
    coeffs = [sp.diff(r, e).xreplace({e2: 0 for e2 in E}) for e in E]
    back = {y: poly for (_, _, poly, _), y in zip(funcs, Y, strict=True)}
    return R0, [c.xreplace(back) for c in coeffs], Y


def region_matching_checks(design: Design, budget: float | None = 120.0, points: int = 12, seed: int = 0) -> list[Check]:
    """``kinetic_matching (2.16)`` and ``potential_matching (2.17)``, region-certified (module docstring)."""
    model = design.model
    nd = design.structure["numeric"]
    funcs, box = nd["functions"], [tuple(b) for b in nd["region"]]
    params = {s: sp.Rational(float(v)) for s, v in model.parameters.items()}
    template = Design(model, design.target, nd["Md"], nd["Vd"], J2=design.J2, Kv=design.Kv, method=design.method)
    q, p = list(model.coordinates), list(model.momenta)
    where = region_text(design)
    eps = [float(e) for _, _, _, e in funcs]
    rng = np.random.default_rng(seed)
    pts = np.array([[rng.uniform(lo, hi) for lo, hi in box] for _ in range(points)])
    moms = rng.normal(size=(points, model.n))
    out = []
    for name, residual, quadratic in (("kinetic_matching (2.16)", template.kinetic_residual(), True),
                                      ("potential_matching (2.17)", template.potential_residual(), False)):
        bound = 0.0
        for row in range(residual.rows):
            R0, coeffs, _ = _split(residual[row], funcs, params)
            proof = prove_zero(sp.Matrix([R0]), budget=budget)
            if not proof.proved:
                out.append(Check(name, False, math.inf, f"region check: the exact part R0 of the residual was not proved 0 "
                                 f"({proof.method})", f"R0 = {sp.sstr(R0)[:300]}", status="unproved"))
                break
            total = 0.0
            for e, c in zip(eps, coeffs, strict=True):
                if e == 0 or c == 0:
                    continue
                if quadratic:
                    C = sp.hessian(c, p) / 2
                    sup = math.sqrt(_sup(sum(C[i, j] ** 2 for i in range(model.n) for j in range(model.n)), q, box))
                else:
                    sup = max(_sup(c, q, box), _sup(-c, q, box))
                total += e * sup
            bound = max(bound, total)
        else:
            # the realized residual at seeded points of the region respects the bound
            real = design.kinetic_residual() if quadratic else design.potential_residual()
            f = sp.lambdify([*q, *p], sp.Matrix(real).xreplace(params), modules="mpmath")
            worst = 0.0
            with mpmath.workdps(30):
                for qq, pp in zip(pts, moms, strict=True):
                    vals = np.array(f(*[mpmath.mpf(float(v)) for v in (*qq, *pp)]).tolist(), dtype=object).ravel()
                    scale = float(np.dot(pp, pp)) if quadratic else 1.0
                    worst = max(worst, max(float(abs(v)) for v in vals) / scale)
            unit = " |p|^2" if quadratic else ""
            method = (f"region-certified over {where}: |residual| <= {bound:.3g}{unit} (exact part proved 0; numeric "
                      f"quadratures' errors {', '.join(f'{e:.2g}' for e in eps)} enclosed, their coefficients enclosed by "
                      f"interval branch and bound; largest at {points} seeded points of the region {worst:.3g}{unit})")
            if worst > bound * (1 + 1e-6) + 1e-15:
                out.append(Check(name, False, worst, method, "the residual at a sample point exceeds the enclosed bound: "
                                 "an internal error of the region certificate", status="failed"))
            else:
                out.append(Check(name, True, bound, method, f"holds up to the stated residual over {where} only",
                                 status="region-certified"))
    return out
