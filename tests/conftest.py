"""Shared test fixtures: a small mixed revolute/prismatic arm and its tool frame."""

import importlib
import pkgutil

import numpy as np
import pytest

import vf_drake
from vf_drake import TaskFrame, VirtualFixtureProblem
from vf_drake.fixtures import FollowInput

from mixed_arm import Q0, make_mixed_arm


def _import_every_vf_drake_module():
    """Imports every module of vf_drake (an optional one only where its extra is installed).

    Hypothesis draws some examples from the literals of the project's imported modules (its
    "local constants"), so a module that an earlier test imported lazily changed the examples
    of every property test after it: the same derandomised test ran different examples alone
    and in the full suite, and in two full-suite runs. With every module imported first, the
    examples depend only on the test (and on which extras are installed).
    """
    for module in pkgutil.walk_packages(vf_drake.__path__, "vf_drake."):
        try:
            importlib.import_module(module.name)
        except ImportError:  # an optional extra (the bench's mink) that is not installed
            pass


_import_every_vf_drake_module()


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
