"""Meta-test: every public callable is documented, and every parameter is named in its docstring."""

import inspect

import pytest

import idapbc

PUBLIC = [(name, getattr(idapbc, name)) for name in idapbc.__all__]


@pytest.mark.parametrize(("name", "obj"), PUBLIC, ids=[n for n, _ in PUBLIC])
def test_public_object_is_documented(name, obj):
    if not (inspect.isfunction(obj) or inspect.isclass(obj)):
        return
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20, f"{name} has no docstring"
    if inspect.isfunction(obj):
        for pname, param in inspect.signature(obj).parameters.items():
            if param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
                continue
            assert pname in doc, f"{name}: parameter {pname!r} is not documented"
