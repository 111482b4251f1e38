"""Scenarios (TOML) and the built-in studies."""

from idapbc.scenarios._config import apply_overrides, parse_override, validate_config
from idapbc.scenarios._scenario import Scenario, list_scenarios, load_scenario

__all__ = ["Scenario", "apply_overrides", "list_scenarios", "load_scenario", "parse_override", "validate_config"]
