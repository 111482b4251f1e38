"""Designs (Md, Vd, J2, Kv), their matching equations and certificates."""

from idapbc.design._cable_designs import prop6_design, stiffness_6_30, target_from_lengths, theorem1_design
from idapbc.design._certificate import Certificate, Check, certify
from idapbc.design._design import Design, as_gain_matrix
from idapbc.design._potential import SHAPES, potential_shaping, resolve_target

__all__ = ["SHAPES", "Certificate", "Check", "Design", "as_gain_matrix", "certify", "potential_shaping", "prop6_design",
           "resolve_target", "stiffness_6_30", "target_from_lengths", "theorem1_design"]
