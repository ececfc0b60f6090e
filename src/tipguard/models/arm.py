"""The arm of a robot MJCF (or of a URDF of the arm) as an
:class:`~tipguard.physics.arm.ArmModel`.

The XML handed to pinocchio is generated from the ElementTree of the robot MJCF
(structure, names, joint types), but every body placement, joint axis/position and
``<inertial>`` is written explicitly from MuJoCo's COMPILED model, and geoms/sites are
stripped — so defaults classes, geom-derived inertias, ``<frame>``s and angle units cannot
make the two models differ. Pinocchio then parses that XML with its own MJCF reader.

Joint limits, velocity-servo ranges, joint damping, the mount site and the payload
placeholder mass are read from the compiled MuJoCo model.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from tipguard.errors import ValidationError
from tipguard.models.machine_file import MachineDescription, describe
from tipguard.models.mjcf import model_gravity, resolve_model_path
from tipguard.physics.arm import (
    ARM_ROOT_BODY,
    MOUNT_SITE,
    PAYLOAD_BODY,
    TOOL_TIP_SITE,
    ArmModel,
)


def _fmt(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _mj_id(model: Any, obj: Any, name: str, kind: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValidationError(f"MJCF {kind}", name, "present (docs/CONVENTIONS.md, Model files)")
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
    p = resolve_model_path(path)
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


def arm_from_urdf(path: str | Path) -> Any:
    """The pinocchio model of an arm given as URDF, on a floating mount.

    The URDF's root link is the mount B_M with the chassis axes (site ``arm_mount`` of
    the robot MJCF); pinocchio's own URDF reader (``pinocchio.buildModelFromUrdf``) puts
    it on a free-flyer joint, named ``mount`` as in :func:`arm_mjcf_for_pinocchio`. The
    tool and ``payload`` links are frames of the last joint (fixed joints); a mass of
    the root link counts with the arm.

    Raises:
        ValidationError: a file pinocchio cannot read as URDF.
    """
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError for a bad file
        raise ValidationError("arm_model", str(path), "a URDF pinocchio can read") from exc
    model.names[1] = "mount"
    return model


def load_arm(path: str | Path | None = None, *, gravity: float | None = None,
             description: MachineDescription | None = None) -> ArmModel:
    """The :class:`~tipguard.physics.arm.ArmModel` of a robot MJCF (None = the shipped model).

    Args:
        path: Robot MJCF with the contract's chassis names
            (``tipguard.models.contract_model.contract_model_path``).
        gravity: g [m/s²]; None = :func:`tipguard.models.mjcf.model_gravity` (the scenes').
        description: The ``MachineDescription`` naming the arm root, its joints (in
            order), the tool, the joint speed/acceleration limits and, if any, the URDF
            the arm is built from (``arm_model``: :func:`arm_from_urdf`); None =
            :func:`tipguard.models.machine_file.describe` of ``path``.
    """
    p = resolve_model_path(path)
    desc = describe(p) if description is None else description
    joints = tuple(desc.arm_joints)
    if desc.arm_model is not None:
        model = arm_from_urdf(desc.arm_model)
    else:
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
    damping = []
    for i, name in enumerate(joints):
        jid = _mj_id(mj, j_obj, name, "joint")
        damping.append(float(mj.dof_damping[int(mj.jnt_dofadr[jid])]))
        if bool(mj.jnt_limited[jid]):
            q_min[i], q_max[i] = mj.jnt_range[jid]
        for aid in range(mj.nu):
            if int(mj.actuator_trnid[aid, 0]) == jid and bool(mj.actuator_ctrllimited[aid]):
                qd_max[i] = min(qd_max[i], float(np.max(np.abs(mj.actuator_ctrlrange[aid]))))
    site = _mj_id(mj, mujoco.mjtObj.mjOBJ_SITE, MOUNT_SITE, "site")
    chassis = _mj_id(mj, mujoco.mjtObj.mjOBJ_BODY, "chassis", "body")
    mount = np.array(mj.site_pos[site]) - np.array(mj.body_ipos[chassis])
    pay = _mj_id(mj, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY, "body")
    tip = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, TOOL_TIP_SITE)
    tool = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, desc.tool)
    tool_tip = (np.array(mj.site_pos[tip]) if tip >= 0 and int(mj.site_bodyid[tip]) == tool
                else np.zeros(3))
    return ArmModel(model, mount, q_min, q_max, qd_max, qdd_max, float(mj.body_mass[pay]),
                    joint_names=joints, tool_body=desc.tool, joint_damping=tuple(damping),
                    tool_tip=tool_tip)
