"""Test configuration: float64 JAX (the project's standard) and fixed random seeds."""

import random

import numpy as np
import pytest

import minmaxpid._jax  # noqa: F401  (enables float64 before any array is made)


@pytest.fixture(autouse=True)
def _fixed_seeds():
    # Tests draw from explicit generators; seeding the global ones too keeps any stray draw stable.
    random.seed(0)
    np.random.seed(0)
    yield
