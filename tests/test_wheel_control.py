"""Wheel kinematics (eqs. 16-34): steering angles and speeds realise a rigid chassis twist."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.simulation.wheel_control import (
    WheelController,
    WheelGeometry,
    contact_velocities,
    slip_angles,
    twist_from_wheels,
    wheel_commands,
    wheel_speeds_for,
)

GEOM = WheelGeometry()
twists = st.tuples(
    st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0)
).map(np.array)
angles = st.lists(st.floats(-math.pi / 2, math.pi / 2), min_size=4, max_size=4).map(np.array)


def _rigid_velocity(twist: np.ndarray, point: np.ndarray) -> np.ndarray:
    """v + ω × r in 3-D (independent of contact_velocities)."""
    v = np.array([twist[0], twist[1], 0.0])
    omega = np.array([0.0, 0.0, twist[2]])
    return (v + np.cross(omega, np.array([point[0], point[1], 0.0])))[:2]


@given(twists, angles)
@settings(max_examples=200, deadline=None)
def test_commanded_wheel_velocities_are_a_rigid_twist(twist, prev):
    cmd = wheel_commands(GEOM, twist, previous_steer=prev)
    assert np.all(np.abs(cmd.steer) <= GEOM.steer_limit + 1e-12)
    for i in range(4):
        v_cmd = cmd.wheel_speed[i] * GEOM.radius * np.array(
            [math.cos(cmd.steer[i]), math.sin(cmd.steer[i])]
        )
        expected = _rigid_velocity(twist, GEOM.positions[i])
        if np.linalg.norm(expected) >= GEOM.standstill_speed:
            np.testing.assert_allclose(v_cmd, expected, atol=1e-9)
        else:
            assert cmd.wheel_speed[i] == 0.0
            assert cmd.steer[i] == prev[i]  # held at standstill


@given(twists)
@settings(max_examples=100, deadline=None)
def test_twist_recovered_from_wheels(twist):
    cmd = wheel_commands(GEOM, twist)
    if np.min(cmd.contact_speed) < GEOM.standstill_speed:
        return
    np.testing.assert_allclose(twist_from_wheels(GEOM, cmd.steer, cmd.wheel_speed), twist,
                               atol=1e-9)


@given(twists)
@settings(max_examples=100, deadline=None)
def test_wheel_axles_meet_at_the_instantaneous_centre(twist):
    """Ackermann condition: every heading is perpendicular to the ray from the ICR."""
    if abs(twist[2]) < 1e-2:
        return
    icr = np.array([-twist[1] / twist[2], twist[0] / twist[2]])
    cmd = wheel_commands(GEOM, twist)
    for i in range(4):
        ray = GEOM.positions[i] - icr
        if np.linalg.norm(ray) * abs(twist[2]) < GEOM.standstill_speed:
            continue
        heading = np.array([math.cos(cmd.steer[i]), math.sin(cmd.steer[i])])
        assert abs(heading @ ray) <= 1e-9 * max(1.0, np.linalg.norm(ray))


def test_contact_velocities_match_paper_equations():
    vx, vy, r = 0.7, -0.3, 0.4
    vel = contact_velocities(GEOM, (vx, vy, r))
    l2, w = 1.15, 0.875
    # eqs. 16-17 (FL) and 20-21 (RR)
    np.testing.assert_allclose(vel[0], [vx - w * r, vy + l2 * r])
    np.testing.assert_allclose(vel[2], [vx + w * r, vy - 1.15 * r])


def test_reverse_flips_speed_not_angle():
    cmd = wheel_commands(GEOM, (-1.0, 0.0, 0.0))
    np.testing.assert_allclose(cmd.steer, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.wheel_speed, -1.0 / GEOM.radius)
    np.testing.assert_allclose(cmd.slip_angle, 0.0, atol=1e-12)


def test_lateral_motion_keeps_the_closest_branch():
    """Near ±90° the wheel does not flip-flop: it stays on the branch nearest the last angle."""
    left = wheel_commands(GEOM, (1e-3, 1.0, 0.0), previous_steer=np.full(4, 1.5))
    np.testing.assert_allclose(left.steer, math.atan2(1.0, 1e-3))
    right = wheel_commands(GEOM, (-1e-3, 1.0, 0.0), previous_steer=np.full(4, -1.5))
    assert np.all(right.steer < 0) and np.all(right.wheel_speed < 0)
    # both realise the same contact velocity
    for cmd in (left, right):
        vy = cmd.wheel_speed * GEOM.radius * np.sin(cmd.steer)
        np.testing.assert_allclose(vy, 1.0, atol=1e-9)


@given(twists, angles, st.floats(1e-3, 0.1))
@settings(max_examples=100, deadline=None)
def test_steering_rate_limit(twist, prev, dt):
    cmd = wheel_commands(GEOM, twist, previous_steer=prev, dt=dt)
    assert np.all(np.abs(cmd.steer - prev) <= GEOM.steer_rate_limit * dt + 1e-12)
    # the wheel speed is the projection of the wanted contact velocity on the heading
    np.testing.assert_allclose(
        cmd.wheel_speed * GEOM.radius,
        np.where(cmd.contact_speed >= GEOM.standstill_speed,
                 cmd.contact_speed * np.cos(cmd.beta - cmd.steer), 0.0),
        atol=1e-12,
    )


def test_controller_converges_to_target():
    ctl = WheelController(GEOM)
    twist = (0.5, 0.2, 0.3)
    for _ in range(200):
        cmd = ctl.update(twist, dt=0.01)
    np.testing.assert_allclose(cmd.steer, wheel_commands(GEOM, twist).steer, atol=1e-12)
    np.testing.assert_allclose(ctl.steer, cmd.steer)
    ctl.reset()
    np.testing.assert_allclose(ctl.steer, 0.0)


@given(twists, angles)
@settings(max_examples=100, deadline=None)
def test_wheel_speeds_for_is_the_projection_on_the_heading(twist, steer):
    speeds = wheel_speeds_for(GEOM, twist, steer)
    for i in range(4):
        heading = np.array([math.cos(steer[i]), math.sin(steer[i])])
        expected = _rigid_velocity(twist, GEOM.positions[i]) @ heading / GEOM.radius
        assert speeds[i] == pytest.approx(expected, abs=1e-9)
    cmd = wheel_commands(GEOM, twist)  # at the commanded angles: the commanded speeds
    moving = cmd.contact_speed >= GEOM.standstill_speed
    np.testing.assert_allclose(wheel_speeds_for(GEOM, twist, cmd.steer)[moving],
                               cmd.wheel_speed[moving], atol=1e-9)


def test_slip_angle_modulo_pi():
    np.testing.assert_allclose(slip_angles([0.3, math.pi], [0.1, 0.0]), [0.2, 0.0], atol=1e-12)


def test_geometry_from_dimensions_and_validation():
    g = WheelGeometry.from_dimensions(1.0, 1.5, 0.8, 0.3)
    np.testing.assert_allclose(g.positions, [[1.5, 0.8], [1.5, -0.8], [-1.0, -0.8], [-1.0, 0.8]])
    with pytest.raises(ValidationError, match="radius"):
        WheelGeometry(radius=-1.0)
    with pytest.raises(ValidationError, match="steer_limit"):
        WheelGeometry(steer_limit=1.0)
    with pytest.raises(ValidationError, match="positions"):
        WheelGeometry(positions=np.zeros((3, 2)))
    with pytest.raises(ValidationError, match="twist"):
        wheel_commands(GEOM, (1.0, float("nan"), 0.0))
    with pytest.raises(ValidationError, match="dt"):
        wheel_commands(GEOM, (1.0, 0.0, 0.0), dt=0.0)
