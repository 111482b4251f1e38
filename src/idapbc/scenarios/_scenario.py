"""Scenarios: a model, a design, bounds and a simulation set-up, from TOML."""

from __future__ import annotations

import sys
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from idapbc._cache import Pieces
from idapbc._io import parse_toml, read_text, resolve_source
from idapbc.control import IDAPBCController, InputBounds, LawBasis, LawSpec, law_spec
from idapbc.design import Certificate, Design, certify
from idapbc.errors import DesignError, ModelError, ScenarioError, check_memory
from idapbc.expr import DEFAULT_TIME_LIMIT, DEFAULT_WORK, parse_expression
from idapbc.model import MechanicalModel, get_model, load_model_file
from idapbc.numeric import CompiledDesign, CompiledModel, compile_design, compile_model
from idapbc.scenarios._config import apply_overrides, validate_config
from idapbc.scenarios._designs import build_design
from idapbc.scenarios._notebook import scenario_html, scenario_repr
from idapbc.sim import NativeLoop, SimOptions, Trajectory, compile_closed_loop, default_integrator, simulate

__all__ = ["SCENARIO_KINDS", "Scenario", "list_scenarios", "load_scenario", "register_scenario_kind"]

# Other scenario kinds (e.g. port-Hamiltonian models): ``select(config, base_dir) -> class or None``,
# tried in order by :func:`load_scenario` before the mechanical :class:`Scenario`.
SCENARIO_KINDS: list[Callable[[Mapping[str, Any], Path | None], Any]] = []


def register_scenario_kind(select: Callable[[Mapping[str, Any], Path | None], Any]) -> Callable[[Mapping[str, Any], Path | None], Any]:
    """Register a selector returning a scenario class for configs it handles (else ``None``)."""
    SCENARIO_KINDS.append(select)
    return select

_DATA = "idapbc.scenarios.data"


def list_scenarios() -> dict[str, str]:
    """Built-in scenario names and their descriptions."""
    out = {}
    for entry in sorted(resources.files(_DATA).iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            cfg = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = cfg.get("scenario", {}).get("description", "")
    return out


def load_scenario(name_or_path: str | Path, overrides: Sequence[str] | Mapping[str, Any] | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file, with overrides.

    Parameters
    ----------
    name_or_path : str or Path
        ``idapbc list`` names the built-in scenarios.
    overrides : sequence of ``"key=value"`` or mapping of dotted keys
        E.g. ``["design.target=[3.0,-3.5,null]", "plant.params.m=2.2"]``.

    Examples
    --------
    >>> sc = load_scenario("planar-ucdr", ["simulation.t_final=5"])
    >>> sc.config["simulation"]["t_final"]
    5.0
    """
    text_path = Path(name_or_path)
    builtin = resources.files(_DATA) / f"{name_or_path}.toml"
    # a file only when it names one (a directory named like a built-in, e.g. an earlier --out, never hides it)
    if resolve_source(str(name_or_path), builtin.is_file(), "scenario", ScenarioError) is not None:
        source, base = str(text_path), text_path.resolve().parent
        text = read_text(text_path, source, ScenarioError)
    elif builtin.is_file():
        # robot / model files of built-in scenarios are resolved beside them (e.g. data/robots/)
        source, text, base = f"built-in scenario {name_or_path!r}", builtin.read_text(), Path(str(builtin)).parent
    else:
        raise ScenarioError(f"no scenario named {str(name_or_path)!r}: built-in scenarios are {sorted(list_scenarios())}; "
                            "or give the path of a .toml file")
    raw = parse_toml(text, source, ScenarioError)
    validate_config(raw, source)
    merged = apply_overrides(raw, overrides)
    config = validate_config(merged, source + (" with overrides" if overrides else ""))
    name = config.get("scenario", {}).get("name", str(name_or_path) if source.startswith("built-in") else text_path.stem)
    for select in SCENARIO_KINDS:
        kind = select(config, base)
        if kind is not None:
            return kind(name=name, source=source, config=config, base_dir=base)
    return Scenario(name=name, source=source, config=config, base_dir=base)


@dataclass(frozen=True, eq=False)
class Scenario(Pieces):
    """A validated scenario; its pieces are built once and reused.

    ``run()`` builds (on first use) model -> design -> certificate -> compile ->
    controller, then simulates; a second ``run()`` costs only the integration.  Each piece is a cached
    property; :meth:`built` says whether one has been built (``sc.built("certificate")``: the certificate or None).
    """

    name: str
    source: str
    config: Mapping[str, Any]
    base_dir: Path | None = None
    timings: dict[str, float] = field(default_factory=dict)

    def _section(self, name: str) -> dict[str, Any]:
        return dict(self.config.get(name, {}))

    def __repr__(self) -> str:  # one line, from the configuration (builds nothing)
        return scenario_repr(self)

    def _repr_html_(self) -> str:
        return scenario_html(self)

    @cached_property
    def model(self) -> MechanicalModel:
        sec = self._section("model")
        if ("name" in sec) == ("file" in sec):
            raise ScenarioError(f"{self.source}: [model] needs either name = \"<catalog name>\" or file = \"<model file>\"")
        try:
            if "file" in sec:
                path = Path(sec["file"])
                if not path.is_absolute() and self.base_dir is not None:
                    path = self.base_dir / path
                model = load_model_file(path)
                return model.with_params(sec["params"]) if sec.get("params") else model
            return get_model(sec["name"], sec.get("params"))
        except ModelError as exc:
            raise ScenarioError([f"model: {p}" for p in exc.problems]) from exc

    @cached_property
    def law(self) -> LawSpec:
        """The declaration of ``[controller] law`` (default ``"ida-pbc"``)."""
        try:
            return law_spec(self._section("controller").get("law", "ida-pbc"))
        except DesignError as exc:
            raise ScenarioError([f"controller: {p}" for p in exc.problems]) from exc

    @property
    def has_design(self) -> bool:
        """Whether the scenario has a design: always for a law that needs one; for a law that needs none, when
        ``[design]`` names a method (the design is then built and certified, and reported, but not required)."""
        return self.law.needs_design or "method" in self._section("design")

    @cached_property
    def design(self) -> Design:
        if not self.has_design:
            raise ScenarioError(f"{self.source}: law {self.law.name!r} uses no design and [design] names no method")
        start = time.perf_counter()
        design = build_design(self.model, self._section("design"), self.source)
        self.timings["design_s"] = time.perf_counter() - start
        return design

    def certify_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`certify` from ``[certificate]`` and ``[bounds]``."""
        sec = self._section("certificate")
        bounds = self._section("bounds")
        _ = self.bounds  # bad bounds (lower > upper, negative tensions) are bad input, not an infeasible target
        return {"budget": sec.get("budget", DEFAULT_WORK), "time_limit": sec.get("time_limit", DEFAULT_TIME_LIMIT),
                "accept_unproved": sec.get("accept_unproved", False),
                "tension_bounds": (bounds.get("lower"), bounds.get("upper"))}

    @cached_property
    def certificate(self) -> Certificate:
        design = self.design
        start = time.perf_counter()
        opts = self.certify_options()

        def announce() -> None:  # a progress line for people, not for scripts; none for a certificate from the cache
            if sys.stderr.isatty():
                print(f"idapbc: certifying the design (work budget {opts['budget']} term operations per residual entry, "
                      f"certificate.budget; time guard {opts['time_limit']:g} s, certificate.time_limit) ...",
                      file=sys.stderr, flush=True)

        # a law that needs no design runs whatever the certificate says (it is reported with the run)
        cert = certify(design, **opts, cache=True, on_start=announce, raise_on_failure=self.law.needs_design)
        self.timings["certify_s"] = time.perf_counter() - start
        return cert

    @cached_property
    def compiled(self) -> CompiledDesign:
        _ = self.certificate  # compile only certified designs
        start = time.perf_counter()
        cd = compile_design(self.design)
        self.timings["compile_s"] = time.perf_counter() - start
        return cd

    @cached_property
    def bounds(self) -> InputBounds:
        sec = self._section("bounds")
        m = self.model
        return InputBounds.create(m.m, sec.get("lower"), sec.get("upper"), input_kind=m.input_kind, names=m.input_names)

    @cached_property
    def law_basis(self) -> LawBasis:
        """The model and target a law that needs no design is built on: the design's target when ``[design]`` names
        a method (not certified for it), else ``[design] target`` (one number per coordinate)."""
        if self.has_design:
            target = self.design.target
        else:
            target = self._section("design").get("target")
            n, names = self.model.n, list(self.model.coordinate_names)
            if target is None or len(target) != n or any(t is None for t in target):
                raise ScenarioError(f"{self.source}: law {self.law.name!r} needs design.target, {n} numbers {names} "
                                    f"(no design method: nothing solves a null entry), got {target}")
        try:
            return LawBasis(self.model, target)
        except DesignError as exc:
            raise ScenarioError(f"{self.source}: {exc.problems[0]}") from exc

    @cached_property
    def controller(self) -> IDAPBCController:
        """``[controller] law`` (default ``"ida-pbc"``) with its parameters, on the scenario's design (or, for a law
        that needs none, on :attr:`law_basis`)."""
        sec = self._section("controller")
        law = sec.pop("law", "ida-pbc")
        # the adaptive laws' storage reads the plant's m, b (plant.params, else the model's): a controller.m_plant /
        # b_plant would be a second source of the same number, so it is accepted only when it repeats that value
        truth = {**self.model.params, **self.plant[1]}
        for key, name in (("m_plant", "m"), ("b_plant", "b")):
            if key in sec:
                given = float(sec.pop(key))
                if name not in truth or given != float(truth[name]):
                    where = f"plant.params.{name}" if name in self.plant[1] else f"the model's {name} (no plant.params.{name})"
                    raise ScenarioError(f"controller.{key} = {given} contradicts {where} = {truth.get(name)}: the storage "
                                        f"uses the plant's {name}; drop controller.{key} or set plant.params.{name}")
        try:
            basis = self.compiled if self.law.needs_design else self.law_basis
            return IDAPBCController(basis, self.bounds, law=law, params=sec)
        except DesignError as exc:
            raise ScenarioError([f"controller: {p}" for p in exc.problems]) from exc

    @cached_property
    def plant(self) -> tuple[CompiledModel, dict[str, float]]:
        params = self._section("plant").get("params", {})
        known = self.model.params
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ScenarioError(f"plant.params: unknown parameter(s) {unknown}; the model's parameters are {sorted(known)}")
        if params:
            try:  # the plant must be a valid mechanical system: M(q) > 0 at sampled configurations (m = 0 or -2 is not)
                self.model.with_params(params)
            except ModelError as exc:
                more = len(exc.problems) - 1
                raise ScenarioError(f"plant.params {params} do not give a valid plant: {exc.problems[0]}"
                                    + (f" (and {more} more configurations)" if more else "")) from None
        return (self.compiled.model if self.law.needs_design else compile_model(self.model)), dict(params)

    @cached_property
    def disturbance_exprs(self) -> tuple[list[sp.Expr] | None, list[sp.Expr] | None]:
        """``[disturbance]`` parsed: matched d(t) (m formulas in t) and unmatched f(t) (n formulas in t)."""
        sec = self._section("disturbance")
        t = sp.Symbol("t", real=True)
        out: list[list[sp.Expr] | None] = []
        for key, size in (("matched", self.model.m), ("unmatched", self.model.n)):
            if key not in sec:
                out.append(None)
                continue
            if len(sec[key]) != size:
                raise ScenarioError(f"disturbance.{key} has {len(sec[key])} formulas, expected {size}")
            out.append([parse_expression(e, [t], where=f"{self.source}: disturbance.{key}[{i}]") for i, e in enumerate(sec[key])])
        return out[0], out[1]

    @cached_property
    def disturbances(self) -> tuple[Callable[[float], np.ndarray] | None, Callable[[float], np.ndarray] | None]:
        """The disturbances as callables of t (for the SciPy integrator)."""
        t = sp.Symbol("t", real=True)
        out: list[Callable[[float], np.ndarray] | None] = []
        for exprs in self.disturbance_exprs:
            if exprs is None:
                out.append(None)
                continue
            f = sp.lambdify([t], exprs, modules="numpy")
            out.append(lambda tt, f=f: np.asarray(f(tt), dtype=float))
        return out[0], out[1]

    @cached_property
    def native(self) -> NativeLoop:
        """The compiled closed loop (numba), generated once and cached on disk."""
        controller = self.controller
        matched, unmatched = self.disturbance_exprs
        start = time.perf_counter()
        loop = compile_closed_loop(controller, matched=matched, unmatched=unmatched)
        self.timings["compile_s"] = self.timings.get("compile_s", 0.0) + time.perf_counter() - start
        return loop

    @cached_property
    def description(self) -> str:
        """The design as text (:meth:`~idapbc.design.Design.describe`), or why there is none."""
        if not self.has_design:
            return f"none (law {self.law.name!r} uses no design)"
        return self.design.describe()  # SymPy printing: once, not at every run

    @property
    def integrator(self) -> str:
        """``simulation.integrator``: ``"numba"`` (default when numba imports) or ``"scipy"``."""
        return self._section("simulation").get("integrator") or default_integrator()

    @cached_property
    def _run_setup(self) -> tuple[dict[str, Any], list[float], list[float]]:
        """The checked ``[simulation]`` table, q0 and p0 of :meth:`run` (the same at every run)."""
        sim = self._section("simulation")
        model = self.model
        try:
            q0 = sim["q0"]
        except KeyError as exc:
            raise ScenarioError(f"{self.source}: [simulation] needs q0 ({model.n} numbers)") from exc
        if len(q0) != model.n:
            raise ScenarioError(f"simulation.q0 has {len(q0)} entries, expected {model.n} ({list(model.coordinate_names)})")
        p0 = sim.get("p0", [0.0] * model.n)
        if len(p0) != model.n:
            raise ScenarioError(f"simulation.p0 has {len(p0)} entries, expected {model.n}")
        return sim, q0, p0

    @cached_property
    def sim_options(self) -> SimOptions:
        """The ``[simulation]`` table as one frozen :class:`~idapbc.sim.SimOptions` value."""
        return SimOptions.from_table(self._section("simulation"))

    @cached_property
    def _simulation(self) -> tuple[Any, dict[str, Any], np.ndarray]:
        """What :meth:`run` passes to :func:`~idapbc.sim.simulate`: the compiled loop (its disturbances compiled in)
        or, with ``simulation.integrator = "scipy"``, the controller with the plant and the disturbances as
        functions of t; the keyword arguments; the initial state ``(q0, p0)``."""
        sim, q0, p0 = self._run_setup
        x0 = np.concatenate([np.asarray(q0, dtype=float), np.asarray(p0, dtype=float)])
        plant, plant_params = self.plant
        if self.integrator == "numba":
            return self.native, {"plant_params": plant_params}, x0
        matched, unmatched = self.disturbances
        return self.controller, {"plant": plant, "plant_params": plant_params, "matched": matched,
                                 "unmatched": unmatched}, x0

    @cached_property
    def _certificate_dict(self) -> dict[str, Any] | None:
        return self.certificate.to_dict() if self.has_design else None

    def run(self) -> Trajectory:
        """Simulate the scenario; metrics include certificate, target and timings."""
        sim, q0, p0 = self._run_setup
        model = self.model
        horizon = sum(leg["t_final"] for leg in sim["legs"]) if "legs" in sim else sim.get("t_final", 20.0)
        count = sim.get("samples") or max(201, int(round(100 * horizon)) + 1)
        # the trajectory keeps t, q, p, u, u_unsat, Hd (and lengths) per sample, with a few working copies
        check_memory(count * (2 * model.n + 3 * model.m + 4) * 8.0 * 4, f"{count:,} trajectory samples "
                     f"(simulation.t_final = {horizon:g} s at 100 samples/s)",
                     "shorten simulation.t_final or set simulation.samples to fewer output samples")
        if "legs" in sim:  # several targets in sequence, one trajectory (scenarios/_cable_methods.py)
            from idapbc.scenarios._cable_methods import run_legs

            start = time.perf_counter()
            traj = run_legs(self)
        else:
            system, kwargs, x0 = self._simulation
            start = time.perf_counter()
            traj = simulate(system, x0, sim.get("t_final", 20.0), options=self.sim_options, **kwargs)
        timings = {k: self.timings.get(k, 0.0) for k in ("design_s", "certify_s", "compile_s")}
        timings["simulate_s"] = time.perf_counter() - start
        metrics = dict(traj.metrics)
        metrics["certificate"] = self._certificate_dict
        metrics["target"] = [float(v) for v in traj.target]  # the last leg's target when there are legs
        metrics["timings"] = timings
        metrics["expectations"] = self._expectations(metrics, traj)
        design = self.has_design
        meta = dict(traj.meta, scenario=self.name, source=self.source, design=self.description,
                    constants=self.design.constants if design else {},
                    certificate_status=self.certificate.status if design else "none (no design)")
        return traj.replace(metrics=metrics, meta=meta)

    def _expectations(self, metrics: Mapping[str, Any], traj: Any = None) -> dict[str, dict[str, Any]]:
        exp = self._section("expected")
        out: dict[str, dict[str, Any]] = {}
        if traj is not None:  # input extremes per input, monitors (scenarios/_ch5.py)
            from idapbc.scenarios._ch5 import check_expectations

            out.update(check_expectations(exp, metrics, traj))
        if "final_error_max" in exp:
            out["final_error_max"] = {"limit": exp["final_error_max"], "ok": metrics["final_error"] <= exp["final_error_max"]}
        if "min_input_min" in exp:
            val = float(np.min(metrics["min_input"]))
            out["min_input_min"] = {"limit": exp["min_input_min"], "ok": val >= exp["min_input_min"]}
        if "settling_time_max" in exp:
            st = metrics["settling_time"]
            out["settling_time_max"] = {"limit": exp["settling_time_max"], "ok": st is not None and st <= exp["settling_time_max"]}
        if "Hd_increase_max" in exp:  # the law's storage function (Hd, Hd_new, ...) along the samples
            inc = metrics.get("Hd_max_increase")
            out["Hd_increase_max"] = {"limit": exp["Hd_increase_max"], "ok": inc is not None and inc <= exp["Hd_increase_max"]}
        return out

