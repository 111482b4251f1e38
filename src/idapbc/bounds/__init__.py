"""Guaranteed input bounds (Chapter 5): interval enclosures, Theorem 2, Remarks 5-6, Theorems 3-4.

Layer: ``control > bounds > numeric`` (imports design, model, errors; the control laws of Theorems 3-4 call
:func:`optimal_ju` / :func:`kbar_scaling` or their SymPy forms).  Scenario-level studies (a simulated run beside
the bounds, gain selection) are in :mod:`idapbc.scenarios` (``bounds_study``, ``tune_gain``).
"""

from idapbc.bounds._excursion import axis_excursions
from idapbc.bounds._guaranteed import BoundsBudget, GuaranteedInputs, chain_range, guaranteed_inputs
from idapbc.bounds._inputs import InputEnclosure, enclose_inputs, law_expressions, sample_inputs
from idapbc.bounds._invariant import InvariantRegion, check_hd_decreases, hd_level, invariant_region, periodic_coordinates
from idapbc.bounds._progress import BoundsProgress
from idapbc.bounds._theorem2 import Theorem2Bounds, design_region, excursions, theorem2_bounds
from idapbc.bounds._theorem3 import (
    KBar,
    OptimalJu,
    kbar_expressions,
    kbar_scaling,
    optimal_ju,
    optimal_ju_expressions,
    script_Y,
    skew_from_vector,
)
from idapbc.expr import (
    Budget,
    EigenQuantity,
    Enclosure,
    IntervalProgram,
    MeanValueProgram,
    Progress,
    Quantity,
    Region,
    RegionError,
    ScalarQuantity,
    UnsupportedExpression,
    maximize,
    minimize,
    symmetric_eigen_enclosure,
)

__all__ = [
    "BoundsBudget", "BoundsProgress", "GuaranteedInputs", "InputEnclosure", "InvariantRegion", "Progress", "chain_range",
    "enclose_inputs", "guaranteed_inputs", "hd_level", "invariant_region", "law_expressions", "sample_inputs",
    "Budget", "EigenQuantity", "axis_excursions", "KBar", "OptimalJu", "kbar_expressions", "kbar_scaling", "optimal_ju", "optimal_ju_expressions", "script_Y", "skew_from_vector", "Enclosure", "IntervalProgram", "MeanValueProgram", "Quantity", "Region", "RegionError", "ScalarQuantity",
    "Theorem2Bounds", "UnsupportedExpression", "design_region", "excursions", "maximize", "minimize",
    "symmetric_eigen_enclosure", "theorem2_bounds", "check_hd_decreases", "periodic_coordinates",
]
