"""idapbc: IDA-PBC for underactuated mechanical systems, cable-driven robots first.

The flow (``DESIGN.md``): model -> design -> certificate -> compile ->
controller -> simulate -> trajectory -> report.

>>> import idapbc
>>> sc = idapbc.load_scenario("planar-ucdr", ["simulation.t_final=2"])
>>> sc.certificate.ok
True
"""

from idapbc import bounds, pde
from idapbc.bounds import kbar_scaling, optimal_ju, theorem2_bounds
from idapbc.control import IDAPBCController, InputBounds, PHController
from idapbc.design import (
    Certificate,
    Check,
    Design,
    PHDesign,
    certify,
    certify_ph,
    pde_potential_design,
    ph_ida_design,
    potential_shaping,
    resolve_target,
)
from idapbc.errors import (
    BoundsError,
    CertificateError,
    DesignError,
    EquilibriumError,
    IdapbcError,
    ModelError,
    ScenarioError,
    SimulationError,
)
from idapbc.expr import prove_zero
from idapbc.model import (
    CableRobot,
    MechanicalModel,
    PortHamiltonianModel,
    equilibrium_tools,
    get_model,
    get_ph_model,
    left_annihilator,
    list_models,
    list_ph_models,
)
from idapbc.numeric import CompiledDesign, CompiledModel, compile_design, compile_model
from idapbc.scenarios import Scenario, list_scenarios, load_scenario
from idapbc.sim import BatchResult, NativeLoop, Trajectory, compile_closed_loop, simulate, simulate_batch, simulate_ph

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
    "simulate_ph",
    "simulate_batch",
    "theorem2_bounds",
]
