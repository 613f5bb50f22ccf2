"""PassThroughPoint: the port stays on the tool axis (a point-to-line bound on the shaft).

The contract shared with every fixture (bound after one tick, never growing from outside,
strict holds, free motion) is in test_fixtures.py; here: the geometry, the linearisation, the
correction inside ε, and that it is what keeps a steered shaft on the port.
"""

import math
import re

import numpy as np
import pytest

from vf_drake import (
    FixtureError,
    FollowInput,
    PassThroughPoint,
    Status,
    VirtualFixtureProblem,
)
from vf_drake.geometry import perpendicular_basis
from vf_drake.kinematics import FrameKinematics

from mixed_arm import Q0

H = 1e-3
EPS = 1e-4


def port_above(k, depth=0.04, off=0.0):
    """A port ``depth`` up the shaft from the tip, ``off`` (m) to the side of the axis."""
    side = perpendicular_basis(k.axis_W)[:, 0]
    return k.p_WF - depth * k.axis_W + off * side


def test_error_is_the_distance_from_the_port_to_the_axis_line(tip):
    axis = np.array([0.0, 0.6, -0.8])
    k = FrameKinematics(np.array([0.1, 0.2, 0.3]), np.eye(3), axis, np.zeros((6, 4)))
    side = np.array([1.0, 0.0, 0.0])  # ⊥ axis
    port = k.p_WF - 0.03 * axis + 0.002 * side
    fixture = PassThroughPoint("port", tip, port)
    assert fixture.error(k) == pytest.approx(0.002, abs=1e-12)
    # s < 0: the port is 30 mm behind the tip, up the shaft.
    assert fixture.axis_offset(k) == pytest.approx(-0.03, abs=1e-12)
    rows = fixture.compute_rows(k, np.zeros(6), H)
    assert rows.bound_offset.shape == (2,)
    assert np.linalg.norm(rows.bound_offset) == pytest.approx(0.002, abs=1e-12)
    # Sliding the port along the axis changes nothing.
    along = PassThroughPoint("port", tip, port + 0.05 * axis)
    assert along.error(k) == pytest.approx(0.002, abs=1e-12)


def test_linearisation_is_the_motion_of_the_axis_point_nearest_the_port(arm, tip, tip_kinematics):
    fixture = PassThroughPoint("port", tip, port_above(tip_kinematics, off=3e-5))
    problem = VirtualFixtureProblem(arm, [fixture])
    k = problem.FrameKinematics(Q0, "tip")
    rows = fixture.compute_rows(k, np.zeros(6), H)
    B = perpendicular_basis(k.axis_W)
    rng = np.random.default_rng(4)
    dq = rng.normal(size=Q0.size) * 2e-3
    naive = B.T @ k.J_WF[3:]  # the tip's own velocity, without ω × (s l̂)
    residuals, naive_residuals = [], []
    for scale in (1.0, 0.1):
        k_after = problem.FrameKinematics(Q0 + scale * dq, "tip")
        s = fixture.axis_offset(k_after)
        delta_after = B.T @ (k_after.p_WF + s * k_after.axis_W - fixture.point_W)
        residuals.append(
            np.linalg.norm(delta_after - rows.bound_matrix @ (scale * dq) - rows.bound_offset)
        )
        naive_residuals.append(
            np.linalg.norm(delta_after - naive @ (scale * dq) - rows.bound_offset)
        )
    # Exact to first order: a step 10× smaller leaves a residual ~100× smaller; the tip's
    # velocity alone is off to first order (only ~10× smaller).
    assert residuals[1] < residuals[0] / 50
    assert naive_residuals[1] > naive_residuals[0] / 20
    assert residuals[1] < 1e-2 * naive_residuals[1]


def test_inside_the_tolerance_the_correction_is_a_first_order_lag(tip, tip_kinematics):
    k = tip_kinematics
    # 5 µm off the axis: less than one tick's correction at correction_speed (10 µm).
    fixture = PassThroughPoint("port", tip, port_above(k, off=0.05 * EPS))
    rows = fixture.compute_rows(k, np.zeros(6), H)
    lateral = perpendicular_basis(k.axis_W).T @ rows.objective_target
    # h / τ = 1 ms / 10 ms of the way back per tick.
    np.testing.assert_allclose(lateral, -0.1 * rows.bound_offset, atol=1e-15)
    deadbeat = PassThroughPoint("port", tip, fixture.point_W, correction_time=0.0)
    rows = deadbeat.compute_rows(k, np.zeros(6), H)
    lateral = perpendicular_basis(k.axis_W).T @ rows.objective_target
    np.testing.assert_allclose(lateral, -rows.bound_offset, atol=1e-15)


def test_outside_the_tolerance_it_comes_back_at_the_correction_speed(tip, tip_kinematics):
    k = tip_kinematics
    fixture = PassThroughPoint("port", tip, port_above(k, off=20 * EPS))
    rows = fixture.compute_rows(k, np.zeros(6), H)
    lateral = perpendicular_basis(k.axis_W).T @ rows.objective_target
    assert np.linalg.norm(lateral) == pytest.approx(fixture.correction_speed * H, rel=1e-12)
    assert lateral @ rows.bound_offset < 0  # toward the port


def test_the_user_slides_the_shaft_through_the_port(tip, tip_kinematics):
    k = tip_kinematics
    fixture = PassThroughPoint("port", tip, port_above(k))
    V = np.r_[0.0, 0.0, 0.0, 0.004 * k.axis_W]
    rows = fixture.compute_rows(k, V, H)
    np.testing.assert_allclose(rows.objective_target, 0.004 * H * k.axis_W, atol=1e-15)


@pytest.mark.parametrize("representation", ["exact", "polyhedral"])
def test_the_port_holds_while_the_tip_is_steered_and_not_without_it(
    arm, tip, tip_kinematics, representation
):
    port = port_above(tip_kinematics)
    fixture = PassThroughPoint("port", tip, port, representation=representation)
    steer = FollowInput("steer", tip, components="translation")
    held = VirtualFixtureProblem(arm, [fixture, steer])
    free = VirtualFixtureProblem(arm, [FollowInput("steer", tip, components="translation")])
    if representation == "polyhedral":
        assert held.programs[0].num_constraint_rows == 8  # the paper's 8-gon
    worst = {}
    paths = {}
    for name, problem in (("held", held), ("free", free)):
        q = Q0.copy()
        errors, path = [], []
        for i in range(600):
            t = i * H
            # The tip sweeps a 6 mm circle across the axis in 0.6 s.
            v = 0.03 * np.array([-math.sin(10 * t), math.cos(10 * t), 0.0])
            result = problem.Solve(q, np.r_[0.0, 0.0, 0.0, v], H)
            assert result.report.status == Status.OK, result.report.message
            q = q + result.report.dq
            k = problem.FrameKinematics(q, "tip")
            errors.append(fixture.error(k))
            path.append(k.p_WF)
        worst[name] = max(errors)
        paths[name] = np.array(path)
    assert worst["held"] <= EPS + 1e-7
    assert worst["free"] > 10 * EPS  # without the fixture the shaft leaves the port
    # The tip goes where the surgeon steers it either way (a 6 mm circle).
    assert np.ptp(paths["held"], axis=0).max() > 5e-3
    assert np.max(np.linalg.norm(paths["held"] - paths["free"], axis=1)) < 1e-4


def test_parameters_are_validated(tip):
    with pytest.raises(
        FixtureError, match=re.escape("fixture 'port': correction_time must be ≥ 0; got -1.0")
    ):
        PassThroughPoint("port", tip, [0, 0, 0], correction_time=-1)
    with pytest.raises(FixtureError, match="fixture 'port': point_W must be 3 finite numbers"):
        PassThroughPoint("port", tip, [0, np.inf, 0])
    with pytest.raises(
        FixtureError, match=re.escape("fixture 'port': tolerance must be ≥ 0; got -0.1")
    ):
        PassThroughPoint("port", tip, [0, 0, 0], tolerance=-0.1)
