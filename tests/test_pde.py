"""The first-order PDE solver (Sec. 4.1, Corollary 1) on PDEs the thesis never solved."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from idapbc.pde import (
    NoSolutionError,
    PDEError,
    default_basis,
    first_integrals,
    integrability,
    pfaffian_integral,
    solve_linear,
    solve_pde,
)

x, y, z = sp.symbols("x y z", real=True)
V3 = [x, y, z]


def _rank(funcs, variables, seed=0):
    """Numeric rank of the Jacobian of ``funcs`` at a few seeded points."""
    J = sp.lambdify(variables, sp.Matrix(funcs).jacobian(sp.Matrix(variables)), modules="numpy")
    rng = np.random.default_rng(seed)
    ranks = []
    for _ in range(4):
        A = np.asarray(J(*rng.uniform(0.3, 1.7, len(variables))), dtype=float)
        sv = np.linalg.svd(A, compute_uv=False)
        ranks.append(int(np.sum(sv > 1e-8 * max(1.0, sv[0]))))
    return max(ranks)


def _cross_field(f1, f2):
    g1 = sp.Matrix([sp.diff(f1, v) for v in V3])
    g2 = sp.Matrix([sp.diff(f2, v) for v in V3])
    return [sp.expand(e) for e in g1.cross(g2)]


def _assert_recovers(found, known):
    assert len(found) == len(known)
    assert _rank(found, V3) == len(known)  # functionally independent
    for f in found:  # every returned one is a function of the known ones
        assert _rank([*known, f], V3) == len(known)
        res = sum(P * sp.diff(f, v) for P, v in zip(FIELD[0], V3, strict=True))
        assert sp.simplify(res) == 0


FIELD: list = [None]


@pytest.mark.parametrize(
    ("f1", "f2"),
    [
        (x * y + z, x**2 - y),
        (x * sp.cos(z) + y * sp.sin(z), x**2 + y**2),
        (x + y * z, sp.sin(x) * y + z**2),
    ],
)
def test_first_integrals_built_from_known_ones(f1, f2):
    """P = grad f1 x grad f2 has f1, f2 as first integrals: both are recovered (up to functions of them)."""
    field = _cross_field(f1, f2)
    FIELD[0] = field
    found = first_integrals(field, V3)
    _assert_recovers(found, [f1, f2])


@given(st.lists(st.integers(-3, 3), min_size=6, max_size=6))
def test_first_integrals_of_generated_quadratic_pairs(c):
    """Hypothesis: f1 linear, f2 quadratic with random coefficients; both recovered, all certified."""
    f1 = c[0] * x + c[1] * y + z
    f2 = c[2] * x**2 + c[3] * y * z + c[4] * x + c[5] * z**2 + y
    if _rank([f1, f2], V3) < 2:
        return
    field = _cross_field(f1, f2)
    FIELD[0] = field
    _assert_recovers(first_integrals(field, V3), [f1, f2])


@given(st.lists(st.integers(-4, 4), min_size=3, max_size=3).filter(lambda a: any(a)))
def test_constant_fields_have_linear_first_integrals(a):
    """A constant field has n - 1 independent linear first integrals."""
    sol = solve_pde([a], None, V3)
    assert sol.complete and len(sol.integrals) == 2
    for f in sol.integrals:
        assert sp.expand(sum(ai * sp.diff(f, v) for ai, v in zip(a, V3, strict=True))) == 0


@given(st.lists(st.integers(-3, 3), min_size=3, max_size=3).filter(lambda a: any(a)))
def test_rotation_fields_keep_the_squared_norm(w):
    """The linear field P = w x X (a rotation) has |X|^2 and w . X as first integrals."""
    X = sp.Matrix(V3)
    field = list(sp.Matrix(w).cross(X))
    found = first_integrals(field, V3)
    assert len(found) == 2
    known = [x**2 + y**2 + z**2, w[0] * x + w[1] * y + w[2] * z]
    assert _rank([*known, *found], V3) == 2


def test_particular_solution_and_general_solution():
    """Corollary 1: z = z_p + phi(first integrals)."""
    sol = solve_pde([0, -z, y], -z, V3)
    assert sol.particular is not None and sol.particular.expr == y
    assert sol.particular.route == "corollary1"
    general = sol.general()
    res = -z * sp.diff(general, y) + y * sp.diff(general, z) + z
    assert sp.simplify(res.doit()) == 0


def test_particular_solution_by_ansatz():
    zp, ints = solve_linear([-y, x], x * y, [x, y])
    assert sp.expand(-y * sp.diff(zp, x) + x * sp.diff(zp, y) - x * y) == 0
    assert ints == [x**2 + y**2]


def test_pfaffian_route_finds_exponential_integrals():
    """P = (1, y, z): y e^-x and z e^-x are not polynomial; the Pfaffian route (4.4) finds them."""
    sol = solve_pde([1, y, z], None, V3, routes=("ansatz",))
    assert sol.integrals == [] and not sol.complete  # none in the polynomial span
    sol = solve_pde([1, y, z], None, V3)
    assert sol.complete
    assert {c.route for c in sol.first_integrals} <= {"pfaffian", "sympy"}
    assert _rank([*sol.integrals, y * sp.exp(-x), z * sp.exp(-x)], V3) == 2


def test_no_solution_in_the_basis_is_reported():
    """-y z_x + x z_y = 1 has the angle as solution: not in any polynomial basis, and not returned."""
    with pytest.raises(NoSolutionError, match="no particular solution in the span"):
        solve_linear([1, y**2 + x], y, [x, y])
    sol = solve_pde([-y, x], 1, [x, y])
    assert sol.particular is None and "basis" in sol.reason
    assert sol.integrals == [x**2 + y**2]  # the homogeneous part is still reported


def test_incompatible_system_is_proved_unsolvable():
    """z_x = 0 and z_y = x: the commutator condition fails, so no solution exists at all."""
    sol = solve_pde([[1, 0, 0], [0, 1, 0]], [0, x], V3)
    assert sol.particular is None
    assert "no solution exists" in sol.reason


def test_pfaffian_integral_reproduces_4_9():
    """The five-stage procedure on the thesis's (4.9) (times 4a) gives U - 2ab cos(theta)."""
    a, b, t = sp.symbols("a b theta", real=True)
    X = [4 * a * sp.cos(t) - 2 * b, 4 * a * sp.sin(t), -4 * a * sp.sin(t) * x + 4 * a * sp.cos(t) * y + 2 * a * b * sp.sin(t)]
    assert integrability(X, [x, y, t]).proved
    res = pfaffian_integral(X, [x, y, t])
    chi = (2 * a * sp.cos(t) - b) * x + 2 * a * sp.sin(t) * y - a * b * sp.cos(t)
    assert sp.simplify(res.integral - 2 * chi) == 0


def test_non_integrable_pfaffian_form_is_rejected():
    X = [y, 0, 1]
    assert not integrability(X, V3).proved
    with pytest.raises(PDEError, match=r"\(4.4\)"):
        pfaffian_integral(X, V3)


def test_malformed_pde_errors_list_every_problem():
    with pytest.raises(PDEError) as err:
        solve_pde([[1, 2]], [1, 2], V3)
    text = str(err.value)
    assert "2 columns, expected 3" in text and "rhs has 2 entries" in text


def test_default_basis_has_trig_factors_of_trig_variables_only():
    basis = default_basis([sp.sin(z) * x], V3, degree=1)
    assert sp.sin(z) in basis and sp.cos(z) * x in basis
    assert not any(b.has(sp.sin(x)) or b.has(sp.cos(y)) for b in basis)
    assert sp.Integer(1) not in basis


def test_quasilinear_characteristics():
    """u u_x + u_t = 0: u and x - t u are first integrals of (4.1); the solution is Phi(u, x - t u) = 0."""
    from idapbc.pde import solve_quasilinear

    t, u = sp.symbols("t u", real=True)
    sol = solve_quasilinear([u, 1], 0, [x, t], u)
    assert sol.complete
    assert _rank([u, x - t * u, *sol.integrals], [x, t, u]) == 2
    # z_x + z_y = z: x - y and z e^-x (not polynomial: found by the Pfaffian/SymPy routes)
    sol = solve_quasilinear([1, 1], z, [x, y], z)
    assert sol.complete
    assert _rank([x - y, z * sp.exp(-x), *sol.integrals], V3) == 2


def test_no_first_integral_found_is_an_error():
    """A Riccati characteristic (dy/dx = x + y^2): nothing certified is found, and first_integrals says so."""
    with pytest.raises(NoSolutionError, match="no certified first integral"):
        first_integrals([1, y**2 + x], [x, y])
    sol = solve_pde([1, y**2 + x], None, [x, y])
    assert sol.first_integrals == () and not sol.complete


@given(st.lists(st.integers(-3, 3), min_size=4, max_size=4))
def test_particular_solutions_of_generated_right_hand_sides(c):
    """R = P . grad z0 for a random z0: solve_linear returns a certified z_p with P . grad z_p = R."""
    f1, f2 = x * y + z, x**2 - y
    field = _cross_field(f1, f2)
    z0 = c[0] * x**2 + c[1] * y * z + c[2] * z + c[3] * x * y
    rhs = sp.expand(sum(P * sp.diff(z0, v) for P, v in zip(field, V3, strict=True)))
    if rhs == 0:
        return
    zp, ints = solve_linear(field, rhs, V3)
    assert sp.expand(sum(P * sp.diff(zp, v) for P, v in zip(field, V3, strict=True)) - rhs) == 0
    assert len(ints) == 2
