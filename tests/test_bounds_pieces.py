"""The tension distribution's pieces are selected and enclosed as the algorithm of ``model/_distribution.py``
chooses them: on each box only the pieces that can be the distribution's value there (planar-point-3 within 1.5x of
a dense sample of the actual distribution, where the hull of every piece over the whole set was 12-14x)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import sympy as sp


def _numeric_pieces(G, f, lo, hi, margin=1.0):
    from idapbc.bounds._inputs import _pieces

    return _pieces(sp.Matrix(G), sp.Matrix(f), lo, hi, margin)


@pytest.mark.parametrize("n,m", [(2, 3), (2, 4)])
def test_piece_selection_is_the_distribution_algorithm(n, m):
    """At points, the piece the selection picks equals ``distribute_tensions``; on point boxes, the hull of the
    pieces that can be the result contains it (and is a single value)."""
    from idapbc.bounds._inputs import _Distribution
    from idapbc.model import distribute_tensions

    rng = np.random.default_rng(11 + m)
    lo, hi = np.full(m, 1.0), np.full(m, 30.0)
    clamped_somewhere = 0
    for _ in range(60):
        ang = rng.uniform(0, 2 * np.pi, m)
        G = np.vstack([np.cos(ang), np.sin(ang)])[:n]
        f = rng.normal(0, 25, n)
        pieces = _numeric_pieces(G, f, lo, hi)
        dist = _Distribution(pieces, n, m, lo, hi)
        U = np.array([[float(v) for v in u] for _, u, _ in pieces])[None]
        got = dist.select(U)[0]
        ref = distribute_tensions(G, f, lo, hi, 1.0)
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-9)
        a, b = dist.hull(U, U)
        tol = 1e-9 * (1 + np.abs(ref))
        assert np.all(a[0] <= ref + tol) and np.all(ref - tol <= b[0])
        assert np.allclose(a[0], b[0], rtol=1e-9, atol=1e-9)  # at a point exactly one piece is the result
        clamped_somewhere += int(np.any(np.isclose(ref, lo) | np.isclose(ref, hi)))
    assert clamped_somewhere >= 10  # the cases clamp (else the test would not test the pieces)


def test_piece_hull_on_boxes_holds_every_point_of_the_box():
    """Enclosures of the pieces over a box of (G, f) values: the hull holds the distribution at every point."""
    from idapbc.bounds._inputs import _Distribution
    from idapbc.model import distribute_tensions

    n, m = 2, 3
    rng = np.random.default_rng(5)
    lo, hi = np.full(m, 1.0), np.full(m, 30.0)
    ang = np.array([0.3, 2.2, 4.1])
    G = np.vstack([np.cos(ang), np.sin(ang)])
    held = 0
    for _ in range(20):
        f0 = rng.normal(0, 30, n)
        fs = f0 + rng.uniform(-3, 3, (400, n))
        # the pieces are affine in f: their range over the box of f is spanned by the box's corners
        corners = np.array(list(itertools.product(*[(f0[i] - 3, f0[i] + 3) for i in range(n)])))
        Pc = np.array([[[float(v) for v in u] for _, u, _ in _numeric_pieces(G, c, lo, hi)] for c in corners])
        dist = _Distribution(_numeric_pieces(G, f0, lo, hi), n, m, lo, hi)
        a, b = dist.hull(Pc.min(axis=0)[None], Pc.max(axis=0)[None])
        vals = np.array([distribute_tensions(G, fk, lo, hi, 1.0) for fk in fs])
        tol = 1e-9 * (1 + np.abs(vals).max(axis=0))
        assert np.all(a[0] <= vals.min(axis=0) + tol) and np.all(vals.max(axis=0) <= b[0] + tol)
        held += 1
    assert held == 20


@pytest.mark.slow
def test_planar_point_3_encloses_the_distribution_within_1_5x():
    """About 18 s CPU on 2 workers (9 s wall on an idle 2-core machine): 40k box evaluations, 1.24 / 1.24 / 1.01x."""
    from idapbc.bounds import BoundsBudget, guaranteed_inputs, sample_inputs
    from idapbc.expr import Budget
    from idapbc.scenarios import run_target

    sc = run_target("planar-point-3", None)
    _ = sc.certificate
    ctrl = sc.controller
    lo, hi = np.asarray(ctrl.bounds.lower, float), np.asarray(ctrl.bounds.upper, float)
    q0 = [float(v) for v in sc.config["simulation"]["q0"]]
    p0 = [float(v) for v in sc.config["simulation"].get("p0", [0.0] * sc.model.n)]
    budget = BoundsBudget(direct=Budget(rel_tol=1e-2, max_evaluations=40_000), chain=None)
    g = guaranteed_inputs(sc.design, [(q0, p0)], lower=lo, upper=hi, margin=ctrl.margin, budget=budget)
    assert g.proved and len(g.direct.pieces) == 7  # the unclamped piece leaves [1, 50] N: every one-clamp piece
    # the distribution itself (model/_distribution.py, point by point) at a dense seeded sample of the same set
    smp = sample_inputs(sc.design, g.region, lower=lo, upper=hi, margin=ctrl.margin, samples=2000, seed=7, directed=800)
    assert 1.0 in smp["lower"]  # the sample clamps a cable at its lower bound
    for i in range(3):
        assert g.lower[i] <= smp["lower"][i] <= smp["upper"][i] <= g.upper[i]
        assert (g.upper[i] - g.lower[i]) <= 1.5 * (smp["upper"][i] - smp["lower"][i])
