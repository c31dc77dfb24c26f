"""Session fixtures: the built-in reference arm and a seeded generator."""

from __future__ import annotations

import numpy as np
import pytest

from planner import Robot, load_builtin_robot


@pytest.fixture(scope="session")
def arm3() -> Robot:
    """The built-in 3-DOF reference arm."""
    return load_builtin_robot("arm3")


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (seed 0)."""
    return np.random.default_rng(0)
