"""[system] model files: whitelist parsing and error messages (file, key, text, position)."""

import pytest

from idapbc.errors import ModelError
from idapbc.model import load_model_file

GOOD = """
[system]
coordinates = ["q1", "q2"]
parameters = { m = 1.0, l = 0.5, g = 9.81 }
M = [["m*l**2 + 1", "m*l*cos(q2)"], ["m*l*cos(q2)", "m*l**2"]]
V = "m*g*l*cos(q2)"
G = [["1"], ["0"]]
R = [["0.1", "0"], ["0", "0.05"]]
"""


def _write(tmp_path, text, name="sys.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_good_file(tmp_path):
    m = load_model_file(_write(tmp_path, GOOD))
    assert m.name == "sys" and m.n == 2 and m.m == 1 and m.has_damping
    assert m.params == {"m": 1.0, "l": 0.5, "g": 9.81}


@pytest.mark.parametrize(("old", "new", "pattern"), [
    ('V = "m*g*l*cos(q2)"', 'V = "m*g*l*cos(q2) + __import__(1)"',
     r"sys.toml: system.V: only the functions .* may be called: '__import__\(1\)' at position 16"),
    ('V = "m*g*l*cos(q2)"', 'V = "m*g*h"', r"system.V: unknown name .*'h' at position 4 in 'm\*g\*h'"),
    ('V = "m*g*l*cos(q2)"', 'V = "m*g*(l"', r"system.V: 'm\*g\*\(l' is not a formula: syntax error at position"),
    ('["m*l*cos(q2)", "m*l**2"]]', '["m*l*cos(q2)", "m.l"]]', r"system.M\[1\]\[1\]: Attribute is not allowed"),
    ('G = [["1"], ["0"]]', 'G = [["1"]]', r"system.G has 1 rows, expected 2"),
    ('R = [["0.1", "0"], ["0", "0.05"]]', 'R = [["0.1"]]\nfoo = 1', r"system.R is 1x1, expected 2x2"),
    ('parameters = { m = 1.0, l = 0.5, g = 9.81 }', 'parameters = { m = 1.0, l = "x", g = 9.81 }', r"parameters.l = 'x' is not a number"),
    ('coordinates = ["q1", "q2"]', 'coordinates = ["q1", "sin"]', r"reserved function"),
])
def test_errors_name_file_key_text_position(tmp_path, old, new, pattern):
    assert old in GOOD
    with pytest.raises(ModelError, match=pattern):
        load_model_file(_write(tmp_path, GOOD.replace(old, new)))


def test_all_problems_reported_at_once(tmp_path):
    text = GOOD.replace('V = "m*g*l*cos(q2)"', 'V = "h"').replace('G = [["1"], ["0"]]', 'G = [["1"], ["eval(1)"]]') + "extra = 1\n"
    with pytest.raises(ModelError) as exc:
        load_model_file(_write(tmp_path, text))
    assert len(exc.value.problems) == 3
    assert any("unknown key" in p and "system.extra" in p for p in exc.value.problems)


def test_missing_keys_and_not_positive_M(tmp_path):
    with pytest.raises(ModelError, match="needs 'V'"):
        load_model_file(_write(tmp_path, GOOD.replace('V = "m*g*l*cos(q2)"\n', "")))
    with pytest.raises(ModelError, match="not positive definite"):
        load_model_file(_write(tmp_path, GOOD.replace('"m*l**2 + 1"', '"-1"')))
