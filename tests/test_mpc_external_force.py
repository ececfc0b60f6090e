"""A force on the tool carried over tof_mpc's horizon (eqs. X1, X3).

The same loads two ways: the MPC's predicted loads with the estimated force at every
node against the numpy load formula (``physics/loads.py``) with the arm's RNEA wrench
and the force's wrench built here by hand at that node's tool point; the affine model
with the force against central finite differences of the prediction; and the wrench's
posture derivative against finite differences of the tool point.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_tof_mpc import (
    CRITICAL_Q,
    central_jacobian,
    cycle_at,
    make_mpc,
    plan_rollout,
)
from tipguard.control.base import ExternalForce
from tipguard.control.mpc.linear_model import _arm_wrenches, affine_loads
from tipguard.observation import Command
from tipguard.physics.loads import wheel_loads
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.physics.tool_force import tool_force_wrench_jacobian

#: a log resting on a pile (upwards), with a sideways and a backwards pull [N]
FORCE = np.array([-300.0, 800.0, 5000.0])


@pytest.fixture(scope="module")
def models():
    from tipguard.models import load_arm
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def _cycle(models, force=FORCE):
    models[1].set_payload(350.0)
    rot = rotation_ground_from_chassis(0.05, -0.04, 0.3)
    cyc = cycle_at(CRITICAL_Q, Command([0.5, 0, 0], [0.2, 0, 0, 0.1]),
                   Command([0.3, 0.1, 0.2], [0.1, 0.05, -0.1, 0.1]), rotation=rot)
    return dataclasses.replace(cyc, external=ExternalForce(np.asarray(force, dtype=float)))


def test_the_predicted_loads_of_every_node_carry_the_tool_force(models):
    """With a linearisation at every node the MPC's loads equal the numpy formula with
    the arm's wrench plus (f, (p(q_k) − r_M) × f) at node k's tool point."""
    mpc = make_mpc(models, arm_linearisation_nodes=10)
    arm = mpc.context.arm
    cyc = _cycle(models)
    u = np.random.default_rng(3).normal(size=(mpc.n, mpc.nu)) * 0.3
    pred = mpc.predict_loads(cyc, u).loads.tof
    roll = plan_rollout(mpc, cyc, u)
    expected = np.empty_like(pred)
    for k in range(mpc.n):
        a = u[k]
        xi = roll.xi[k]
        orient = np.array([cyc.orientation[0], cyc.orientation[1], roll.psi[k]])
        w = arm.wrench_on_chassis(roll.q[k], roll.qd[k], a[3:],
                                  rotation_ground_from_chassis(*orient), [0.0, 0.0, xi[2]],
                                  [xi[0], xi[1], 0.0], [a[0], a[1], 0.0], [0.0, 0.0, a[2]])
        lever = arm.tool_position(roll.q[k]) - arm.mount_in_chassis
        w = np.asarray(w) + np.concatenate([FORCE, np.cross(lever, FORCE)])
        state = ChassisState.from_vectors(orient, xi, a[:3])
        expected[k] = wheel_loads(mpc.context.machine, state, w).total
    np.testing.assert_allclose(pred, expected, atol=1e-6 * np.abs(expected).max())
    # the force matters: without it the loads differ by its share (kN)
    bare = mpc.predict_loads(dataclasses.replace(cyc, external=None), u).loads.tof
    assert np.abs(pred - bare).max() > 1000.0


def test_the_affine_loads_with_the_tool_force_match_finite_differences(models):
    """L of the affine model (with ∂W/∂q of the force, eq. X3) against central
    differences of the nonlinear prediction, every node linearised."""
    _assert_affine_matches_finite_differences(models, _cycle(models), seed=1)


def test_the_wrench_derivative_is_the_tool_points(models):
    """∂W/∂q of (X3) against central differences of (f, (p(q) − r_M) × f)."""
    arm = models[1]
    q = CRITICAL_Q.astype(float)

    def wrench(x):
        return np.concatenate([FORCE, np.cross(arm.tool_position(x) - arm.mount_in_chassis,
                                               FORCE)])

    jac_p = central_jacobian(lambda x: arm.tool_position(x), q, h=1e-6)
    fd = central_jacobian(wrench, q, h=1e-6)
    np.testing.assert_allclose(tool_force_wrench_jacobian(FORCE, jac_p), fd,
                               atol=1e-4 * np.abs(fd).max())


def test_the_extrapolated_wrenches_are_the_per_node_first_order_model(models):
    """The nodes between arm linearisations: F_k = F_m + ∂F/∂q (q_k − q_m) + ∂F/∂q̇ (q̇_k −
    q̇_m) + ∂F/∂q̈ (q̈_k − q̈_m) + ∂F/∂ξ (ξ_k − ξ_m) + ∂F/∂ξ̇ (ξ̇_k − ξ̇_m) + ∂F/∂ψ (ψ_k − ψ_m),
    node by node, equals the prediction's (computed for all the nodes of a linearisation
    at once) to the bit, with and without the tool force."""
    mpc = make_mpc(models)
    horizon = mpc.horizon
    cyc = _cycle(models)
    u = np.random.default_rng(5).normal(size=(mpc.n, mpc.nu)) * 0.3
    roll = horizon.rollout(cyc.previous.twist, np.asarray(cyc.obs.arm_q, dtype=float),
                           cyc.previous.arm_qd, float(cyc.orientation[2]), u)
    nodes = horizon.lin_nodes.tolist()
    for force in (FORCE, None):
        wrench, lins, _ = _arm_wrenches(mpc.context, horizon, cyc.orientation, roll, u,
                                        force)
        assert len(set(map(id, lins))) == len(nodes) < mpc.n
        for k in range(mpc.n):
            m = nodes[horizon.lin_of_node[k]]
            lin = lins[k]
            assert lin is lins[m]
            expected = lin.wrench if k == m else (
                lin.wrench + lin.d_q @ (roll.q[k] - roll.q[m])
                + lin.d_qd @ (roll.qd[k] - roll.qd[m]) + lin.d_qdd @ (u[k, 3:] - u[m, 3:])
                + lin.d_xi @ (roll.xi[k] - roll.xi[m]) + lin.d_xi_dot @ (u[k, :3] - u[m, :3])
                + lin.d_orientation[:, 2] * (roll.psi[k] - roll.psi[m]))
            assert wrench[k].tobytes() == np.asarray(expected).tobytes()


#: the wheels that keep the release floor in the held-share tests (front-left, rear-left)
HELD = np.array([True, False, False, True])


def _held_cycle(models):
    cyc = _cycle(models)
    return dataclasses.replace(cyc, external=ExternalForce(FORCE.copy(), HELD))


def test_held_wheels_keep_the_force_share_of_the_current_posture(models):
    """A held wheel's loads at every node are those of the numpy formula with the force's
    wrench taken at the CURRENT tool point p(q_0) (not node k's); the other wheels keep
    it at node k's tool point, as without ``held``."""
    mpc = make_mpc(models, arm_linearisation_nodes=10)
    arm = mpc.context.arm
    cyc = _held_cycle(models)
    u = np.random.default_rng(5).normal(size=(mpc.n, mpc.nu)) * 0.3
    pred = mpc.predict_loads(cyc, u).loads.tof
    free = mpc.predict_loads(_cycle(models), u).loads.tof
    roll = plan_rollout(mpc, cyc, u)
    lever_now = arm.tool_position(np.asarray(cyc.obs.arm_q, dtype=float)) - arm.mount_in_chassis
    w_now = np.concatenate([FORCE, np.cross(lever_now, FORCE)])
    expected = np.empty_like(pred)
    for k in range(mpc.n):
        a = u[k]
        xi = roll.xi[k]
        orient = np.array([cyc.orientation[0], cyc.orientation[1], roll.psi[k]])
        w = arm.wrench_on_chassis(roll.q[k], roll.qd[k], a[3:],
                                  rotation_ground_from_chassis(*orient), [0.0, 0.0, xi[2]],
                                  [xi[0], xi[1], 0.0], [a[0], a[1], 0.0], [0.0, 0.0, a[2]])
        state = ChassisState.from_vectors(orient, xi, a[:3])
        expected[k] = wheel_loads(mpc.context.machine, state, np.asarray(w) + w_now).total
    scale = np.abs(expected).max()
    np.testing.assert_allclose(pred[:, HELD], expected[:, HELD], atol=1e-6 * scale)
    np.testing.assert_array_equal(pred[:, ~HELD], free[:, ~HELD])
    # the plan moves the tool: holding the share changes the held rows (by > 1 N)
    assert np.abs(pred[:, HELD] - free[:, HELD]).max() > 1.0


def test_the_affine_loads_of_held_wheels_match_finite_differences(models):
    """L of the affine model with held wheels (their rows without the force's posture
    derivative) against central differences of the held prediction."""
    mpc, u, model = _assert_affine_matches_finite_differences(models, _held_cycle(models),
                                                               seed=2)
    free = affine_loads(mpc.horizon, mpc.predict_loads(_cycle(models), u), u, 0.0, u[0])
    rows = np.tile(HELD, mpc.n)
    assert np.abs(free.l_mat[rows] - model.l_mat[rows]).max() > 1.0


def _assert_affine_matches_finite_differences(models, cyc, seed):
    """Every node linearised: the affine load model reproduces the prediction at its own
    point, and its L equals central differences of the prediction. Returns (mpc, u,
    model) for further checks."""
    mpc = make_mpc(models, arm_linearisation_nodes=10)
    u = np.random.default_rng(seed).normal(size=(mpc.n, mpc.nu)) * 0.3
    pred = mpc.predict_loads(cyc, u)
    model = affine_loads(mpc.horizon, pred, u, 0.0, u[0])
    np.testing.assert_allclose(model.c + model.l_mat @ u.ravel(), pred.loads.tof.ravel(),
                               atol=1e-6)
    fd = central_jacobian(lambda x: mpc.predict_loads(cyc, x).loads.tof.ravel(), u)
    assert np.max(np.abs(fd - model.l_mat)) < 1e-3 * max(1.0, np.max(np.abs(fd)))
    return mpc, u, model
