"""A described machine rewritten to the naming contract, with MuJoCo's own parser.

:func:`contract_spec` reads the robot model of a :class:`~tipguard.models.machine_file.
MachineDescription` with ``mujoco.MjSpec.from_file`` (MJCF or URDF) and renames its chassis
and corner elements to the names the plant and the chassis reader use; it adds the free
joint, the sites ``arm_mount`` / ``tool_tip`` / ``touch_<corner>`` and the ``payload``
body where the model lacks them (docs/MACHINES.md). :func:`contract_model_path` writes
the result as an MJCF file (the model itself when it already follows the contract).

The arm keeps its names; every actuator is renamed after the joint it drives.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from tipguard.errors import ConfigError
from tipguard.models.machine_file import CORNERS, MachineDescription


def _fail(desc: MachineDescription, field: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(desc.source or desc.model, field, value, allowed)


def _body(spec: Any, desc: MachineDescription, field: str, name: str) -> Any:
    body = spec.body(name)
    if body is None:
        raise _fail(desc, field, name, "a body of the model")
    return body


def _joints(body: Any, kinds: tuple[Any, ...]) -> list[Any]:
    return [j for j in body.joints if j.type in kinds]


def _rename_joint(spec: Any, joint: Any, new: str) -> None:
    """Rename a joint and every actuator / sensor that names it; the actuator takes the
    joint's new name."""
    old = joint.name
    joint.name = new
    for act in spec.actuators:
        if act.target == old and act.trntype == mujoco.mjtTrn.mjTRN_JOINT:
            act.target = new
            act.name = new
    for sensor in spec.sensors:
        if sensor.objname == old:
            sensor.objname = new


def _corner(spec: Any, desc: MachineDescription, chassis: Any, i: int) -> None:
    c = CORNERS[i]
    hinge, slide_type = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    wheel = _body(spec, desc, f"names.wheels[{i}]", desc.wheels[i])
    steer = wheel.parent
    susp = steer.parent
    if susp.parent is None or susp.parent.name != chassis.name:
        raise _fail(desc, f"names.wheels[{i}]", desc.wheels[i],
                    "a wheel body whose parent (steering) body's parent (suspension) body "
                    f"is the chassis {chassis.name!r}")
    slide = [j for j in susp.joints if j.name == desc.suspension[i] and j.type == slide_type]
    if not slide:
        raise _fail(desc, f"names.suspension[{i}]", desc.suspension[i],
                    f"a slide joint of body {susp.name!r}")
    steer_j, drive_j = _joints(steer, (hinge,)), _joints(wheel, (hinge,))
    if len(steer_j) != 1 or len(drive_j) != 1:
        raise _fail(desc, f"names.wheels[{i}]", desc.wheels[i],
                    "one steering hinge on its parent body and one spin hinge on itself")
    tyres = [g for g in wheel.geoms if g.contype != 0 or g.conaffinity != 0]
    if not tyres:
        raise _fail(desc, f"names.wheels[{i}]", desc.wheels[i], "a colliding tyre geom")
    _rename_joint(spec, slide[0], f"susp_{c}")
    _rename_joint(spec, steer_j[0], f"steer_{c}")
    _rename_joint(spec, drive_j[0], f"drive_{c}")
    susp.name, steer.name, wheel.name = f"susp_{c}", f"steer_{c}", f"wheel_{c}"
    tyres[0].name = f"tyre_{c}"
    if spec.site(f"touch_{c}") is None:
        radius = float(tyres[0].size[0])
        wheel.add_site(name=f"touch_{c}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                       size=[1.15 * radius, 0.0, 0.0], group=5, rgba=[0.0, 0.0, 0.0, 0.0])


def _arm_sites(spec: Any, desc: MachineDescription, chassis: Any) -> None:
    root = _body(spec, desc, "names.arm_root", desc.arm_root)
    if root.parent is None or root.parent.name != chassis.name:
        raise _fail(desc, "names.arm_root", desc.arm_root, "a child body of the chassis")
    tool = _body(spec, desc, "names.tool", desc.tool)
    if spec.site("arm_mount") is None:
        chassis.add_site(name="arm_mount", pos=np.array(root.pos, dtype=float), size=[0.03, 0, 0])
    if spec.site("tool_tip") is None:
        tool.add_site(name="tool_tip", pos=[0.0, 0.0, 0.0], size=[0.02, 0, 0])
    if spec.body("payload") is None:
        tool.add_body(name="payload", pos=[0.0, 0.0, 0.0], mass=0.001, explicitinertial=True,
                      inertia=[1e-6, 1e-6, 1e-6])
    for i, name in enumerate(desc.arm_joints):
        joint = spec.joint(name)
        if joint is None or joint.type not in (mujoco.mjtJoint.mjJNT_HINGE,
                                               mujoco.mjtJoint.mjJNT_SLIDE):
            raise _fail(desc, f"names.arm_joints[{i}]", name,
                        "a revolute (hinge) or prismatic (slide) joint of the model")
        for act in spec.actuators:
            if act.target == name and act.trntype == mujoco.mjtTrn.mjTRN_JOINT:
                act.name = name


def contract_spec(desc: MachineDescription) -> Any:
    """The model of ``desc`` as a ``mujoco.MjSpec`` with the contract's names.

    Raises:
        ConfigError: a named element missing or of the wrong kind (the field of the
            machine file, the name and what was expected).
    """
    try:
        spec = mujoco.MjSpec.from_file(str(desc.model))
    except Exception as exc:
        raise _fail(desc, "model", str(desc.model), "a model MuJoCo can read") from exc
    chassis = _body(spec, desc, "names.chassis", desc.chassis)
    free = _joints(chassis, (mujoco.mjtJoint.mjJNT_FREE,))
    if free:
        free[0].name = "root"
    else:
        chassis.add_freejoint(name="root")
    for i in range(4):
        _corner(spec, desc, chassis, i)
    chassis.name = "chassis"
    _arm_sites(spec, desc, chassis)
    if spec.meshdir and not Path(spec.meshdir).is_absolute():
        spec.meshdir = str((desc.model.parent / spec.meshdir).resolve())
    return spec


def arm_joint_kinds(desc: MachineDescription) -> tuple[str, ...]:
    """"hinge" (revolute) or "slide" (prismatic) for each arm joint of ``desc``, in order.

    Raises:
        ConfigError: an arm joint missing or of another kind.
    """
    try:
        spec = mujoco.MjSpec.from_file(str(desc.model))
    except Exception as exc:
        raise _fail(desc, "model", str(desc.model), "a model MuJoCo can read") from exc
    kinds = {mujoco.mjtJoint.mjJNT_HINGE: "hinge", mujoco.mjtJoint.mjJNT_SLIDE: "slide"}
    out = []
    for i, name in enumerate(desc.arm_joints):
        joint = spec.joint(name)
        if joint is None or joint.type not in kinds:
            raise _fail(desc, f"names.arm_joints[{i}]", name,
                        "a revolute (hinge) or prismatic (slide) joint of the model")
        out.append(kinds[joint.type])
    return tuple(out)


def contract_model_path(desc: MachineDescription, folder: str | Path) -> Path:
    """An MJCF file of ``desc`` with the contract's names: the model itself when it
    follows the contract already, else :func:`contract_spec` written to ``folder``."""
    if desc.is_contract:
        return desc.model
    spec = contract_spec(desc)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{desc.model.stem}_contract.xml"
    out.write_text(spec.to_xml(), encoding="utf-8")
    return out
