"""Design methods a scenario can name in ``[design] method``.

Each method is a function ``build(model, section, source) -> Design`` taking
the validated ``[design]`` table.  Modules that add methods call
:func:`register_design_method` (and :func:`register_keys` for new keys).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from idapbc.design import Design, potential_shaping
from idapbc.errors import ScenarioError
from idapbc.model import MechanicalModel
from idapbc.scenarios._config import register_choice

__all__ = ["DESIGN_METHODS", "build_design", "register_design_method", "resolve_gains"]

DesignBuilder = Callable[[MechanicalModel, Mapping[str, Any], str], Design]
DESIGN_METHODS: dict[str, DesignBuilder] = {}

# Names of the shaping gains per invariant set (thesis notation), besides ``k``.
GAIN_NAMES = {"chi_psi": ("k3", "k4")}


def register_design_method(name: str) -> Callable[[DesignBuilder], DesignBuilder]:
    def deco(fn: DesignBuilder) -> DesignBuilder:
        DESIGN_METHODS[name] = fn
        register_choice("design.method", name)
        return fn

    return deco


def resolve_gains(gains: Mapping[str, Any], names: tuple[str, ...], count: int) -> Any:
    """``{k = ...}`` or one entry per named gain -> a number or a list."""
    unknown = sorted(set(gains) - {"k", *names})
    if unknown:
        raise ScenarioError(f"design.gains: unknown gain(s) {unknown}; use k (a number or {count} numbers) or {list(names)}")
    if "k" in gains:
        if set(gains) & set(names):
            raise ScenarioError(f"design.gains: give either k or {list(names)}, not both")
        return gains["k"]
    missing = [n for n in names if n not in gains]
    if missing:
        raise ScenarioError(f"design.gains: missing {missing} (or give k)")
    return [gains[n] for n in names]


def build_design(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    method = section.get("method", "potential")
    if method not in DESIGN_METHODS:
        raise ScenarioError(f"design.method: {method!r} is not one of {sorted(DESIGN_METHODS)}")
    return DESIGN_METHODS[method](model, section, source)


def _require_target(model: MechanicalModel, section: Mapping[str, Any], source: str) -> list[float | None]:
    if "target" not in section:
        raise ScenarioError(f"{source}: [design] needs target = [...] ({model.n} entries, \"null\" to solve)")
    target = section["target"]
    if len(target) != model.n:
        raise ScenarioError(f"design.target has {len(target)} entries, expected {model.n} ({list(model.coordinate_names)})")
    return list(target)


@register_design_method("potential")
def _potential(model: MechanicalModel, section: Mapping[str, Any], source: str) -> Design:
    """Md = M, Vd = V + sum c_i f_i + sum k_i S(f_i - f_i*) over an invariant set of the model."""
    target = _require_target(model, section, source)
    invariants = section.get("invariants", next(iter(model.invariants), None))
    if invariants is not None and invariants not in model.invariants:
        raise ScenarioError(f"design.invariants: {invariants!r} is not one of {sorted(model.invariants)}")
    funcs = model.invariants.get(invariants, ()) if invariants else ()
    names = GAIN_NAMES.get(invariants or "", tuple(f"k{i + 1}" for i in range(len(funcs))))
    gains = resolve_gains(section.get("gains", {"k": 1.0}), names, len(funcs))
    return potential_shaping(model, target, shape=section.get("shape", "lncosh"), gains=gains,
                             Kv=section.get("Kv", 1.0), invariants=invariants)
