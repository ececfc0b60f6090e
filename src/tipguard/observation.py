"""What the machine measures and what it is told: the plant ↔ supervisor contract.

This module imports neither MuJoCo nor pinocchio: a user's own stack fills an
``Observation`` from its sensors and sends the ``Command`` it gets back.

Frames: {B_C} is the chassis frame at the chassis COM (x forward, y left, z up along
the ground normal, docs/CONVENTIONS.md); {G} is the ground/world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    """A command to the machine.

    Attributes:
        twist: Chassis twist ξ = (v_x [m/s], v_y [m/s], ψ̇ [rad/s]) in {B_C}.
        arm_qd: Arm joint velocities [rad/s or m/s], in the arm's joint order
            (slew, lift, tilt, extension).
    """

    twist: FloatArray
    arm_qd: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "twist", np.asarray(self.twist, dtype=float).reshape(3))
        object.__setattr__(self, "arm_qd", np.asarray(self.arm_qd, dtype=float).reshape(-1))

    @staticmethod
    def stop(n_arm: int) -> Command:
        """Zero twist, arm held."""
        return Command(np.zeros(3), np.zeros(n_arm))


@dataclass(frozen=True)
class Observation:
    """One sample of what a real machine measures.

    Attributes:
        time: Sample time [s].
        rotation: ^G R_BC, the chassis orientation (IMU attitude) [3×3].
        angular_velocity: Chassis angular velocity in {B_C} [rad/s] (gyro).
        linear_velocity: Chassis COM velocity in {B_C} [m/s].
        accel_body: Time derivative of the {B_C} components of the COM velocity
            (v̇_x, v̇_y, v̇_z) [m/s²] — the ξ̇ of the paper, not the inertial acceleration.
        angular_acceleration: Chassis angular acceleration in {B_C} [rad/s²].
        arm_q: Arm joint positions [rad, m].
        arm_qd: Arm joint velocities [rad/s, m/s].
        arm_qdd: Arm joint accelerations [rad/s², m/s²] (estimated).
        payload_mass: The payload declared by the operator [kg].
        arm_effort: Measured arm joint torques/forces [N·m, N] (cylinder forces mapped
            to the joints), if the machine has the sensors; else empty.
        strut_force: Measured suspension strut forces per corner FL, FR, RR, RL [N]
            (spring + damper force along the chassis z axis, compression positive, e.g.
            from suspension-cylinder pressures or load pins), if the machine has the
            sensors; else empty. ``tipguard.supervision.load_feedback`` turns them into measured
            wheel
            loads.
        payload_planned: The payload the operator has announced it is about to pick up
            (declared) [kg]; 0 = none. Until it is gripped the supervisor plans the arm's
            motion as if the tool already carried max(payload_mass, payload_planned), so
            the reach it allows still stands once the load is on the tool (a planned
            lift, as a crane's load-moment limiter is set before the lift).
    """

    time: float
    rotation: FloatArray
    angular_velocity: FloatArray
    linear_velocity: FloatArray
    accel_body: FloatArray
    angular_acceleration: FloatArray
    arm_q: FloatArray
    arm_qd: FloatArray
    arm_qdd: FloatArray
    payload_mass: float
    arm_effort: FloatArray = field(default_factory=lambda: np.zeros(0))
    strut_force: FloatArray = field(default_factory=lambda: np.zeros(0))
    payload_planned: float = 0.0

    @property
    def twist(self) -> FloatArray:
        """ξ = (v_x, v_y, ψ̇) [m/s, m/s, rad/s]."""
        return np.array(
            [self.linear_velocity[0], self.linear_velocity[1], self.angular_velocity[2]]
        )

    @property
    def twist_dot(self) -> FloatArray:
        """ξ̇ = (v̇_x, v̇_y, ψ̈) [m/s², m/s², rad/s²]."""
        return np.array(
            [self.accel_body[0], self.accel_body[1], self.angular_acceleration[2]]
        )

    def is_finite(self) -> bool:
        """True when every numeric field is finite."""
        parts = (
            self.rotation, self.angular_velocity, self.linear_velocity, self.accel_body,
            self.angular_acceleration, self.arm_q, self.arm_qd, self.arm_qdd,
            np.atleast_1d(self.payload_mass), np.atleast_1d(self.time), self.arm_effort,
            self.strut_force, np.atleast_1d(self.payload_planned),
        )
        return all(bool(np.all(np.isfinite(np.asarray(p, dtype=float)))) for p in parts)
