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
