import numpy as np
import pytest

from mjexo.arm import PAPER_MODEL, load_arm


@pytest.fixture(scope="session")
def arm():
    return load_arm(PAPER_MODEL)


@pytest.fixture
def rng():
    return np.random.default_rng(20240424)  # fixed seed: the same draws on every run
