"""Scenarios for port-Hamiltonian models (A.1): model -> design (2.3)-(2.6) -> certificate -> run.

Selected automatically when ``[model] name`` is in the port-Hamiltonian
catalog (``maglev``, ``mems-switch``, ``food-chain``) or ``[model] file`` holds
a ``[port-hamiltonian]`` table.  ``[design]``::

    method = "ph-ida"
    Jd = [["0", "0", "-alpha"], ...]   # formulas in states, parameters, constants
    Rd = [[...]]                       # optional, default R
    constants = { alpha = 2.0 }        # design constants used in Jd, Rd
    target = ["null", 0.5, 0.0]        # x*; "null" solved from g_perp f(x*) = 0
    shape = "quadratic"                # or "lncosh"
    gains = 5.0                        # k (one number or one per first integral)
    degree = 3                         # default ansatz basis degree
    basis = ["log(x1)", ...]           # optional extra basis functions

``[simulation] q0`` is the initial state ``x0`` (there is no ``p0``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from idapbc._cache import Pieces
from idapbc._io import read_toml
from idapbc.control import InputBounds, PHController
from idapbc.design import Certificate, PHDesign, certify_ph, ph_ida_design
from idapbc.errors import IdapbcError, ModelError, ScenarioError
from idapbc.expr import DEFAULT_TIME_LIMIT, DEFAULT_WORK, parse_expression, parse_matrix
from idapbc.model import PortHamiltonianModel, get_ph_model, list_ph_models, load_model_file
from idapbc.numeric import CompiledPHDesign, compile_ph_design
from idapbc.pde import default_basis
from idapbc.scenarios._config import register_choice, register_keys
from idapbc.scenarios._notebook import scenario_html, scenario_repr
from idapbc.scenarios._scenario import register_scenario_kind
from idapbc.sim import SimOptions, Trajectory, simulate

__all__ = ["PHScenario"]

register_keys("design", {"Jd": "formula_matrix", "Rd": "formula_matrix", "constants": "params", "basis": "formulas",
                         "degree": "int"})
register_choice("design.method", "ph-ida")


def _model_path(config: Mapping[str, Any], base: Path | None) -> Path | None:
    file = config.get("model", {}).get("file")
    if file is None:
        return None
    path = Path(file)
    return base / path if not path.is_absolute() and base is not None else path


@register_scenario_kind
def _select(config: Mapping[str, Any], base: Path | None) -> type | None:
    model = config.get("model", {})
    if model.get("name") in list_ph_models():
        return PHScenario
    path = _model_path(config, base)
    if path is not None and path.is_file():
        try:
            data = read_toml(path, str(path), ScenarioError)
        except IdapbcError:
            return None  # the mechanical loader reports the file's problem
        if "port-hamiltonian" in data:
            return PHScenario
    return None


@dataclass(frozen=True, eq=False)
class PHScenario(Pieces):
    """A validated port-Hamiltonian scenario; pieces are built once and reused (like :class:`Scenario`)."""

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
    def model(self) -> PortHamiltonianModel:
        sec = self._section("model")
        if ("name" in sec) == ("file" in sec):
            raise ScenarioError(f"{self.source}: [model] needs either name = \"<catalog name>\" or file = \"<model file>\"")
        try:
            if "file" in sec:
                model = load_model_file(_model_path(self.config, self.base_dir))  # type: ignore[arg-type]
                if not isinstance(model, PortHamiltonianModel):
                    raise ScenarioError(f"{self.source}: model file {sec['file']!r} is not a [port-hamiltonian] model")
            else:
                model = get_ph_model(sec["name"])
            return model.with_params(sec["params"]) if sec.get("params") else model
        except ModelError as exc:
            raise ScenarioError([f"model: {p}" for p in exc.problems]) from exc

    @cached_property
    def design(self) -> PHDesign:
        start = time.perf_counter()
        sec = self._section("design")
        model = self.model
        if sec.get("method", "ph-ida") != "ph-ida":
            raise ScenarioError(f"design.method: {sec['method']!r} is not available for port-Hamiltonian models; use \"ph-ida\"")
        for key in ("Jd", "target"):
            if key not in sec:
                raise ScenarioError(f"{self.source}: [design] needs {key} for a port-Hamiltonian model")
        consts = sec.get("constants", {})
        clash = sorted(set(consts) & (set(model.params) | set(model.state_names)))
        if clash:
            raise ScenarioError(f"design.constants: {clash} already name states or parameters of {model.name!r}")
        table: dict[str, sp.Symbol] = {s.name: s for s in model.states}
        table.update({s.name: s for s in model.parameters})
        cs = {c: sp.Symbol(c, real=True) for c in consts}
        table.update(cs)
        subs = {cs[c]: sp.Rational(str(v)) for c, v in consts.items()}
        smooth = {"smooth_in": model.states, "derivatives": "the design solves (2.3) symbolically and certifies Hd by its "
                                                            "gradient and Hessian"}
        try:
            Jd = parse_matrix(sec["Jd"], table, where=f"{self.source}: design.Jd", **smooth).subs(subs)
            Rd = parse_matrix(sec["Rd"], table, where=f"{self.source}: design.Rd", **smooth).subs(subs) if "Rd" in sec else None
            extra = [parse_expression(b, table, where=f"{self.source}: design.basis[{i}]", **smooth).subs(subs)
                     for i, b in enumerate(sec.get("basis", []))]
        except IdapbcError as exc:
            raise ScenarioError(list(exc.problems)) from exc
        if len(sec["target"]) != model.n:
            raise ScenarioError(f"design.target has {len(sec['target'])} entries, expected {model.n} ({list(model.state_names)})")
        Rd_m = sp.Matrix(model.R) if Rd is None else Rd
        fields_ = list(model.g_perp * (Jd - Rd_m)) + list(model.grad_H)
        basis = default_basis(fields_, list(model.states), sec.get("degree", 2))
        basis = list(dict.fromkeys(basis + [sp.expand(b) for b in extra]))
        gains = sec.get("gains", {"k": 1.0})
        if set(gains) != {"k"}:
            raise ScenarioError(f"design.gains: use k = <number or list> for port-Hamiltonian designs, got {sorted(gains)}")
        design = ph_ida_design(model, list(sec["target"]), Jd, Rd, basis=basis, shape=sec.get("shape", "quadratic"),
                               gains=gains["k"], constants=consts)
        self.timings["design_s"] = time.perf_counter() - start
        return design

    def certify_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`certify_ph` from ``[certificate]``."""
        sec = self._section("certificate")
        return {"budget": sec.get("budget", DEFAULT_WORK), "time_limit": sec.get("time_limit", DEFAULT_TIME_LIMIT),
                "accept_unproved": sec.get("accept_unproved", False)}

    @cached_property
    def certificate(self) -> Certificate:
        start = time.perf_counter()
        cert = certify_ph(self.design, **self.certify_options())
        self.timings["certify_s"] = time.perf_counter() - start
        return cert

    @cached_property
    def compiled(self) -> CompiledPHDesign:
        _ = self.certificate  # compile only certified designs
        start = time.perf_counter()
        cd = compile_ph_design(self.design)
        self.timings["compile_s"] = time.perf_counter() - start
        return cd

    @cached_property
    def bounds(self) -> InputBounds:
        sec = self._section("bounds")
        m = self.model
        return InputBounds.create(m.m, sec.get("lower"), sec.get("upper"), names=m.input_names)

    @cached_property
    def controller(self) -> PHController:
        return PHController(self.compiled, self.bounds)

    def run(self) -> Trajectory:
        """Simulate the closed loop; metrics include certificate, target, timings and expectations."""
        sim = self._section("simulation")
        model = self.model
        if "q0" not in sim:
            raise ScenarioError(f"{self.source}: [simulation] needs q0 (the initial state, {model.n} numbers)")
        if "p0" in sim:
            raise ScenarioError(f"{self.source}: simulation.p0 does not apply to a port-Hamiltonian model (q0 is the state)")
        plant_params = self._section("plant").get("params", {})
        unknown = sorted(set(plant_params) - set(model.params))
        if unknown:
            raise ScenarioError(f"plant.params: unknown parameter(s) {unknown}; the model's parameters are {sorted(model.params)}")
        controller = self.controller
        start = time.perf_counter()
        options = SimOptions(method=sim.get("method", "LSODA"), rtol=sim.get("rtol", 1e-8), atol=sim.get("atol", 1e-10),
                             samples=sim.get("samples"), backend="scipy")
        traj = simulate(controller, sim["q0"], sim.get("t_final", 10.0), options=options, plant_params=plant_params)
        timings = {k: self.timings.get(k, 0.0) for k in ("design_s", "certify_s", "compile_s")}
        timings["simulate_s"] = time.perf_counter() - start
        metrics = dict(traj.metrics)
        metrics["certificate"] = self.certificate.to_dict()
        metrics["target"] = list(self.design.target)
        metrics["timings"] = timings
        exp = self._section("expected")
        out: dict[str, dict[str, Any]] = {}
        if "final_error_max" in exp:
            out["final_error_max"] = {"limit": exp["final_error_max"], "ok": metrics["final_error"] <= exp["final_error_max"]}
        if "min_input_min" in exp:
            out["min_input_min"] = {"limit": exp["min_input_min"], "ok": float(np.min(metrics["min_input"])) >= exp["min_input_min"]}
        if "settling_time_max" in exp:
            st = metrics["settling_time"]
            out["settling_time_max"] = {"limit": exp["settling_time_max"], "ok": st is not None and st <= exp["settling_time_max"]}
        metrics["expectations"] = out
        meta = dict(traj.meta, scenario=self.name, source=self.source, design=self.design.describe(),
                    constants=self.design.constants, certificate_status=self.certificate.status)
        return traj.replace(metrics=metrics, meta=meta)
