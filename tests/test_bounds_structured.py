"""The structured enclosures of the law (bounds/_solve.py, expr TaylorProgram): sound on sampled points, tighter than
the expanded expression, and a proved range on a cable robot the thesis does not treat (a user's [robot] file)."""

import numpy as np
import pytest
import sympy as sp

from idapbc.bounds import guaranteed_inputs, sample_inputs
from idapbc.bounds._solve import SolvedLaw
from idapbc.expr import IntervalProgram, TaylorProgram, cse_program

x, y, t = sp.symbols("x y t", real=True)


@pytest.mark.parametrize("width", [1.0, 0.1, 0.01])
def test_taylor_program_contains_every_sampled_value_and_is_tighter_on_small_boxes(width):
    exprs = [x**2 - 2 * x * y + sp.sqrt(x**2 + y**2 + 1), sp.log(sp.cosh(x * y)) + sp.sin(x) / (1 + y**2), sp.Abs(x - y) * sp.exp(y)]
    nat = IntervalProgram(exprs, [x, y])
    tay = TaylorProgram(nat)
    rng = np.random.default_rng(7)
    lo = rng.uniform(-2, 2, (400, 2))
    hi = lo + width
    a, b = nat(lo, hi)
    c, d = tay(lo, hi)
    pts = lo[:, None, :] + (hi - lo)[:, None, :] * rng.random((400, 60, 2))
    vals = np.array(sp.lambdify([x, y], exprs)(pts[..., 0], pts[..., 1]))  # (3, 400, 60)
    assert np.all(c <= vals.min(axis=2).T) and np.all(d >= vals.max(axis=2).T)
    assert np.all(c >= a) and np.all(d <= b)  # the intersection never widens the natural extension
    if width <= 0.01:
        assert np.sum(d - c) < 0.9 * np.sum(b - a)


def test_krawczyk_least_squares_enclosure_contains_the_solution_at_sampled_points():
    # a 3 x 2 G(x, y, t) like a planar cable robot's (unit-ish columns), r(x, y, t) with trigonometry
    l1 = sp.sqrt((x - sp.cos(t)) ** 2 + (y - sp.sin(t)) ** 2)
    l2 = sp.sqrt((x + sp.cos(t) - 3) ** 2 + (y + sp.sin(t)) ** 2)
    G = sp.Matrix([[-(x - sp.cos(t)) / l1, -(x + sp.cos(t) - 3) / l2], [-(y - sp.sin(t)) / l1, -(y + sp.sin(t)) / l2],
                   [x * sp.sin(t) / l1, -y * sp.cos(t) / l2]])
    r = sp.Matrix([x - 1.5, 20 + y, sp.sin(2 * t)])
    box = np.array([[1.0, 2.0], [-3.0, -2.0], [-0.4, 0.4]])
    law = SolvedLaw(G, r, (x, y, t), box[:, 1] - box[:, 0], None)
    rng = np.random.default_rng(3)
    C = box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((300, 3))
    lo, hi = C - 0.01, C + 0.01
    ulo, uhi, ok = law(lo, hi)
    assert ok.mean() > 0.95
    fG, fr = sp.lambdify((x, y, t), G), sp.lambdify((x, y, t), r)
    for k in range(300):
        for pt in lo[k] + (hi[k] - lo[k]) * rng.random((20, 3)):
            u = np.linalg.lstsq(np.array(fG(*pt), float), np.array(fr(*pt), float).ravel(), rcond=None)[0]
            assert np.all(ulo[k] <= u) and np.all(u <= uhi[k])
    # tighter than the expanded symbolic pseudo-inverse on the same boxes
    A = G.T * G
    expanded = cse_program(list(A.adjugate() * G.T * r / A.det()), (x, y, t))
    elo, ehi = expanded(lo, hi)
    assert np.median((uhi - ulo)[ok] / (ehi - elo)[ok]) < 0.5


ROBOT = """[robot]
kind = "planar-rigid"
mass = 1.6
inertia = 0.03
gravity = [0.0, -9.81]
[robot.parameters]
b = 1.49
[[cable]]
anchor = [0.0, 0.0]
attachment = [-0.24, 0.0]
[[cable]]
anchor = ["b", 0.0]
attachment = [0.24, 0.0]
"""


@pytest.mark.slow
def test_a_user_planar_robot_file_gets_a_proved_range_that_holds_on_a_dense_sample(tmp_path):
    """Not a thesis case: a 1.49 m wide rigid body on two cables from a [robot] file, from a start 5 cm off q* (a
    small set; still about 2-4 minutes on 2 cores: the invariant-set search and the chain dominate, hence slow)."""
    from idapbc.design import potential_shaping
    from idapbc.model import load_model_file

    path = tmp_path / "robot.toml"
    path.write_text(ROBOT)
    model = load_model_file(path)
    d = potential_shaping(model, [0.745, -0.9, None], gains=0.1, Kv=2.0)
    g = guaranteed_inputs(d, [([0.78, -0.87, 0.05], [0.0, 0.0, 0.0])])
    assert g.proved
    smp = sample_inputs(d, g.region, samples=20_000, seed=11)
    for i in range(model.m):
        assert g.lower[i] <= smp["lower"][i] <= smp["upper"][i] <= g.upper[i]
    # the structured G the enclosure uses is the model's G (same function, sum-of-squares form)
    from idapbc.bounds._inputs import structured_G

    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    Gs, G0 = structured_G(d), model.G.xreplace(sub)
    assert sp.count_ops(Gs) < sp.count_ops(G0)
    fs, f0 = sp.lambdify(model.coordinates, Gs), sp.lambdify(model.coordinates, G0)
    for qk in np.random.default_rng(5).uniform([0.3, -1.2, -0.6], [1.2, -0.3, 0.6], (20, 3)):
        assert np.allclose(np.array(fs(*qk), float), np.array(f0(*qk), float), rtol=1e-12, atol=1e-12)
