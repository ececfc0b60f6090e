"""The robot model file and the chassis parameters read from it.

One MJCF (``models/tipguard_machine.xml``, robot only) is the single source of every
physical parameter: the MuJoCo plant simulates it, :func:`machine_from_model` reads the
chassis parameters of the load formula (Table 1 of Petrović & Mattila 2022) from it, and
:class:`tipguard.physics.arm.ArmModel` builds the pinocchio arm from it. No parameter is written
twice.

Frames: {B_C} has its origin at the chassis COM (the ``<inertial>`` of body ``chassis``)
and the axes of the chassis body frame (x forward, y left, z up, docs/CONVENTIONS.md).

This module uses MuJoCo's own MJCF parser; the supervisor never imports it (it takes
the ``Machine`` and the arm as data).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError
from tipguard.models.machine_file import CORNERS
from tipguard.physics.arm import payload_principal_inertia
from tipguard.physics.machine import Machine

FloatArray = NDArray[np.float64]

#: scenes shipped next to the robot file: name -> file name
SCENES: dict[str, str] = {
    "flat": "scene_flat.xml",
    "slope": "scene_slope.xml",
    "kerb": "scene_kerb.xml",
    "low_friction": "scene_low_friction.xml",
}
ROBOT_FILE = "tipguard_machine.xml"
#: tolerance of the symmetry checks (Assumption 8) [m] and [relative]
SYMMETRY_TOL_M = 1e-6
SYMMETRY_TOL_REL = 1e-6

Suspension = Literal["static", "qpos0"]


def models_dir() -> Path:
    """The folder of the shipped MJCF files (this package, ``tipguard/models``)."""
    return Path(__file__).resolve().parent


def default_model_path() -> Path:
    """The robot-only MJCF shipped in the package (``models/tipguard_machine.xml``)."""
    return models_dir() / ROBOT_FILE


def scene_path(name: str) -> Path:
    """The scene MJCF ``name`` ("flat", "slope", "kerb", "low_friction").

    Raises:
        ValidationError: unknown scene name.
    """
    if name not in SCENES:
        raise ValidationError("scene", name, f"one of {sorted(SCENES)}")
    return models_dir() / SCENES[name]


def resolve_model_path(path: str | Path | None) -> Path:
    """``path`` (None = the shipped robot file), checked to be an existing file."""
    p = default_model_path() if path is None else Path(path)
    if not p.is_file():
        raise ValidationError("model path", str(p), "an existing MJCF file")
    return p


def load_mujoco_model(path: str | Path | None = None) -> Any:
    """Compile an MJCF with MuJoCo and return the ``mujoco.MjModel``."""
    return mujoco.MjModel.from_xml_path(str(resolve_model_path(path)))


def _id(model: Any, kind: str, name: str) -> int:
    obj = {
        "body": mujoco.mjtObj.mjOBJ_BODY,
        "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "geom": mujoco.mjtObj.mjOBJ_GEOM,
        "site": mujoco.mjtObj.mjOBJ_SITE,
    }[kind]
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValidationError(f"MJCF {kind}", name, "present (docs/CONVENTIONS.md, Model files)")
    return int(i)


def model_gravity(path: str | Path | None = None) -> float:
    """Gravity magnitude g [m/s²] that goes with a robot MJCF.

    The robot file is robot-only (no ``<option>``, so that pinocchio can read it); the
    gravity is then the one of the shipped scenes (``scene_flat.xml``'s
    ``<option gravity>``), which include the robot. A robot file that declares its own
    ``<option gravity>`` wins.
    """
    for candidate in (resolve_model_path(path), scene_path("flat")):
        if not candidate.is_file():
            continue
        for opt in ET.parse(candidate).getroot().iter("option"):
            if opt.get("gravity") is not None:
                vec = np.array([float(x) for x in opt.get("gravity", "").split()])
                return float(np.linalg.norm(vec))
    return float(np.linalg.norm(load_mujoco_model(path).opt.gravity))


def quat_to_matrix(quat: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion (w, x, y, z) (MuJoCo order) [3×3]."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, eq=False)
class ChassisParameters(Machine):
    """Chassis parameters as read from the MJCF: a ``Machine`` (its fields and validation;
    ``d_split`` is not in the model: the equal-spring split, see :meth:`machine`) plus where they
    were read from.

    The ``Machine`` fields as read: m_bc = body ``chassis`` alone [kg]; m_w = one corner,
    susp + steer + wheel bodies [kg]; z_c = chassis COM height above the ground plane at
    the ``suspension`` state [m]; g = :func:`model_gravity` [m/s²].

    Attributes:
        com_in_body: Chassis COM in the chassis body frame [m] (origin of {B_C}).
        wheel_centres: Wheel centres in {B_C} at the chosen suspension state [m] (4×3).
        susp_qpos: Suspension slide positions used for z_c [m] (4,).
        suspension: "static" or "qpos0", the suspension state z_c refers to.
    """

    com_in_body: FloatArray = field(default_factory=lambda: np.zeros(3))
    wheel_centres: FloatArray = field(default_factory=lambda: np.zeros((4, 3)))
    susp_qpos: FloatArray = field(default_factory=lambda: np.zeros(4))
    suspension: str = "static"

    def machine(self, d_split: float | None = None) -> Machine:
        """The plain ``Machine`` of these parameters with D = ``d_split`` (eq. 57; None:
        the equal-spring split w_f² / (w_f² + w_r²), 0.5 for equal tracks)."""
        values = {f.name: getattr(self, f.name) for f in fields(Machine)}
        return Machine(**{**values, "d_split": d_split})


def static_suspension_qpos(
    model: Any, g: float | None = None, payload_mass: float | None = None
) -> FloatArray:
    """Suspension slide positions at static equilibrium on level ground [m] (4,).

    A rigid chassis on four equal vertical springs of stiffness k deflects planarly, so
    the MEAN spring force is the sprung weight over four whatever the arm pose:
    the sum of the spring forces is g (m_bc + m_arm) (the arm rides on the chassis;
    the corner masses m_w hang below the springs). The spring's force on the corner body
    along +z is −k (q − q_ref) = m_corner g − N_i, so Σ_i (q_i − q_ref) = g (m_bc + m_arm) / k:
    the wheels ride up into the chassis. The mean deflection is what moves the
    chassis COM (exactly so when the COM is over the centroid of the wheel rectangle;
    the pitch/roll contribution is zero for l1 = l2 and the arm centred laterally).
    Each corner is given the mean deflection q_i = q_ref + g (m_bc + m_arm) / (4 k).
    Corners whose slide has zero stiffness keep qpos0.

    Args:
        model: Compiled ``mujoco.MjModel`` of the robot.
        g: Gravity [m/s²]; None = |opt.gravity| of ``model``.
        payload_mass: Payload [kg] to add to the arm; None keeps the MJCF's.
    """
    chassis = _id(model, "body", "chassis")
    g = float(np.linalg.norm(model.opt.gravity)) if g is None else float(g)
    sprung = float(model.body_subtreemass[chassis])
    for c in CORNERS:
        sprung -= float(model.body_subtreemass[_id(model, "body", f"susp_{c}")])
    if payload_mass is not None:
        sprung += payload_mass - float(model.body_mass[_id(model, "body", "payload")])
    out = np.zeros(4)
    for i, c in enumerate(CORNERS):
        j = _id(model, "joint", f"susp_{c}")
        k = float(model.jnt_stiffness[j])
        adr = int(model.jnt_qposadr[j])
        ref = float(model.qpos_spring[adr])
        out[i] = ref + g * sprung / (4.0 * k) if k > 0.0 else float(model.qpos0[adr])
    return out


def _corners(model: Any, chassis: int, com: FloatArray, susp_q: FloatArray
             ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Wheel centres in {B_C} [m] (4, 3) with the suspension slides at ``susp_q``, the
    corner masses m_w [kg] (4,) and the tyre radii r_w [m] (4,), order FL, FR, RR, RL."""
    centres = np.zeros((4, 3))
    masses = np.zeros(4)
    radii = np.zeros(4)
    for i, c in enumerate(CORNERS):
        susp = _id(model, "body", f"susp_{c}")
        if int(model.body_parentid[susp]) != chassis:
            raise ValidationError(f"body susp_{c} parent", int(model.body_parentid[susp]),
                                  "body 'chassis'")
        j = _id(model, "joint", f"susp_{c}")
        axis = quat_to_matrix(model.body_quat[susp]) @ model.jnt_axis[j]
        p = np.array(model.body_pos[susp], dtype=float) + susp_q[i] * axis
        r_s = quat_to_matrix(model.body_quat[susp])
        steer = _id(model, "body", f"steer_{c}")
        wheel = _id(model, "body", f"wheel_{c}")
        p = p + r_s @ model.body_pos[steer]
        r_st = r_s @ quat_to_matrix(model.body_quat[steer])
        p = p + r_st @ model.body_pos[wheel]
        centres[i] = p - com
        masses[i] = float(model.body_subtreemass[susp])
        radii[i] = float(model.geom_size[_id(model, "geom", f"tyre_{c}")][0])
    return centres, masses, radii


def _check_symmetry(centres: FloatArray, masses: FloatArray, radii: FloatArray) -> None:
    """Assumption 8: each axle symmetric about x, the four centres level, the corner
    masses and tyre radii equal; else ValidationError."""
    fl, fr, rr, rl = centres
    checks = {
        "FL/FR x": (fl[0], fr[0]), "RR/RL x": (rr[0], rl[0]),
        "front left/right |y|": (fl[1], -fr[1]), "rear left/right |y|": (rl[1], -rr[1]),
    }
    for label, (a, b) in checks.items():
        if abs(a - b) > SYMMETRY_TOL_M:
            raise ValidationError(f"wheel centres {label}", (float(a), float(b)),
                                  f"equal within {SYMMETRY_TOL_M} m (Assumption 8)")
    if np.ptp(centres[:, 2]) > SYMMETRY_TOL_M:
        raise ValidationError("wheel centre heights", centres[:, 2].tolist(),
                              "equal (Assumption 8)")
    for label, arr in (("corner masses m_w", masses), ("tyre radii", radii)):
        if np.ptp(arr) > SYMMETRY_TOL_REL * max(float(np.max(np.abs(arr))), 1e-12):
            raise ValidationError(label, arr.tolist(), "equal at every corner (Assumption 8)")


def chassis_parameters(
    path: str | Path | None = None, *, suspension: Suspension = "static"
) -> ChassisParameters:
    """Read the chassis parameters of the load formula from the robot MJCF.

    - m_bc = mass of body ``chassis``; {B_C} origin = its ``body_ipos``.
    - inertia = R(iquat) diag(body_inertia) R(iquat)ᵀ, the full tensor about the chassis
      COM in chassis-body axes (I·ω convention: off-diagonals are tensor entries).
    - wheel contact points: centres of bodies ``wheel_w`` in {B_C} (the susp slide set to
      ``susp_qpos``), giving FL (l2, w), FR (l2, −w), RR (−l1, −w), RL (−l1, w)
      (w_f front, w_r = w rear: the tracks may differ); each axle must be symmetric about
      x and the four centres level (Assumption 8) or ValidationError is raised.
    - m_w = subtree mass of ``susp_w`` (susp + steer + wheel), equal at every corner.
    - r_w = radius (size[0]) of geom ``tyre_w``, equal at every corner.
    - z_c = −(wheel centre z in {B_C}) + r_w: the COM height over the plane the tyres
      touch, with ``suspension="static"`` at the spring equilibrium of
      :func:`static_suspension_qpos` (nominal arm and payload) or with "qpos0" at the
      model's reference configuration. Tyre/ground penetration of the soft contact is
      not included (millimetres; see tests/test_model.py).
    - mount (x_ca, y_ca, z_ca) = site ``arm_mount`` in {B_C} (eq. 63).
    - g = :func:`model_gravity` (the scenes' gravity; the robot file has no options).

    Args:
        path: Robot MJCF; None = :func:`default_model_path`.
        suspension: "static" (default) or "qpos0".
    """
    if suspension not in ("static", "qpos0"):
        raise ValidationError("suspension", suspension, "'static' or 'qpos0'")
    model = load_mujoco_model(path)
    g = model_gravity(path)
    chassis = _id(model, "body", "chassis")
    m_bc = float(model.body_mass[chassis])
    com = np.array(model.body_ipos[chassis], dtype=float)
    r_i = quat_to_matrix(model.body_iquat[chassis])
    inertia = r_i @ np.diag(model.body_inertia[chassis]) @ r_i.T
    inertia = 0.5 * (inertia + inertia.T)

    if suspension == "static":
        susp_q = static_suspension_qpos(model, g)
    else:
        susp_q = np.array(
            [model.qpos0[model.jnt_qposadr[_id(model, "joint", f"susp_{c}")]] for c in CORNERS]
        )

    centres, masses, radii = _corners(model, chassis, com, susp_q)
    _check_symmetry(centres, masses, radii)
    fl, fr, rr, rl = centres

    site = _id(model, "site", "arm_mount")
    if int(model.site_bodyid[site]) != chassis:
        raise ValidationError("site arm_mount body", int(model.site_bodyid[site]),
                              "body 'chassis'")
    mount = np.array(model.site_pos[site], dtype=float) - com
    r_w = float(radii[0])
    return ChassisParameters(
        m_bc=m_bc,
        l1=float(-0.5 * (rr[0] + rl[0])),
        l2=float(0.5 * (fl[0] + fr[0])),
        w=float(0.5 * (rl[1] - rr[1])),
        w_front=float(0.5 * (fl[1] - fr[1])),
        m_w=float(np.mean(masses)),
        r_w=r_w,
        z_c=float(-np.mean(centres[:, 2]) + r_w),
        x_ca=float(mount[0]),
        y_ca=float(mount[1]),
        z_ca=float(mount[2]),
        inertia=inertia,
        g=g,
        com_in_body=com,
        wheel_centres=centres,
        susp_qpos=susp_q,
        suspension=suspension,
    )


def machine_from_model(
    path: str | Path | None = None,
    *,
    d_split: float | None = None,
    suspension: Suspension = "static",
) -> Machine:
    """The ``Machine`` (chassis parameters of eqs. 59-111) read from the robot MJCF.

    See :func:`chassis_parameters` for what is read and how. ``d_split`` is D of
    eq. 57; None: four equal vertical springs, w_f² / (w_f² + w_r²) (eq. T2 of
    ``Machine.load_constants``; 0.5 for equal tracks).

    Args:
        path: Robot MJCF; None = the shipped ``tipguard_machine.xml``.
        d_split: D ∈ [0, 1] of eq. 57, or None (equal springs).
        suspension: z_c at the static spring equilibrium ("static", default) or at
            qpos0 ("qpos0").
    """
    return chassis_parameters(path, suspension=suspension).machine(d_split)


# ---------------------------------------------------------------------------------
# MuJoCo-side helpers shared by the plant, the validation and the parity tests.


def set_mujoco_payload(model: Any, mass: float, com_offset: Any = (0.0, 0.0, 0.0)) -> None:
    """Set the payload of body ``payload`` in a compiled MuJoCo model, in place.

    Convention shared with ``Plant.set_payload`` and
    :meth:`tipguard.physics.arm.ArmModel.set_payload`:
    mass ``mass`` [kg] at ``com_offset`` in the payload body frame [m], principal axes =
    body axes, inertia :func:`payload_principal_inertia`. ``body_subtreemass`` of the
    payload and its ancestors is updated, and ``body_sameframe`` is cleared (MuJoCo skips
    ``body_ipos`` at run time for bodies compiled with inertial frame = body frame, so a
    COM offset would otherwise be silently ignored).
    """
    mass = float(mass)
    if not np.isfinite(mass) or mass < 0.0:
        raise ValidationError("payload_mass", mass, ">= 0 kg")
    b = _id(model, "body", "payload")
    dm = mass - float(model.body_mass[b])
    model.body_mass[b] = mass
    model.body_ipos[b] = np.asarray(com_offset, dtype=float).reshape(3)
    model.body_iquat[b] = (1.0, 0.0, 0.0, 0.0)
    model.body_inertia[b] = payload_principal_inertia(mass)
    model.body_sameframe[b] = 0
    j = b
    while True:  # the payload, its ancestors and the world body
        model.body_subtreemass[j] += dm
        if j == 0:
            break
        j = int(model.body_parentid[j])


def set_chassis_motion(
    model: Any, data: Any, rotation: Any, angular_velocity: Any, linear_velocity: Any,
    accel_body: Any, angular_acceleration: Any, position: Any = (0.0, 0.0, 1.0),
) -> None:
    """Write the chassis motion into the free joint ``root`` (qpos, qvel, qacc).

    Inputs are the chassis-COM quantities of ``Observation`` ({B_C} components); MuJoCo's
    free joint wants the BODY-FRAME ORIGIN (COM offset p = ``body_ipos``), its linear
    velocity/acceleration in WORLD axes and its angular ones in body axes::

        v_o = v_C − ω × p,            qvel[:3] = R v_o,      qvel[3:] = ω
        v̇_o = v̇_C − ω̇ × p,           qacc[:3] = R (v̇_o + ω × v_o),   qacc[3:] = ω̇

    Args:
        rotation: ^G R_BC [3×3]; position: chassis body origin in {G} [m].
    """
    chassis = _id(model, "body", "chassis")
    jnt = int(model.body_jntadr[chassis])
    qa, va = int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])
    r = np.asarray(rotation, dtype=float).reshape(3, 3)
    w = np.asarray(angular_velocity, dtype=float).reshape(3)
    wd = np.asarray(angular_acceleration, dtype=float).reshape(3)
    p = np.array(model.body_ipos[chassis], dtype=float)
    v_o = np.asarray(linear_velocity, dtype=float).reshape(3) - np.cross(w, p)
    vd_o = np.asarray(accel_body, dtype=float).reshape(3) - np.cross(wd, p)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r.reshape(-1))
    data.qpos[qa:qa + 3] = np.asarray(position, dtype=float)
    data.qpos[qa + 3:qa + 7] = quat
    data.qvel[va:va + 3] = r @ v_o
    data.qvel[va + 3:va + 6] = w
    data.qacc[va:va + 3] = r @ (vd_o + np.cross(w, v_o))
    data.qacc[va + 3:va + 6] = wd


def mount_wrench_from_mujoco(model: Any, data: Any, arm_root: str = "slew") -> FloatArray:
    """^BM F measured in MuJoCo: the arm's wrench on the chassis at site ``arm_mount``,
    chassis axes (f, m) [N, N·m] (6,).

    From ``cfrc_int`` of the arm root body (``slew`` in the contract; the wrench its
    parent exerts on it: torque then
    force, world axes, about ``subtree_com`` of the tree root): moment moved to the mount
    (m_M = m_ref + (p_ref − p_M) × f), rotated into chassis axes, negated. Requires
    ``cfrc_int`` to be current (``mujoco.mj_rnePostConstraint`` after forward/inverse).
    """
    slew = _id(model, "body", arm_root)
    chassis = _id(model, "body", "chassis")
    site = _id(model, "site", "arm_mount")
    torque = np.array(data.cfrc_int[slew, :3])
    force = np.array(data.cfrc_int[slew, 3:])
    p_ref = np.array(data.subtree_com[int(model.body_rootid[slew])])
    p_m = np.array(data.site_xpos[site])
    moment = torque + np.cross(p_ref - p_m, force)
    r = np.array(data.xmat[chassis]).reshape(3, 3)
    return -np.concatenate([r.T @ force, r.T @ moment])
