"""Systems a user brings (issue 28): Furuta pendulum, an acrobot with other link data, a 2-link arm with a passive
elbow.  Reference dynamics are derived here, independently of idapbc, with sympy.physics.mechanics (Lagrange's
method from positions of the bodies); idapbc's [system] model must equal them.  Then: catalog designs are chosen
by structure, never by name; the certified quadrature's bound is a true bound; the kinetic method without Vd
gives a design or the exact reason."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

from idapbc.errors import DesignError, ScenarioError
from idapbc.model import load_model_file
from idapbc.pde import certified_antiderivative

FURUTA = """
[system]
name = "furuta"
coordinates = ["th", "al"]
parameters = { J = 0.05, m = 0.2, L = 0.3, l = 0.15, Jp = 0.002, g = 9.81 }
M = [["J + m*L**2 + m*l**2*sin(al)**2", "m*L*l*cos(al)"], ["m*L*l*cos(al)", "Jp + m*l**2"]]
V = "m*g*l*cos(al)"
G = [["1"], ["0"]]
domain = [[-3.14, 3.14], [-0.6, 0.6]]
"""

DOUBLE = """
[system]
name = "{name}"
coordinates = ["q1", "q2"]
parameters = {{ m1 = {m1}, m2 = {m2}, l1 = {l1}, lc1 = {lc1}, lc2 = {lc2}, I1 = {I1}, I2 = {I2}, g = 9.81 }}
M = [["I1 + I2 + m1*lc1**2 + m2*(l1**2 + lc2**2 + 2*l1*lc2*cos(q2))", "I2 + m2*(lc2**2 + l1*lc2*cos(q2))"], ["I2 + m2*(lc2**2 + l1*lc2*cos(q2))", "I2 + m2*lc2**2"]]
V = "(m1*lc1 + m2*l1)*g*cos(q1) + m2*lc2*g*cos(q1 + q2)"
G = [["{g1}"], ["{g2}"]]
domain = [[-0.5, 0.5], [-1.0, 1.0]]
"""
ACROBOT = DOUBLE.format(name="acrobot", m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=0.083, I2=0.33, g1=0, g2=1)
ARM = DOUBLE.format(name="passive-elbow-arm", m1=1.0, m2=0.5, l1=0.4, lc1=0.2, lc2=0.25, I1=0.02, I2=0.01, g1=1, g2=0)


def _write(tmp_path, text, name):
    f = tmp_path / name
    f.write_text(text)
    return load_model_file(f)


def _lagrange(T, V, q, qd):
    """M (the Hessian of T in q') and V from Lagrange's method of sympy.physics.mechanics."""
    L = T - V
    lm = me.LagrangesMethod(L, q)
    lm.form_lagranges_equations()
    M = lm.mass_matrix.applyfunc(sp.simplify)
    return M, V


def _furuta_reference():
    th, al = me.dynamicsymbols("th al")
    J, m, L, l, Jp, g = sp.symbols("J m L l Jp g")
    N = me.ReferenceFrame("N")
    # arm tip at L (cos th, sin th, 0); the pendulum swings in the plane normal to the arm, al from upright
    tip = L * (sp.cos(th) * N.x + sp.sin(th) * N.y)
    com = tip + l * sp.sin(al) * (-sp.sin(th) * N.x + sp.cos(th) * N.y) + l * sp.cos(al) * N.z
    v = com.diff(me.dynamicsymbols._t, N)
    T = J * th.diff() ** 2 / 2 + m * v.dot(v) / 2 + Jp * al.diff() ** 2 / 2
    return _lagrange(T, m * g * l * sp.cos(al), [th, al], None), (th, al)


def _double_reference():
    q1, q2 = me.dynamicsymbols("q1 q2")
    m1, m2, l1, lc1, lc2, I1, I2, g = sp.symbols("m1 m2 l1 lc1 lc2 I1 I2 g")
    N = me.ReferenceFrame("N")
    # angles from the upward vertical, q2 relative to link 1; y up
    e1 = sp.sin(q1) * N.x + sp.cos(q1) * N.y
    e2 = sp.sin(q1 + q2) * N.x + sp.cos(q1 + q2) * N.y
    c1, c2 = lc1 * e1, l1 * e1 + lc2 * e2
    t = me.dynamicsymbols._t
    v1, v2 = c1.diff(t, N), c2.diff(t, N)
    T = (m1 * v1.dot(v1) + m2 * v2.dot(v2) + I1 * q1.diff() ** 2 + I2 * (q1.diff() + q2.diff()) ** 2) / 2
    V = m1 * g * c1.dot(N.y) + m2 * g * c2.dot(N.y)
    return _lagrange(T, V, [q1, q2], None), (q1, q2)


def _same(model, M_ref, V_ref, dyn):
    ren = {d: c for d, c in zip(dyn, model.coordinates, strict=True)}
    by_name = {s.name: s for s in model.parameters}
    ren.update({s: by_name[s.name] for s in (M_ref.free_symbols | V_ref.free_symbols) if s.name in by_name})
    M_ref = M_ref.subs(ren)
    V_ref = sp.sympify(V_ref).subs(ren)
    assert all(sp.simplify(e) == 0 for e in sp.Matrix(model.M) - M_ref)
    assert sp.simplify(model.V - V_ref) == 0


def test_furuta_model_equals_the_lagrangian(tmp_path):
    (M, V), dyn = _furuta_reference()
    _same(_write(tmp_path, FURUTA, "furuta.toml"), M, V, dyn)


@pytest.mark.parametrize("text", [ACROBOT, ARM])
def test_double_link_models_equal_the_lagrangian(tmp_path, text):
    (M, V), dyn = _double_reference()
    _same(_write(tmp_path, text, "sys.toml"), M, V, dyn)


def test_catalog_design_is_chosen_by_structure_not_by_name(tmp_path):
    """A [system] file named 'acrobot' with its own M (physical link data) gets no catalog design."""
    from idapbc.model import get_model
    from idapbc.scenarios._design_target import _default_design
    from idapbc.scenarios._mech import catalog_match

    user = _write(tmp_path, ACROBOT, "acrobot.toml")
    assert user.name == "acrobot"
    assert catalog_match(user) is None
    assert _default_design(user) == {"method": "kinetic"}
    assert catalog_match(get_model("acrobot")) == "acrobot"  # the catalog model itself still matches


def test_explicit_catalog_method_needs_the_structure_or_the_name(tmp_path):
    from idapbc.scenarios import build_design

    user = _write(tmp_path, ACROBOT, "acrobot.toml")
    with pytest.raises(ScenarioError, match="structure .* of no catalog model"):
        build_design(user, {"method": "catalog"}, "test")
    with pytest.raises(ScenarioError, match="is not one of"):
        build_design(user, {"method": "catalog:no-such-model"}, "test")


def test_certified_quadrature_bound_is_a_true_bound():
    s = sp.Symbol("s")
    h = 1 / (sp.Rational(3, 2) + sp.cos(s))
    q = certified_antiderivative(h, s, -0.8, 0.8, 0.1)
    assert sp.simplify(q.poly.subs(s, sp.Rational(0.1))) == 0  # the anchor is the exact value of the float 0.1
    exact = sp.integrate(h, (s, sp.Rational(0.1), s))
    f, g = sp.lambdify(s, sp.diff(q.poly, s) - h), sp.lambdify(s, q.poly - exact)
    xs = np.linspace(-0.8, 0.8, 401)
    assert np.max(np.abs(f(xs))) <= q.error
    assert q.error < 1e-7
    assert np.max(np.abs(g(xs))) <= q.error * 1.6 + 1e-12  # |P - F| <= eps |s - s*|


def test_choosing_b_names_every_value_tried(tmp_path):
    """Furuta, a1 = 1: (4.26) fails for b1 in {0, +-1, +-2, +-5, 10} and holds first for b1 = -10; the kinetic
    procedure's own (4.26) value agrees in sign at both."""
    from idapbc.design._family import _choose_b, exact_model

    model = exact_model(_write(tmp_path, FURUTA, "furuta.toml"))
    assert _choose_b(model, [0.0, 0.0], [1]) == [-10.0]
    from idapbc.design import kinetic_procedure

    with pytest.raises(DesignError, match=r"Proposition 1 \(4.26\) fails"):
        kinetic_procedure(model, [0.0, 0.0], a=[1], b=[-5], closed_form=False, numeric_interval=(-0.5, 0.5))


def test_acrobot_other_data_gets_a_region_certified_design(tmp_path):
    """The acrobot with other link data: constant Md (Sec. 4.3 case 2), Vd from (2.17) by characteristics with
    certified numeric quadratures; the certificate is region-certified (not proved), with its region and bound."""
    from idapbc.design import certify
    from idapbc.scenarios import build_design

    model = _write(tmp_path, ACROBOT, "my-acrobot.toml")
    d = build_design(model, {"method": "kinetic", "target": [0.0, 0.0], "region": [[-0.3, 0.3], [-0.5, 0.5]],
                             "quadrature": "numeric"}, "test")
    cert = certify(d, raise_on_failure=False)
    assert cert.ok and cert.status == "region-certified", cert.summary()
    pot = cert["potential_matching (2.17)"]
    assert pot.status == "region-certified" and 0 < pot.residual < 1e-4
    assert "q1 in [-0.3, 0.3] x q2 in [-0.5, 0.5]" in pot.method
    assert cert["grad_Vd_zero_at_target"].status == "proved"
    assert cert["hess_Vd_positive_definite"].status == "proved"
