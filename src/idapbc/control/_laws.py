"""The law library: every controller is a :class:`~idapbc.numeric.ControllerProgram` built here.

* ``ida-pbc``: (2.15) with natural damping (2.18)-(2.20).  With ``v = M^-1 p`` and ``w = Md^-1 p``
  (``grad_p Hd = w``), the closed loop (2.19) is matched by

      G u = grad_q H + R v - Md M^-1 grad_q Hd + J2 w - 1/2 (R M^-1 Md + Md M^-1 R) w - G Kv G^T w,

  and u is its least-squares solution (``(G^T G)^-1 G^T``); for more inputs than coordinates the force
  is handed to the loop's tension distribution.  Without natural damping this is exactly (2.15).
* ``observer``: Prop. 3 (6.3)-(6.5), the damping injected through a filtered state ``nu`` (n entries):
  ``u = u_es - Kv G^T nu``, ``nu' = -A nu + G Kv G^T Md^-1 p``, storage ``Hd_new = Hd + 1/2 nu^T nu`` with
  ``Hd_new' = -nu^T A nu`` (``A`` symmetric positive definite).  As in the thesis's simulation, ``nu`` is driven
  by the momentum (for a configuration-dependent G, ``G Kv G^T q'`` is not the derivative of a function of q).
* ``pd-gravity``: a law that is not IDA-PBC, the comparator of Sec. 7.2.1 (PD with gravity compensation on
  chosen coordinates S): ``G_S u = grad_S V - Kp (q_S - q*_S) - Kd (M^-1 p)_S`` (minimum-norm for |S| < m).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from idapbc.control._law_spec import DESIGN_KV, Param, law
from idapbc.errors import DesignError
from idapbc.numeric import ControllerProgram, LawContext, LawOutput

__all__ = ["KV", "gain_matrix"]

KV = Param("Kv", "matrix", "m x m", DESIGN_KV, "symmetric", "damping injection -Kv G^T Md^-1 p")


def gain_matrix(value: Any, size: int, label: str) -> np.ndarray:
    """A gain as a (size, size) matrix: a number (times I), a diagonal list or a matrix; symmetric (``label`` names it
    in the error)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1 and arr.size == size:
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise DesignError(f"{label} must be a number, {size} diagonal entries or a {size}x{size} matrix, "
                          f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{label} must be finite")
    if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * max(1.0, float(np.max(np.abs(arr))))):
        raise DesignError(f"{label} must be symmetric")
    return arr


def _es_force(ctx: LawContext) -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr], dict[str, Any]]:
    """``(r, w, Gtw-free data)``: the energy-shaping generalized force r of (2.19) (G u_es = r), w = Md^-1 p and the
    shared model terms."""
    prog, n = ctx.prog, ctx.n
    d = ctx.design
    assert d is not None
    T = ctx.terms()
    R, Md, dMd, gVd, J2 = T["R"], T["Md"], T["dMd"], T["gVd"], T["J2"]
    v, gH = ctx.velocity(), ctx.grad_H()
    md_eq_m = d.Md_equals_M
    w = v if md_eq_m else prog.chol_solve(Md, ctx.p)
    gHd = [prog.let(gVd[k] - sp.Rational(1, 2) * sum(w[i] * dMd[k][i, j] * w[j] for i in range(n) for j in range(n)), "g")
           for k in range(n)]
    J2w = [sum(J2[i, j] * w[j] for j in range(n)) for i in range(n)]
    if md_eq_m:
        r = [prog.let(gH[i] - gHd[i] + J2w[i], "r") for i in range(n)]  # w = v: the natural-damping terms cancel
    else:
        t1 = [prog.let(gHd[i] + sp.Rational(1, 2) * sum(R[i, j] * w[j] for j in range(n)), "r") for i in range(n)]
        t2 = prog.chol_solve(T["M"], t1)
        r = [prog.let(gH[i] + sp.Rational(1, 2) * sum(R[i, j] * v[j] for j in range(n))
                      - sum(Md[i, j] * t2[j] for j in range(n)) + J2w[i], "r") for i in range(n)]
    return r, w, gH, {"G": T["G"], "R": R, "v": v, "gH": gH}


def _damping(ctx: LawContext, Kv: sp.Matrix, y: Sequence[sp.Expr]) -> list[sp.Expr]:
    """``Kv G^T y`` (a diagonal Kv keeps it O(m) in the number of inputs)."""
    G, n, m = ctx.terms()["G"], ctx.n, ctx.m
    Gty = [ctx.prog.let(sum(G[i, a] * y[i] for i in range(n)), "G") for a in range(m)]
    return [ctx.prog.let(sum(Kv[a, b] * Gty[b] for b in range(m)), "u") for a in range(m)]


def _least_squares(ctx: LawContext, r: Sequence[sp.Expr]) -> list[sp.Expr]:
    """``(G^T G)^-1 G^T r`` (m <= n)."""
    G, n, m, prog = ctx.terms()["G"], ctx.n, ctx.m, ctx.prog
    GtG = sp.Matrix(m, m, lambda a, b: sum(G[i, a] * G[i, b] for i in range(n)))
    GtG = sp.Matrix(m, m, lambda a, b: prog.let(GtG[a, b], "G") if a <= b else 0)
    GtG = sp.Matrix(m, m, lambda a, b: GtG[min(a, b), max(a, b)])
    Gtr = [prog.let(sum(G[i, a] * r[i] for i in range(n)), "G") for a in range(m)]
    return prog.chol_solve(GtG, Gtr)


def _shaped(ctx: LawContext, r: Sequence[sp.Expr], damp: Sequence[sp.Expr]) -> LawOutput:
    """``u = u_es(r) - damp`` for m <= n, else the force ``r - G damp`` for the loop to distribute."""
    n, m = ctx.n, ctx.m
    if m <= n:
        ues = _least_squares(ctx, r)
        return LawOutput(u=[ctx.prog.let(ues[a] - damp[a], "u") for a in range(m)])
    G = ctx.terms()["G"]
    return LawOutput(force=[r[i] - sum(G[i, a] * damp[a] for a in range(m)) for i in range(n)])


def ida_pbc_law(ctx: LawContext) -> LawOutput:
    """(2.15)/(2.19) with damping injection ``-Kv G^T Md^-1 p``."""
    r, w, _, shared = _es_force(ctx)
    out = _shaped(ctx, r, _damping(ctx, ctx.param("Kv"), w))
    out.shared = shared
    return out


def observer_law(ctx: LawContext) -> LawOutput:
    """Prop. 3: the damping through the filtered state nu."""
    r, w, _, shared = _es_force(ctx)
    Kv, A = ctx.param("Kv"), ctx.param("A")
    nu = ctx.z
    out = _shaped(ctx, r, _damping(ctx, Kv, nu))
    n = ctx.n
    G = ctx.terms()["G"]
    KvGtw = _damping(ctx, Kv, w)
    out.zdot = [-sum(A[i, j] * nu[j] for j in range(n)) + sum(G[i, a] * KvGtw[a] for a in range(ctx.m))
                for i in range(n)]
    out.shared = shared
    return out


def observer_storage(ctx: LawContext) -> sp.Expr:
    """``Hd_new = Hd + 1/2 nu^T nu`` (6.5)."""
    from idapbc.numeric import default_storage

    return default_storage(ctx) + sp.Rational(1, 2) * sum(z ** 2 for z in ctx.z)


def observer_monitors(ctx: LawContext) -> LawOutput:
    out = observer_law(ctx)
    from idapbc.numeric import default_storage

    out.monitors = {"Hd": default_storage(ctx), "nu_norm": sp.sqrt(sum(z ** 2 for z in ctx.z))}
    return out


def pd_gravity_law(ctx: LawContext) -> LawOutput:
    """PD with gravity compensation on the coordinates S (``params['select']`` as a 0/1 row mask)."""
    T, prog = ctx.terms(with_design=False), ctx.prog
    sel = list(ctx.program.options["select"])
    k = len(sel)
    Kp, Kd, qs = ctx.param("Kp"), ctx.param("Kd"), ctx.param("qstar")
    v = ctx.velocity()
    G = T["G"]
    e = [ctx.q[i] - qs[i, 0] for i in sel]
    F = [prog.let(T["gV"][i] - sum(Kp[a, b] * e[b] for b in range(k)) - sum(Kd[a, b] * v[sel[b]] for b in range(k)),
                  "F") for a, i in enumerate(sel)]
    GS = sp.Matrix(k, ctx.m, lambda a, b: G[sel[a], b])
    if k == ctx.m:
        u = prog.lu_solve(GS, F)
    else:  # minimum norm: u = G_S^T (G_S G_S^T)^-1 F
        GG = GS * GS.T
        y = prog.chol_solve(sp.Matrix(k, k, lambda a, b: prog.let(GG[a, b], "G")), F)
        u = [prog.let(sum(GS[a, b] * y[a] for a in range(k)), "u") for b in range(ctx.m)]
    return LawOutput(u=list(u), shared={"v": v})


def pd_gravity_storage(ctx: LawContext) -> sp.Expr:
    """Kinetic energy plus the PD potential ``1/2 e^T Kp e`` (a Lyapunov function when S holds every coordinate)."""
    v = ctx.velocity()
    sel = list(ctx.program.options["select"])
    Kp, qs = ctx.param("Kp"), ctx.param("qstar")
    e = [ctx.q[i] - qs[i, 0] for i in sel]
    k = len(sel)
    return (sp.Rational(1, 2) * sum(ctx.p[i] * v[i] for i in range(ctx.n))
            + sp.Rational(1, 2) * sum(e[a] * Kp[a, b] * e[b] for a in range(k) for b in range(k)))


@law("ida-pbc", KV, summary="IDA-PBC (2.15) with damping injection")
def _ida(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    m = d.model.m
    Kv = gain_matrix(params.get("Kv", compiled.Kv), m, "Kv")
    return ControllerProgram("ida-pbc", d.model, compiled.target, ida_pbc_law, design=d, params={"Kv": Kv},
                             description="IDA-PBC (2.15) with damping injection")


@law("observer", Param("A", "matrix", "n x n", range="positive definite", doc="filter nu' = -A nu + ..."), KV,
     Param("nu0", "vector", "n", "zeros", doc="initial filter state"), storage=observer_storage,
     summary="IDA-PBC with the dirty-derivative observer (Prop. 3)")
def _observer(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    n, m = d.model.n, d.model.m
    if "A" not in params:
        raise DesignError("law 'observer' needs A (a positive number, n diagonal entries or an n x n matrix), "
                          "e.g. [controller] A = 10.0")
    A = gain_matrix(params["A"], n, "A")
    if np.min(np.linalg.eigvalsh(A)) <= 0:
        raise DesignError(f"A must be positive definite (eigenvalues {np.round(np.linalg.eigvalsh(A), 6).tolist()}):"
                          " Hd_new' = -nu^T A nu")
    Kv = gain_matrix(params.get("Kv", compiled.Kv), m, "Kv")
    nu0 = np.zeros(n) if params.get("nu0") is None else np.asarray(params["nu0"], dtype=float).reshape(-1)
    if nu0.shape != (n,) or not np.all(np.isfinite(nu0)):
        raise DesignError(f"nu0 must be {n} finite numbers")
    names = tuple(f"nu_{c}" for c in d.model.coordinate_names)
    return ControllerProgram("observer", d.model, compiled.target, observer_monitors, design=d,
                             z_names=names, z0=nu0, params={"Kv": Kv, "A": A}, monitors=("Hd", "nu_norm"),
                             description="IDA-PBC with the dirty-derivative observer (Prop. 3)")


@law("pd-gravity", Param("Kp", "matrix", "k x k (k coordinates)"), Param("Kd", "matrix", "k x k"),
     Param("coordinates", "names", "1 to m coordinate names", "the first m coordinates"), needs_design=False,
     storage=pd_gravity_storage, summary="PD with gravity compensation on chosen coordinates (Sec. 7.2.1)")
def _pd_gravity(basis: Any, params: Mapping[str, Any]) -> ControllerProgram:
    model = basis.model
    target = np.asarray(basis.target, dtype=float)
    names = list(model.coordinate_names)
    coords = params.get("coordinates", names[:model.m])
    if isinstance(coords, str) or not all(isinstance(c, str) for c in coords):
        raise DesignError(f"coordinates must be a list of coordinate names out of {names}")
    bad = [c for c in coords if c not in names]
    if bad or not coords or len(set(coords)) != len(coords) or len(coords) > model.m:
        raise DesignError(f"coordinates {list(coords)}: give 1 to {model.m} distinct names out of {names}")
    k = len(coords)
    for key in ("Kp", "Kd"):
        if key not in params:
            raise DesignError(f"law 'pd-gravity' needs {key} (the thesis gives no PD gains: choose them)")
    Kp, Kd = gain_matrix(params["Kp"], k, "Kp"), gain_matrix(params["Kd"], k, "Kd")
    select = tuple(names.index(c) for c in coords)
    return ControllerProgram("pd-gravity", model, target, pd_gravity_law,
                             params={"Kp": Kp, "Kd": Kd, "qstar": target}, options={"select": select},
                             dense=("qstar",),
                             description=f"PD with gravity compensation on {', '.join(coords)}")
