"""Guaranteed input bounds (Chapter 5): interval enclosures, Theorem 2, Remarks 5-6, Theorems 3-4."""

from idapbc.bounds._bnb import Budget, EigenQuantity, Enclosure, Quantity, Region, RegionError, ScalarQuantity, maximize, minimize
from idapbc.bounds._interval import IntervalProgram, UnsupportedExpression, symmetric_eigen_enclosure

__all__ = [
    "Budget", "EigenQuantity", "Enclosure", "IntervalProgram", "Quantity", "Region", "RegionError", "ScalarQuantity",
    "UnsupportedExpression", "maximize", "minimize", "symmetric_eigen_enclosure",
]
