"""Scenarios (TOML) and the built-in studies."""

from idapbc.scenarios import _mech as _mech  # noqa: F401  (registers the "catalog" and "kinetic" design methods)
from idapbc.scenarios._config import apply_overrides, parse_override, register_choice, register_keys, validate_config
from idapbc.scenarios._designs import DESIGN_METHODS, build_design, register_design_method, resolve_gains
from idapbc.scenarios._scenario import Scenario, list_scenarios, load_scenario

__all__ = [
    "DESIGN_METHODS",
    "Scenario",
    "apply_overrides",
    "build_design",
    "list_scenarios",
    "load_scenario",
    "parse_override",
    "register_choice",
    "register_design_method",
    "register_keys",
    "resolve_gains",
    "validate_config",
]
