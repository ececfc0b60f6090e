"""The arm model: the wrench the arm exerts on the chassis, and its derivatives.

The arm subtree of the robot MJCF (body ``slew`` and below) is rebuilt in pinocchio on a
FLOATING MOUNT: a root body with a free joint whose frame is B_M (the site
``arm_mount``) with the axes of {B_C} (Assumption 9 of Petrović & Mattila 2022). The
chassis motion is the motion of that root:

- configuration: position 0 (gravity is uniform), orientation ^G R_BC (eq. 8), so
  gravity appears in mount axes as −g (r31, r32, r33);
- velocity (pinocchio free-flyer velocity = spatial velocity in the LOCAL frame)::

      v_M = v_C + ω × r_M,        ω                                   (body axes)

- acceleration (pinocchio's free-flyer acceleration is the time derivative of those
  local components, i.e. the spatial — not the classical — acceleration)::

      a_M = v̇_C + ω̇ × r_M,        ω̇

  where v_C, v̇_C are the {B_C} components of the chassis COM velocity and their time
  derivatives (``Observation.linear_velocity`` / ``accel_body``, the ξ, ξ̇ of the
  paper), r_M = (x_CA, y_CA, z_CA) (eq. 63) is constant in {B_C}.

RNEA then gives τ[:6] of the free flyer = the wrench the chassis exerts ON the arm at
B_M, mount axes, (force, moment). The arm-on-chassis wrench ^BM F of eqs. 56, 62 is its
negative (docs/CONVENTIONS.md: a static arm of mass m gives f_z ≈ −m g r33).

Derivatives come from ``pinocchio.computeRNEADerivatives``; the free-flyer columns are
mapped to ξ, ξ̇ and to the eq. 8 angles (φ, θ, ψ) by the chain rule (see
:meth:`ArmModel.linearise`).

The pinocchio model itself is built from the robot MJCF by :mod:`tipguard.models.arm`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from tipguard.errors import ValidationError
from tipguard.observation import Observation

FloatArray = NDArray[np.float64]

ARM_ROOT_BODY = "slew"
ARM_JOINTS: tuple[str, ...] = ("slew", "lift", "tilt", "extend")
PAYLOAD_BODY = "payload"
TOOL_BODY = "tool"
MOUNT_SITE = "arm_mount"
#: optional site on the ``tool`` body: the tool's working point (its lowest point)
TOOL_TIP_SITE = "tool_tip"

#: bulk density of the payload, a solid cube [kg/m³]
PAYLOAD_DENSITY = 1000.0


def payload_principal_inertia(mass: float) -> FloatArray:
    """Principal inertia of the payload about its COM [kg·m²] (3,).

    The payload is a solid cube of density :data:`PAYLOAD_DENSITY`, side
    s = (m / ρ)^(1/3): I = m s² / 6 about every axis (the plant's convention).
    """
    side = (mass / PAYLOAD_DENSITY) ** (1.0 / 3.0)
    return np.full(3, mass * side**2 / 6.0)


@dataclass(frozen=True)
class WrenchLinearisation:
    """First-order model of the arm-on-chassis wrench ^BM F (eq. 62) about a point.

    ``wrench + d_q δq + d_qd δq̇ + d_qdd δq̈ + d_xi δξ + d_xi_dot δξ̇ + d_orientation δ(φ, θ, ψ)``

    Attributes:
        wrench: ^BM F = (f_x, f_y, f_z, m_x, m_y, m_z) at B_M, {B_C} axes [N, N·m] (6,).
        d_q: ∂F/∂q (6×nq).  d_qd: ∂F/∂q̇ (6×nq).  d_qdd: ∂F/∂q̈ (6×nq).
        d_xi: ∂F/∂ξ, ξ = (v_x, v_y, ψ̇) (6×3).
        d_xi_dot: ∂F/∂ξ̇, ξ̇ = (v̇_x, v̇_y, ψ̈) (6×3).
        d_orientation: ∂F/∂(φ, θ, ψ) of eq. 8 at fixed body-frame velocities (6×3).
    """

    wrench: FloatArray
    d_q: FloatArray
    d_qd: FloatArray
    d_qdd: FloatArray
    d_xi: FloatArray
    d_xi_dot: FloatArray
    d_orientation: FloatArray


def _sqrt(x: float) -> float:
    """√x, NaN below 0 (as C's sqrt; ``math.sqrt`` raises there)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


def quaternion_coeffs(r: FloatArray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the unit quaternion of the rotation matrix r (3, 3): Shepperd's
    method with Eigen's branches and operations (``Quaternion(r).coeffs()`` of pinocchio,
    the same floats), on Python floats without the bindings' conversions.

    tr r > 0: w = ½ t, t = √(1 + tr r), (x, y, z) = (r21 − r12, r02 − r20, r10 − r01) / (2t);
    else with i the largest diagonal entry, j, k the next (cyclic): t = √(r_ii − r_jj −
    r_kk + 1), q_i = ½ t, w = (r_kj − r_jk) / (2t), q_j = (r_ji + r_ij) / (2t), q_k =
    (r_ki + r_ik) / (2t)."""
    m = r.tolist()
    t = m[0][0] + (m[1][1] + m[2][2])  # Eigen's trace: its reduction's order
    if t > 0.0:
        t = _sqrt(t + 1.0)
        w = 0.5 * t
        t = 0.5 / t
        return ((m[2][1] - m[1][2]) * t, (m[0][2] - m[2][0]) * t,
                (m[1][0] - m[0][1]) * t, w)
    i = 1 if m[1][1] > m[0][0] else 0
    if m[2][2] > m[i][i]:
        i = 2
    j = (i + 1) % 3
    k = (j + 1) % 3
    t = _sqrt(m[i][i] - m[j][j] - m[k][k] + 1.0)
    q = [0.0, 0.0, 0.0]
    q[i] = 0.5 * t
    t = 0.5 / t if t != 0.0 else math.copysign(math.inf, t)
    q[j] = (m[j][i] + m[i][j]) * t
    q[k] = (m[k][i] + m[i][k]) * t
    return (q[0], q[1], q[2], (m[k][j] - m[j][k]) * t)


def tool_height(arm: Any, q: Any, z_c: float) -> float:
    """h(q) = p_z(q) + z_C [m]: the tool's working point (``ArmModel.tool_tip_position``,
    in {B_C}) above the ground plane of the tyre contacts, z = −z_C in {B_C}."""
    return float(arm.tool_tip_position(q)[2]) + float(z_c)


class ArmModel:
    """Pinocchio model of the arm on a floating mount (see module docstring).

    Built from data: a pinocchio model of the arm on its floating mount and the limits
    below. :func:`tipguard.models.load_arm` builds one from a robot MJCF.

    Attributes:
        joint_names: The arm joints, root first (the machine file's ``arm_joints``;
            ("slew", "lift", "tilt", "extend") for the contract).
        nq: Number of arm joints.
        q_min, q_max: Joint ranges from the MJCF ``range`` [rad, m] (±inf if unlimited).
        qd_max: Joint speed limits [rad/s, m/s] (the machine file's ``joint_speed``, which
            the plant enforces too, lowered to the |ctrlrange| of the joint's velocity
            servo when read from an MJCF that sets one).
        qdd_max: Joint acceleration limits [rad/s², m/s²] (the machine file's
            ``joint_accel``).
        mount_in_chassis: B_M in {B_C} (eq. 63) [m] (3,).
        g: Gravity magnitude [m/s²].
        joint_damping: Viscous damping of the joints [N·m·s/rad, N·s/m], or None.
    """

    def __init__(self, model: Any, mount_in_chassis: FloatArray, q_min: FloatArray,
                 q_max: FloatArray, qd_max: FloatArray, qdd_max: FloatArray,
                 payload_mass: float = 0.0, joint_names: tuple[str, ...] = ARM_JOINTS,
                 tool_body: str = TOOL_BODY,
                 joint_damping: tuple[float, ...] | None = None,
                 tool_tip: Any = (0.0, 0.0, 0.0)) -> None:
        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.joint_names: tuple[str, ...] = tuple(joint_names)
        self.nq = len(self.joint_names)
        self.mount_in_chassis = np.asarray(mount_in_chassis, dtype=float).reshape(3)
        self.g = float(-model.gravity.linear[2])
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.qd_max, self.qdd_max = np.asarray(qd_max, float), np.asarray(qdd_max, float)
        #: viscous damping of the arm joints [N·m·s/rad, N·s/m] (None = not known)
        self.joint_damping = None if joint_damping is None else tuple(
            float(d) for d in joint_damping)
        self._r_list = self.mount_in_chassis.tolist()
        #: ∂(v_M, ω)/∂ξ for the planar motion (see linearise)
        self._xi_jac = np.zeros((6, 3))
        self._xi_jac[0, 0] = self._xi_jac[1, 1] = self._xi_jac[5, 2] = 1.0
        self._xi_jac[0, 2] = -self.mount_in_chassis[1]
        self._xi_jac[1, 2] = self.mount_in_chassis[0]
        fid = model.getFrameId(PAYLOAD_BODY)
        self._payload_joint = int(model.frames[fid].parentJoint)
        self._payload_placement = model.frames[fid].placement.copy()
        self._inertia_without_payload = model.inertias[self._payload_joint].copy()
        self._tool_frame = int(model.getFrameId(tool_body))
        #: the tool's working point in the ``tool`` body frame (site ``tool_tip`` of the
        #: MJCF if it has one, else the body origin) [m] (3,)
        self.tool_tip = np.asarray(tool_tip, dtype=float).reshape(3)
        self._payload_mass = 0.0
        self._q = np.zeros(model.nq)
        self._q[6] = 1.0
        self._v = np.zeros(model.nv)
        self._a = np.zeros(model.nv)
        self.set_payload(payload_mass)

    # ------------------------------------------------------------------ payload
    @property
    def payload_mass(self) -> float:
        """Current payload mass [kg]."""
        return self._payload_mass

    def set_payload(self, mass: float, com_offset: Any = (0.0, 0.0, 0.0)) -> None:
        """Set the payload carried by body ``payload``.

        Convention shared with ``Plant.set_payload`` and
        :func:`tipguard.models.mjcf.set_mujoco_payload`: mass ``mass`` [kg] at ``com_offset`` in
        the payload body frame [m], a solid cube of density 1000 kg/m³
        (:func:`payload_principal_inertia`). The MJCF's own payload
        placeholder (1 g) is replaced, not added to.
        """
        mass = float(mass)
        if not np.isfinite(mass) or mass < 0.0:
            raise ValidationError("payload_mass", mass, ">= 0 kg")
        off = np.asarray(com_offset, dtype=float).reshape(3)
        if not np.all(np.isfinite(off)):
            raise ValidationError("payload com_offset", off.tolist(), "finite [m]")
        pin = self._pin
        inertia = pin.Inertia(mass, off, np.diag(payload_principal_inertia(mass)))
        self.model.inertias[self._payload_joint] = (
            self._inertia_without_payload + self._payload_placement.act(inertia)
        )
        self._payload_mass = mass

    @property
    def total_mass(self) -> float:
        """Arm mass including the payload [kg]."""
        return float(sum(self.model.inertias[i].mass for i in range(1, self.model.njoints)))

    # ------------------------------------------------------------------ kinematics
    def _check(self, name: str, x: Any, n: int) -> FloatArray:
        arr = np.asarray(x, dtype=float)
        if arr.shape != (n,):
            arr = arr.reshape(-1)
            if arr.shape != (n,):
                raise ValidationError(name, arr.shape, f"shape ({n},)")
        return arr

    def _set_q(self, q: Any, rotation: FloatArray | None = None) -> FloatArray:
        self._q[7:] = self._check("arm q", q, self.nq)
        if rotation is None:
            self._q[3:7] = (0.0, 0.0, 0.0, 1.0)
        else:
            r = np.asarray(rotation, dtype=float)
            if r.shape != (3, 3):
                raise ValidationError("rotation", r.shape, "a 3×3 rotation matrix")
            self._q[3:7] = quaternion_coeffs(r)
        return self._q

    def tool_position(self, q: Any) -> FloatArray:
        """Origin of body ``tool`` in {B_C} [m] (3,)."""
        pin = self._pin
        qf = self._set_q(q)
        pin.forwardKinematics(self.model, self.data, qf)
        pin.updateFramePlacement(self.model, self.data, self._tool_frame)
        return self.data.oMf[self._tool_frame].translation + self.mount_in_chassis

    def tool_tip_position(self, q: Any) -> FloatArray:
        """The tool's working point ``tool_tip`` in {B_C} [m] (3,): the origin of body
        ``tool`` (``tool_position``) plus its axes times ``tool_tip``."""
        pin = self._pin
        qf = self._set_q(q)
        pin.forwardKinematics(self.model, self.data, qf)
        placement = pin.updateFramePlacement(self.model, self.data, self._tool_frame)
        return (placement.translation + self.mount_in_chassis
                + placement.rotation @ self.tool_tip)

    def payload_pose(self, q: Any) -> tuple[FloatArray, FloatArray]:
        """Origin of body ``payload`` in {B_C} [m] (3,) and its axes ^{B_C}R_payload (3, 3)
        (the payload's COM offset of ``set_payload`` is in these axes)."""
        pin = self._pin
        qf = self._set_q(q)
        pin.forwardKinematics(self.model, self.data, qf)
        placement = self.data.oMi[self._payload_joint] * self._payload_placement
        return (np.asarray(placement.translation, dtype=float) + self.mount_in_chassis,
                np.asarray(placement.rotation, dtype=float))

    def com_in_chassis(self, q: Any) -> FloatArray:
        """Arm COM (payload included) in {B_C} [m] (3,)."""
        return self._pin.centerOfMass(self.model, self.data, self._set_q(q)) + \
            self.mount_in_chassis

    # ------------------------------------------------------------------ dynamics
    def _motion(self, omega: FloatArray, v_com: FloatArray, a_com: FloatArray,
                omega_dot: FloatArray) -> None:
        # v_M = v_C + ω × r_M, a_M = v̇_C + ω̇ × r_M in scalars (np.cross costs ~15 µs)
        rx, ry, rz = self._r_list
        wx, wy, wz = omega.tolist()
        vx, vy, vz = v_com.tolist()
        self._v[0:6] = (vx + wy * rz - wz * ry, vy + wz * rx - wx * rz,
                        vz + wx * ry - wy * rx, wx, wy, wz)
        wx, wy, wz = omega_dot.tolist()
        vx, vy, vz = a_com.tolist()
        self._a[0:6] = (vx + wy * rz - wz * ry, vy + wz * rx - wx * rz,
                        vz + wx * ry - wy * rx, wx, wy, wz)

    def wrench_on_chassis(self, q: Any, qd: Any, qdd: Any, rotation: Any,
                          angular_velocity: Any, linear_velocity: Any, accel_body: Any,
                          angular_acceleration: Any) -> FloatArray:
        """^BM F, the wrench of the arm ON the chassis at B_M, {B_C} axes (eqs. 56, 62).

        Args:
            q, qd, qdd: Arm joint positions/velocities/accelerations [rad, m, /s, /s²].
            rotation: ^G R_BC (eq. 8) [3×3].
            angular_velocity: ω in {B_C} [rad/s].
            linear_velocity: Chassis COM velocity, {B_C} components [m/s].
            accel_body: Time derivative of those components [m/s²] (ξ̇, not inertial).
            angular_acceleration: ω̇ in {B_C} [rad/s²].

        Returns:
            (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m] = −τ_RNEA[:6] of the floating mount.
        """
        qf = self._set_q(q, rotation)
        self._v[6:] = self._check("arm qd", qd, self.nq)
        self._a[6:] = self._check("arm qdd", qdd, self.nq)
        self._motion(self._check("angular_velocity", angular_velocity, 3),
                     self._check("linear_velocity", linear_velocity, 3),
                     self._check("accel_body", accel_body, 3),
                     self._check("angular_acceleration", angular_acceleration, 3))
        tau = self._pin.rnea(self.model, self.data, qf, self._v, self._a)
        return -tau[:6]  # a new array

    def joint_torques(self, q: Any, qd: Any, qdd: Any, rotation: Any,
                      angular_velocity: Any, linear_velocity: Any, accel_body: Any,
                      angular_acceleration: Any) -> FloatArray:
        """Arm joint torques/forces τ[6:] of the same RNEA [N·m, N] (nq,)."""
        self.wrench_on_chassis(q, qd, qdd, rotation, angular_velocity, linear_velocity,
                               accel_body, angular_acceleration)
        return np.array(self.data.tau[6:])

    def wrench_from_observation(self, obs: Observation) -> FloatArray:
        """^BM F for an :class:`~tipguard.observation.Observation` (payload from
        ``obs.payload_mass``)."""
        if obs.payload_mass != self._payload_mass:
            self.set_payload(obs.payload_mass)
        return self.wrench_on_chassis(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation,
                                      obs.angular_velocity, obs.linear_velocity,
                                      obs.accel_body, obs.angular_acceleration)

    def linearise(self, q: Any, qd: Any, qdd: Any, rotation: Any, xi: Any,
                  xi_dot: Any) -> WrenchLinearisation:
        """^BM F and its derivatives for the paper's planar chassis motion.

        Chassis motion: ω = (0, 0, ψ̇), v_C = (v_x, v_y, 0), v̇_C = (v̇_x, v̇_y, 0),
        ω̇ = (0, 0, ψ̈), with ξ = (v_x, v_y, ψ̇), ξ̇ = (v̇_x, v̇_y, ψ̈) (ChassisState).

        Chain rule on ``computeRNEADerivatives`` (F = −τ[:6]):

        - ∂F/∂(q, q̇, q̈) = −∂τ[:6]/∂(q, v, a)[:, 6:];
        - the mount velocity is v_M = J ξ with J = [e_x, e_y, (−y_CA, x_CA, 0, 0, 0, 1)]
          (the last column is ω × r_M per unit ψ̇), so ∂F/∂ξ = −∂τ[:6]/∂v[:, :6] J, and
          likewise ∂F/∂ξ̇ = −∂τ[:6]/∂a[:, :6] J (a_M = J ξ̇);
        - orientation enters through gravity only (velocities are body components);
          pinocchio differentiates w.r.t. a right perturbation R exp([δ]×), and for
          R = R_y(θ) R_x(φ) R_z(ψ) (eq. 8): Rᵀ∂R/∂φ = [R_zᵀ e_x]×, Rᵀ∂R/∂θ = [Rᵀ e_y]×,
          Rᵀ∂R/∂ψ = [e_z]×, so ∂F/∂(φ, θ, ψ) = −∂τ[:6]/∂q[:, 3:6] (R_zᵀe_x, Rᵀe_y, e_z),
          with ψ = atan2(r21, r22) from the middle row of eq. 8.
        """
        pin = self._pin
        r = np.asarray(rotation, dtype=float)
        x0, x1, x2 = self._check("xi", xi, 3).tolist()
        a0, a1, a2 = self._check("xi_dot", xi_dot, 3).tolist()
        qf = self._set_q(q, r)
        v, a = self._v, self._a
        v[6:] = self._check("arm qd", qd, self.nq)
        a[6:] = self._check("arm qdd", qdd, self.nq)
        rx, ry = self._r_list[0], self._r_list[1]
        v[0:6] = (x0 - ry * x2, x1 + rx * x2, 0.0, 0.0, 0.0, x2)
        a[0:6] = (a0 - ry * a2, a1 + rx * a2, 0.0, 0.0, 0.0, a2)
        # computeRNEADerivatives also leaves τ(q, v, a) in data.tau
        dq, dv, da = pin.computeRNEADerivatives(self.model, self.data, qf, v, a)
        r10, r11, r12 = r[1].tolist()
        psi = math.atan2(r10, r11)
        axes = np.array([
            [math.cos(psi), r10, 0.0],
            [-math.sin(psi), r11, 0.0],
            [0.0, r12, 1.0],
        ])
        jac = self._xi_jac
        # one negation per derivative matrix (the top six rows: the mount's wrench),
        # its column blocks taken from it: −∂τ[:6]/∂(·) exactly
        n_dq, n_dv, n_da = -dq[:6], -dv[:6], -da[:6]
        return WrenchLinearisation(
            wrench=-self.data.tau[:6],
            d_q=n_dq[:, 6:],
            d_qd=n_dv[:, 6:],
            d_qdd=n_da[:, 6:],
            d_xi=n_dv[:, :6] @ jac,
            d_xi_dot=n_da[:, :6] @ jac,
            d_orientation=n_dq[:, 3:6] @ axes,
        )
