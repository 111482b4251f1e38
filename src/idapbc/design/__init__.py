"""Designs (Md, Vd, J2, Kv), their matching equations and certificates."""

from idapbc.design._cable_designs import prop6_design, stiffness_6_30, target_from_lengths, theorem1_design
from idapbc.design._certificate import Certificate, Check, certify
from idapbc.design._design import Design, as_gain_matrix
from idapbc.design._pde_design import as_inertia_matrix, pde_potential_design
from idapbc.design._ph_design import PHDesign, certify_ph, ph_ida_design, ph_matching_pde, resolve_ph_target
from idapbc.design._potential import SHAPES, potential_shaping, resolve_target

__all__ = [
    "SHAPES",
    "Certificate",
    "Check",
    "Design",
    "PHDesign",
    "as_gain_matrix",
    "as_inertia_matrix",
    "certify",
    "certify_ph",
    "pde_potential_design",
    "ph_ida_design",
    "ph_matching_pde",
    "potential_shaping",
    "prop6_design",
    "resolve_ph_target",
    "resolve_target",
    "stiffness_6_30",
    "target_from_lengths",
    "theorem1_design",
]
