"""The posture-backed free arm (eq. A3): the posture effect G against finite differences
of the numpy load formula with the arm's RNEA, its error bound against the payload box's
vertices, and the direction gate."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tipguard.control.load_model import LoadModel
from tipguard.control.mpc.free_arm import (
    PayloadBox,
    clear_of_limits,
    gated_box,
    gradient_bound,
    open_directions,
    posture_effect,
    wheels_to_raise,
)
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.physics.loads import wheel_loads
from tipguard.physics.state import ChassisState

POSTURES = [np.array([0.785, 0.26, -0.44, 0.3]), np.array([0.72, 1.3, -0.01, 1.05]),
            np.array([0.21, 1.2, -0.3, 0.53]), np.array([-1.4, 0.9, -1.0, 0.8])]
MASS = 600.0


@pytest.fixture(scope="module")
def models():
    return machine_from_model(), load_arm()


def static_loads(machine, arm, q, mass, com=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Wheel loads at rest, level, arm at q with the payload (mass, com) [N] (4,)."""
    arm.set_payload(mass, com)
    z = np.zeros(3)
    w = arm.wrench_on_chassis(np.asarray(q, dtype=float), np.zeros(4), np.zeros(4),
                              np.eye(3), z, z, z, z)
    return wheel_loads(machine, ChassisState.from_vectors(), w).total


def fd_gradient(machine, arm, q, mass, com=(0.0, 0.0, 0.0), h=1e-5) -> np.ndarray:
    """∂TOF/∂q (4, nq) by central differences of ``static_loads``."""
    out = np.empty((4, q.size))
    for j in range(q.size):
        e = np.zeros(q.size)
        e[j] = h
        out[:, j] = (static_loads(machine, arm, q + e, mass, com)
                     - static_loads(machine, arm, q - e, mass, com)) / (2 * h)
    return out


def model_terms(machine, arm, q, mass):
    """(∂TOF/∂F (4, 6), ∂F/∂q (6, nq)) at rest, level, from the casadi load model and
    the arm's RNEA derivatives."""
    arm.set_payload(mass)
    z = np.zeros(3)
    lin = arm.linearise(q, np.zeros(4), np.zeros(4), np.eye(3), z, z)
    ev = LoadModel(machine).evaluate_many(np.zeros((1, 3)), np.zeros((1, 3)),
                                          np.zeros((1, 3)), lin.wrench[None, :])
    return ev.d_wrench[0], lin.d_q


@pytest.mark.parametrize("q", POSTURES)
def test_the_posture_effect_is_the_static_load_gradient(models, q):
    """G = ∂TOF/∂F · ∂F/∂q equals the finite-difference gradient of the numpy load
    formula at rest (two independent computations) to 1 %."""
    machine, arm = models
    d_wrench, d_q = model_terms(machine, arm, q, MASS)
    g = posture_effect(d_wrench, d_q)
    fd = fd_gradient(machine, arm, q, MASS)
    assert np.allclose(g, fd, rtol=0.01, atol=0.01 * np.abs(fd).max())


@pytest.mark.parametrize("q", POSTURES)
def test_the_bound_covers_every_payload_of_the_box(models, q):
    """For each vertex of the box (mass ±30 %, COM ±0.1 m per axis) the finite-difference
    gradient differs from the declared payload's by no more than B (eq. A3); and the
    bound is not vacuous: some vertex uses at least a fifth of it."""
    machine, arm = models
    box = PayloadBox(MASS, 0.3, 0.1)
    d_wrench, _ = model_terms(machine, arm, q, MASS)
    bound = gradient_bound(d_wrench, arm, q, np.zeros(3), box)
    nominal = fd_gradient(machine, arm, q, MASS)
    worst = np.zeros_like(bound)
    for dm, *dc in itertools.product((-0.3, 0.3), (-0.1, 0.1), (-0.1, 0.1), (-0.1, 0.1)):
        vertex = fd_gradient(machine, arm, q, MASS * (1 + dm), dc)
        worst = np.maximum(worst, np.abs(vertex - nominal))
    arm.set_payload(MASS)
    assert np.all(worst <= bound + 1.0), (worst, bound)
    assert np.any(worst >= 0.2 * bound)


def test_a_direction_opens_only_where_it_raises_every_wheel_at_risk():
    g = np.array([[100.0, -100.0, 5.0], [50.0, 50.0, -5.0], [0.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0]])
    b = np.full((4, 3), 10.0)
    up, down = open_directions(g, b, np.array([True, True, False, False]), np.zeros(3))
    assert up.tolist() == [True, False, False]
    assert down.tolist() == [False, False, False]
    # no wheel at risk: only back towards the nominal's posture
    up, down = open_directions(g, b, np.zeros(4, dtype=bool), np.array([-0.1, 0.1, 0.0]))
    assert up.tolist() == [True, False, False] and down.tolist() == [False, True, False]


def test_the_wheel_to_raise_is_the_limiting_one_and_then_those_held_at_risk():
    """While a wheel is below TOF_opt now, the wheel whose planned load comes closest to
    TOF_min (relative to its own margin); during the risk hold, every held wheel; then
    none."""
    tof = np.array([[3000.0, 1800.0, 1400.0, 900.0], [3100.0, 1700.0, 1500.0, 950.0]])
    tof_min = np.array([1500.0, 1500.0, 1500.0, 500.0])
    age = np.array([np.inf, 0.0, 0.0, np.inf])
    assert wheels_to_raise(age, tof, tof_min).tolist() == [False, False, True, False]
    age = np.array([np.inf, 0.3, 0.5, 2.0])
    assert wheels_to_raise(age, tof, tof_min).tolist() == [False, True, True, False]
    assert not wheels_to_raise(np.full(4, 5.0), tof, tof_min).any()


def test_a_closed_direction_keeps_the_hull_of_rest_and_the_running_motion():
    lo, hi = gated_box(np.full(2, -0.2), np.full(2, 0.2), np.array([0.1, -0.1]),
                       np.array([False, False]), np.array([False, False]))
    assert lo.tolist() == [0.0, -0.1] and hi.tolist() == [0.1, 0.0]


def test_a_free_joint_stops_short_of_its_limit():
    q_min, q_max, qdd = np.array([0.0]), np.array([1.0]), np.array([0.5])
    up, down = clear_of_limits(np.array([0.5]), np.array([0.0]), q_min, q_max, qdd)
    assert up[0] and down[0]
    up, _ = clear_of_limits(np.array([0.96]), np.array([0.0]), q_min, q_max, qdd)
    assert not up[0]
    # moving at 0.3 towards the limit: the stopping point 0.88 + 0.09 is past 0.95
    up, down = clear_of_limits(np.array([0.88]), np.array([0.3]), q_min, q_max, qdd)
    assert not up[0] and down[0]
