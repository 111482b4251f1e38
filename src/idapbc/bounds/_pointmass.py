"""``G^+ r`` of a point-mass cable robot through minors that are affine in the position (no cancellation).

For a point mass at ``P`` on cables from the anchors ``a_i`` (attachments folded in: ``c_i = P - a_i``), column
``i`` of ``G`` is ``-c_i / l_i``, ``l_i = |c_i|``, so ``G = -C L^-1`` (``C = [c_1 ... c_m]``, ``L = diag(l_i)``)
and ``G^+ r = (G^T G)^-1 G^T r = -L (C^T C)^-1 C^T r``.  By Cramer's rule and the Cauchy-Binet formula, summing
over the sets ``S`` of ``m`` of the ``n`` rows,

    u_i = -l_i  sum_S det C_S det C_S^(i)  /  sum_S (det C_S)^2,

``C_S^(i)`` being ``C_S`` with column ``i`` replaced by ``r_S``.  Every ``det C_S`` is affine in ``P``
(subtracting column 1 from the others leaves ``P`` in one column: ``det [P - a_1, a_1 - a_2, ...]``), and so is each
``det C_S^(i)`` in ``P`` for given ``r`` (the same with a column ``j != i`` as reference).  The expanded
``adj(G^T G) G^T r / det(G^T G)`` divides two small differences of large products where the cables are nearly
parallel; here the denominator is a sum of squares of affine functions (spatial-ucdr: ``9 (y^2 + z^2)``), whose
natural interval extension is tight.  The same function (checked against the model's ``G`` at seeded points of
its workspace, or ``None``).
"""

from __future__ import annotations

import itertools
import weakref
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design import Design

__all__ = ["pointmass_applies", "pointmass_pseudo_inverse"]

_POINT_KINDS = {"planar-point": 2, "spatial-point": 3}
_APPLIED: weakref.WeakKeyDictionary[Design, bool] = weakref.WeakKeyDictionary()


def pointmass_applies(design: Design) -> bool:
    """Whether :func:`pointmass_pseudo_inverse` gave ``design``'s law (then the law's natural extension is tighter
    than Krawczyk's step on the normal equations, which needs boxes on which ``G^T G`` varies less than its smallest
    eigenvalue: tiny where the cables are nearly parallel)."""
    return _APPLIED.get(design, False)


def pointmass_pseudo_inverse(design: Design, r: sp.Matrix, num: Any) -> list[sp.Expr] | None:
    """``G^+ r`` (``m`` SymPy expressions) of a point-mass cable robot with ``m < n`` cables (module docstring), or
    ``None`` when the model is not one (or its stored ``G`` is not its geometry's).  ``num`` substitutes the model's
    parameter values (:func:`idapbc.bounds._theorem2._numeric`)."""
    model = design.model
    n, m = model.n, model.m
    geo = getattr(model, "geometry", None) or {}
    # m = n (aras-cam's 3 cables): not used; its natural extension at points made aras-cam's search several times
    # slower than Krawczyk's (measured: > 12 min CPU against 153 s), so square G keeps the structured route
    if geo.get("kind") not in _POINT_KINDS or _POINT_KINDS[geo["kind"]] != n or m >= n or m < 1:
        return None
    anchors, attach = geo.get("anchors"), geo.get("attachments") or [[0] * n] * m
    if anchors is None or len(anchors) != m or len(attach) != m:
        return None
    q = list(model.coordinates)
    P = sp.Matrix(q)
    try:
        a = [
            num(sp.Matrix([sp.sympify(x) for x in A])) - num(sp.Matrix([sp.sympify(x) for x in B]))
            for A, B in zip(anchors, attach, strict=True)
        ]
    except (TypeError, ValueError, sp.SympifyError):
        return None
    if any(v.free_symbols for v in a) or any(v.shape != (n, 1) for v in a):
        return None
    c = [P - ai for ai in a]
    r = sp.Matrix(r)

    def det_rows(cols: list[sp.Matrix], S: tuple[int, ...]) -> sp.Expr:
        return sp.expand(sp.Matrix.hstack(*[col.extract(list(S), [0]) for col in cols]).det(method="berkowitz"))

    D = sp.Integer(0)
    N = [sp.Integer(0)] * m
    for S in itertools.combinations(range(n), m):
        # columns P - a_1, a_1 - a_2, ..., a_1 - a_m: the same determinant, affine in P by construction
        M_S = det_rows([c[0], *[a[0] - a[j] for j in range(1, m)]], S)
        if M_S == 0:
            continue
        D += M_S**2
        for i in range(m):
            others = [j for j in range(m) if j != i]
            if others:
                ref = others[0]
                cols: list[sp.Matrix] = []
                for j in range(m):
                    cols.append(r if j == i else (c[ref] if j == ref else a[ref] - a[j]))
                N_S = det_rows(cols, S)
            else:
                N_S = r[S[0], 0]
            N[i] += M_S * N_S
    if D == 0:
        return None
    out = [-sp.sqrt((c[i].T * c[i])[0, 0]) * N[i] / D for i in range(m)]
    if not _agrees(design, num, r, out):
        return None
    _APPLIED[design] = True
    return out


def _agrees(design: Design, num: Any, r: sp.Matrix, out: list[sp.Expr]) -> bool:
    """The rewritten ``G^+ r`` equals ``pinv(G) r`` with the model's own ``G`` at seeded points of the workspace."""
    model = design.model
    q = list(model.coordinates)
    extra = sorted((r.free_symbols | set().union(*(e.free_symbols for e in out))) - set(q), key=str)
    f_new = sp.lambdify(q + extra, out, "numpy")
    f_G = sp.lambdify(q, num(sp.Matrix(model.G)), "numpy")
    f_r = sp.lambdify(q + extra, list(r), "numpy")
    box = np.asarray(model.domain if model.domain is not None else [(-1.0, 1.0)] * model.n, dtype=float)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(40):
        x = rng.uniform(box[:, 0], box[:, 1])
        e = rng.uniform(-1.0, 1.0, len(extra))
        with np.errstate(all="ignore"):
            G = np.asarray(f_G(*x), dtype=float)
            rv = np.asarray(f_r(*x, *e), dtype=float).reshape(-1)
            u = np.asarray(f_new(*x, *e), dtype=float).reshape(-1)
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(rv))) or np.linalg.cond(G) > 1e6:
            continue
        ref = np.linalg.pinv(G) @ rv
        if not np.allclose(u, ref, rtol=1e-8, atol=1e-8 * max(1.0, float(np.max(np.abs(ref))))):
            return False
        checked += 1
    return checked >= 8
