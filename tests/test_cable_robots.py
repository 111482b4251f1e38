"""Cable-robot presets reproduce their thesis equations (with REFERENCE.md corrections)."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from idapbc.model import CableRobot, get_model, rotation_matrix
from idapbc.model._cable import body_rate_matrix
from idapbc.model._cable_presets import SPIDERCAM_ANCHORS, SPIDERCAM_ATTACHMENTS

angles = st.floats(-1.2, 1.2)


def _num(model, expr):
    return sp.lambdify(list(model.coordinates) + list(model.parameters), expr, modules="numpy")


@pytest.fixture(scope="module")
def spidercam():
    return get_model("spidercam")


def _R(a, b, g):
    return np.array(rotation_matrix("spatial-rigid", sp.symbols("a b c")).subs(dict(zip(sp.symbols("a b c"), (a, b, g), strict=False))),
                    dtype=float)


@given(angles, angles, angles, st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_body_rate_matrix_is_vee_RtRdot(a, b, g, da, db, dg):
    """w_b = T_b(Theta) Theta' equals vee(R^T R') (central differences of R along Theta')."""
    h = 1e-6
    R = _R(a, b, g)
    Rdot = (_R(a + h * da, b + h * db, g + h * dg) - _R(a - h * da, b - h * db, g - h * dg)) / (2 * h)
    W = R.T @ Rdot
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    T = np.array(body_rate_matrix(sp.symbols("a b c")).subs(dict(zip(sp.symbols("a b c"), (a, b, g), strict=False))), dtype=float)
    assert np.allclose(T @ [da, db, dg], w, atol=1e-7)


def test_spatial_rigid_kinetic_energy_is_exact():
    """M symmetric PD, and 1/2 q'^T M q' = 1/2 m |P'|^2 + 1/2 w_b^T I w_b for a full inertia matrix."""
    inertia = [[0.3, 0.02, -0.01], [0.02, 0.2, 0.03], [-0.01, 0.03, 0.25]]
    robot = CableRobot(kind="spatial-rigid", anchors=[(1, 0, 3), (-1, 1, 3), (0, -1, 3)],
                       attachments=[(0.2, 0, 0.1), (-0.1, 0.15, 0.1), (0, -0.2, 0.1)], mass=2.0, inertia=inertia,
                       gravity=(0, 0, -9.81))
    model = robot.model()
    assert sp.Matrix(model.M) == sp.Matrix(model.M).T
    fM = _num(model, model.M)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-1, 1, 6)
        qd = rng.normal(size=6)
        M = np.asarray(fM(*q), dtype=float)
        assert np.linalg.eigvalsh(M)[0] > 0
        h = 1e-6
        R, Rp, Rm = _R(*q[3:]), _R(*(q[3:] + h * qd[3:])), _R(*(q[3:] - h * qd[3:]))
        W = R.T @ (Rp - Rm) / (2 * h)
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        ke = 0.5 * 2.0 * qd[:3] @ qd[:3] + 0.5 * w @ np.array(inertia) @ w
        assert 0.5 * qd @ M @ qd == pytest.approx(ke, rel=1e-7)


def test_spidercam_lengths_are_3_27_corrected(spidercam):
    """l_i = |P - A_i + R B_i| (3.27 with the factor 2), gravity along z: V = m g z."""
    fl = _num(spidercam, spidercam.outputs["cable_lengths"])
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-0.6, 0.6, 6)
        R = _R(*q[3:])
        P = q[:3]
        want = []
        for A, B in zip(SPIDERCAM_ANCHORS, SPIDERCAM_ATTACHMENTS, strict=True):
            A, B = np.array(A), np.array(B)
            want.append(np.sqrt(P @ P - 2 * P @ A + 2 * P @ R @ B + A @ A - 2 * A @ R @ B + B @ B))
            assert want[-1] == pytest.approx(np.linalg.norm(P - A + R @ B))
        assert np.allclose(np.asarray(fl(*q, 3.0, 9.81), dtype=float).ravel(), want)
    m, g = sp.symbols("m g", real=True, positive=True)
    assert sp.simplify(spidercam.V - m * g * sp.Symbol("z", real=True)) == 0


def test_spidercam_jacobian_is_3_30_times_T(spidercam):
    """dl/dq = Ja(3.30) blockdiag(I, T(Theta)), omega = T(Theta) Theta' in the fixed frame (REFERENCE.md)."""
    fG = _num(spidercam, spidercam.G)
    q = np.array([-0.5, 0.3, 0.5, 0.17, 0.6, 0.07])
    R = _R(*q[3:])
    Tb = np.array(body_rate_matrix(sp.symbols("a b c")).subs(dict(zip(sp.symbols("a b c"), q[3:], strict=False))), dtype=float)
    T = R @ Tb
    rows = []
    for A, B in zip(SPIDERCAM_ANCHORS, SPIDERCAM_ATTACHMENTS, strict=True):
        v = q[:3] - np.array(A) + R @ np.array(B)
        s = v / np.linalg.norm(v)
        rows.append(np.concatenate([s, np.cross(R @ np.array(B), s)]))
    Ja = np.array(rows)
    dl = Ja @ np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), T]])
    assert np.allclose(-np.asarray(fG(*q, 3.0, 9.81), dtype=float).T, dl, atol=1e-12)
    assert spidercam.n == 6 and spidercam.m == 4 and spidercam.underactuation == 2


def test_planar_ucdr_jacobian_3_8_corrected(planar):
    """The theta column of (3.8) carries the factor a (REFERENCE.md)."""
    x, y, th, a, b = sp.symbols("x y theta a b", real=True)
    a_, b_ = [s for s in planar.parameters if s.name == "a"][0], [s for s in planar.parameters if s.name == "b"][0]
    l1 = sp.sqrt((x - a * sp.cos(th)) ** 2 + (y - a * sp.sin(th)) ** 2)
    l2 = sp.sqrt((x - b + a * sp.cos(th)) ** 2 + (y + a * sp.sin(th)) ** 2)
    Ja = sp.Matrix([[(x - a * sp.cos(th)) / l1, (y - a * sp.sin(th)) / l1,
                     a * (sp.sin(th) * (x - a * sp.cos(th)) - sp.cos(th) * (y - a * sp.sin(th))) / l1],
                    [(x - b + a * sp.cos(th)) / l2, (y + a * sp.sin(th)) / l2,
                     a * (sp.cos(th) * (y + a * sp.sin(th)) - sp.sin(th) * (x - b + a * sp.cos(th))) / l2]])
    G = sp.Matrix(planar.G).subs({a_: a, b_: b})
    f = sp.lambdify([x, y, th, a, b], G + Ja.T)
    rng = np.random.default_rng(1)
    for _ in range(6):
        assert np.max(np.abs(np.asarray(f(*rng.uniform(1, 3, 2), *rng.uniform(-1, 1, 1), 0.5, 8.0), dtype=float))) < 1e-12


def test_aras_ucdr_preset_and_manifold_3_14():
    model = get_model("aras-ucdr")
    assert model.params["a"] == 0.24 and model.params["b"] == 1.49 and model.params["m"] == 1.6
    x, y, th = model.coordinates
    a, b = 0.24, 1.49
    manifold = -2 * x * y * sp.cos(th) + b * y * sp.cos(th) + a * b * sp.sin(th) * sp.cos(th) + 2 * x**2 * sp.sin(th) - 2 * b * x * sp.sin(th)
    eq = _num(model, model.equilibrium_condition[0])
    fm = sp.lambdify([x, y, th], manifold)
    rng = np.random.default_rng(2)
    ratios = []
    for _ in range(6):
        q = [rng.uniform(0.3, 1.2), rng.uniform(-1.5, -0.5), rng.uniform(-0.8, 0.8)]
        ratios.append(float(eq(*q, *model.param_values())) / float(fm(*q)))
    assert np.allclose(ratios, ratios[0])  # (3.12) is (3.14) up to a constant factor


def test_aras_cam_matches_3_4_2():
    model = get_model("aras-cam")
    assert model.n == 3 and model.m == 3 and model.underactuation == 0
    x, y, z = model.coordinates
    pv = dict(zip(model.parameters, model.param_values(), strict=True))
    anchors = [(1.78, 3.525, 4.26), (1.78, -3.525, 4.26), (-1.78, -3.525, 4.26)]
    G = sp.Matrix(model.G).subs(pv)
    rows = []
    for A in anchors:
        li = sp.sqrt((x - A[0]) ** 2 + (y - A[1]) ** 2 + (z - A[2]) ** 2)
        rows.append([(A[0] - x) / li, (A[1] - y) / li, (A[2] - z) / li])
    f = sp.lambdify([x, y, z], G - sp.Matrix(rows).T)
    assert np.max(np.abs(np.asarray(f(0.3, -0.2, 1.0), dtype=float))) < 1e-12
    assert float(sp.sympify(model.V).subs(pv).subs(z, 1.0)) == pytest.approx(4.5 * 9.81)


def test_planar_ucdr_keeps_its_results(planar):
    from idapbc.design import potential_shaping

    d = potential_shaping(planar, [4.0, -2.0, 0.0], invariants="chi_psi", gains=0.1, Kv=3.0)
    assert d.constants["alpha"] == pytest.approx(0.0, abs=1e-12)
    assert d.constants["beta"] == pytest.approx(4.905, abs=1e-12)
    l1 = planar.outputs["cable_lengths"][0]
    assert sp.simplify(l1**2 - ((sp.Symbol("x", real=True) - sp.Symbol("a", real=True, positive=True)
                                 * sp.cos(sp.Symbol("theta", real=True))) ** 2
                                + (sp.Symbol("y", real=True) - sp.Symbol("a", real=True, positive=True)
                                   * sp.sin(sp.Symbol("theta", real=True))) ** 2)) == 0
