import numpy as np
import pytest

from bpm_control import Arm


@pytest.fixture(scope="session")
def arm() -> Arm:
    return Arm.default()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
