import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from idapbc.expr import ExpressionError, parse_expression, parse_matrix

q, m, t = sp.symbols("q m t", real=True)


def test_formulas_parse_to_sympy():
    assert parse_expression("m*9.81*(1 - cos(q))", [q, m]) == 9.81 * m * (1 - sp.cos(q))
    assert parse_expression("-q**2/2 + sqrt(m) + pi", [q, m]) == -(q**2) / 2 + sp.sqrt(m) + sp.pi
    assert parse_expression(3, [q]) == 3
    assert parse_matrix([["1", "q"], ["q", "m"]], [q, m]) == sp.Matrix([[1, q], [q, m]])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("__import__('os').system('true')", "only the functions"),
        ("q.real", "Attribute is not allowed"),
        ("z + 1", "unknown name"),
        ("q[0]", "Subscript is not allowed"),
        ("q > 1", "Compare is not allowed"),
        ("'abc'", "only finite numbers"),
        ("q +* 2", "syntax error"),
        ("lambda: 1", "Lambda is not allowed"),
        ("", "empty expression"),
        ("sin(x=q)", "positional arguments only"),
    ],
)
def test_rejections_name_text_and_position(text, message):
    with pytest.raises(ExpressionError) as err:
        parse_expression(text, [q, m], where="sys.toml: V")
    assert "sys.toml: V" in str(err.value)
    assert message in str(err.value)


def test_error_position_points_at_offender():
    with pytest.raises(ExpressionError, match=r"'zz' at position 4"):
        parse_expression("q + zz*2", [q])


@given(st.integers(-50, 50), st.integers(1, 9))
def test_integer_arithmetic_is_exact(a, b):
    assert parse_expression(f"({a})/{b} + q", [q]) == sp.Rational(a, b) + q
