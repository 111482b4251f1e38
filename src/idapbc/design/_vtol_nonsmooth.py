"""The VTOL design of Sec. 7.1.4 ("non-smooth Vd"): constant Md, ln cosh of the first integrals.

With ``kappa = 20``, ``kappa' = 0.1`` (``Md = [[kappa eps^2, 0, eps], [0, 1, 0], [eps, 0, kappa']]``):

    z1 = eps (y - y*) + ln(eps cos th - kappa' eps)
    z2 = (x - x*)/(kappa eps) - th - c1 atanh(c2 tan(th/2)),   c1 = 2 (kappa kappa' - 1)/(kappa sqrt(1 - kappa'^2)),
                                                             c2 = sqrt((1 + kappa')/(1 - kappa'))
    T  = tanh(ln((1 - kappa') eps))                          (= tanh z1 at q*)
    Vd = k1 ln cosh z1 + k2 ln cosh z2 - k1 eps T (y - y*) - (g + k1 eps T)/eps ln(eps cos th - kappa' eps) - rho

(CHAPTERS-5-7 section 3.5: the printed 0.1, 1.1055 are c1 = 1/(3 sqrt 11), c2 = sqrt(11/9) rounded; with them
exact, (2.17) holds.)  ``rho`` makes ``Vd(q*) = 0`` here (the thesis sets ``Vd(t0) = 0``; a constant).  The
``ln`` and ``atanh`` confine theta to ``cos th > kappa'`` and ``|tan(th/2)| < 1/c2``: the gradient is unbounded
there, which is what Remark 6 is about.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import sympy as sp

from idapbc.design._benchmarks import _finish, register_designer, vtol_md
from idapbc.design._design import Design
from idapbc.model import MechanicalModel

__all__ = ["vtol_nonsmooth_design"]


@register_designer("vtol", "nonsmooth", description="Sec. 7.1.4: constant Md, ln cosh Vd of the first integrals (Remark 6, k1 = 4, k2 = 5)")
def vtol_nonsmooth_design(model: MechanicalModel, target: Sequence[float] = (0.0, 0.0, 0.0), gains: Mapping[str, Any] | None = None,
                          Kv: Any = 1.0) -> Design:
    """The Sec. 7.1.4 VTOL design (see the module docstring); gains ``kappa, kappa_p, k1, k2``."""
    g_, eps, g, kap, kp_, Md = vtol_md(model, target, gains, {"k1": 4.0, "k2": 5.0}, "vtol nonsmooth design")
    x, y, th = model.coordinates
    xs, ys = sp.nsimplify(target[0]), sp.nsimplify(target[1])
    c1 = 2 * (kap * kp_ - 1) / (kap * sp.sqrt(1 - kp_**2))
    c2 = sp.sqrt((1 + kp_) / (1 - kp_))
    z1 = eps * (y - ys) + sp.log(eps * sp.cos(th) - kp_ * eps)
    z2 = (x - xs) / (kap * eps) - th - c1 * sp.atanh(c2 * sp.tan(th / 2))
    T = sp.tanh(sp.log((1 - kp_) * eps))
    k1, k2 = g_["k1"], g_["k2"]
    Vd0 = (k1 * sp.log(sp.cosh(z1)) + k2 * sp.log(sp.cosh(z2)) - k1 * eps * T * (y - ys)
           - (g + k1 * eps * T) / eps * sp.log(eps * sp.cos(th) - kp_ * eps))
    rho = Vd0.subs({x: xs, y: ys, th: 0})
    return _finish(model, target, Md, Vd0 - rho, None, Kv, "vtol (Sec. 7.1.4, ln cosh)",
                   ["M = I: constant Md solves (2.16) with J2 = 0 (case 2)",
                    f"c1 = {sp.nsimplify(c1)}, c2 = {sp.nsimplify(c2)} exact (printed 0.1, 1.1055)",
                    "rho makes Vd(q*) = 0"], {k: float(v) for k, v in g_.items()})
