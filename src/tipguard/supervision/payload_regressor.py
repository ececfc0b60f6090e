"""The payload regressor of (E1): the arm's joint efforts are linear in the payload's
inertial parameters π_p = (m, m c, I_o), τ − D q̇ − τ_arm = Y_p π_p (Atkeson, An &
Hollerbach 1986; pinocchio's ``computeJointTorqueRegressor``).

Used by :mod:`tipguard.supervision.estimation` (the recursive estimator) and
:mod:`tipguard.supervision.uncertainty` (the effect of a payload error on the loads).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from tipguard.observation import Observation
from tipguard.physics.arm import ArmModel

FloatArray = NDArray[np.float64]


#: pinocchio's ordering of the 10 dynamic parameters: m, h_x, h_y, h_z, then the inertia
#: about the frame origin I_xx, I_xy, I_yy, I_xz, I_yz, I_zz
_SYM_INDEX: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def payload_parameter_map(placement_rotation: Any, placement_translation: Any) -> FloatArray:
    """T (10 × 10): payload-frame dynamic parameters → parent-joint-frame parameters.

    With the payload frame at (R, p) in the joint frame, for π = (m, h, I_o) (pinocchio
    ordering, I_o about the frame origin)::

        m' = m,   h' = m p + R h,
        I'_o = R I_o Rᵀ + m (|p|² 1 − p pᵀ) + 2 (p·R h) 1 − p (R h)ᵀ − (R h) pᵀ

    (parallel-axis theorem for the point masses Σ m_k (p + R r_k)); linear in π.
    """
    r = np.asarray(placement_rotation, dtype=float).reshape(3, 3)
    p = np.asarray(placement_translation, dtype=float).reshape(3)
    out = np.zeros((10, 10))
    for col in range(10):
        e = np.zeros(10)
        e[col] = 1.0
        m, h = e[0], e[1:4]
        io = np.zeros((3, 3))
        for k, (i, j) in enumerate(_SYM_INDEX):
            io[i, j] = io[j, i] = e[4 + k]
        rh = r @ h
        io2 = (r @ io @ r.T + m * (p @ p * np.eye(3) - np.outer(p, p))
               + 2.0 * (p @ rh) * np.eye(3) - np.outer(p, rh) - np.outer(rh, p))
        out[0, col] = m
        out[1:4, col] = m * p + rh
        out[4:, col] = [io2[i, j] for i, j in _SYM_INDEX]
    return out


def cube_inertia_params(params: Any, density: float = 1000.0) -> FloatArray:
    """ι(π): the 6 rotational parameters of the payload about its frame origin [kg·m²].

    I_o = I_cube(m) 1 + S(h)ᵀ S(h) / m with I_cube = m s²/6, s = (m/ρ)^(1/3) (a solid cube
    about its COM, :func:`tipguard.models.mjcf.payload_principal_inertia`) and
    S(h)ᵀS(h) = |h|² 1 − h hᵀ; 0 for m ≤ 0. Order (xx, xy, yy, xz, yz, zz) (pinocchio).
    """
    m = float(params[0])
    if m <= 1e-9:
        return np.zeros(6)
    hx, hy, hz = float(params[1]), float(params[2]), float(params[3])
    cube = m * (m / density) ** (2.0 / 3.0) / 6.0
    inv_m = 1.0 / m
    return np.array([
        cube + (hy * hy + hz * hz) * inv_m, -hx * hy * inv_m,
        cube + (hx * hx + hz * hz) * inv_m, -hx * hz * inv_m, -hy * hz * inv_m,
        cube + (hx * hx + hy * hy) * inv_m,
    ])


class PayloadRegressor:
    """The terms of (E1) for an :class:`~tipguard.physics.arm.ArmModel` (shared by estimation and
    :mod:`tipguard.supervision.uncertainty`).

    On construction the arm's inertias are snapshot WITHOUT payload (``set_payload(0)``;
    the arm's previous payload mass is restored afterwards with a zero COM offset, the
    only payload the supervisor path sets). Later calls use the arm's pinocchio model
    for kinematics only (the regressor does not read the inertias), so the arm may be
    shared with a supervisor.
    """

    def __init__(self, arm: ArmModel) -> None:

        self._pin = pin
        self.arm = arm
        model = arm.model
        self.model = model
        self.data = model.createData()
        self.nq = int(arm.nq)
        previous = float(arm.payload_mass)
        arm.set_payload(0.0)
        self.params_without_payload = np.concatenate(
            [np.asarray(model.inertias[i].toDynamicParameters(), dtype=float)
             for i in range(1, model.njoints)])
        arm.set_payload(previous)
        fid = model.getFrameId("payload")
        joint = int(model.frames[fid].parentJoint)
        placement = model.frames[fid].placement
        self.payload_joint = joint
        self._cols = slice(10 * (joint - 1), 10 * joint)
        self.param_map = payload_parameter_map(placement.rotation, placement.translation)
        self.mount_in_chassis = np.asarray(arm.mount_in_chassis, dtype=float).reshape(3)
        self._r_skew = np.array([
            [0.0, -self.mount_in_chassis[2], self.mount_in_chassis[1]],
            [self.mount_in_chassis[2], 0.0, -self.mount_in_chassis[0]],
            [-self.mount_in_chassis[1], self.mount_in_chassis[0], 0.0],
        ])
        self._q = np.zeros(model.nq)
        self._q[6] = 1.0
        self._v = np.zeros(model.nv)
        self._a = np.zeros(model.nv)

    def evaluate(self, q: Any, qd: Any, qdd: Any, rotation: Any, angular_velocity: Any,
                 linear_velocity: Any, accel_body: Any, angular_acceleration: Any
                 ) -> tuple[FloatArray, FloatArray]:
        """(τ_full without payload (nv,), Y_p (nv × 10)) of (E1) for the whole floating base.

        Rows 0-5 are the free-flyer generalized forces (the wrench of the chassis ON the
        arm at B_M, {B_C} axes, force then moment: ^BM F = −rows 0-5, eqs. 56, 62), rows
        6… the arm joints. Arguments as :meth:`tipguard.physics.arm.ArmModel.joint_torques`.
        """
        pin = self._pin
        qf, v, a = self._q, self._v, self._a
        qf[7:] = np.asarray(q, dtype=float).reshape(self.nq)
        rot = np.asarray(rotation, dtype=float).reshape(3, 3)
        qf[3:7] = pin.Quaternion(rot).normalized().coeffs()
        omega = np.asarray(angular_velocity, dtype=float).reshape(3)
        omega_dot = np.asarray(angular_acceleration, dtype=float).reshape(3)
        v[0:3] = np.asarray(linear_velocity, dtype=float).reshape(3) - self._r_skew @ omega
        v[3:6] = omega
        v[6:] = np.asarray(qd, dtype=float).reshape(self.nq)
        a[0:3] = np.asarray(accel_body, dtype=float).reshape(3) - self._r_skew @ omega_dot
        a[3:6] = omega_dot
        a[6:] = np.asarray(qdd, dtype=float).reshape(self.nq)
        y_full = pin.computeJointTorqueRegressor(self.model, self.data, qf, v, a)
        tau0 = y_full @ self.params_without_payload
        return tau0, y_full[:, self._cols] @ self.param_map

    def evaluate_observation(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        """:meth:`evaluate` at the state of an observation."""
        return self.evaluate(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation,
                             obs.angular_velocity, obs.linear_velocity, obs.accel_body,
                             obs.angular_acceleration)
