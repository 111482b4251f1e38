"""Potential-energy shaping with Md = M (Sec. 4.1.1, 4.2 Theorem 1, 7.1.1).

    Vd = V + sum_i c_i f_i(q) + sum_i k_i S(f_i(q) - f_i(q*)),
    S(z) = ln cosh z  ("lncosh", (7.3))   or   S(z) = z^2  ("quadratic", (7.1)),

where the ``f_i`` are functions whose gradients lie in the range of G
(``G_perp grad f_i = 0``): the cable lengths (Theorem 1), or for the planar
robot chi and psi of (7.2).  The constants ``c`` solve ``grad Vd(q*) = 0``,
i.e. ``J_f(q*)^T c = -grad V(q*)`` ((7.4) for the planar robot); they are the
static inputs when the ``f_i`` are the cable lengths.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design._design import Design
from idapbc.errors import DesignError, EquilibriumError
from idapbc.model import MechanicalModel, distribute_tensions, equilibrium_tools

__all__ = ["SHAPES", "potential_shaping", "resolve_target"]

SHAPES = ("lncosh", "quadratic")


def _shape(name: str, z: sp.Expr) -> sp.Expr:
    if name == "lncosh":
        return sp.log(sp.cosh(z))
    if name == "quadratic":
        return z**2
    raise DesignError(f"unknown shape {name!r}; expected one of {list(SHAPES)}")


def resolve_target(model: MechanicalModel, target: Sequence[float | None]) -> np.ndarray:
    """Complete a target with ``None`` entries from G_perp grad V = 0, then check it.

    Parameters
    ----------
    model : MechanicalModel
    target : sequence of float or None
        ``None`` marks a coordinate to solve (at most ``n - m`` of them).
    """
    target = list(target)
    if len(target) != model.n:
        raise EquilibriumError(f"target has {len(target)} entries, expected {model.n} ({list(model.coordinate_names)})")
    for name, v in zip(model.coordinate_names, target, strict=True):
        if v is not None and not np.isfinite(float(v)):
            raise EquilibriumError(f"target coordinate {name} = {v} is not finite")
    tools = equilibrium_tools(model)
    q = tools.complete(target)
    with np.errstate(all="ignore"):
        G = tools.G(q)
    if not np.all(np.isfinite(G)):
        where = ", ".join(f"{n}={v:.6g}" for n, v in zip(model.coordinate_names, q, strict=True))
        raise EquilibriumError(f"the input map G is not defined at the target ({where}): a cable has length 0 there "
                               "(the target is at an anchor) or a formula is singular; choose another target")
    tools.check(q)
    return q


def potential_shaping(
    model: MechanicalModel,
    target: Sequence[float | None],
    *,
    shape: str = "lncosh",
    gains: Any = 1.0,
    Kv: Any = 1.0,
    invariants: str | Sequence[sp.Expr] | None = None,
    method: str = "potential",
) -> Design:
    """Potential-energy-shaping design (Md = M, J2 = 0).

    Parameters
    ----------
    model : MechanicalModel
    target : sequence of float or None
        ``q*``; ``None`` entries are solved from the equilibrium condition.
    shape : {"lncosh", "quadratic"}
    gains : number or sequence
        ``k_i`` (one per invariant function, or one number for all).
    Kv : number, diagonal or matrix
        Damping injection gain.
    invariants : str or sequence of expressions, optional
        Name of one of ``model.invariants`` or explicit functions ``f_i(q)``;
        defaults to the model's first set.
    method : str
        Label recorded in the design (``"potential"``, ``"theorem1"``, ...).

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    >>> round(d.constants["c2"], 3)
    4.905
    """
    if shape not in SHAPES:
        raise DesignError(f"unknown shape {shape!r}; expected one of {list(SHAPES)}")
    if invariants is None:
        if not model.invariants:
            raise DesignError(f"model {model.name!r} declares no invariant functions; pass invariants=[f1, ...]")
        key = next(iter(model.invariants))
        funcs = list(model.invariants[key])
        inv_name = key
    elif isinstance(invariants, str):
        if invariants not in model.invariants:
            raise DesignError(f"model {model.name!r} has no invariant set {invariants!r}; known: {sorted(model.invariants)}")
        funcs = list(model.invariants[invariants])
        inv_name = invariants
    else:
        funcs = [sp.sympify(f) for f in invariants]
        inv_name = "user"
    k = np.asarray(gains, dtype=float)
    k = np.full(len(funcs), float(k)) if k.ndim == 0 else k
    if k.shape != (len(funcs),):
        raise DesignError(f"gains has {k.size} entries, expected 1 or {len(funcs)} (one per function {inv_name!r})")
    if not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise DesignError(f"gains must be positive and finite, got {k.tolist()}")

    q_star = resolve_target(model, target)
    coords = model.coordinates
    pvals = model.param_values()
    args = list(coords) + list(model.parameters)
    Jf = sp.Matrix(funcs).jacobian(sp.Matrix(coords))
    fJ = sp.lambdify(args, Jf, modules="numpy")
    fgv = sp.lambdify(args, model.grad_V, modules="numpy")
    ff = sp.lambdify(args, sp.Matrix(funcs), modules="numpy")
    J = np.asarray(fJ(*q_star, *pvals), dtype=float)
    gV = np.asarray(fgv(*q_star, *pvals), dtype=float).reshape(-1)
    c, *_ = np.linalg.lstsq(J.T, -gV, rcond=None)
    if len(funcs) > np.linalg.matrix_rank(J.T):
        # more functions than independent directions (e.g. more cables than coordinates): c is not unique.
        # Take the solution nearest to a uniform value tau = max |c_min-norm| with every c_i >= tau / 10; for cable
        # lengths the c_i are static tensions, and positive ones make Hess Vd(q*) positive definite.
        tau = max(float(np.max(np.abs(c))), 1e-9)
        alt = distribute_tensions(J.T, -gV, np.full(len(funcs), 0.1 * tau), np.full(len(funcs), np.inf), 0.9 * tau)
        if np.all(np.isfinite(alt)):
            c = alt
    miss = float(np.linalg.norm(J.T @ c + gV))
    if miss > 1e-8 * max(1.0, float(np.linalg.norm(gV))):
        raise DesignError(
            f"grad Vd(q*) = 0 cannot be met with the functions {inv_name!r}: the best constants leave "
            f"{miss:.3g}; their gradients do not span grad V at q* (is q* an equilibrium?)"
        )
    f_star = np.asarray(ff(*q_star, *pvals), dtype=float).reshape(-1)
    F = sp.symbols(f"F1:{len(funcs) + 1}", real=True)
    phi = sum(sp.Float(ci, 17) * Fi for ci, Fi in zip(c, F, strict=True)) + sum(
        sp.Float(ki, 17) * _shape(shape, Fi - sp.Float(fi, 17)) for ki, Fi, fi in zip(k, F, f_star, strict=True)
    )
    Vd = model.V + phi.subs(dict(zip(F, funcs, strict=True)))
    names = ["alpha", "beta"] if inv_name == "chi_psi" else [f"c{i + 1}" for i in range(len(funcs))]
    constants = {f"c{i + 1}": float(ci) for i, ci in enumerate(c)}
    constants.update({nm: float(ci) for nm, ci in zip(names, c, strict=True)})
    notes = [
        f"Vd = V + sum c_i f_i + sum k_i S(f_i - f_i*), f = {inv_name}, S = {shape}, k = {k.tolist()}",
        "c solves grad Vd(q*) = 0" + (" ((7.4))" if inv_name == "chi_psi" else "")
        + (" (not unique: nearest to a uniform value, all >= a tenth of it)" if len(funcs) > np.linalg.matrix_rank(J.T)
           else ""),
    ]
    return Design(
        model=model,
        target=tuple(q_star),
        Md=model.M,
        Vd=Vd,
        J2=None,
        Kv=Kv,
        method=method,
        structure={"theorem1": {"functions": tuple(funcs), "phi": phi, "symbols": F, "shape": shape}},
        constants=constants,
        notes=notes,
    )
