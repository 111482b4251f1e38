"""idapbc: IDA-PBC for underactuated mechanical systems, cable-driven robots first.

The flow (``DESIGN.md``): model -> design -> certificate -> compile ->
controller -> simulate -> trajectory -> report.

>>> import idapbc
>>> sc = idapbc.load_scenario("planar-ucdr", ["simulation.t_final=2"])
>>> sc.certificate.ok
True
"""

from importlib import import_module
from typing import Any

# name -> the module that defines it: imported at first use (PEP 562), so ``import idapbc`` and the command
# line load only what they touch (bounds/SciPy's optimisers, the plots' matplotlib, numba, ... on demand)
_LAZY = {
    **dict.fromkeys(("bounds", "pde"), ""),
    **dict.fromkeys(("kbar_scaling", "optimal_ju", "theorem2_bounds"), "idapbc.bounds"),
    **dict.fromkeys(("IDAPBCController", "InputBounds", "PHController"), "idapbc.control"),
    **dict.fromkeys(("Certificate", "Check", "Design", "PHDesign", "certify", "certify_ph", "pde_potential_design",
                     "ph_ida_design", "potential_shaping", "resolve_target"), "idapbc.design"),
    **dict.fromkeys(("BoundsError", "CertificateError", "DesignError", "EquilibriumError", "IdapbcError", "ModelError",
                     "ScenarioError", "SimulationError"), "idapbc.errors"),
    "prove_zero": "idapbc.expr",
    **dict.fromkeys(("CableRobot", "MechanicalModel", "PortHamiltonianModel", "equilibrium_tools", "get_model",
                     "get_ph_model", "left_annihilator", "list_models", "list_ph_models"), "idapbc.model"),
    **dict.fromkeys(("CompiledDesign", "CompiledModel", "compile_design", "compile_model"), "idapbc.numeric"),
    **dict.fromkeys(("Scenario", "list_scenarios", "load_scenario"), "idapbc.scenarios"),
    **dict.fromkeys(("BatchResult", "NativeLoop", "SimOptions", "Trajectory", "compile_closed_loop", "simulate"),
                    "idapbc.sim"),
}


def __getattr__(name: str) -> Any:
    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module 'idapbc' has no attribute {name!r}")
    value = import_module(f"idapbc.{name}") if where == "" else getattr(import_module(where), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = [
    "BatchResult",
    "BoundsError",
    "CableRobot",
    "Certificate",
    "CertificateError",
    "Check",
    "CompiledDesign",
    "CompiledModel",
    "Design",
    "DesignError",
    "EquilibriumError",
    "IDAPBCController",
    "IdapbcError",
    "InputBounds",
    "MechanicalModel",
    "PHController",
    "PHDesign",
    "PortHamiltonianModel",
    "ModelError",
    "NativeLoop",
    "Scenario",
    "ScenarioError",
    "SimOptions",
    "SimulationError",
    "Trajectory",
    "bounds",
    "certify",
    "certify_ph",
    "compile_closed_loop",
    "compile_design",
    "compile_model",
    "equilibrium_tools",
    "get_model",
    "kbar_scaling",
    "get_ph_model",
    "left_annihilator",
    "list_models",
    "list_ph_models",
    "list_scenarios",
    "load_scenario",
    "optimal_ju",
    "pde",
    "pde_potential_design",
    "ph_ida_design",
    "potential_shaping",
    "prove_zero",
    "resolve_target",
    "simulate",
    "theorem2_bounds",
]
