"""SIDA-PBC (Sec. 4.4): the J2 of IDA-PBC equivalent to a given Lambda, or why there is none.

SIDA-PBC closes the loop (4.46) with ``p' = -Md M^-1 grad_q Hd + Lambda(q, p) Md^-1 p``.
Following Sec. 4.4.2, Lambda is split into its p-independent part Lambda_0 and
its p-linear part Lambda_n (4.48):

* the skew part of Lambda_0 goes into J2 (p-independent gyroscopic terms);
* the symmetric part of Lambda_0 must be ``-(1/2 (R M^-1 Md + Md M^-1 R) + G Kv G^T)``
  ((2.20), (4.48)) for a constant ``Kv > 0``, which is returned;
* Lambda_n must be lossless, ``p~^T Lambda_n p~ = 0`` with ``p~ = Md^-1 p``
  (a skew J2 does no work); then ``K = Md^-1 Lambda_n Md^-1`` gives a
  quadratic field ``k(p) = K p`` with ``p . k = 0``, and a skew ``S(p)``,
  linear in p, with ``S(p) p = k(p)`` is found by exact linear algebra (it
  exists: the Koszul complex is exact).  ``J2 = Md S Md`` (as (4.50): the
  cart-pole's J2new) reproduces ``Lambda_n Md^-1 p`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from idapbc.design._j2 import _md_inv
from idapbc.errors import DesignError
from idapbc.expr import prove_zero
from idapbc.model import MechanicalModel

__all__ = ["SidaEquivalent", "sida_to_J2"]


@dataclass(frozen=True)
class SidaEquivalent:
    """``J2`` (in q, p) and ``Kv`` with ``(J2 - R2) Md^-1 p = Lambda Md^-1 p`` (2.19)-(2.20); ``S`` with ``J2_n = Md S Md``."""

    J2: sp.ImmutableMatrix
    S: sp.ImmutableMatrix
    Kv: np.ndarray | None
    notes: tuple[str, ...]


def _split(entry: sp.Expr, p: list[sp.Symbol]) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    zero = {s: 0 for s in p}
    e0 = entry.subs(zero)
    e1 = sum(s * sp.diff(entry, s).subs(zero) for s in p)
    rest = sp.expand(entry - e0 - e1)
    return e0, sp.expand(e1), rest


def sida_to_J2(model: MechanicalModel, Md: sp.MatrixBase, Lambda: sp.MatrixBase, *, budget: float = 10.0) -> SidaEquivalent:
    """The IDA-PBC equivalent (J2, Kv) of a SIDA-PBC design with matrix ``Lambda`` (4.45)-(4.48).

    Parameters
    ----------
    model : MechanicalModel
    Md : the desired inertia matrix
    Lambda : n x n matrix in (q, p): p-independent plus p-linear entries

    Raises
    ------
    DesignError
        Lambda has terms of degree > 1 in p; its symmetric part is not a damping
        of the form (2.20); its p-linear part is not lossless.

    Examples
    --------
    >>> import sympy as sp
    >>> from idapbc.model import get_model
    >>> m = get_model("pendubot")               # G = [1, 0]^T
    >>> p1, p2 = m.momenta
    >>> sida_to_J2(m, sp.eye(2), sp.Matrix([[-2, p2], [-p2, 0]])).Kv.tolist()
    [[2.0]]
    """
    n = model.n
    p = list(model.momenta)
    Lam = sp.Matrix(Lambda)
    if Lam.shape != (n, n):
        raise DesignError(f"Lambda has shape {Lam.shape}, expected {n}x{n}")
    L0, L1 = sp.zeros(n, n), sp.zeros(n, n)
    problems = []
    for i in range(n):
        for j in range(n):
            e0, e1, rest = _split(sp.expand(Lam[i, j]), p)
            if rest != 0:
                problems.append(f"Lambda[{i}][{j}] = {sp.sstr(Lam[i, j])} is not affine in p (the other terms of (4.44) are quadratic)")
            L0[i, j], L1[i, j] = e0, e1
    if problems:
        raise DesignError(problems, header="Lambda cannot be matched (4.45)")
    Md = sp.Matrix(Md)
    Mdi = _md_inv(Md)
    notes: list[str] = []
    # p-independent part: skew -> J2, symmetric -> -(natural damping (2.20) + G Kv G^T)
    S0 = ((L0 - L0.T) / 2).applyfunc(sp.cancel)
    sym = ((L0 + L0.T) / 2).applyfunc(sp.cancel)
    D = -sym
    if model.has_damping:
        R, Mi = sp.Matrix(model.R), sp.Matrix(model.M_inv)
        D = D - (R * Mi * Md + Md * Mi * R) / 2
    G = sp.Matrix(model.G)
    Gl = (G.T * G).inv() * G.T
    Kv_s = (Gl * D * Gl.T).applyfunc(sp.simplify)
    Kv = None
    if any(e != 0 for e in sym):
        left = (D - G * Kv_s * G.T).applyfunc(sp.cancel)
        if not prove_zero(left, budget=budget).proved or (Kv_s.free_symbols - set(model.parameters)):
            raise DesignError(f"the symmetric part of Lambda_0, {sp.sstr(sym)}, is not -(1/2 (R M^-1 Md + Md M^-1 R) + G Kv G^T) "
                              "of (2.20)/(4.48) for a constant Kv: it damps unactuated directions, which no IDA-PBC does")
        Kv = np.array(Kv_s.subs(model.parameters).evalf(), dtype=float)
        if np.linalg.eigvalsh(0.5 * (Kv + Kv.T))[0] <= 0:
            raise DesignError(f"the damping injection of Lambda gives Kv = {Kv.tolist()}, which is not positive definite")
        notes.append(f"damping injection Kv = {Kv.tolist()} (4.48)")
    # p-linear part: lossless, then S(p) p = K p
    w = Mdi * sp.Matrix(p)
    work = sp.cancel(sp.expand((w.T * L1 * w)[0, 0]))
    if work != 0 and not prove_zero(sp.Matrix([work]), budget=budget).proved:
        raise DesignError(f"the p-linear part of Lambda is not lossless: p~^T Lambda_n p~ = {sp.sstr(sp.factor(work))} != 0, "
                          "so no skew-symmetric J2 reproduces it (Lambda_n injects or extracts energy)")
    k = (Mdi * L1 * w).applyfunc(sp.expand)
    unknowns = {}
    S = sp.zeros(n, n)
    for i in range(n):
        for j in range(i + 1, n):
            for l in range(n):
                s = sp.Symbol(f"_s_{i}_{j}_{l}")
                unknowns[s] = None
                S[i, j] += s * p[l]
                S[j, i] -= s * p[l]
    eqs = []
    for e in sp.expand(S * sp.Matrix(p) - k):
        poly = sp.Poly(e, *p)
        eqs.extend(poly.coeffs())
    sol = sp.solve(eqs, list(unknowns), dict=True) if unknowns else [{}]
    if not sol:
        raise DesignError("no skew S(p), linear in p, with S(p) p = Md^-1 Lambda_n p: Lambda_n is not representable by J2")
    chosen = {s: sol[0].get(s, 0) for s in unknowns}
    S = S.subs(chosen).applyfunc(sp.simplify)
    J2 = (Md * S * Md + S0).applyfunc(sp.simplify)
    check = (J2 * w - L1 * w - S0 * w).applyfunc(sp.cancel)
    if not prove_zero(check, budget=budget).proved:
        raise DesignError("internal: the J2 found does not reproduce Lambda_n Md^-1 p")
    notes.append("J2 = Md S Md with S(p) p = Md^-1 Lambda_n p (cf. (4.50)); J2 Md^-1 p = Lambda_n Md^-1 p exactly")
    return SidaEquivalent(sp.ImmutableMatrix(J2), sp.ImmutableMatrix(S), Kv, tuple(notes))
