"""Symbolic utilities shared by every layer (no knowledge of models)."""

from idapbc.expr._timeout import BudgetExceeded, time_limit
from idapbc.expr._zero import ZeroProof, prove_zero

__all__ = ["BudgetExceeded", "ZeroProof", "prove_zero", "time_limit"]
