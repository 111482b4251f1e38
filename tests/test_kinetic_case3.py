"""Sec. 4.3 case 3 of (4.38): M depends on an actuated coordinate and f != 0, the PDE solved by idapbc.pde.

The system is built so that case 3 occurs (the thesis has no example): q1 unactuated, q2 actuated,
``M = diag(1, 1/(2 + q1 + q2))`` (``M^-1`` is linear), ``G = e2``.  With ``Md^-1 = [[a(q), b], [b, a1]]``
(4.30), the algebraic equations (4.37) give ``f = b^2/a1^2`` and (4.38) is
``a1 m22 dz/dq1 - b dz/dq2 = m22 b^2/a1^2`` for ``z = ln(det Md^-1)/a1``, solved by ``z = b^2 q1/a1^3``;
so ``a = (exp(b^2 q1/a1^2) + b^2)/a1``.
"""

from dataclasses import replace

import numpy as np
import sympy as sp

from idapbc.control import IDAPBCController
from idapbc.design import Design, certify, kinetic_procedure, pde_potential_design
from idapbc.expr import prove_zero
from idapbc.model import MechanicalModel
from idapbc.numeric import compile_design
from idapbc.pde import solve_potential_pde
from idapbc.sim import SimOptions, linearize_closed_loop, simulate

q1, q2 = sp.symbols("q1 q2", real=True)
k = sp.Symbol("k", real=True)


def _model(spring: bool) -> MechanicalModel:
    V = k * (1 - sp.cos(q1)) + ((q1 - q2) ** 2 / 2 if spring else 0)
    return MechanicalModel("case3-slider" + ("-spring" if spring else ""), (q1, q2), sp.diag(1, 1 / (2 + q1 + q2)), V,
                           sp.Matrix([[0], [1]]), parameters={"k": 1.0}, domain=((-0.5, 0.5), (-0.5, 0.5)))


def test_case3_kinetic_solution_closed_form_and_certified():
    m = _model(spring=False)
    res = kinetic_procedure(m, [0.0, 0.0], a=[2], b=[1])
    assert res.case == 3 and "case 3" in res.route and "solve_linear" in res.route
    a1, b = 2, 1
    assert sp.simplify(res.a - (sp.exp(sp.Rational(b**2, a1**2) * q1) + b**2) / a1) == 0
    d = Design(m, [0, 0], res.Md, 0, J2=res.J2)
    assert prove_zero(d.kinetic_residual(), budget=20).proved
    assert any(e != 0 for e in res.J2)
    # without a spring q1 is coupled to the input only through p2^2: its swing is uncontrollable at first order
    sol = solve_potential_pde(m, res.Md)
    design = replace(pde_potential_design(m, [0.0, 0.0], Md=res.Md, solution=sol, shape="quadratic"), J2=res.J2)
    assert certify(design).ok
    lin = linearize_closed_loop(IDAPBCController(compile_design(design)))
    assert np.allclose(np.sort(lin.uncontrollable.imag), [-1.0, 1.0]) and not lin.hurwitz  # q1'' = -k q1, k = 1


def test_case3_full_design_certified_and_stable():
    """With a spring between q1 and q2 the loop is linearly controllable: Vd from (2.17) by idapbc.pde, certified."""
    m = _model(spring=True)
    res = kinetic_procedure(m, [0.0, 0.0], a=[2], b=[1])
    assert res.case == 3
    sol = solve_potential_pde(m, res.Md)
    assert sp.simplify(sol.integrals[0] - (q1 + q2) * sp.exp(q1 / 2)) == 0  # first integral of the field of (2.17)
    design = replace(pde_potential_design(m, [0.0, 0.0], Md=res.Md, solution=sol, shape="quadratic", Kv=0.5), J2=res.J2)
    cert = certify(design)
    assert cert.ok and cert["kinetic_matching (2.16)"].method.startswith("symbolic")
    ctrl = IDAPBCController(compile_design(design))
    lin = linearize_closed_loop(ctrl)
    assert lin.hurwitz and lin.uncontrollable.size == 0 and lin.slowest.real < -0.1
    traj = simulate(ctrl, np.r_[[0.3, -0.2], [0.0, 0.0]], 20.0, options=SimOptions(backend="scipy"))
    excess = traj.Hd - ctrl.Hd(np.zeros(2), np.zeros(2))  # Hd - Hd(q*, 0) >= 0 near q*
    assert traj.metrics["Hd_max_increase"] < 1e-9 and 0 <= excess[-1] < 0.2 * excess[0]
