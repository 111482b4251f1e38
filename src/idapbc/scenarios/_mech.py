"""Scenario design methods for mechanical benchmarks: ``catalog`` and ``kinetic``.

* ``method = "catalog"``: the registered certified design of the catalog model
  whose structure (coordinates, parameter names, M, V, G) the model has
  (:func:`catalog_match`; never chosen by the model's or file's name), or
  ``method = "catalog:NAME"`` for NAME's designer explicitly;
  (:func:`idapbc.design.benchmark_design`), ``variant`` selects among several,
  ``gains`` are the designer's named gains.
* ``method = "kinetic"``: Md and J2 from the procedure of Sec. 4.3 with the
  constants ``a``, ``b`` of (4.30) (``lam`` of (4.40), ``a_const`` for case 2),
  and a user ``Vd`` formula (parsed by the whitelist parser), certified like
  every design.  Without ``Vd``, Md comes first and Vd is picked from the general
  solution of (2.17) (:func:`idapbc.design.kinetic_family_design`: two coordinates,
  underactuation one); quadratures without a closed form are certified polynomials
  on ``region`` and the certificate is region-certified.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any

import sympy as sp

from idapbc.design import Design, benchmark_design, benchmark_variants, damping_J2, kinetic_family_design, kinetic_procedure
from idapbc.errors import DesignError, ScenarioError
from idapbc.expr import BudgetExceeded, parse_expression, time_limit
from idapbc.model import MechanicalModel, get_model, list_models
from idapbc.scenarios._config import register_keys
from idapbc.scenarios._designs import register_design_method

__all__: list[str] = []

register_keys("design", {"variant": "str", "a": "vector", "b": "vector", "lam": "number", "a_const": "number", "Vd": "str",
                          "region": "matrix", "quadrature": "str"})


def catalog_match(model: MechanicalModel) -> str | None:
    """The catalog model with a registered design whose structure ``model`` has: the same coordinate and parameter
    names and the same M, V, G as expressions (parameter values may differ), or None.  The name never decides."""
    for name in list_models():
        if not benchmark_variants(name):
            continue
        cat = get_model(name)
        if not isinstance(cat, MechanicalModel) or [c.name for c in cat.coordinates] != [c.name for c in model.coordinates]:
            continue
        if sorted(s.name for s in cat.parameters) != sorted(s.name for s in model.parameters):
            continue
        ren = {s: next(u for u in (*model.coordinates, *model.parameters) if u.name == s.name)
               for s in (*cat.coordinates, *cat.parameters)}
        pairs = [(sp.Matrix(cat.M).xreplace(ren), sp.Matrix(model.M)), (sp.Matrix([cat.V]).xreplace(ren), sp.Matrix([model.V])),
                 (sp.Matrix(cat.G).xreplace(ren), sp.Matrix(model.G))]
        if all(a.shape == b.shape and all(sp.simplify(e) == 0 for e in a - b) for a, b in pairs):
            return name
    return None


def _catalog_design(model: MechanicalModel, section: Mapping[str, Any], name: str) -> Design:
    return benchmark_design(model, section.get("variant"), target=section.get("target"), gains=section.get("gains"),
                            Kv=section.get("Kv"), name=name)


@register_design_method("catalog")
def _catalog(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    name = catalog_match(model)
    if name is None:
        raise ScenarioError(f"{source}: method = \"catalog\": {model.name!r} has the structure (coordinates, parameters, M, V, "
                            "G) of no catalog model with a registered design; use method = \"catalog:NAME\" to apply NAME's "
                            "designer anyway, or method = \"kinetic\"")
    return _catalog_design(model, section, name)


def _register_catalog_names() -> None:
    for name in list_models():
        if benchmark_variants(name):
            register_design_method(f"catalog:{name}")(
                lambda model, section, source, _n=name: _catalog_design(model, section, _n))


_register_catalog_names()


@register_design_method("kinetic")
def _kinetic(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    target = section.get("target")
    if target is None or any(t is None for t in target) or len(target) != model.n:
        raise ScenarioError(f"{source}: method = \"kinetic\" needs a full target q* ({model.n} numbers, no nulls): "
                            f"give one, e.g. --set 'design.target=[{', '.join('0' for _ in range(model.n))}]' "
                            f"({', '.join(model.coordinate_names)}), an equilibrium of the model")
    if "Vd" not in section:
        return _kinetic_family(model, section, source, target)
    symbols = {s.name: s for s in (*model.coordinates, *model.parameters)}
    Vd = parse_expression(section["Vd"], symbols, where=f"{source}: design.Vd", smooth_in=model.coordinates,
                          derivatives="the potential matching (2.17), grad Vd and the Hessian of Vd differentiate it")
    budget = float(section.get("time_budget", 120.0))
    print(f"idapbc: solving the kinetic matching PDE (2.16) of {model.name!r} by the procedure of Sec. 4.3 "
          f"(time budget {budget:g} s, design.time_budget) ...", file=sys.stderr, flush=True)
    start = time.monotonic()
    try:
        with time_limit(budget):
            res = kinetic_procedure(model, target, a=section.get("a"), b=section.get("b"), lam=section.get("lam", 1),
                                    a_const=section.get("a_const"), budget=None)  # design.time_budget above is the guard
    except BudgetExceeded:
        res = None
    if res is None or time.monotonic() - start > budget:
        raise DesignError(f"{source}: the kinetic-energy procedure (Sec. 4.3) found no Md within {budget:g} s "
                          "(design.time_budget); raise it (--set design.time_budget=600) or give the constants a, b")
    J2 = res.J2 + damping_J2(model, res.Md) if model.has_damping else res.J2
    return Design(model, target, res.Md, Vd, J2=J2, Kv=section.get("Kv", 1.0), method="kinetic (Sec. 4.3)",
                  notes=[res.route, res.prop1.reason(), f"PDE (4.38): {res.pde}"])


def _kinetic_family(model: MechanicalModel, section: Mapping[str, Any], source: str, target: Any) -> Design:
    """``kinetic`` without Vd: Md by Sec. 4.3, then Vd from the general solution of (2.17)."""
    quad = section.get("quadrature", "auto")
    if quad not in ("auto", "numeric"):
        raise ScenarioError(f"design.quadrature = {quad!r}: expected \"auto\" (closed form first, then certified numeric) "
                            "or \"numeric\"")
    gains = dict(section.get("gains", {}))
    unknown = sorted(set(gains) - {"k"})
    if unknown:
        raise ScenarioError(f"design.gains: unknown gain(s) {unknown}; the kinetic method without Vd takes k (of k/2 (z - z*)^2)")
    budget = float(section.get("time_budget", 120.0))
    print(f"idapbc: {model.name!r}: Md by the procedure of Sec. 4.3, then Vd from the general solution of (2.17) "
          f"(no design.Vd given) ...", file=sys.stderr, flush=True)
    try:
        with time_limit(budget):
            return kinetic_family_design(model, target, a=section.get("a"), b=section.get("b"), lam=section.get("lam", 1),
                                         a_const=section.get("a_const"), region=section.get("region"),
                                         k=gains.get("k"), Kv=section.get("Kv", 1.0), closed_form=quad == "auto",
                                         budget=None)  # design.time_budget above is the guard
    except BudgetExceeded:
        raise DesignError(f"{source}: the kinetic design (Md by Sec. 4.3, Vd by (2.17)) did not finish within {budget:g} s "
                          "(design.time_budget); raise it (--set design.time_budget=600), or give design.Vd") from None
