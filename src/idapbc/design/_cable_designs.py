"""Theorem 1 and Proposition 6 designs for any cable robot (Sec. 4.2, 6.4, 7.1.3).

``theorem1_design``: Md = M, J2 = 0 and

    Vd = V + sum_i c_i f_i + sum_i k_i S(f_i - f_i*)                     (Theorem 1, (7.3))

over the cable lengths ``f = l`` (or any functions whose gradients lie in the
range of G); ``c`` solves ``grad Vd(q*) = 0`` (for the lengths, ``c`` are the
static tensions).  With ``offset=True`` and ``S = ln cosh`` the linear terms
are absorbed into shifts, ``Vd = V + sum_i k_i ln cosh(f_i - f_i* + delta_i)``
with ``k_i tanh(delta_i) = c_i`` (the form of (7.7); needs ``|c_i| < k_i``).

``prop6_design``: Md = M, J2 = 0 and only the homogeneous part,

    Vd = sum_i k_i ln cosh(l_i - l_id)                                    (7.6), (7.1.3)

The gravity of the unactuated directions is then not compensated: the closed
loop is (6.31), and q* is stable if (6.30) holds: the Hessian of
``Vn = Vd + int (I - G G^+) grad V dq`` at q* is positive definite.  For
Md = M, ``(G_perp grad V) G_perp^T / |G_perp|^2`` generalises to
``P grad V`` with the projector ``P = I - G G^+`` and, at an equilibrium
(``grad V = G u*``),

    d(P grad V)/dq (q*) = P (Hess V + sum_i u*_i Hess l_i),

so the test matrix is ``K = Hess Vd + P (Hess V + sum u*_i Hess l_i)``.  When
Vn is not integrable (``P grad V`` is not a gradient) K is not symmetric and
(6.30) cannot be read literally.  K is block triangular in the splitting
range(G) + range(G)^perp: its eigenvalues are those of ``J^T diag(k S'') J``
on range(G) and of the reduced Hessian ``P (Hess V + sum u* Hess l) P`` (the
stability of the settled pose, see :mod:`idapbc.model._statics`).  The check
therefore requires every eigenvalue of K to have positive real part *and*
the linearised closed loop (6.31) with damping ``G Kv G^T`` to be Hurwitz
(Lyapunov's indirect method: local asymptotic stability).  The
control law is the IDA-PBC law (2.15) unchanged: with ``grad Vd`` in the
range of G, ``u_es = G^+ (grad V - grad Vd)``.

Large models (6 DOF and more, or underactuation degree two and more) are
marked ``residuals = "projected"``: the certificate then checks ``G_perp x = 0``
as ``(I - G G^+) x = 0`` and proves Theorem 1 structurally (``grad l_i = -G e_i``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design._check import Check
from idapbc.design._checks import cable_equilibrium, linearised_prop6
from idapbc.design._design import Design, compose
from idapbc.design._potential import potential_shaping, resolve_target
from idapbc.errors import DesignError
from idapbc.model import MechanicalModel, statics

__all__ = ["prop6_design", "target_from_lengths", "theorem1_design", "uses_projection"]


def uses_projection(model: MechanicalModel) -> bool:
    """True when a symbolic ``G_perp`` would be too large (n >= 5 or n - m >= 2 with n >= 4)."""
    return model.n >= 5 or (model.underactuation >= 2 and model.n >= 4)


def target_from_lengths(model: MechanicalModel, lengths: Sequence[float]) -> np.ndarray:
    """q* from desired cable lengths: the settled pose (forward kinematics, stable, tensions > 0; kept in the cache
    directory, see :meth:`~idapbc.model.Statics.forward_kinematics`)."""
    return statics(model).forward_kinematics(lengths, cache=True).q


def _target(model: MechanicalModel, target: Sequence[float | None] | None, target_lengths: Sequence[float] | None) -> np.ndarray:
    if (target is None) == (target_lengths is None):
        raise DesignError("give exactly one of target (a pose, null for solved coordinates) or target_lengths (one per cable)")
    if target_lengths is not None:
        return target_from_lengths(model, target_lengths)
    return resolve_target(model, list(target))  # type: ignore[arg-type]


def theorem1_design(model: MechanicalModel, target: Sequence[float | None] | None = None, *,
                    target_lengths: Sequence[float] | None = None, gains: Any = 1.0, Kv: Any = 1.0,
                    shape: str = "lncosh", invariants: str | Sequence[sp.Expr] = "lengths", offset: bool = False) -> Design:
    """Theorem 1 potential shaping on the cable lengths (or other invariant functions).

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> d = theorem1_design(get_model("aras-cam"), [0.2, 0.1, 1.0], gains=5.0, Kv=5.0)
    >>> d.method
    'theorem1'
    """
    q_star = _target(model, target, target_lengths)
    d = potential_shaping(model, list(q_star), shape=shape, gains=gains, Kv=Kv, invariants=invariants, method="theorem1")
    structure = dict(d.structure)
    if offset:
        if shape != "lncosh":
            raise DesignError("offset = true needs shape = 'lncosh' (the form of (7.7))")
        th1 = structure["theorem1"]
        funcs, F = th1["functions"], th1["symbols"]
        k = np.broadcast_to(np.asarray(gains, dtype=float), (len(funcs),))
        c = np.array([d.constants[f"c{i + 1}"] for i in range(len(funcs))])
        if np.any(np.abs(c) >= k):
            raise DesignError(f"offset form needs |c_i| < k_i; c = {np.round(c, 6).tolist()}, k = {k.tolist()}: increase the gains")
        delta = np.arctanh(c / k)
        fs = sp.lambdify(list(model.coordinates) + list(model.parameters), sp.Matrix(funcs), modules="numpy")
        f_star = np.asarray(fs(*q_star, *model.param_values()), dtype=float).reshape(-1)
        phi = sum(sp.Float(ki, 17) * sp.log(sp.cosh(Fi - sp.Float(fi - di, 17)))
                  for ki, Fi, fi, di in zip(k, F, f_star, delta, strict=True))
        Vd = model.V + phi.subs(dict(zip(F, funcs, strict=True)))
        structure["theorem1"] = dict(th1, phi=phi)
        constants = dict(d.constants, **{f"delta{i + 1}": float(v) for i, v in enumerate(delta)})
        notes = [f"Vd = V + sum k_i ln cosh(f_i - f_i* + delta_i), k_i tanh(delta_i) = c_i (form of (7.7)), k = {k.tolist()}"]
        d = replace(d, Vd=Vd, constants=constants, notes=notes)
    structure["prefer_structural"] = True  # Theorem 1 is proved by structure; direct simplification of sqrt terms is slow
    if uses_projection(model):
        structure["residuals"] = "projected"
    d = replace(d, structure=structure)
    return d


def _check_6_30(design: Design) -> list[Check]:
    """The equilibrium near q* (Krawczyk on (q, cable forces)) and (6.30)/(6.31) on its enclosure, both proved."""
    grad, proof, unknowns = cable_equilibrium(design)
    return [grad, linearised_prop6(design, proof, unknowns)]


def prop6_design(model: MechanicalModel, target: Sequence[float | None] | None = None, *,
                 target_lengths: Sequence[float] | None = None, gains: Any = 1.0, Kv: Any = 1.0) -> Design:
    """Proposition 6: ``Vd = sum k_i ln cosh(l_i - l_id)``, stability by (6.30).

    ``l_id = l_i(q*)``; q* is either given (an equilibrium; null entries are
    solved) or the settled pose for ``target_lengths``.
    """
    if "cable_lengths" not in model.outputs:
        raise DesignError(f"model {model.name!r} has no cable lengths: prop6 needs a cable robot")
    if target_lengths is not None and target is None:  # the settled pose carries l(q*) and the static tensions
        pose = statics(model).forward_kinematics(target_lengths, cache=True)
        q_star, ld, u = pose.q, pose.lengths, pose.tensions
    else:
        q_star = _target(model, target, target_lengths)
        ld, u = statics(model).lengths(q_star), statics(model).tensions(q_star)
    lengths = list(model.outputs["cable_lengths"])
    k = np.asarray(gains, dtype=float)
    k = np.full(len(lengths), float(k)) if k.ndim == 0 else k
    if k.shape != (len(lengths),):
        raise DesignError(f"gains has {k.size} entries, expected 1 or {len(lengths)} (one per cable)")
    if not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise DesignError(f"gains must be positive and finite, got {k.tolist()}")
    F = sp.symbols(f"F1:{len(lengths) + 1}", real=True)
    phi = sum(sp.Float(ki, 17) * sp.log(sp.cosh(Fi - sp.Float(li, 17))) for ki, Fi, li in zip(k, F, ld, strict=True))
    Vd = compose(phi, F, lengths)
    structure: dict[str, Any] = {"theorem1": {"functions": tuple(lengths), "phi": phi, "symbols": F, "shape": "lncosh"},
                                 "prop6": _check_6_30, "prefer_structural": True}
    if uses_projection(model):
        structure["residuals"] = "projected"
    constants = {f"l{i + 1}d": float(v) for i, v in enumerate(ld)}
    constants.update({f"T{i + 1}*": float(v) for i, v in enumerate(u)})
    d = Design(model=model, target=tuple(q_star), Md=model.M, Vd=Vd, J2=None, Kv=Kv, method="prop6",
               structure=structure, constants=constants,
               notes=[f"Vd = sum k_i ln cosh(l_i - l_id) (Prop. 6), k = {k.tolist()}",
                      "gravity of the unactuated directions not compensated: closed loop (6.31), stability by (6.30)"])
    return d
