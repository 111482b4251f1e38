"""Pytest set-up shared by the doctests in src/ and the tests in tests/."""

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _native_cache_dir(tmp_path_factory):
    """Compiled closed loops go to a cache under pytest's temporary root, kept between sessions
    (numba's cache needs the generated files on disk; a second session does not recompile)."""
    path = tmp_path_factory.getbasetemp().parent / "idapbc-native-cache"
    old = os.environ.get("IDAPBC_CACHE_DIR")
    os.environ["IDAPBC_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("IDAPBC_CACHE_DIR", None)
    else:
        os.environ["IDAPBC_CACHE_DIR"] = old
