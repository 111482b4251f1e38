"""Issue 25: Theorem 2's set taken modulo 2 pi in periodic angles, and the refusals that name a missing hypothesis.

The system is a user's (a ``[system]`` file the thesis does not treat): a fully actuated pendulum on a cart,
q = (x, th), M = [[mc + mp, mp l cos th], [mp l cos th, mp l^2]], V = mp g l cos th (upright at th = 0), G = I, with
Vd = V + ka (1 - cos th) + kx x^2, Md = M, Kv = 2.  Vd - Vd* = (ka - mp g l)(1 - cos th) + kx x^2 has the barrier
2 (ka - mp g l) = 10.19 at th = pi; the start (x, th) = (0.5, 2.5), p = (0, 2) has Hd - Hd* = 14.77 above it, so the
set holds every angle: before, ``invariant_region`` refused it (no box encloses the set).  Reference values by hand:
x-extent sqrt(14.77 / kx) = 2.717; the law (2.15) with Md = M, G = I is u = grad V - grad Vd - Kv M^-1 p (the kinetic
terms cancel), evaluated here without the package's law.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from idapbc.bounds import BoundsBudget, Budget, guaranteed_inputs, invariant_region, periodic_coordinates, sample_inputs
from idapbc.bounds._invariant import _periodic_in
from idapbc.cli import main
from idapbc.design import Design
from idapbc.errors import IdapbcError
from idapbc.model import load_model_file

CART = """
[system]
name = "cart-pendulum-actuated"
coordinates = ["x", "th"]
parameters = { mc = 1.0, mp = 0.5, l = 1.0, g = 9.81 }
M = [["mc + mp", "mp*l*cos(th)"], ["mp*l*cos(th)", "mp*l**2"]]
V = "mp*g*l*cos(th)"
G = [["1", "0"], ["0", "1"]]
"""
KA, KX, KV = 10.0, 2.0, 2.0
MC, MP, L, GRAV = 1.0, 0.5, 1.0, 9.81
START = ([0.5, 2.5], [0.0, 2.0])
SMALL = BoundsBudget(region=Budget(rel_tol=2e-3, max_evaluations=8000), direct=Budget(rel_tol=1e-2, max_evaluations=20000), chain=None)


def _design(tmp_path, text=CART, vd=None):
    path = tmp_path / "system.toml"
    path.write_text(text)
    m = load_model_file(path)
    x, th = m.coordinates
    Vd = m.V + KA * (1 - sp.cos(th)) + KX * x**2 if vd is None else vd(m)
    return Design(model=m, target=(0.0, 0.0), Md=m.M, Vd=Vd, Kv=KV, method="user")


def _hd(q, p):
    """Hd - Hd* by hand (numpy, rows of q and p)."""
    x, th = q[:, 0], q[:, 1]
    a, b, d = MC + MP, MP * L * np.cos(th), MP * L**2
    det = a * d - b * b
    ke = 0.5 * (d * p[:, 0] ** 2 - 2 * b * p[:, 0] * p[:, 1] + a * p[:, 1] ** 2) / det
    return (KA - MP * GRAV * L) * (1 - np.cos(th)) + KX * x**2 + ke


def _law(q, p):
    """u = grad V - grad Vd - Kv M^-1 p = -(2 kx x, ka sin th) - Kv M^-1 p."""
    x, th = q[:, 0], q[:, 1]
    a, b, d = MC + MP, MP * L * np.cos(th), MP * L**2
    det = a * d - b * b
    v = np.stack([(d * p[:, 0] - b * p[:, 1]) / det, (a * p[:, 1] - b * p[:, 0]) / det], axis=1)
    return -np.stack([2 * KX * x, KA * np.sin(th)], axis=1) - KV * v


def test_structural_periodicity_check():
    th, x = sp.symbols("th x", real=True)
    assert _periodic_in(sp.cos(2 * th) + sp.sin(th + x) ** 2 + sp.sqrt(3 + sp.cos(th)), th)
    assert not _periodic_in(x**2, th) and _periodic_in(x**2, th, free_ok=True)  # free of th
    assert not _periodic_in(sp.cos(th / 2), th)
    assert not _periodic_in(th**2 + sp.cos(th), th)
    assert not _periodic_in(sp.cos(x * th), th)


def test_wrapped_angle_and_dense_sample_inside_the_enclosure(tmp_path):
    d = _design(tmp_path)
    assert periodic_coordinates(d) == (1,)  # th, not x (Vd has kx x^2)
    g = guaranteed_inputs(d, [START], budget=SMALL)
    r = g.region
    assert r.periodic == ("th",) and any("2 pi-periodic" in n for n in r.notes)
    assert r.level == pytest.approx(float(_hd(np.array([START[0]]), np.array([START[1]]))[0]), rel=1e-9)
    assert r.level > 2 * (KA - MP * GRAV * L)  # above the barrier at th = pi: the set wraps
    (xlo, xhi), (tlo, thi) = r.q_box
    assert tlo <= -np.pi and thi >= np.pi and thi - tlo < 2 * np.pi + 1e-6  # one whole period
    assert -2.8 < xlo <= -np.sqrt(r.level / KX) and np.sqrt(r.level / KX) <= xhi < 2.8  # x confined: 2.717
    assert g.proved and all(np.isfinite(g.lower)) and all(np.isfinite(g.upper))
    # a dense seeded sample of the set itself, over three periods of th (not reduced): reduced modulo 2 pi it lies in
    # the boxes, and the hand-written law at the unreduced points stays inside the guaranteed range
    rng = np.random.default_rng(11)
    N = 400_000
    q = np.column_stack([rng.uniform(-3, 3, N), rng.uniform(-3 * np.pi, 3 * np.pi, N)])
    p = np.column_stack([rng.uniform(-8, 8, N), rng.uniform(-5, 5, N)])
    keep = _hd(q, p) <= r.level
    q, p = q[keep], p[keep]
    assert q.shape[0] > 20_000 and np.ptp(q[:, 1]) > 5 * np.pi  # the sample covers every angle, several times
    red = q.copy()
    red[:, 1] = (q[:, 1] + np.pi) % (2 * np.pi) - np.pi
    qb, pb = np.asarray(r.q_box), np.asarray(r.p_box)
    assert np.all(red >= qb[:, 0]) and np.all(red <= qb[:, 1])
    assert np.all(p >= pb[:, 0]) and np.all(p <= pb[:, 1])
    u = _law(q, p)
    assert np.all(u >= np.asarray(g.lower) - 1e-9) and np.all(u <= np.asarray(g.upper) + 1e-9)
    s = sample_inputs(d, r, samples=3000, seed=2)  # the package's sample agrees and is nearly the enclosure
    assert np.all(np.asarray(s["lower"]) >= np.asarray(g.lower)) and np.all(np.asarray(s["upper"]) <= np.asarray(g.upper))
    assert max((b - a) / (sb - sa) for a, b, sa, sb in zip(g.lower, g.upper, s["lower"], s["upper"], strict=True)) < 1.5


def test_below_the_barrier_nothing_is_wrapped(tmp_path):
    r = invariant_region(_design(tmp_path), [([0.2, 1.0], [0.0, 0.0])], budget=Budget(rel_tol=2e-3, max_evaluations=8000))
    assert r.periodic == () and r.q_box[1][1] < np.pi - 0.5


def test_a_non_periodic_vd_is_not_wrapped(tmp_path):
    """Vd with a th^2 term is not periodic: the set is bounded in th by the growing box, no wrap."""
    d = _design(tmp_path, vd=lambda m: m.V + KA * (1 - sp.cos(m.coordinates[1])) + m.coordinates[1] ** 2 + KX * m.coordinates[0] ** 2)
    assert periodic_coordinates(d) == ()
    r = invariant_region(d, [START], budget=Budget(rel_tol=2e-3, max_evaluations=8000))
    assert r.periodic == () and np.pi < r.q_box[1][1] < 6.0


def test_a_singular_md_in_the_wrapped_set_is_refused_with_the_point(tmp_path):
    """M = diag(1, 2 + 2 cos th) is singular at th = pi (a 'gimbal lock'); the wrapped set reaches it."""
    text = CART.replace('M = [["mc + mp", "mp*l*cos(th)"], ["mp*l*cos(th)", "mp*l**2"]]', 'M = [["1", "0"], ["0", "2 + 2*cos(th)"]]')
    d = _design(tmp_path, text, vd=lambda m: (1 - sp.cos(m.coordinates[1])) + m.coordinates[0] ** 2)
    with pytest.raises(IdapbcError, match=r"singularity of Md .* th = -?3\.1"):
        invariant_region(d, [([0.0, 2.0], [0.0, 3.0])], budget=Budget(rel_tol=2e-3, max_evaluations=8000))


def test_spidercam_refused_in_one_line_naming_the_missing_hypothesis(capsys):
    """Prop. 6 (Vd = Vdh, closed loop (6.31)) leaves (I - G G^+) grad V uncompensated: Hd' <= 0 fails (along the
    scenario's run without disturbance Hd rises in 411 of 6000 steps), so Theorem 2 does not apply."""
    assert main(["bounds", "spidercam", "--json", "--quiet", "--no-simulate"]) == 2
    err = json.loads(capsys.readouterr().out)["error"]
    assert "\n" not in err and "Hd' <= 0" in err and "Proposition 6" in err and "(I - G G^+) grad V" in err
    assert float(err.split("grad V| = ")[1].split(" ")[0]) > 0.5  # the witness: unactuated gravity near q*
