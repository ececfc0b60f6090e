"""Route deviation (``tipguard.control.route``, ``metrics.route_deviation``): the angle
of a commanded twist against the nominal's, against the arc geometry it stands for."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from tipguard.control.route import ROUTE_LENGTH_M, route_angle
from tipguard.experiments.metrics import route_deviation

speeds = st.floats(-2.0, 2.0)


@given(speeds, speeds, speeds, st.floats(0.01, 10.0))
def test_a_twist_scaled_along_the_nominal_drives_its_route(vx, vy, wz, lam):
    twist = np.array([vx, vy, wz])
    if np.linalg.norm(twist * [1.0, 1.0, ROUTE_LENGTH_M]) < 1e-2:
        return
    assert route_angle(lam * twist, twist) < 1e-6
    assert abs(route_angle(-twist, twist) - np.pi) < 1e-6


def test_the_angle_is_that_of_the_arc_directions():
    """A straight drive against a turn on the spot is a right angle; a crab at 45° against
    the straight drive is 45°; ψ̇ counts as the speed 1 m out (v = 1 m/s against
    ψ̇ = 1 rad/s at the same v: 45°)."""
    assert abs(route_angle([1.0, 0.0, 0.0], [0.0, 0.0, 0.5]) - np.pi / 2) < 1e-12
    assert abs(route_angle([1.0, 1.0, 0.0], [2.0, 0.0, 0.0]) - np.pi / 4) < 1e-12
    assert abs(route_angle([1.0, 0.0, 1.0], [1.0, 0.0, 0.0]) - np.pi / 4) < 1e-12
    assert route_angle([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]) == 0.0  # a stop follows any route


def test_the_run_figure_weights_the_angle_by_the_commanded_speed():
    nominal = np.tile([1.0, 0.0, 0.0], (4, 1))
    command = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.5, 0.0, 0.0]])
    mean, worst = route_deviation(command, nominal)
    speeds = np.array([1.0, 0.0, np.sqrt(2.0), 0.5])
    assert abs(mean - 45.0 * speeds[2] / speeds.sum()) < 1e-9
    assert abs(worst - 45.0) < 1e-9
    assert route_deviation(np.zeros((0, 3)), np.zeros((0, 3))) == (0.0, 0.0)
