"""Scenario configuration: the TOML schema, validation and ``--set`` overrides.

Values in files and overrides are parsed as data (TOML / JSON), never
evaluated.  In TOML, which has no null, a coordinate left to be solved is
written as the string ``"null"``; in ``--set`` the JSON ``null`` works too.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from idapbc._io import MAX_NESTING, nesting_depth
from idapbc.control import LAWS, law_names
from idapbc.errors import ScenarioError

__all__ = ["CHOICES", "KIND_CHECKS", "SCHEMA", "apply_overrides", "choices", "parse_override", "register_choice",
           "register_keys", "register_kind", "section_keys", "validate_config"]

MAX_OVERRIDE = 100_000  # characters in one --set value
_NONFINITE_WORD = re.compile(r"(?<![\w.])(?:nan|inf|infinity)(?![\w.])", re.IGNORECASE)
MAX_T_FINAL = 1e9  # seconds (about 32 years): a longer horizon is a typo, and 100 samples/s of it overflows

# kind names: "str", "number", "positive", "int", "vector", "target", "matrix", "params", "gains", "bool",
# "formulas", "formula_matrix"
SCHEMA: dict[str, dict[str, str]] = {
    "scenario": {"name": "str", "description": "str"},
    "model": {"name": "str", "file": "str", "params": "params"},
    "design": {"method": "str", "target": "target", "shape": "str", "gains": "gains", "Kv": "matrix", "invariants": "str"},
    "bounds": {"lower": "vector_or_number", "upper": "vector_or_number"},
    "plant": {"params": "params"},
    "simulation": {"q0": "vector", "p0": "vector", "t_final": "positive", "method": "str", "rtol": "positive",
                   "atol": "positive", "samples": "int", "native_method": "str"},
    "disturbance": {"matched": "formulas", "unmatched": "formulas"},
    # the law; its parameters are those the laws declare (idapbc.control.LAWS, see section_keys).  m_plant, b_plant:
    # accepted only when they repeat the plant's m, b (_scenario.py)
    "controller": {"law": "str", "m_plant": "positive", "b_plant": "positive"},
    "expected": {"final_error_max": "positive", "min_input_min": "number", "settling_time_max": "positive",
                 "Hd_increase_max": "number",
                 # where each expected value comes from ([expected.source] key = "thesis L2430 ...", "REFERENCE.md ...",
                 # "physics ..."): idapbc reproduce shows it, and counts a missed thesis value as "differs"
                 "source": "sources"},
    # budget: term operations per residual entry of each symbolic proof (counted: the same verdict on every machine);
    # time_limit: the outer wall-clock guard of the certificate, seconds; accept_unproved: let unproved checks pass
    "certificate": {"budget": "int", "time_limit": "positive", "accept_unproved": "bool"},
}


def register_keys(section: str, keys: Mapping[str, str]) -> None:
    """Extend the schema (used by modules that add design methods or tables)."""
    SCHEMA.setdefault(section, {}).update(keys)


def register_choice(key: str, value: str) -> None:
    """Allow one more value for a key with a fixed set of choices."""
    CHOICES[key] = tuple(dict.fromkeys((*CHOICES.get(key, ()), value)))

CHOICES: dict[str, tuple[str, ...]] = {  # extended by register_choice
    "design.method": ("potential",),
    "design.shape": ("lncosh", "quadratic"),
    "simulation.method": ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"),
    "simulation.native_method": ("dopri5", "dop853"),  # the compiled loop's integrator (idapbc.sim._kernel)
}


def section_keys(section: str) -> dict[str, str]:
    """The keys of ``[section]`` and their value kinds; ``[controller]`` adds every parameter the laws declare
    (:data:`idapbc.control.LAWS`, read now: a law declared after import is included)."""
    keys = dict(SCHEMA[section])
    if section == "controller":
        for spec in LAWS.values():
            keys.update({p.name: p.kind for p in spec.params})
    return keys


def choices(key: str) -> tuple[str, ...] | None:
    """The allowed values of a key with a fixed set of choices (``controller.law``: the declared laws)."""
    return law_names() if key == "controller.law" else CHOICES.get(key)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def show(v: Any, limit: int = 120) -> str:
    """``repr(v)`` clipped to ``limit`` characters (values in messages can be huge)."""
    try:
        text = repr(v)
    except RecursionError:
        text = f"<a {type(v).__name__} nested too deeply>"
    return text if len(text) <= limit else text[:limit] + f"... ({len(text):,} characters)"


def _finite(key: str, v: Any) -> float:
    if isinstance(v, str):
        try:
            x = float(v)
        except ValueError:
            x = None
        if x is not None and not math.isfinite(x):
            raise ScenarioError(f"{key}: {show(v)} is not a finite number (NaN and infinities are not allowed)")
        if x is not None:
            raise ScenarioError(f"{key}: expected a number, got the string {show(v)}; write it without quotes: {x:g}")
    if not _is_number(v):
        raise ScenarioError(f"{key}: expected a number, got {show(v)} ({type(v).__name__})")
    try:
        v = float(v)
    except OverflowError:
        raise ScenarioError(f"{key}: {show(v, 40)} is too large for a floating-point number") from None
    if not math.isfinite(v):
        raise ScenarioError(f"{key}: {v} is not a finite number")
    return float(v)


def _check_value(key: str, kind: str, v: Any) -> Any:
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(f"{key}: expected a string, got {show(v)}")
        allowed = choices(key)
        if allowed and v not in allowed:
            raise ScenarioError(f"{key}: {show(v)} is not one of {list(allowed)}")
        return v
    if kind == "number":
        return _finite(key, v)
    if kind == "positive":
        x = _finite(key, v)
        if x <= 0:
            raise ScenarioError(f"{key}: expected a positive number, got {v}")
        if key.endswith("t_final") and x > MAX_T_FINAL:
            raise ScenarioError(f"{key}: {x:g} s is longer than the {MAX_T_FINAL:g} s limit (about 32 years); "
                                f"use a horizon in seconds such as {key}=30")
        return x
    if kind == "int":
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise ScenarioError(f"{key}: expected a positive integer, got {show(v)}")
        return v
    if kind == "vector":
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{key}: expected a list of numbers, got {show(v)}")
        return [_finite(f"{key}[{i}]", x) for i, x in enumerate(v)]
    if kind == "vector_or_number":
        return _finite(key, v) if not isinstance(v, list) else _check_value(key, "vector", v)
    if kind == "target":
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{key}: expected a list with a number or null (\"null\" in TOML) per coordinate, got {show(v)}")
        out: list[float | None] = []
        for i, x in enumerate(v):
            if x is None or x == "null":
                out.append(None)
            else:
                out.append(_finite(f"{key}[{i}]", x))
        return out
    if kind == "matrix":
        if isinstance(v, list) and v and all(isinstance(r, list) for r in v):
            return [[_finite(f"{key}[{i}][{j}]", x) for j, x in enumerate(r)] for i, r in enumerate(v)]
        return _check_value(key, "vector_or_number", v)
    if kind == "names":
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise ScenarioError(f"{key}: expected a list of names (strings), got {show(v)}")
        return list(v)
    if kind == "formulas":
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{key}: expected a list of formulas in t (strings or numbers), got {show(v)}")
        for i, x in enumerate(v):
            if not isinstance(x, str) and not _is_number(x):
                raise ScenarioError(f"{key}[{i}]: expected a formula (string) or a number, got {show(x)}")
            if _is_number(x):
                _finite(f"{key}[{i}]", x)
        return list(v)
    if kind == "formula_matrix":
        if not isinstance(v, list) or not v or not all(isinstance(r, list) and r for r in v):
            raise ScenarioError(f"{key}: expected a matrix of formulas (a list of rows of strings or numbers), got {show(v)}")
        for i, r in enumerate(v):
            for j, x in enumerate(r):
                if not isinstance(x, str) and not _is_number(x):
                    raise ScenarioError(f"{key}[{i}][{j}]: expected a formula (string) or a number, got {show(x)}")
        return [list(r) for r in v]
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{key}: expected true or false, got {show(v)}")
        return v
    if kind == "box":
        if not (isinstance(v, list) and v and all(isinstance(r, list) and len(r) == 2 for r in v)):
            raise ScenarioError(f"{key}: expected a list of [low, high] pairs, one per coordinate, got {show(v)}")
        return [[_finite(f"{key}[{i}][{j}]", x) for j, x in enumerate(r)] for i, r in enumerate(v)]
    if kind == "seed":
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ScenarioError(f"{key}: expected a non-negative integer, got {show(v)}")
        return v
    if kind == "params":
        if not isinstance(v, dict):
            raise ScenarioError(f"{key}: expected a table of parameter = number, got {show(v)}")
        return {name: _finite(f"{key}.{name}", x) for name, x in v.items()}
    if kind == "gains":
        if _is_number(v) or isinstance(v, list):
            return {"k": _check_value(key, "vector_or_number", v)}
        if not isinstance(v, dict):
            raise ScenarioError(f"{key}: expected a table such as {{k = 0.1}} or {{k3 = 0.1, k4 = 0.1}}, got {show(v)}")
        return {name: _check_value(f"{key}.{name}", "vector_or_number", x) for name, x in v.items()}
    if kind == "sources":
        if not isinstance(v, dict) or not all(isinstance(x, str) and x for x in v.values()):
            raise ScenarioError(f"{key}: expected a table of expected-key = \"source\" (strings), got {show(v)}")
        return dict(v)
    if kind in KIND_CHECKS:
        return KIND_CHECKS[kind](key, v)
    raise AssertionError(kind)


# Checkers for value kinds added by other modules: ``check(key, value) -> normalized value``.
KIND_CHECKS: dict[str, Any] = {}


def register_kind(kind: str, check: Any) -> None:
    """Add a value kind (``check(key, value)`` raises ScenarioError or returns the normalized value)."""
    KIND_CHECKS[kind] = check


def validate_config(config: Mapping[str, Any], source: str = "scenario") -> dict[str, Any]:
    """Check sections, keys and value types; return a normalized deep copy."""
    problems: list[str] = []
    out: dict[str, Any] = {}
    for section, body in config.items():
        if section not in SCHEMA:
            problems.append(f"{source}: unknown table [{section}]; expected one of {sorted(SCHEMA)}")
            continue
        if not isinstance(body, dict):
            problems.append(f"{source}: [{section}] must be a table, got {show(body)}")
            continue
        out[section] = {}
        keys = section_keys(section)
        for key, value in body.items():
            full = f"{section}.{key}"
            if key not in keys:
                problems.append(f"{source}: unknown key {full!r}; [{section}] takes {sorted(keys)}")
                continue
            try:
                out[section][key] = _check_value(full, keys[key], value)
            except ScenarioError as exc:
                problems.extend(f"{source}: {p}" for p in exc.problems)
    if problems:
        raise ScenarioError(problems, header=f"{source} is invalid ({len(problems)} problems)")
    return out


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``key=value`` and parse the value as JSON (bare words are strings)."""
    if "=" not in text:
        raise ScenarioError(f"override {show(text)} is not of the form key=value (e.g. simulation.t_final=30)")
    key, raw = text.split("=", 1)
    key = key.strip()
    raw = raw.strip()
    if not key:
        raise ScenarioError(f"override {show(text)} has an empty key")
    if len(raw) > MAX_OVERRIDE:
        raise ScenarioError(f"--set {key}: the value has {len(raw):,} characters, more than the {MAX_OVERRIDE:,} allowed")
    if nesting_depth(raw) > MAX_NESTING:
        raise ScenarioError(f"--set {key}: the value is nested more than {MAX_NESTING} levels deep (lists inside lists)")
    try:
        value = json.loads(raw, parse_constant=lambda c: float(c))
    except (json.JSONDecodeError, RecursionError):
        value = raw
        if raw[:1] == "[" and _NONFINITE_WORD.search(raw):  # [nan, -2, 0]: say NaN, not "expected a list of numbers"
            try:
                value = json.loads(_NONFINITE_WORD.sub(lambda mt: "NaN" if mt.group(0).lower() == "nan" else "Infinity", raw),
                                   parse_constant=lambda c: float(c))
            except (json.JSONDecodeError, RecursionError):
                value = raw
    path: list[str] = []
    for part in key.split("."):
        if not part:
            raise ScenarioError(f"override key {key!r} has an empty component")
        path.append(part)
    return path, value


def _reject_nonfinite(key: str, v: Any) -> None:
    if isinstance(v, float) and not math.isfinite(v):
        raise ScenarioError(f"{key}: {v} is not a finite number (NaN and infinities are not allowed); replace it with a number")
    if isinstance(v, list):
        for i, x in enumerate(v):
            _reject_nonfinite(f"{key}[{i}]", x)


def apply_overrides(config: Mapping[str, Any], overrides: Sequence[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """Apply ``key=value`` strings (or a mapping of dotted keys) to a config copy."""
    out = copy.deepcopy(dict(config))
    if isinstance(overrides, (str, bytes)):  # a str is a Sequence: it would be read one character at a time
        raise ScenarioError(f"overrides: expected a list of 'key=value' strings (or a mapping), got the string "
                            f"{show(overrides)}; write [{show(overrides)}]")
    if not overrides:
        return out
    items = overrides.items() if isinstance(overrides, Mapping) else [parse_override(o) for o in overrides]
    for key, value in items:
        path = key.split(".") if isinstance(key, str) else list(key)
        full = ".".join(path)
        _reject_nonfinite(full, value)
        section = path[0]
        if section not in SCHEMA:
            raise ScenarioError(f"--set {full}: unknown table {section!r}; expected one of {sorted(SCHEMA)}")
        keys = section_keys(section)
        if len(path) < 2 or path[1] not in keys:
            raise ScenarioError(f"--set {full}: unknown key; [{section}] takes {sorted(keys)}")
        kind = keys[path[1]]
        node = out.setdefault(section, {})
        if len(path) == 2:
            node[path[1]] = value
        elif len(path) == 3 and kind in ("params", "gains"):
            sub = node.get(path[1])
            if kind == "gains" and not isinstance(sub, dict):
                sub = {} if sub is None else {"k": sub}
            node[path[1]] = dict(sub or {}, **{path[2]: value})
        else:
            raise ScenarioError(f"--set {full}: {section}.{path[1]} has no sub-keys")
    return out
