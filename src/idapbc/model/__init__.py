"""Models: mechanical port-Hamiltonian systems and the cable-robot builder."""

from idapbc.model import (
    _cable_presets,  # noqa: F401  (registers spidercam, aras-ucdr, aras-cam)
    _damped_presets,  # noqa: F401  (registers aras-ucdr-damped, spatial-ucdr-damped)
)
from idapbc.model._annihilator import clear_row_denominators, left_annihilator
from idapbc.model._cable import KINDS, CableRobot, rotation_matrix
from idapbc.model._catalog import get_model, list_models, planar_ucdr_robot, register_model
from idapbc.model._distribution import (
    distribute,
    distribute_footprint,
    distribute_tensions,
    reference_tensions,
    work_layout,
)
from idapbc.model._equilibrium import EquilibriumTools, equilibrium_tools
from idapbc.model._files import MODEL_FILE_LOADERS, load_model_file, register_model_file
from idapbc.model._mechanical import MechanicalModel, momentum_symbols
from idapbc.model._ph_catalog import get_ph_model, list_ph_models, load_ph_table, register_ph_model
from idapbc.model._port_hamiltonian import PortHamiltonianModel
from idapbc.model._robotfile import load_robot, robot_from_dict
from idapbc.model._statics import Pose, Statics, WorkspaceMap, aras_theta, statics

__all__ = [
    "distribute",
    "distribute_footprint",
    "distribute_tensions",
    "reference_tensions",
    "work_layout",
    "KINDS",
    "MODEL_FILE_LOADERS",
    "CableRobot",
    "EquilibriumTools",
    "MechanicalModel",
    "Pose",
    "Statics",
    "WorkspaceMap",
    "aras_theta",
    "statics",
    "PortHamiltonianModel",
    "equilibrium_tools",
    "get_model",
    "get_ph_model",
    "clear_row_denominators",
    "left_annihilator",
    "list_models",
    "load_robot",
    "robot_from_dict",
    "list_ph_models",
    "load_model_file",
    "load_ph_table",
    "momentum_symbols",
    "planar_ucdr_robot",
    "register_model",
    "register_model_file",
    "register_ph_model",
    "rotation_matrix",
]

from idapbc.model import _benchmarks as _benchmarks  # noqa: E402,F401  (registers the benchmark systems)
from idapbc.model import _system_file as _system_file  # noqa: E402,F401  (registers the [system] file loader)
