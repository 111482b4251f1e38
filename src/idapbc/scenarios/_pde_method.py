"""Scenario design method ``"pde"``: potential shaping from the solved PDE (2.17).

``[design] method = "pde"`` works for any catalog model (or model file) with a
constant ``Md`` (key ``Md``: a number, diagonal entries or a matrix; default
``M``).  The PDE is solved from the model alone (:mod:`idapbc.pde`); gains are
``k`` (one number or one per first integral) or ``k1, k2, ...``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from idapbc.design import Design, as_inertia_matrix, pde_potential_design
from idapbc.errors import DesignError, ScenarioError
from idapbc.model import MechanicalModel
from idapbc.pde import solve_potential_pde
from idapbc.scenarios._config import register_keys
from idapbc.scenarios._designs import register_design_method, resolve_gains

__all__: list[str] = []

register_keys("design", {"Md": "matrix", "degree": "int"})


@register_design_method("pde")
def _pde(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    """Vd = Vd_p + sum c_i f_i + sum k_i S(f_i - f_i*) from the solved (2.17) for constant Md."""
    if "target" not in section:
        raise ScenarioError(f"{source}: [design] needs target = [...] ({model.n} entries, \"null\" to solve)")
    if len(section["target"]) != model.n:
        raise ScenarioError(f"design.target has {len(section['target'])} entries, expected {model.n} "
                            f"({list(model.coordinate_names)})")
    try:
        Md = as_inertia_matrix(section["Md"], model.n) if "Md" in section else None
    except DesignError as exc:
        raise ScenarioError([f"design.Md: {p}" for p in exc.problems]) from exc
    sol = solve_potential_pde(model, Md, degree=section.get("degree", 2))
    count = len(sol.first_integrals)
    gains = resolve_gains(section.get("gains", {"k": 1.0}), tuple(f"k{i + 1}" for i in range(count)), count)
    return pde_potential_design(model, list(section["target"]), Md=Md, shape=section.get("shape", "lncosh"),
                                gains=gains, Kv=section.get("Kv", 1.0), solution=sol)
