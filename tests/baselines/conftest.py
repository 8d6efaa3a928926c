"""Shared fixtures of the baseline-planner tests (Method 1 `wpinv`, Method 2 `pnn`)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.robot.model import RobotModel
from planner.world.scenario import Scenario, load_scenario


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return load_scenario("bridge-i")


@pytest.fixture(scope="session")
def model(scenario: Scenario) -> RobotModel:
    return scenario.model()


@pytest.fixture(scope="session")
def q_mid(scenario: Scenario) -> np.ndarray:
    """Every joint at the middle of its range: the WLN weights are exactly 1 there."""
    lim = scenario.limits
    return 0.5 * (lim.q_min + lim.q_max)
