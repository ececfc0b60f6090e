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
negative (DESIGN.md §2: a static arm of mass m gives f_z ≈ −m g r33).

Derivatives come from ``pinocchio.computeRNEADerivatives``; the free-flyer columns are
mapped to ξ, ξ̇ and to the eq. 8 angles (φ, θ, ψ) by the chain rule (see
:meth:`ArmModel.linearise`).

Pinocchio traps handled here (DESIGN.md §3): the XML handed to pinocchio is generated
from the ElementTree of the robot MJCF (structure, names, joint types) but every body
placement, joint axis/position and ``<inertial>`` is written explicitly from MuJoCo's
COMPILED model, and geoms/sites are stripped — so defaults classes, geom-derived
inertias, ``<frame>``s and angle units cannot make the two models differ.
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError

if TYPE_CHECKING:
    from tipguard.observation import Observation

FloatArray = NDArray[np.float64]

ARM_ROOT_BODY = "slew"
ARM_JOINTS: tuple[str, ...] = ("slew", "lift", "tilt", "extend")
PAYLOAD_BODY = "payload"
TOOL_BODY = "tool"
MOUNT_SITE = "arm_mount"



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


def _fmt(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _mj_id(model: Any, obj: Any, name: str, kind: str) -> int:
    import mujoco

    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValidationError(f"MJCF {kind}", name, "present (docs/ARCHITECTURE.md MJCF naming)")
    return int(i)


def arm_mjcf_for_pinocchio(path: str | Path | None = None, root: str = ARM_ROOT_BODY) -> str:
    """The arm on a floating mount as an MJCF string for pinocchio.

    The subtree under body ``root`` (the arm root, ``slew`` in the contract) is copied
    from the robot MJCF (ElementTree) and put under a root body ``arm_mount`` with a
    free joint ``mount``, whose frame is site ``arm_mount`` with chassis axes. Body
    placements, joint axes/positions and ``<inertial>`` elements are rewritten from the
    compiled MuJoCo model; geoms, sites and other non-kinematic children are removed.
    The payload body gets zero mass (:meth:`ArmModel.set_payload` adds it).
    """
    import mujoco

    from tipguard.model import _resolve

    p = _resolve(path)
    model = mujoco.MjModel.from_xml_path(str(p))
    tree = ET.parse(p)
    if tree.getroot().find(".//include") is not None:
        raise ValidationError("MJCF <include>", str(p), "a robot file without <include>")
    src = next((b for b in tree.getroot().iter("body") if b.get("name") == root), None)
    if src is None:
        raise ValidationError("MJCF body", root, "present")

    b_obj, j_obj = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT
    chassis = _mj_id(model, b_obj, "chassis", "body")
    slew = _mj_id(model, b_obj, root, "body")
    if int(model.body_parentid[slew]) != chassis:
        raise ValidationError(f"body {root} parent", int(model.body_parentid[slew]),
                              "'chassis'")
    site = _mj_id(model, mujoco.mjtObj.mjOBJ_SITE, MOUNT_SITE, "site")
    if int(model.site_bodyid[site]) != chassis:
        raise ValidationError("site arm_mount body", int(model.site_bodyid[site]), "'chassis'")
    mount_in_body = np.array(model.site_pos[site], dtype=float)
    joint_types = {
        int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
        int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    }
    payload_id = _mj_id(model, b_obj, PAYLOAD_BODY, "body")

    def rebuild(elem: ET.Element, is_root: bool) -> ET.Element:
        name = elem.get("name")
        if name is None:
            raise ValidationError("arm body name", None, "every arm body named")
        bid = _mj_id(model, b_obj, name, "body")
        pos = np.array(model.body_pos[bid], dtype=float)
        if is_root:
            pos = pos - mount_in_body
        out = ET.Element(
            "body", name=name, pos=_fmt(pos), quat=_fmt(model.body_quat[bid])
        )
        for jid in range(model.njnt):
            if int(model.jnt_bodyid[jid]) != bid:
                continue
            jtype = joint_types.get(int(model.jnt_type[jid]))
            jname = mujoco.mj_id2name(model, j_obj, jid)
            if jtype is None:
                raise ValidationError(f"arm joint {jname} type", int(model.jnt_type[jid]),
                                      "hinge or slide")
            ET.SubElement(out, "joint", name=jname, type=jtype,
                          pos=_fmt(model.jnt_pos[jid]), axis=_fmt(model.jnt_axis[jid]))
        mass = 0.0 if bid == payload_id else float(model.body_mass[bid])
        inertia = np.zeros(3) if bid == payload_id else model.body_inertia[bid]
        ET.SubElement(out, "inertial", pos=_fmt(model.body_ipos[bid]),
                      quat=_fmt(model.body_iquat[bid]), mass=repr(mass),
                      diaginertia=_fmt(inertia))
        for child in elem.findall("body"):
            out.append(rebuild(child, False))
        return out

    root = ET.Element("mujoco", model="tipguard_arm_on_floating_mount")
    ET.SubElement(root, "compiler", angle="radian")
    world = ET.SubElement(root, "worldbody")
    base = ET.SubElement(world, "body", name="arm_mount", pos="0 0 0", quat="1 0 0 0")
    ET.SubElement(base, "freejoint", name="mount")
    base.append(rebuild(src, True))
    return ET.tostring(root, encoding="unicode")


class ArmModel:
    """Pinocchio model of the arm on a floating mount (see module docstring).

    Attributes:
        joint_names: The arm joints, root first (the machine file's ``arm_joints``;
            ("slew", "lift", "tilt", "extend") for the contract).
        nq: Number of arm joints.
        q_min, q_max: Joint ranges from the MJCF ``range`` [rad, m] (±inf if unlimited).
        qd_max: Joint speed limits [rad/s, m/s]: the machine file's ``joint_speed`` (the
            plant enforces the same), lowered to the |ctrlrange| of the joint's velocity
            servo if the MJCF sets one.
        qdd_max: Joint acceleration limits [rad/s², m/s²]: the machine file's
            ``joint_accel``.
        mount_in_chassis: B_M in {B_C} (eq. 63) [m] (3,).
        g: Gravity magnitude [m/s²].
    """

    def __init__(self, model: Any, mount_in_chassis: FloatArray, q_min: FloatArray,
                 q_max: FloatArray, qd_max: FloatArray, qdd_max: FloatArray,
                 payload_mass: float = 0.0, joint_names: tuple[str, ...] = ARM_JOINTS,
                 tool_body: str = TOOL_BODY) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.joint_names: tuple[str, ...] = tuple(joint_names)
        self.nq = len(self.joint_names)
        self.mount_in_chassis = np.asarray(mount_in_chassis, dtype=float).reshape(3)
        self.g = float(-model.gravity.linear[2])
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.qd_max, self.qdd_max = np.asarray(qd_max, float), np.asarray(qdd_max, float)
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
        self._payload_mass = 0.0
        self._q = np.zeros(model.nq)
        self._q[6] = 1.0
        self._v = np.zeros(model.nv)
        self._a = np.zeros(model.nv)
        self.set_payload(payload_mass)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_model(cls, path: str | Path | None = None, *, gravity: float | None = None,
                   description: Any = None) -> ArmModel:
        """Build the arm from the robot MJCF (None = the shipped model).

        Args:
            path: Robot MJCF with the contract's chassis names
                (``tipguard.contract_model.contract_model_path``).
            gravity: g [m/s²]; None = :func:`tipguard.model.model_gravity` (the scenes').
            description: ``tipguard.machine_file.MachineDescription`` naming the arm root,
                its joints (in order), the tool and the joint speed/acceleration limits;
                None = :func:`tipguard.machine_file.describe` of ``path``.
        """
        import mujoco
        import pinocchio as pin

        from tipguard.machine_file import describe
        from tipguard.model import _resolve, model_gravity

        p = _resolve(path)
        desc = describe(p) if description is None else description
        joints = tuple(desc.arm_joints)
        xml = arm_mjcf_for_pinocchio(p, desc.arm_root)
        fd, tmp = tempfile.mkstemp(suffix=".xml", prefix="tipguard_arm_")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(xml)
            model = pin.buildModelFromMJCF(tmp)
        finally:
            os.unlink(tmp)
        mj = mujoco.MjModel.from_xml_path(str(p))
        g = model_gravity(p) if gravity is None else float(gravity)
        if not np.isfinite(g) or g <= 0.0:
            raise ValidationError("gravity", gravity, "> 0 m/s²")
        model.gravity = pin.Motion(np.array([0.0, 0.0, -g]), np.zeros(3))
        names = [model.names[i] for i in range(1, model.njoints)]
        if names != ["mount", *joints]:
            raise ValidationError("arm joints", names, f"mount then {joints}")

        n = len(joints)
        j_obj = mujoco.mjtObj.mjOBJ_JOINT
        q_min, q_max = np.full(n, -np.inf), np.full(n, np.inf)
        qd_max = np.array(desc.joint_speed, dtype=float)
        qdd_max = np.array(desc.joint_accel, dtype=float)
        for i, name in enumerate(joints):
            jid = _mj_id(mj, j_obj, name, "joint")
            if bool(mj.jnt_limited[jid]):
                q_min[i], q_max[i] = mj.jnt_range[jid]
            for aid in range(mj.nu):
                if int(mj.actuator_trnid[aid, 0]) == jid and bool(mj.actuator_ctrllimited[aid]):
                    qd_max[i] = min(qd_max[i],
                                    float(np.max(np.abs(mj.actuator_ctrlrange[aid]))))
        site = _mj_id(mj, mujoco.mjtObj.mjOBJ_SITE, MOUNT_SITE, "site")
        chassis = _mj_id(mj, mujoco.mjtObj.mjOBJ_BODY, "chassis", "body")
        mount = np.array(mj.site_pos[site]) - np.array(mj.body_ipos[chassis])
        pay = _mj_id(mj, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY, "body")
        return cls(model, mount, q_min, q_max, qd_max, qdd_max, float(mj.body_mass[pay]),
                   joint_names=joints, tool_body=desc.tool)

    # ------------------------------------------------------------------ payload
    @property
    def payload_mass(self) -> float:
        """Current payload mass [kg]."""
        return self._payload_mass

    def set_payload(self, mass: float, com_offset: Any = (0.0, 0.0, 0.0)) -> None:
        """Set the payload carried by body ``payload``.

        Convention shared with ``Plant.set_payload`` and
        :func:`tipguard.model.set_mujoco_payload`: mass ``mass`` [kg] at ``com_offset`` in
        the payload body frame [m], a solid cube of density 1000 kg/m³
        (:func:`tipguard.model.payload_principal_inertia`). The MJCF's own payload
        placeholder (1 g) is replaced, not added to.
        """
        from tipguard.model import payload_principal_inertia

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
            self._q[3:7] = self._pin.Quaternion(r).coeffs()
        return self._q

    def tool_position(self, q: Any) -> FloatArray:
        """Origin of body ``tool`` in {B_C} [m] (3,)."""
        pin = self._pin
        qf = self._set_q(q)
        pin.forwardKinematics(self.model, self.data, qf)
        pin.updateFramePlacement(self.model, self.data, self._tool_frame)
        return self.data.oMf[self._tool_frame].translation + self.mount_in_chassis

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
        return -np.array(tau[:6])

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
        xi = self._check("xi", xi, 3)
        xi_dot = self._check("xi_dot", xi_dot, 3)
        qf = self._set_q(q, r)
        v, a = self._v, self._a
        v[6:] = self._check("arm qd", qd, self.nq)
        a[6:] = self._check("arm qdd", qdd, self.nq)
        rx, ry = self.mount_in_chassis[0], self.mount_in_chassis[1]
        v[0:6] = (xi[0] - ry * xi[2], xi[1] + rx * xi[2], 0.0, 0.0, 0.0, xi[2])
        a[0:6] = (xi_dot[0] - ry * xi_dot[2], xi_dot[1] + rx * xi_dot[2], 0.0, 0.0, 0.0,
                  xi_dot[2])
        # computeRNEADerivatives also leaves τ(q, v, a) in data.tau
        dq, dv, da = pin.computeRNEADerivatives(self.model, self.data, qf, v, a)
        psi = math.atan2(r[1, 0], r[1, 1])
        axes = np.array([
            [math.cos(psi), r[1, 0], 0.0],
            [-math.sin(psi), r[1, 1], 0.0],
            [0.0, r[1, 2], 1.0],
        ])
        jac = self._xi_jac
        return WrenchLinearisation(
            wrench=-self.data.tau[:6],
            d_q=-dq[:6, 6:],
            d_qd=-dv[:6, 6:],
            d_qdd=-da[:6, 6:],
            d_xi=-(dv[:6, :6] @ jac),
            d_xi_dot=-(da[:6, :6] @ jac),
            d_orientation=-(dq[:6, 3:6] @ axes),
        )
