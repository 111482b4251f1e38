"""Symbolic utilities shared by every layer (no knowledge of models)."""

from idapbc.expr._fast import (
    fast_gradient,
    fast_hessian,
    fast_jacobian,
    fingerprint,
    from_symengine,
    numpy_function,
    rebuild_unevaluated,
    rename_unevaluated,
    to_symengine,
)
from idapbc.expr._parse import FUNCTIONS, ExpressionError, parse_expression, parse_matrix
from idapbc.expr._timeout import BudgetExceeded, time_limit
from idapbc.expr._zero import ZeroProof, prove_zero
from idapbc.expr._zero import _algebraize as algebraize
from idapbc.expr._zero import _exact as exact

__all__ = ["algebraize", "exact", "fast_gradient", "fingerprint", "fast_hessian", "fast_jacobian", "from_symengine", "numpy_function", "rebuild_unevaluated", "rename_unevaluated", "to_symengine", "FUNCTIONS", "BudgetExceeded", "ExpressionError", "ZeroProof", "parse_expression", "parse_matrix", "prove_zero", "time_limit"]
