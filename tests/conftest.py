"""Shared test fixtures: a small mixed revolute/prismatic arm and its tool frame."""

import numpy as np
import pytest

from vf_drake import TaskFrame, VirtualFixtureProblem
from vf_drake.fixtures import FollowInput

from mixed_arm import Q0, make_mixed_arm


@pytest.fixture(scope="session")
def arm():
    """The finalized 7-joint mixed arm (shared, read-only)."""
    return make_mixed_arm()


@pytest.fixture(scope="session")
def tip():
    """The arm's tool-tip task frame (axis = tool z)."""
    return TaskFrame("tip", "tool")


@pytest.fixture(scope="session")
def tip_kinematics(arm, tip):
    """The tip's kinematics at Q0."""
    return VirtualFixtureProblem(arm, [FollowInput("free", tip)]).FrameKinematics(Q0, "tip")


@pytest.fixture
def q0():
    return Q0.copy()


def pytest_configure(config):
    np.set_printoptions(precision=6, suppress=True)
