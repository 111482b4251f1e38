"""Chapter 5 laws with bounded inputs: Theorem 3 (5.41), Theorem 4 (5.43)-(5.46), Remark 7 (two-phase).

Every law here takes the input limits as its own parameters ``u_min``, ``u_max`` (m finite numbers each; the
loop's ``[bounds]`` are the saturation (5.48), which the studies switch off) and writes, with
``y_d = G^T Md^-1 p`` and ``mid = (u_m + u_M)/2``, ``rho = min_i (u_Mi - u_mi)/2``:

* ``theorem3``: ``u = u_I + u_J*`` (5.41): ``u_I`` is (2.15) (``u_es - Kv y_d``), ``b = mid - u_I`` (5.29) and
  ``u_J*`` Theorem 3's optimum ``min ||u_J - b||_inf`` over ``u_J = J_u y_d``, ``J_u`` skew
  (:func:`idapbc.bounds.optimal_ju_expressions`: ``u = mid + sigma* v*``, ``v* = -sgn(y_d^T b) sgn(y_d)``;
  ``u = u_I`` where ``y_d = 0``).  ``J_n = G J_u G^T`` is workless: ``Hd' = -y_d^T Kv y_d`` as for (2.15).
  ``delta > 0`` replaces ``sgn(y_d)`` by ``y_d/sqrt(y_d^2 + delta^2)`` (:func:`smoothed_uj`); the result is still in
  ``y_d^perp`` (still a skew ``J_u``, still workless) and tends to the exact optimum as ``delta -> 0``.
* ``theorem4``: ``u = u_A + kbar (u_B + u_J*)`` with ``u_A = G^+ (grad V - Md M^-1 grad Vdn)``,
  ``u_B = -G^+ (Md M^-1 grad Vdh + G Kv G^T Md^-1 p)`` (``Vd = Vdn + Vdh``; fully actuated (5.43):
  ``Vdn = 0``), Theorem 3 for ``b = -u_B``, ``rho' = rho - ||u_A - mid||_inf`` (5.46) and
  ``kbar = 1`` if ``sigma* <= rho'`` else ``rho'/sigma*`` (5.45) (``0`` where ``rho' <= 0``).  Assumption 5
  is checked when the program is built: ``Md = M``, or constant ``Md`` and ``M``; ``J2 = 0``; for
  ``m < n`` the design states ``Vdn`` (``design.structure["theorem4"]["Vdn"]``) and
  ``G_perp (grad V - Md M^-1 grad Vdn) = 0`` is tested at sample points.
* ``ida-pbc-tanh``: (2.15) with saturated damping ``-Kv tanh(y_d)`` (Sec. 7.1.4's VTOL law; ``Hd' =
  -y_d^T Kv tanh(y_d) <= 0`` for diagonal ``Kv > 0``).
* ``two-phase`` (Remark 7): controller state ``z = (phase, t_switch)``.  Phase 1 (``phase = 0``) is a
  saturated PD on one coordinate per input, ``u_a = u0_a - theta_a tanh(kp_a (q_c - q*_c) + kd_a q'_c)``
  (Sec. 7.1.4: ``u1 = g - 8 tanh(30 y + 20 y')``, ``u2 = -8 tanh(80 th + 30 th')``); phase 2 is
  ``ida-pbc-tanh``.  The switching rule (the thesis leaves it to the designer) is: switch once, the first
  time that

      sum_k (s_k / s_k^max)^2 < 1    (the chosen coordinates and velocities inside an ellipsoid) and
      Hd(q, p) < H_switch            (Hd of the phase-2 design, min Hd = 0 at q*).

  In phase 2 Hd does not increase, so the state stays in ``{Hd <= H_switch}``; ``H_switch`` is chosen
  offline so that the bound (7.13) over that set fits the limits (the scenario states it).  The switch
  is a :class:`~idapbc.numeric.Switch` (located on the interpolant); ``t_switch`` and ``phase`` are
  monitors.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from idapbc.control._law_spec import Param, law
from idapbc.control._laws import KV, _es_force, _least_squares, gain_matrix
from idapbc.errors import DesignError
from idapbc.numeric import ControllerProgram, LawContext, LawOutput, Switch, default_storage

__all__ = ["assumption5", "minimal_lambda", "smoothed_uj"]


# ------------------------------------------------------------------------------------------ shared pieces

def _limits(params: Mapping[str, Any], m: int, law: str) -> tuple[np.ndarray, np.ndarray]:
    problems = []
    out = []
    for key in ("u_min", "u_max"):
        if key not in params:
            problems.append(f"law {law!r} needs {key} (the input limits of (5.18), {m} numbers or one)")
            continue
        arr = np.asarray(params[key], dtype=float).reshape(-1)
        arr = np.full(m, float(arr[0])) if arr.size == 1 else arr
        if arr.shape != (m,) or not np.all(np.isfinite(arr)):
            problems.append(f"{key} must be {m} finite numbers (one per input), got {np.asarray(params[key]).tolist()}")
        out.append(arr)
    if problems:
        raise DesignError(problems)
    lo, hi = out
    if np.any(lo >= hi):
        raise DesignError(f"u_min must be below u_max for every input: u_min = {lo.tolist()}, u_max = {hi.tolist()}")
    return lo, hi


# the parameters of Theorems 3 and 4: the input limits of (5.18) and how Theorem 3's u_J* is applied
LIMITS = (Param("u_min", "vector_or_number", "m or 1", doc="input limits of (5.18)"),
          Param("u_max", "vector_or_number", "m or 1", range="> u_min"),
          Param("delta", "number", "1", 0.0, ">= 0", "width of the smoothed sign (0: exact)"),
          Param("ju", "str", "\"optimal\" or \"minimal\"", "optimal", doc="u_J* in full or its least part"))


def _ju(params: Mapping[str, Any]) -> str:
    ju = params.get("ju", "optimal")
    if ju not in ("optimal", "minimal"):
        raise DesignError(f"ju must be \"optimal\" (Theorem 3's u_J* applied in full, as printed) or \"minimal\" "
                          f"(the least part of it that fits the limits), got {ju!r}")
    return ju


def _delta(params: Mapping[str, Any]) -> float:
    d = float(params.get("delta", 0.0))
    if not np.isfinite(d) or d < 0:
        raise DesignError(f"delta (the width of the smoothed sign) must be >= 0, got {params.get('delta')}")
    return d


def _tanh(a: Any) -> sp.Expr:
    """``tanh`` of an argument clipped to [-20, 20]: the same double (tanh(20) rounds to 1), and the printed Python
    form ``1 - 2/(exp(2a) + 1)`` of :class:`idapbc.numeric._program.Printer` raises OverflowError for a > 354."""
    # not evaluated: SymPy would compare a with +-20 (assumption queries, costly inside a model's code generation)
    return sp.tanh(sp.Max(-20, sp.Min(20, a, evaluate=False), evaluate=False))


def _y_d(ctx: LawContext, w: Sequence[sp.Expr]) -> list[sp.Expr]:
    """``y_d = G^T w``, ``w = Md^-1 p``."""
    G = ctx.terms()["G"]
    return [ctx.prog.let(sum(G[i, a] * w[i] for i in range(ctx.n)), "yd") for a in range(ctx.m)]


def _times(ctx: LawContext, K: sp.Matrix, y: Sequence[sp.Expr]) -> list[sp.Expr]:
    return [ctx.prog.let(sum(K[a, b] * y[b] for b in range(ctx.m)), "u") for a in range(ctx.m)]


def smoothed_uj(y_d: Sequence[Any], b: Sequence[Any], delta: float,
                let: Any = None) -> tuple[list[sp.Expr], sp.Expr]:
    """Theorem 3 with ``sgn(y_d)`` smoothed: ``u_J = b - (y_d^T b) t / (y_d^T t)``, ``t_i = y_i / sqrt(y_i^2 + delta^2)``.

    ``y_d^T u_J = 0`` exactly (so ``u_J = J_u y_d`` with a skew ``J_u``: workless), ``||u_J - b||_inf =
    |y_d^T b| max|t_i| / (y_d^T t) -> sigma* = |y_d^T b| / ||y_d||_1`` as ``delta -> 0``, and for ``|y_d| << delta``
    ``u_J`` tends to the Euclidean projection of ``b`` onto ``y_d^perp``.  Returns ``(u_J, sigma)`` with
    ``sigma = ||u_J - b||_inf`` (``u_J = 0``, ``sigma = ||b||_inf`` where ``y_d = 0``).  (An algebraic smooth
    sign, not ``tanh(y/delta)``: the printed Python ``tanh`` overflows ``math.exp`` for large arguments.)
    ``let`` (a program's ``let``) names the shared subexpressions.
    """
    let = let or (lambda e, hint="t": e)
    y = [sp.sympify(e) for e in y_d]
    bb = [sp.sympify(e) for e in b]
    t = [let(e / sp.sqrt(e ** 2 + delta ** 2), "sgn") for e in y]
    s = let(sp.Add(*[a * c for a, c in zip(y, bb, strict=True)]), "s")
    D = let(sp.Add(*[a * c for a, c in zip(y, t, strict=True)]), "D")
    zero = sp.Eq(D, 0)
    ratio = let(sp.Piecewise((0, zero), (s / sp.Piecewise((1, zero), (D, True)), True)), "rt")
    u_J = [sp.Piecewise((0, zero), (c - ratio * tk, True)) for c, tk in zip(bb, t, strict=True)]
    sigma = sp.Piecewise((sp.Max(*[sp.Abs(c) for c in bb]), zero), (sp.Abs(ratio) * sp.Max(*[sp.Abs(tk) for tk in t]), True))
    return u_J, sigma


def _optimum(ctx: LawContext, y: Sequence[sp.Expr], b: Sequence[sp.Expr], delta: float) -> tuple[list[sp.Expr], sp.Expr]:
    """``(u_J*, sigma*)`` of Theorem 3 (exact for ``delta = 0``), as program values."""
    if delta == 0.0:
        from idapbc.bounds import optimal_ju_expressions  # lazy: bounds loads SciPy's optimisers

        opt = optimal_ju_expressions(y, b)
        return [ctx.prog.let(e, "uj") for e in opt["u_J"]], ctx.prog.let(opt["sigma"], "sg")
    u_J, sigma = smoothed_uj(y, b, delta, ctx.prog.let)
    return [ctx.prog.let(e, "uj") for e in u_J], ctx.prog.let(sigma, "sg")


def minimal_lambda(c: Sequence[Any], a: Sequence[Any], r: Any, sigma: Any) -> sp.Expr:
    """The smallest ``lam`` in [0, 1] with ``||c + lam a||_inf <= r`` (1 where ``sigma > r``: no lam fits).

    With ``c = u_nominal - mid`` and ``a = u_J*`` (Theorem 3's optimum for ``b = -c``, ``||c + a||_inf = sigma``):
    the least part of the workless ``u_J*`` that brings the input inside the limits (``ju = "minimal"``).
    The feasible set of ``lam`` is an interval containing 1 when ``sigma <= r``; its lower end is
    ``max_i (-c_i - r sgn(a_i)) / a_i`` over ``a_i != 0``.
    """
    lows = [sp.Piecewise((-1, sp.Eq(ai, 0)), ((-ci - r * sp.sign(ai)) / sp.Piecewise((1, sp.Eq(ai, 0)), (ai, True)), True))
            for ci, ai in zip(c, a, strict=True)]
    lam = sp.Min(1, sp.Max(0, *lows))
    return sp.Piecewise((1, sigma > r), (lam, True))


# ------------------------------------------------------------------------------------------ Theorem 3 (5.41)

def theorem3_law(ctx: LawContext) -> LawOutput:
    """(5.41): ``u = u_I + u_J*`` (module docstring)."""
    r, w, _, shared = _es_force(ctx)
    ues = _least_squares(ctx, r)
    y = _y_d(ctx, w)
    damp = _times(ctx, ctx.param("Kv"), y)
    u_I = [ctx.prog.let(ues[a] - damp[a], "ui") for a in range(ctx.m)]
    mid = ctx.param("mid")
    b = [ctx.prog.let(mid[a, 0] - u_I[a], "b") for a in range(ctx.m)]
    u_J, sigma = _optimum(ctx, y, b, float(ctx.program.options["delta"]))
    rho = ctx.param("rho")[0, 0]
    if ctx.program.options["ju"] == "minimal":
        lam = ctx.prog.let(minimal_lambda([-e for e in b], u_J, rho, sigma), "lam")
    else:
        lam = sp.Integer(1)
    u = [ctx.prog.let(u_I[a] + lam * u_J[a], "u") for a in range(ctx.m)]
    mons: dict[str, sp.Expr] = {"Hd": default_storage(ctx), "sigma": sigma, "sigma_minus_rho": sigma - rho,
                                "lambda": lam}
    mons.update({f"u_I_{k + 1}": u_I[k] for k in range(ctx.m)})
    return LawOutput(u=u, monitors=mons, shared=shared)


@law("theorem3", KV, *LIMITS, summary="IDA-PBC with Theorem 3's optimal J_u (5.41)")
def _theorem3(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    m, n = d.model.m, d.model.n
    if m > n:
        raise DesignError(f"law 'theorem3' computes u (m = {m} <= n = {n}); for more cables than coordinates the "
                          "tension distribution is the loop's")
    if m < 2:
        raise DesignError("Theorem 3 needs m >= 2 inputs (Assumption 4): a 1 x 1 skew J_u is zero")
    lo, hi = _limits(params, m, "theorem3")
    Kv = gain_matrix(params.get("Kv", compiled.Kv), m, "Kv")
    delta = _delta(params)
    mons = ("Hd", "sigma", "sigma_minus_rho", "lambda", *(f"u_I_{k + 1}" for k in range(m)))
    ju = _ju(params)
    return ControllerProgram("theorem3", d.model, compiled.target, theorem3_law, design=d,
                             params={"Kv": Kv, "mid": 0.5 * (lo + hi), "rho": [float(np.min(0.5 * (hi - lo)))]},
                             monitors=mons, options={"delta": delta, "ju": ju}, dense=("mid",),
                             description="IDA-PBC with Theorem 3's optimal J_u (5.41)"
                             + (f", sgn smoothed (delta = {delta:g})" if delta else "") + (", minimal J_u" if ju == "minimal" else ""))


# ------------------------------------------------------------------------------------------ Theorem 4 (5.45)

def _split_gradient(ctx: LawContext, expr: sp.Expr) -> list[sp.Expr]:
    from idapbc.numeric import gradient

    g = gradient(expr, list(ctx.model.coordinates))
    return ctx.prog.exprs([ctx.sub(e) for e in g], "vn")


def theorem4_law(ctx: LawContext) -> LawOutput:
    """(5.43)/(5.44) with (5.45)-(5.46) (module docstring)."""
    T = ctx.terms()
    n, m, prog = ctx.n, ctx.m, ctx.prog
    d = ctx.program.design
    Vdn = sp.sympify(d.structure.get("theorem4", {}).get("Vdn", 0))
    gV, gVd, Md = T["gV"], T["gVd"], T["Md"]
    gVn = _split_gradient(ctx, Vdn) if Vdn != 0 else [sp.Integer(0)] * n
    gVh = [prog.let(gVd[i] - gVn[i], "vh") for i in range(n)]
    if ctx.design.Md_equals_M:
        w = ctx.velocity()
        MdMi_n, MdMi_h = gVn, gVh
    else:  # constant Md and M (Assumption 5 (2))
        w = prog.chol_solve(Md, ctx.p)
        Mi_n, Mi_h = prog.chol_solve(T["M"], gVn), prog.chol_solve(T["M"], gVh)
        MdMi_n = [prog.let(sum(Md[i, j] * Mi_n[j] for j in range(n)), "mn") for i in range(n)]
        MdMi_h = [prog.let(sum(Md[i, j] * Mi_h[j] for j in range(n)), "mh") for i in range(n)]
    u_A = _least_squares(ctx, [prog.let(gV[i] - MdMi_n[i], "ra") for i in range(n)])
    y = _y_d(ctx, w)
    damp = _times(ctx, ctx.param("Kv"), y)
    sh = _least_squares(ctx, MdMi_h)
    u_B = [prog.let(-sh[a] - damp[a], "ub") for a in range(m)]
    lo, hi = ctx.program.options["lower"], ctx.program.options["upper"]
    delta = float(ctx.program.options["delta"])
    if delta == 0.0 and ctx.program.options["ju"] == "optimal":
        from idapbc.bounds import kbar_expressions  # lazy: bounds loads SciPy's optimisers

        k = kbar_expressions(u_A, u_B, y, lo, hi)
        kbar, sigma, rho_p = prog.let(k["kbar"], "kb"), prog.let(k["sigma"], "sg"), prog.let(k["rho_prime"], "rp")
        u = [prog.let(e, "u") for e in k["u"]]
    else:
        mid = [0.5 * (a + c) for a, c in zip(lo, hi, strict=True)]
        rho = min(0.5 * (c - a) for a, c in zip(lo, hi, strict=True))
        rho_p = prog.let(rho - sp.Max(*[sp.Abs(u_A[a] - mid[a]) for a in range(m)]), "rp")
        u_J, sigma = _optimum(ctx, y, [-e for e in u_B], delta)
        kbar = prog.let(sp.Piecewise((0, rho_p <= 0), (1, sigma <= rho_p), (rho_p / sigma, True)), "kb")
        lam = (prog.let(minimal_lambda(u_B, u_J, rho_p, sigma), "lam") if ctx.program.options["ju"] == "minimal"
               else sp.Integer(1))
        u = [prog.let(u_A[a] + kbar * (u_B[a] + lam * u_J[a]), "u") for a in range(m)]
    mons = {"Hd": default_storage(ctx), "kbar": kbar, "sigma": sigma, "rho_prime": rho_p}
    mons.update({f"u_plain_{a + 1}": prog.let(u_A[a] + u_B[a], "up") for a in range(m)})
    return LawOutput(u=u, monitors=mons, shared={"G": T["G"], "R": T["R"], "v": ctx.velocity()})


def assumption5(design: Any, samples: int = 6, seed: int = 0) -> str | None:
    """Why ``design`` violates Assumption 5 (or the split Vdn/Vdh of (5.44)), None if it does not."""
    model = design.model
    q = list(model.coordinates)
    J2 = sp.Matrix(design.J2) if design.J2 is not None else sp.zeros(model.n, model.n)
    if any(sp.simplify(e) != 0 for e in J2):
        return "Theorem 4 needs J2 = 0 (Assumption 5: no kinetic-energy shaping terms)"
    Md, M = sp.Matrix(design.Md), sp.Matrix(model.M)
    if not design.Md_equals_M:
        if Md.free_symbols & set(q) or M.free_symbols & set(q):
            return ("Assumption 5 fails: Md != M and Md or M depends on q (needs (1) Md = M, or (2) constant Md with "
                    "grad_q (p^T M^-1 p) = 0)")
    if model.m == model.n:
        return None
    if "Vdn" not in design.structure.get("theorem4", {}):
        return (f"underactuated (m = {model.m} < n = {model.n}): (5.44) needs the split Vd = Vdn + Vdh "
                "(design.structure['theorem4']['Vdn']) with G_perp (grad V - Md M^-1 grad Vdn) = 0")
    Vdn = sp.sympify(design.structure["theorem4"]["Vdn"])
    vals = model.param_values() if hasattr(model, "param_values") else []
    args = q + list(model.parameters)
    G = sp.Matrix(model.G)
    expr = sp.Matrix(model.grad_V) - Md * M.inv() * sp.Matrix([sp.diff(Vdn, s) for s in q])
    f = sp.lambdify(args, sp.Matrix.hstack(G, expr), modules="numpy")
    rng = np.random.default_rng(seed)
    t = np.asarray(design.target, dtype=float)
    worst = 0.0
    for _ in range(samples):
        x = t + rng.uniform(-0.3, 0.3, t.size)
        A = np.asarray(f(*x, *vals), dtype=float)
        Gx, e = A[:, :model.m], A[:, model.m]
        res = e - Gx @ np.linalg.lstsq(Gx, e, rcond=None)[0]
        worst = max(worst, float(np.max(np.abs(res))))
    if worst > 1e-8:
        return f"the stated Vdn does not match: |G_perp (grad V - Md M^-1 grad Vdn)| reaches {worst:.3g}"
    return None


@law("theorem4", KV, *LIMITS, summary="Theorem 4: k-bar scaling (5.43)-(5.46) with Theorem 3's J_u")
def _theorem4(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    m, n = d.model.m, d.model.n
    if m > n:
        raise DesignError(f"law 'theorem4' computes u (m = {m} <= n = {n})")
    why = assumption5(d)
    if why:
        raise DesignError(f"law 'theorem4' rejects the design: {why}")
    lo, hi = _limits(params, m, "theorem4")
    Kv = gain_matrix(params.get("Kv", compiled.Kv), m, "Kv")
    delta = _delta(params)
    mons = ("Hd", "kbar", "sigma", "rho_prime", *(f"u_plain_{a + 1}" for a in range(m)))
    ju = _ju(params)
    form = "(5.43)" if m == n else "(5.44)"
    return ControllerProgram("theorem4", d.model, compiled.target, theorem4_law, design=d, params={"Kv": Kv},
                             monitors=mons, options={"delta": delta, "ju": ju, "lower": tuple(lo.tolist()),
                                                       "upper": tuple(hi.tolist())},
                             description=f"Theorem 4: k-bar scaling {form} with Theorem 3's J_u, bounds "
                                         f"[{lo.tolist()}, {hi.tolist()}]")


# ------------------------------------------------------------------------------------------ tanh damping, two-phase

def _tanh_phase2(ctx: LawContext) -> tuple[list[sp.Expr], dict[str, Any]]:
    r, w, _, shared = _es_force(ctx)
    ues = _least_squares(ctx, r)
    y = _y_d(ctx, w)
    Kv = ctx.param("Kv")
    th = [ctx.prog.let(_tanh(e), "th") for e in y]
    damp = _times(ctx, Kv, th)
    return [ctx.prog.let(ues[a] - damp[a], "u2p") for a in range(ctx.m)], shared


def ida_pbc_tanh_law(ctx: LawContext) -> LawOutput:
    u, shared = _tanh_phase2(ctx)
    return LawOutput(u=u, monitors={"Hd": default_storage(ctx)}, shared=shared)


def _diag_kv(params: Mapping[str, Any], compiled: Any, m: int) -> np.ndarray:
    Kv = gain_matrix(params.get("Kv", compiled.Kv), m, "Kv")
    if np.any(Kv != np.diag(np.diag(Kv))) or np.any(np.diag(Kv) <= 0):
        raise DesignError(f"tanh damping needs a diagonal Kv > 0 (Hd' = -y^T Kv tanh(y) <= 0), got {Kv.tolist()}")
    return Kv


KV_DIAGONAL = Param("Kv", "matrix", "m x m", KV.default, "diagonal > 0", "saturated damping -Kv tanh(G^T Md^-1 p)")


@law("ida-pbc-tanh", KV_DIAGONAL, summary="IDA-PBC with saturated damping -Kv tanh(G^T Md^-1 p) (Sec. 7.1.4)")
def _ida_tanh(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    Kv = _diag_kv(params, compiled, d.model.m)
    return ControllerProgram("ida-pbc-tanh", d.model, compiled.target, ida_pbc_tanh_law, design=d, params={"Kv": Kv},
                             monitors=("Hd",), description="IDA-PBC with saturated damping -Kv tanh(G^T Md^-1 p)")


def two_phase_law(ctx: LawContext) -> LawOutput:
    """Remark 7 (module docstring): phase 1 saturated PD, phase 2 IDA-PBC with tanh damping, one switch."""
    prog, m = ctx.prog, ctx.m
    phase, t_sw = ctx.z[0], ctx.z[1]
    sel = list(ctx.program.options["select"])
    v = ctx.velocity()
    qs, u0 = ctx.param("qstar"), ctx.param("u0")
    th, kp, kd = ctx.param("theta"), ctx.param("kp"), ctx.param("kd")
    u1 = [prog.let(u0[a, 0] - th[a, 0] * _tanh(kp[a, 0] * (ctx.q[i] - qs[i, 0]) + kd[a, 0] * v[i]), "ph1")
          for a, i in enumerate(sel)]
    u2, shared = _tanh_phase2(ctx)
    u = [prog.let(u1[a] + phase * (u2[a] - u1[a]), "u") for a in range(m)]
    # switching rule: the ellipsoid in the chosen signals and Hd below H_switch, evaluated in phase 1 only
    Hd = prog.let(default_storage(ctx), "hd")
    ell = ctx.param("ellipse")  # rows: (kind 0 = q / 1 = q', coordinate index, max)
    spec = ctx.program.options["ellipse"]
    terms = []
    for k, (kind, i) in enumerate(spec):
        sig = ctx.q[i] - qs[i, 0] if kind == 0 else v[i]
        terms.append((sig / ell[k, 0]) ** 2)
    e_margin = prog.let(sp.Add(*terms) - 1, "sw")
    h_margin = prog.let(Hd / ctx.param("H_switch")[0, 0] - 1, "sw")
    margin = prog.let((1 - phase) * sp.Max(e_margin, h_margin) - phase, "sw")
    mons = {"Hd": Hd, "phase": phase, "t_switch": t_sw, "switch_margin_signals": e_margin, "switch_margin_Hd": h_margin}
    mons.update({f"u_phase1_{a + 1}": u1[a] for a in range(m)})
    return LawOutput(u=u, zdot=[sp.Integer(0), sp.Integer(0)], monitors=mons, shared=shared,
                     switches=[Switch(margin, {0: sp.Integer(1), 1: ctx.t})])


def _vec(params: Mapping[str, Any], key: str, m: int) -> np.ndarray:
    if key not in params:
        raise DesignError(f"law 'two-phase' needs {key} ({m} numbers, one per input: phase 1 of Remark 7; "
                          "the thesis's VTOL values are theta = 8, kp = (30, 80), kd = (20, 30))")
    arr = np.asarray(params[key], dtype=float).reshape(-1)
    arr = np.full(m, float(arr[0])) if arr.size == 1 else arr
    if arr.shape != (m,) or not np.all(np.isfinite(arr)):
        raise DesignError(f"{key} must be {m} finite numbers")
    return arr


@law("two-phase", KV_DIAGONAL, Param("coordinates", "names", "m coordinate names", doc="phase 1's PD coordinates"),
     Param("u0", "vector", "m", "G^+ grad V(q*)"), Param("theta", "vector_or_number", "m or 1", range="> 0"),
     Param("kp", "vector_or_number", "m or 1", range="> 0"), Param("kd", "vector_or_number", "m or 1", range="> 0"),
     Param("switch_q", "params", "coordinate = largest |q - q*|", "none"),
     Param("switch_v", "params", "coordinate = largest |q'|", "none"),
     Param("H_switch", "positive", "1", range="> 0", doc="switch once Hd < H_switch"),
     summary="two-phase control (Remark 7): saturated PD, then IDA-PBC with tanh damping")
def _two_phase(compiled: Any, params: Mapping[str, Any]) -> ControllerProgram:
    d = compiled.design
    model = d.model
    m = model.m
    names = list(model.coordinate_names)
    coords = params.get("coordinates")
    if coords is None or isinstance(coords, str) or len(coords) != m or any(c not in names for c in coords):
        raise DesignError(f"law 'two-phase' needs coordinates: {m} names out of {names}, the coordinate each input's "
                          "phase-1 PD acts on (VTOL: [\"y\", \"theta\"])")
    select = tuple(names.index(c) for c in coords)
    theta, kp, kd = (_vec(params, k, m) for k in ("theta", "kp", "kd"))
    if np.any(theta <= 0) or np.any(kp <= 0) or np.any(kd <= 0):
        raise DesignError("theta, kp, kd must be positive")
    target = np.asarray(compiled.target, dtype=float)
    if "u0" in params:
        u0 = _vec(params, "u0", m)
    else:  # the static input at q*: G^+ grad V (q*)
        args = list(model.coordinates) + list(model.parameters)
        Gf = sp.lambdify(args, sp.Matrix(model.G), modules="numpy")
        gf = sp.lambdify(args, sp.Matrix(model.grad_V), modules="numpy")
        pv = model.param_values()
        u0 = np.linalg.lstsq(np.asarray(Gf(*target, *pv), dtype=float),
                             np.asarray(gf(*target, *pv), dtype=float).reshape(-1), rcond=None)[0]
    spec, maxima = [], []
    for kind, key in ((0, "switch_q"), (1, "switch_v")):
        table = params.get(key, {})
        if not isinstance(table, Mapping):
            raise DesignError(f"{key} must be a table coordinate = largest |value| at the switch")
        for c, val in table.items():
            if c not in names or not np.isfinite(float(val)) or float(val) <= 0:
                raise DesignError(f"{key}.{c}: a coordinate out of {names} with a positive number, got {val!r}")
            spec.append((kind, names.index(c)))
            maxima.append(float(val))
    if not spec:
        raise DesignError("law 'two-phase' needs switch_q and/or switch_v (e.g. switch_q = {theta = 0.05})")
    if "H_switch" not in params or not float(params["H_switch"]) > 0:
        raise DesignError("law 'two-phase' needs H_switch > 0: switch only once Hd (min 0 at q*) is below it")
    Kv = _diag_kv(params, compiled, m)
    mons = ("Hd", "phase", "t_switch", "switch_margin_signals", "switch_margin_Hd", *(f"u_phase1_{a + 1}" for a in range(m)))
    return ControllerProgram("two-phase", model, target, two_phase_law, design=d, z_names=("phase", "t_switch"),
                             z0=[0.0, -1.0], switches=1, monitors=mons,
                             params={"Kv": Kv, "qstar": target, "u0": u0, "theta": theta, "kp": kp, "kd": kd,
                                     "ellipse": np.array(maxima), "H_switch": [float(params["H_switch"])]},
                             options={"select": select, "ellipse": tuple(spec)}, dense=("qstar", "u0"),
                             description="two-phase control (Remark 7): saturated PD, then IDA-PBC with tanh damping")
