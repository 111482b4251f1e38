"""Theorem 3 (optimal J_u) against SciPy's HiGHS LP, and Theorem 4's k-bar against the ARAS cam check values."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from idapbc.bounds import kbar_scaling, optimal_ju, script_Y, skew_from_vector
from idapbc.errors import BoundsError


def _instances(rng: np.random.Generator, count: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Random (y_d, b) with the special cases: y_d = 0, y_d^T b = 0 exactly, zero entries in y_d."""
    y = rng.normal(size=(count, m)) * rng.choice([0.01, 1.0, 100.0], size=(count, 1))
    b = rng.normal(size=(count, m)) * rng.choice([0.1, 1.0, 50.0], size=(count, 1))
    kind = rng.integers(0, 10, size=count)
    y[kind == 0] = 0.0  # y_d = 0
    ints = kind == 1  # exact y^T b = 0 with integer vectors: b = swap-and-negate of two entries of y
    yi = rng.integers(-5, 6, size=(count, m)).astype(float)
    bi = np.zeros((count, m))
    bi[:, 0], bi[:, 1] = yi[:, 1], -yi[:, 0]
    y[ints], b[ints] = yi[ints], bi[ints]
    zero_some = kind == 2  # some zero components of y_d
    mask = rng.random((count, m)) < 0.4
    y[zero_some] = np.where(mask[zero_some], 0.0, y[zero_some])
    return y, b


def _lp_optimum(ys: np.ndarray, bs: np.ndarray) -> np.ndarray:
    """min_J ||Y J - b||_inf for every instance, as one block-diagonal LP (separable: each block is optimal)."""
    count, m = ys.shape
    K = m * (m - 1) // 2
    Ys = np.array([script_Y(y) for y in ys])  # (count, m, K)
    one = np.ones((count, m, 1))
    blocks = np.concatenate([np.concatenate([Ys, -one], axis=2), np.concatenate([-Ys, -one], axis=2)], axis=1)
    rows = np.arange(count)[:, None, None] * (2 * m) + np.arange(2 * m)[None, :, None]
    cols = np.arange(count)[:, None, None] * (K + 1) + np.arange(K + 1)[None, None, :]
    rows, cols = np.broadcast_to(rows, blocks.shape), np.broadcast_to(cols, blocks.shape)
    nz = blocks != 0
    A = sps.csr_matrix((blocks[nz], (rows[nz], cols[nz])), shape=(count * 2 * m, count * (K + 1)))
    c = np.tile(np.r_[np.zeros(K), 1.0], count)
    lower = np.tile(np.r_[np.full(K, -np.inf), 0.0], count)
    res = linprog(c, A_ub=A, b_ub=np.concatenate([bs, -bs], axis=1).ravel(), bounds=np.stack([lower, np.full_like(lower, np.inf)], axis=1),
                  method="highs")
    assert res.status == 0, res.message
    return res.x.reshape(count, K + 1)[:, -1]


def test_theorem3_closed_form_equals_highs_on_10000_instances() -> None:
    rng = np.random.default_rng(20261215)
    ms = rng.integers(2, 6, size=10_000)
    checked = 0
    for m in range(2, 6):
        count = int(np.sum(ms == m))
        ys, bs = _instances(rng, count, m)
        for lo in range(0, count, 100):
            y, b = ys[lo:lo + 100], bs[lo:lo + 100]
            t_lp = _lp_optimum(y, b)
            res = [optimal_ju(y[k], b[k]) for k in range(y.shape[0])]
            sigma = np.array([r.sigma for r in res])
            u_J = np.array([r.u_J for r in res])
            J_u = np.array([r.J_u for r in res])
            J = np.array([r.J for r in res])
            scale = 1.0 + np.max(np.abs(b), axis=1)
            assert np.all(np.abs(sigma - t_lp) <= 1e-7 * scale), np.max(np.abs(sigma - t_lp) / scale)
            assert np.all(np.max(np.abs(u_J - b), axis=1) <= sigma + 1e-9 * scale)  # the optimum is attained by u_J
            assert np.array_equal(J_u, -np.swapaxes(J_u, 1, 2))
            assert np.all(np.max(np.abs(np.einsum("kij,kj->ki", J_u, y) - u_J), axis=1) <= 1e-9 * scale)
            Yall = np.array([script_Y(v) for v in y])
            assert np.all(np.max(np.abs(np.einsum("kij,kj->ki", Yall, J) - u_J), axis=1) <= 1e-9 * scale)
            assert all(np.array_equal(skew_from_vector(J[k], m), J_u[k]) for k in range(0, y.shape[0], 97))
            zero = ~np.any(y, axis=1)
            assert np.all(sigma[zero] == np.max(np.abs(b[zero]), axis=1)) and not np.any(u_J[zero])
            ortho = ~zero & (np.einsum("ki,ki->k", y, b) == 0.0)
            assert np.all(sigma[ortho] == 0.0) and ortho.sum() > 0 and zero.sum() > 0
            checked += y.shape[0]
    assert checked == 10_000


def test_theorem3_reference_example_and_structure() -> None:
    r = optimal_ju([2.0, 1.0], [1.0, 3.0])  # REFERENCE.md
    assert r.sigma == pytest.approx(5 / 3, abs=1e-15)
    assert r.J_u[0, 1] == pytest.approx(-2 / 3, abs=1e-15)
    np.testing.assert_allclose(r.u_J, [-2 / 3, 4 / 3], atol=1e-15)
    np.testing.assert_array_equal(r.v, [-1.0, -1.0])
    # (5.32) for m = 3 and Lemma 2: y_d^T Y = 0, rank m - 1
    y = np.array([1.5, -2.0, 0.5])
    Y = script_Y(y)
    np.testing.assert_array_equal(Y, [[-2.0, 0.5, 0.0], [-1.5, 0.0, 0.5], [0.0, -1.5, 2.0]])
    np.testing.assert_allclose(y @ Y, 0.0)
    for m in range(2, 6):
        assert np.linalg.matrix_rank(script_Y(np.arange(1.0, m + 1))) == m - 1
    with pytest.raises(BoundsError, match="one per input"):
        optimal_ju([1.0, 2.0], [1.0, 2.0, 3.0])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=5).flatmap(
    lambda y: st.tuples(st.just(y), st.lists(st.floats(-1e3, 1e3), min_size=len(y), max_size=len(y)))),
    st.floats(0.01, 100.0))
def test_theorem3_sigma_is_the_distance_to_the_hyperplane(yb: tuple[list[float], list[float]], scale: float) -> None:
    y, b = np.array(yb[0]), np.array(yb[1])
    r = optimal_ju(y, b)
    # invariant under a positive scaling of y_d (same hyperplane), and never above ||b||_inf (J_u = 0 is feasible)
    assert optimal_ju(scale * y, b).sigma == pytest.approx(r.sigma, rel=1e-9, abs=1e-9)
    assert r.sigma <= np.max(np.abs(b)) * (1 + 1e-12) + 1e-12
    # no u in y_d^perp is closer: the dual certificate y_d^T (u - b) = -y_d^T b gives ||u - b||_inf >= |y^T b| / ||y||_1
    if np.any(y):
        assert r.sigma == pytest.approx(abs(y @ b) / np.sum(np.abs(y)), rel=1e-12, abs=1e-12)


def test_kbar_reproduces_the_aras_cam_check_values() -> None:
    """CHAPTERS-5-7 section 5 (derived there, reproduced here from the aras-cam model)."""
    import sympy as sp

    from idapbc.model import get_model

    model = get_model("aras-cam")
    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    q0, qs = np.array([1.23, -0.6, 1.41]), np.array([1.11, -0.72, 1.28])
    G = np.array(sp.Matrix(model.G).xreplace(sub).xreplace(dict(zip(model.coordinates, q0, strict=True))), dtype=float)
    mg = model.params["m"] * model.params["g"]
    u_A = np.linalg.solve(G, [0.0, 0.0, mg])
    u_B = -np.linalg.solve(G, 2 * 1100.0 * (q0 - qs))  # q'(0) = 0: no damping term, y_d = 0
    np.testing.assert_allclose(u_A, [32.414, 27.485, 12.141], atol=1e-3)
    np.testing.assert_allclose(u_A + u_B, [-366.46, -301.86, 309.71], atol=1e-2)
    k = kbar_scaling(u_A, u_B, np.zeros(3), [0.5] * 3, [60.0] * 3)
    assert k.rho == 29.75 and k.rho_prime == pytest.approx(11.641, abs=1e-3)
    assert k.sigma == pytest.approx(398.88, abs=1e-2) and k.kbar == pytest.approx(0.02918, abs=1e-5)
    assert np.all(k.u >= 0.5 - 1e-12) and np.all(k.u <= 60.0 + 1e-12) and k.feasible


def test_kbar_keeps_inputs_in_bounds_and_is_one_when_it_fits() -> None:
    rng = np.random.default_rng(7)
    lo, hi = np.array([0.5, 0.5, 0.5]), np.array([60.0, 60.0, 60.0])
    for _ in range(2000):
        u_A = rng.uniform(10, 50, 3)
        u_B = rng.normal(0, rng.choice([1.0, 300.0]), 3)
        y = rng.normal(0, 1, 3) * rng.integers(0, 2)
        k = kbar_scaling(u_A, u_B, y, lo, hi)
        assert 0 < k.kbar <= 1 and k.feasible
        assert np.all(k.u >= lo - 1e-9) and np.all(k.u <= hi + 1e-9)
        if k.sigma <= k.rho_prime:
            assert k.kbar == 1.0
        else:
            assert np.max(np.abs(k.u - 0.5 * (lo + hi))) == pytest.approx(k.rho, rel=1e-9) or k.kbar < 1
    infeasible = kbar_scaling([61.0, 30.0], [1.0, 1.0], [0.0, 0.0], [0.5, 0.5], [60.0, 60.0])
    assert not infeasible.feasible and infeasible.kbar == 0.0


def test_symbolic_forms_equal_the_numeric_functions() -> None:
    import sympy as sp

    from idapbc.bounds import kbar_expressions, optimal_ju_expressions

    m = 3
    ys, bs, ua = sp.symbols("y1:4", real=True), sp.symbols("b1:4", real=True), sp.symbols("a1:4", real=True)
    opt = optimal_ju_expressions(ys, bs)
    f_opt = sp.lambdify([*ys, *bs], [opt["sigma"], *opt["u_J"]], modules="math")
    kb = kbar_expressions(ua, bs, ys, [0.5] * m, [60.0] * m)
    f_kb = sp.lambdify([*ua, *bs, *ys], [kb["kbar"], kb["sigma"], *kb["u"]], modules="math")
    rng = np.random.default_rng(5)
    for k in range(500):
        y = rng.normal(size=m) * (k % 5 != 0)
        if k % 7 == 0:
            y[rng.integers(m)] = 0.0
        b = rng.normal(0, 100, m)
        r = optimal_ju(y, b)
        vals = f_opt(*y, *b)
        assert vals[0] == pytest.approx(r.sigma, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(vals[1:], r.u_J, rtol=1e-9, atol=1e-9)
        a = rng.uniform(5, 55, m)
        ref = kbar_scaling(a, b, y, [0.5] * m, [60.0] * m)
        got = f_kb(*a, *b, *y)
        assert got[0] == pytest.approx(ref.kbar, rel=1e-12, abs=1e-15) and got[1] == pytest.approx(ref.sigma, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(got[2:], ref.u, rtol=1e-9, atol=1e-9)
