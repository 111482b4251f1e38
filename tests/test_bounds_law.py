"""Issue 25: the law the bounds enclose is the scenario's controller, term for term.

``idapbc bounds`` encloses ``law_expressions`` (bounds/_inputs.py): the whole law (the q-only closed form of
the affine-in-p route) and its parts ``[G, r, damp]`` (the structured route, ``u = (G^T G)^-1 G^T r - damp``).
Both are compared with ``controller.evaluate`` (the generated code the simulations run) at seeded states with
sizeable momenta.  A law that drops or rescales a term (``w = p`` instead of ``M^-1 p`` when ``Md = M``, a Kv,
an R or J2 term) differs by O(1) relative; the two evaluations of one formula differ only by float rounding:
a few hundred operations of relative error ``eps`` each, amplified by the cancellation between terms, so the
tolerance is ``TOL_ULPS * eps`` relative to the size of the terms (``|u|``, ``|G^+ r|``, ``|damp|``).

planar-ucdr: a cable robot (geometric G rebuilt from the anchors), Md = M, Kv = 3 I; ball-beam: not a cable
robot, Md != M with natural damping R (the ``1/2 R`` terms of the law).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from idapbc.bounds import law_expressions
from idapbc.scenarios import load_scenario

EPS = np.finfo(float).eps
TOL_ULPS = 2**12
"""Rounding allowance in units of ``eps`` (measured differences are below ``16 eps``; a wrong term is ``> 1e-2``)."""


def _states(design, seed: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded states around the target: ``q* + U(-1/2, 1/2)``, ``p ~ U(-3, 3)`` (one of them at rest)."""
    rng = np.random.default_rng(seed)
    n = design.model.n
    Q = np.asarray(design.target, dtype=float) + rng.uniform(-0.5, 0.5, (count, n))
    P = rng.uniform(-3.0, 3.0, (count, n))
    P[0] = 0.0
    return Q, P


def _rel(a: np.ndarray, b: np.ndarray, scale: float) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, scale))


@functools.cache
def _case(name: str):
    sc = load_scenario(name)
    return sc.design, sc.controller


@pytest.mark.parametrize("name", ["planar-ucdr", "ball-beam"])
def test_bounded_law_parts_are_the_controller(name):
    """The structured route's ``(G^T G)^-1 G^T r - damp`` equals ``controller.evaluate`` (unsaturated)."""
    design, ctrl = _case(name)
    model = design.model
    (G, r, damp), kind = law_expressions(design, parts=True)
    assert kind == "parts"
    args = [*model.coordinates, *model.momenta]
    fG, fr, fd = (sp.lambdify(args, e, modules="numpy") for e in (G, r, damp))
    Q, P = _states(design, seed=25, count=40)
    for q, p in zip(Q, P, strict=True):
        ref = ctrl.evaluate(0.0, q, p, saturate=False)[0]
        Gk = np.asarray(fG(*q, *p), dtype=float).reshape(model.n, model.m)
        ues = np.linalg.solve(Gk.T @ Gk, Gk.T @ np.asarray(fr(*q, *p), dtype=float).reshape(-1))
        dk = np.asarray(fd(*q, *p), dtype=float).reshape(-1)
        scale = max(np.max(np.abs(ref)), np.max(np.abs(ues)), np.max(np.abs(dk)))
        err = _rel(ues - dk, ref, scale)
        assert err <= TOL_ULPS * EPS, f"{name} at q={q}, p={p}: bounded law {ues - dk} vs controller {ref}"


@pytest.mark.parametrize("name", [pytest.param("planar-ucdr", marks=pytest.mark.slow), "ball-beam"])
def test_bounded_law_is_the_controller(name):
    """The whole expression (what the affine-in-p route and ``sample_inputs`` evaluate) equals the controller
    (planar-ucdr: slow, SymPy's 2 x 2 ``det`` of the geometric ``G^T G`` takes about 10 s)."""
    design, ctrl = _case(name)
    model = design.model
    exprs, kind = law_expressions(design)
    assert kind == "u"
    f = sp.lambdify([*model.coordinates, *model.momenta], exprs, modules="numpy")
    Q, P = _states(design, seed=26, count=40)
    for q, p in zip(Q, P, strict=True):
        ref = ctrl.evaluate(0.0, q, p, saturate=False)[0]
        val = np.asarray(f(*q, *p), dtype=float).reshape(-1)
        err = _rel(val, ref, float(np.max(np.abs(ref))))
        assert err <= TOL_ULPS * EPS, f"{name} at q={q}, p={p}: bounded law {val} vs controller {ref}"

