import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("idapbc", deadline=None, derandomize=True, max_examples=20, print_blob=True)
settings.load_profile("idapbc")


@pytest.fixture(autouse=True)
def _strict_numerics():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


@pytest.fixture(scope="session")
def planar():
    from idapbc.model import get_model

    return get_model("planar-ucdr")


@pytest.fixture(scope="session", autouse=True)
def _native_cache_dir(tmp_path_factory):
    """Compiled closed loops go to a cache under pytest's temporary root, kept between sessions."""
    import os

    path = tmp_path_factory.getbasetemp().parent / "idapbc-native-cache"
    old = os.environ.get("IDAPBC_CACHE_DIR")
    os.environ["IDAPBC_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("IDAPBC_CACHE_DIR", None)
    else:
        os.environ["IDAPBC_CACHE_DIR"] = old
