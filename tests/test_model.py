import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from idapbc.errors import ModelError
from idapbc.model import CableRobot, MechanicalModel, equilibrium_tools, left_annihilator

x, y, th = sp.symbols("x y theta", real=True)
a, b, m, g = sp.symbols("a b m g", real=True, positive=True)


def test_planar_jacobian_is_corrected_3_8(planar):
    """G = -(dl/dq)^T with the theta column multiplied by a (REFERENCE.md)."""
    l1 = sp.sqrt((x - a * sp.cos(th)) ** 2 + (y - a * sp.sin(th)) ** 2)
    l2 = sp.sqrt((x - b + a * sp.cos(th)) ** 2 + (y + a * sp.sin(th)) ** 2)
    Ja = sp.Matrix([
        [(x - a * sp.cos(th)) / l1, (y - a * sp.sin(th)) / l1, a * (sp.sin(th) * (x - a * sp.cos(th)) - sp.cos(th) * (y - a * sp.sin(th))) / l1],
        [(x - b + a * sp.cos(th)) / l2, (y + a * sp.sin(th)) / l2, a * (sp.cos(th) * (y + a * sp.sin(th)) - sp.sin(th) * (x - b + a * sp.cos(th))) / l2],
    ])
    sub = {s: sp.Symbol(s.name, real=True, positive=True) for s in ()}
    diff = (planar.G + Ja.T).subs(sub)
    f = sp.lambdify([x, y, th, a, b], diff)
    rng = np.random.default_rng(0)
    for _ in range(10):
        vals = [rng.uniform(1, 7), rng.uniform(-5, -1), rng.uniform(-1, 1), 0.5, 8.0]
        assert np.max(np.abs(np.array(f(*vals), dtype=float))) < 1e-12
    # the printed (3.8) theta column (without the factor a) is wrong:
    wrong = -(sp.cos(th) * (y - a * sp.sin(th)) - sp.sin(th) * (x - a * sp.cos(th))) / l1
    fw = sp.lambdify([x, y, th, a], wrong + planar.G[2, 0])
    assert abs(fw(3.0, -2.0, 0.3, 0.5)) > 1e-3


def test_G_perp_annihilates_G_symbolically(planar):
    assert (planar.G_perp * planar.G).applyfunc(sp.expand) == sp.zeros(1, 2)


def test_G_perp_equals_corrected_3_13(planar):
    """Corrected (3.13): G_perp = [a G1, a G2, G3] (REFERENCE.md), up to a nonzero factor."""
    S, C = sp.sin(th), sp.cos(th)
    G1 = 2 * C * y**2 - 2 * S * x * y + b * y * S - a * b * S**2
    G2 = -2 * x * y * C + b * y * C + a * b * S * C + 2 * x**2 * S - 2 * b * x * S
    G3 = 2 * a * x * S - 2 * a * y * C + b * y - a * b * S
    ref = sp.Matrix([[a * G1, a * G2, G3]])
    ours = planar.G_perp
    # proportional: all 2x2 minors of [ours; ref] vanish, and here the factor is exactly 1
    assert sp.expand(ours - ref) == sp.zeros(1, 3)


def test_equilibrium_manifold_is_3_14(planar):
    S, C = sp.sin(th), sp.cos(th)
    manifold = -2 * x * y * C + b * y * C + a * b * S * C + 2 * x**2 * S - 2 * b * x * S
    cond = planar.equilibrium_condition[0]
    assert sp.expand(cond - a * m * g * manifold) == 0


def test_chi_psi_are_functions_of_lengths(planar):
    l1, l2 = planar.invariants["lengths"]
    chi, psi = planar.invariants["chi_psi"]
    assert sp.expand(chi - ((l2**2 - l1**2) / 2 - b**2 / 2)) == 0 or sp.simplify(chi - ((l2**2 - l1**2) / 2 - b**2 / 2)) == 0
    assert sp.simplify(psi - ((l1**2 + l2**2) / 2 - a**2 - b**2 / 2)) == 0


def test_equilibrium_completion_and_rejection(planar):
    tools = equilibrium_tools(planar)
    q = tools.complete([4.0, -2.0, None])
    assert abs(q[2]) < 1e-9  # x = b/2 -> theta = 0 (Sec. 3.1.3)
    q = tools.complete([3.0, -3.5, None])
    assert tools.residual(q) < 1e-9
    assert np.all(tools.static_inputs(q) > 0)
    with pytest.raises(Exception, match="not an equilibrium.*nearest equilibrium"):
        tools.check([3.0, -3.5, 0.3])


def _model(**over):
    q1, q2, k = sp.symbols("q1 q2 k", real=True)
    kw = dict(name="toy", coordinates=(q1, q2), M=sp.diag(1, 2), V=k * q2**2, G=sp.Matrix([[1], [0]]), parameters={"k": 1.0})
    kw.update(over)
    return MechanicalModel(**kw), (q1, q2)


def test_model_reports_every_problem_at_once():
    q1, q2, z = sp.symbols("q1 q2 z", real=True)
    with pytest.raises(ModelError) as err:
        _model(M=sp.Matrix([[1, q1], [0, 1]]), G=sp.Matrix([[1], [0], [0]]), V=z * q1)
    text = str(err.value)
    assert "M is not symmetric" in text
    assert "G has 3 rows, expected 2" in text
    assert "['z']" in text and "declare them as parameters" in text


@pytest.mark.parametrize(
    ("over", "message"),
    [
        ({"M": sp.Matrix([[1, 0, 0], [0, 1, 0]])}, "M has shape 2x3, expected 2x2"),
        ({"M": sp.diag(1, -1)}, "M is not positive definite"),
        ({"G": sp.Matrix([[0], [0]])}, "full column rank"),
        ({"parameters": {"k": float("nan")}}, "not finite"),
        ({"parameters": {"k": "heavy"}}, "is not a number"),
    ],
)
def test_model_bad_inputs(over, message):
    with pytest.raises(ModelError, match=message):
        _model(**over)


def test_with_params_rejects_unknown_names(planar):
    assert planar.with_params(m=3.0).params["m"] == 3.0
    with pytest.raises(ModelError, match="no parameter"):
        planar.with_params(mass=3.0)


@given(st.integers(2, 5), st.data())
def test_left_annihilator_any_n_m(n, data):
    m_inputs = data.draw(st.integers(1, n - 1))
    rng = np.random.default_rng(n * 10 + m_inputs)
    q = sp.symbols(f"q1:{n + 1}", real=True)
    G = sp.Matrix(n, m_inputs, lambda i, j: int(rng.integers(-2, 3)) + int(rng.integers(0, 2)) * q[(i + j) % n])
    Gp = left_annihilator(G)
    assert Gp.shape == (n - m_inputs, n)
    assert (Gp * G).applyfunc(sp.expand) == sp.zeros(n - m_inputs, m_inputs)
    f = sp.lambdify(q, Gp)
    vals = rng.uniform(-1, 1, n)
    assert np.linalg.matrix_rank(np.array(f(*vals), dtype=float)) == n - m_inputs


def test_cable_robot_bad_geometry():
    with pytest.raises(ModelError) as err:
        CableRobot(kind="planar-rigid", anchors=[(0, 0), (0, 0, 1)], attachments=[(0, 0)], mass=-1, inertia=0.1)
    text = str(err.value)
    assert "anchor has 3 coordinates, expected 2" in text
    assert "attachment points" in text
    with pytest.raises(ModelError, match="mass must be positive"):
        CableRobot(kind="planar-point", anchors=[(0, 0), (1, 0)], attachments=None, mass=-1)
    with pytest.raises(ModelError, match="identical"):
        CableRobot(kind="planar-point", anchors=[(0, 0), (0, 0)], attachments=None, mass=1)
    with pytest.raises(ModelError, match="unknown robot kind"):
        CableRobot(kind="planar", anchors=[(0, 0)], attachments=None, mass=1)


def test_open_loop_vector_field_2_18():
    q1, q2, c, k = sp.symbols("q1 q2 c k", real=True)
    model = MechanicalModel("pendulum-cart", (q1, q2), sp.Matrix([[2, sp.cos(q2)], [sp.cos(q2), 1]]), k * (1 - sp.cos(q2)),
                            sp.Matrix([[1], [0]]), R=sp.diag(c, 0), parameters={"k": 9.81, "c": 0.1}, domain=[(-1, 1), (-1, 1)])
    u = sp.Symbol("u", real=True)
    f = model.vector_field([u])
    p = sp.Matrix(model.momenta)
    Minv = sp.Matrix(model.M).inv()
    qdot = Minv * p
    H = (p.T * Minv * p)[0, 0] / 2 + model.V
    pdot = -sp.Matrix([sp.diff(H, s) for s in (q1, q2)]) - sp.diag(c, 0) * qdot + sp.Matrix([u, 0])
    assert sp.simplify(f - sp.Matrix.vstack(qdot, pdot)) == sp.zeros(4, 1)
    assert model.underactuation == 1
    assert model.has_damping
