"""What ``idapbc design NAME-or-FILE`` designs: a scenario's design, or a catalog model's / model file's.

A built-in scenario name (``idapbc list``) or a scenario file gives the design that scenario would use,
certified with its ``[certificate]`` and ``[bounds]`` options.  A catalog model without a scenario of
the same name, or a model file (``[robot]``, ``[system]``, ``[port-hamiltonian]``), is designed by its
registered catalog design when it has a catalog model's structure (``method = "catalog"``; chosen by structure,
never by name), or by the kinetic procedure of Sec. 4.3 (``method = "kinetic"``, which needs ``design.target``;
without ``design.Vd`` the Vd is picked from the general solution of (2.17)).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from idapbc._io import read_toml, resolve_source
from idapbc.design import benchmark_variants, certify
from idapbc.errors import ScenarioError
from idapbc.expr import DEFAULT_TIME_LIMIT, DEFAULT_WORK
from idapbc.model import get_model, list_models, load_model_file
from idapbc.scenarios._config import apply_overrides, validate_config
from idapbc.scenarios._designs import build_design
from idapbc.scenarios._scenario import list_scenarios, load_scenario

__all__ = ["design_target", "run_target"]


def _most_tensioned(model: Any, points: int = 7) -> list[float]:
    """A default target for a cable robot without a catalog design: the configuration of a grid over its domain
    whose smallest static tension is largest (override with ``--set design.target=[...]``)."""
    from idapbc.model import distribute_tensions, equilibrium_tools

    tools = equilibrium_tools(model)
    axes = [np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), points) for lo, hi in model.domain]
    best, best_q = -np.inf, [float(np.mean(d)) for d in model.domain]
    lo, hi = np.zeros(model.m), np.full(model.m, np.inf)
    for q in itertools.product(*axes):
        with np.errstate(all="ignore"):
            G, w = tools.G(q), tools.grad_V(q)
            if not (np.all(np.isfinite(G)) and np.all(np.isfinite(w))):
                continue
            u = distribute_tensions(G, w, lo, hi)
        if np.all(np.isfinite(u)) and np.allclose(G @ u, w, atol=1e-9) and u.min() > best:
            best, best_q = float(u.min()), [float(v) for v in q]
    return best_q


def _central_equilibrium(model: Any) -> list[float]:
    """A default target for an underactuated cable robot (m < n: the equilibria form a manifold of dimension m,
    which a grid misses): the equilibrium nearest the centre of its domain (override with
    ``--set design.target=[...]``, null entries solved)."""
    from idapbc.model import equilibrium_tools

    centre = [0.5 * (lo + hi) for lo, hi in model.domain]
    return [float(v) for v in equilibrium_tools(model).nearest(centre)]


def _is_scenario_file(path: Path) -> bool:
    data = read_toml(path, str(path), ScenarioError)
    return any(k in data for k in ("scenario", "design", "simulation"))


def _builtin_kind(target: str) -> tuple[bool, str]:
    """Whether ``target`` names a built-in, and what it names (for :func:`~idapbc._io.resolve_source`)."""
    if target in list_scenarios():
        return True, "scenario"
    return (True, "model") if target in list_models() else (False, "scenario or model")


def design_target(target: str, overrides: Sequence[str] | None, source: str) -> tuple[Any, Any]:
    """``(design, certificate)`` for ``idapbc design TARGET``; the certificate is returned, not raised, on failure."""
    found = resolve_source(target, *_builtin_kind(target), ScenarioError)
    path, is_file = Path(target), found is not None
    picks_variant = any(str(o).replace(" ", "").startswith("design.variant=") for o in overrides or [])
    if (not is_file and target in list_scenarios()) or (is_file and _is_scenario_file(path)):
        sc = load_scenario(target, None if picks_variant else overrides)
        if picks_variant and hasattr(sc.model, "G_perp"):
            # another catalog variant than the scenario's: its own gains, not the scenario's (A.4 takes no lambda3)
            return _catalog_or_kinetic(sc.model, overrides, source)
        if picks_variant:
            sc = load_scenario(target, overrides)
        opts = sc.certify_options()
        if hasattr(sc.design, "kinetic_residual"):
            return sc.design, certify(sc.design, raise_on_failure=False, **opts)
        from idapbc.design import certify_ph

        return sc.design, certify_ph(sc.design, raise_on_failure=False, **opts)
    if not is_file and target not in list_models():
        raise ScenarioError(f"{target!r} is neither a built-in scenario ({sorted(list_scenarios())}), a catalog model "
                            f"({sorted(list_models())}) nor an existing .toml file")
    return _catalog_or_kinetic(_mechanical(get_model(target) if not is_file else load_model_file(path), target), overrides,
                               source)


def _mechanical(model: Any, target: str) -> Any:
    """``model`` when it is mechanical; a port-Hamiltonian model file is designed and run from a scenario file."""
    from idapbc.model import MechanicalModel

    if not isinstance(model, MechanicalModel):
        raise ScenarioError(f"{target}: a [port-hamiltonian] model is designed and run from a scenario file: [model] file = "
                            f"\"{target}\" with [design] method = \"ph-ida\" (Jd, Rd, target, gains) and [simulation] q0 "
                            "(the built-in scenario 'maglev' is one)")
    return model


def _default_design(model: Any) -> dict[str, Any]:
    """The ``[design]`` table of a model without a scenario: its registered catalog design, Theorem 1 for a cable
    robot with as many cables as degrees of freedom or more, else the kinetic procedure (Sec. 4.3)."""
    from idapbc.scenarios._mech import catalog_match

    match = catalog_match(model)  # by structure (coordinates, parameters, M, V, G), never by the file's name
    variants = benchmark_variants(match) if match is not None else {}
    base: dict[str, Any] = {}
    if variants:
        base = {"method": "catalog"}
        if "default" not in variants:
            base["variant"] = next(iter(variants))
    elif model.input_kind == "tension" and model.m >= model.n:
        base = {"method": "theorem1", "gains": {"k": 5.0}, "Kv": 5.0, "target": _most_tensioned(model)}
    elif model.input_kind == "tension":  # underactuated: Theorem 1's Vd at the equilibrium nearest the domain's centre
        base = {"method": "theorem1", "gains": {"k": 5.0}, "Kv": 5.0, "target": _central_equilibrium(model)}
    else:
        base = {"method": "kinetic"}
    return base


def _noted_target(design: Any, base: Mapping[str, Any], table: Mapping[str, Any]) -> Any:
    """The design with a note saying where its default target came from (when the target is the default one)."""
    if "target" in base and table.get("target") == base["target"]:
        note = ("target: the point of a 7^n grid over the domain whose smallest static tension is largest "
                "(choose another with --set design.target=[...])") if design.model.m >= design.model.n else (
                "target: the equilibrium nearest the centre of the domain (choose another with "
                "--set design.target=[...], null entries solved)")
        design = dataclasses.replace(design, notes=[*design.notes, note])
    return design


def _catalog_or_kinetic(model: Any, overrides: Sequence[str] | None, source: str) -> tuple[Any, Any]:
    """A model's registered catalog design, Theorem 1 for a cable robot, else the kinetic procedure (Sec. 4.3)."""
    base = _default_design(model)
    config = validate_config(apply_overrides({"design": base}, overrides), source)
    cert_opts = config.get("certificate", {})
    bounds = config.get("bounds", {})
    design = _noted_target(build_design(model, config["design"], source), base, config["design"])
    return design, certify(design, raise_on_failure=False, budget=cert_opts.get("budget", DEFAULT_WORK),
                           time_limit=cert_opts.get("time_limit", DEFAULT_TIME_LIMIT),
                           accept_unproved=cert_opts.get("accept_unproved", False),
                           tension_bounds=(bounds.get("lower"), bounds.get("upper")))


DEFAULT_RUN_T_FINAL = 20.0  # s, ``idapbc run`` of a model without a scenario
DEFAULT_RUN_OFFSET = 0.05  # q0 = q* + this fraction of the domain's width, in every coordinate


def run_target(target: str, overrides: Sequence[str] | None, load: Any = load_scenario) -> Any:
    """The scenario ``idapbc run TARGET`` runs.

    A built-in scenario or a scenario file is loaded as it is.  A catalog model without a scenario of that name,
    or a model file (``[system]``, ``[robot]``), gets the design ``idapbc design`` makes for it (the catalog design,
    Theorem 1 for a cable robot, else the kinetic procedure of Sec. 4.3, which needs ``design.target``), no input bounds other than the model's (tensions >= 0), and ``[simulation]`` defaults:
    ``q0 = q* + 5 %`` of the domain's width in every coordinate, ``p0 = 0``, ``t_final = 20`` s, no
    ``[expected]`` limits.  ``--set`` overrides any of it (``simulation.q0=[...]``, ``bounds.lower=[...]``, ...).
    ``load`` loads a scenario (``load_scenario``).
    """
    from idapbc.scenarios._scenario import Scenario

    found = resolve_source(target, *_builtin_kind(target), ScenarioError)
    if (found is None and target in list_scenarios()) or (found is not None and _is_scenario_file(found)):
        return load(target, overrides)
    if found is None and target not in list_models():
        raise ScenarioError(f"no scenario or model named {target!r}: built-in scenarios are {sorted(list_scenarios())}, "
                            f"catalog models {sorted(list_models())}; or give the path of a .toml file")
    model = _mechanical(get_model(target) if found is None else load_model_file(found), target)
    if found is None:
        table: dict[str, Any] = {"name": target}
        source = f"catalog model {target!r}, the design of 'idapbc design'"
    else:
        table = {"file": str(found.resolve())}
        source = f"model file {str(found)!r}, the design of 'idapbc design'"
    base = _default_design(model)
    config = {"scenario": {"name": model.name}, "model": table, "design": base,
              "simulation": {"t_final": DEFAULT_RUN_T_FINAL}}
    config = validate_config(apply_overrides(config, overrides), source + (" with overrides" if overrides else ""))
    first = Scenario(name=model.name, source=source, config=config)
    design = _noted_target(first.design, base, config["design"])
    sim = dict(config.get("simulation", {}))
    if "q0" not in sim:
        sim["q0"] = [float(q + DEFAULT_RUN_OFFSET * (hi - lo)) for q, (lo, hi) in zip(design.target, first.model.domain, strict=True)]
        source += f", q0 = q* + {DEFAULT_RUN_OFFSET:.0%} of the domain's width"
    sc = Scenario(name=model.name, source=source, config={**config, "simulation": sim}, timings=first.timings)
    sc.preset(model=first.model, design=design)  # built once: the first one's (q0 needs q*)
    return sc
