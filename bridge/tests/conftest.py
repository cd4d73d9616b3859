import os
import random
import warnings

import pytest

warnings.filterwarnings("ignore", message=".*Adroit.*")


@pytest.fixture
def domain() -> int:
    """A DDS domain of the test's own, so parallel runs on one machine do not hear each other."""
    return random.Random(os.getpid() ^ random.getrandbits(16)).randint(100, 200)
