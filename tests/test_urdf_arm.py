"""An arm given as URDF: pinocchio's URDF reader builds the same arm as the robot MJCF.

The shipped ``tipguard_ur10_arm.urdf`` is the UR10 arm of ``tipguard_ur10.xml`` written
as URDF. Built through a machine file's ``arm_model`` (``pinocchio.buildModelFromUrdf``)
and through the MJCF (``pinocchio.buildModelFromMJCF``), the two arm models must agree in
their masses and centres of mass, their kinematics and the wrench on the chassis at any
posture, rate, acceleration, attitude and payload.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ConfigError, ValidationError
from tipguard.models.arm import arm_from_urdf, load_arm
from tipguard.models.machine_file import describe, load_machine_file, models_dir
from tipguard.physics.arm import ArmModel
from tipguard.physics.orientation import rotation_ground_from_chassis

URDF = models_dir() / "tipguard_ur10_arm.urdf"
UR10 = describe("tipguard_ur10")


def _machine_file(folder: Path, arm_model: str) -> Path:
    text = (models_dir() / "tipguard_ur10.toml").read_text(encoding="utf-8")
    text = text.replace('model = "tipguard_ur10.xml"',
                        f'model = "{UR10.model.as_posix()}"\narm_model = "{arm_model}"')
    path = folder / "ur10_urdf_arm.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def arms(tmp_path_factory: pytest.TempPathFactory) -> tuple[ArmModel, ArmModel]:
    desc = load_machine_file(_machine_file(tmp_path_factory.mktemp("urdf"), URDF.as_posix()))
    assert desc.arm_model == URDF.resolve()
    return (load_arm(UR10.model, description=desc),
            load_arm(UR10.model, description=UR10))


def _q(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], q])


def test_the_urdf_arm_has_the_mjcf_arms_joints_limits_and_link_inertias(arms) -> None:
    urdf, mjcf = arms
    assert urdf.joint_names == mjcf.joint_names == UR10.arm_joints
    assert list(urdf.model.names) == list(mjcf.model.names)
    for a, b in ((urdf.q_min, mjcf.q_min), (urdf.q_max, mjcf.q_max),
                 (urdf.qd_max, mjcf.qd_max), (urdf.qdd_max, mjcf.qdd_max)):
        np.testing.assert_array_equal(a, b)
    assert urdf.total_mass == pytest.approx(mjcf.total_mass, abs=1e-12)
    for i in range(1, mjcf.model.njoints):  # per joint: mass, COM, rotational inertia
        iu, im = urdf.model.inertias[i], mjcf.model.inertias[i]
        assert iu.mass == pytest.approx(im.mass, abs=1e-12)
        np.testing.assert_allclose(iu.lever, im.lever, atol=1e-12)
        np.testing.assert_allclose(iu.inertia, im.inertia, atol=1e-9)
        np.testing.assert_allclose(urdf.model.jointPlacements[i].homogeneous,
                                   mjcf.model.jointPlacements[i].homogeneous, atol=1e-9)


joint_values = st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6).map(np.array)


@settings(max_examples=40, deadline=None)
@given(q=joint_values, qd=joint_values, qdd=joint_values,
       angles=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-3.1, 3.1)),
       payload=st.floats(0.0, 10.0))
def test_the_urdf_arm_moves_and_loads_the_chassis_as_the_mjcf_arm(arms, q, qd, qdd, angles,
                                                                 payload) -> None:
    """Frames (tool, payload, every joint) and the wrench on the chassis at B_M agree at
    random postures, rates and accelerations, chassis attitudes and payloads."""
    urdf, mjcf = arms
    frames = {}
    for arm in arms:
        data = arm.model.createData()
        pin.framesForwardKinematics(arm.model, data, _q(arm, q))
        frames[id(arm)] = {arm.model.frames[f].name: data.oMf[f].homogeneous.copy()
                           for f in range(arm.model.nframes)
                           if arm.model.frames[f].type in (pin.FrameType.BODY,
                                                           pin.FrameType.JOINT)}
    shared = set(frames[id(urdf)]) & set(frames[id(mjcf)])
    assert {"tool0", "payload", *UR10.arm_joints} <= shared
    for name in shared:
        np.testing.assert_allclose(frames[id(urdf)][name], frames[id(mjcf)][name], atol=1e-9,
                                   err_msg=name)
    rotation = rotation_ground_from_chassis(*angles)
    w, v, a, dw = (np.array([0.05, -0.1, 0.3]), np.array([0.8, 0.2, 0.0]),
                   np.array([0.5, -0.3, 0.1]), np.array([0.1, 0.0, -0.2]))
    wrenches = []
    for arm in arms:
        arm.set_payload(payload)
        wrenches.append(arm.wrench_on_chassis(q, qd, qdd, rotation, w, v, a, dw))
    scale = 1.0 + float(np.max(np.abs(wrenches[1])))
    np.testing.assert_allclose(wrenches[0], wrenches[1], atol=1e-9 * scale)


def test_a_file_that_is_not_a_urdf_is_refused(tmp_path) -> None:
    bad = tmp_path / "arm.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j'/></robot>")
    with pytest.raises(ValidationError, match="arm_model"):
        arm_from_urdf(bad)
    with pytest.raises(ConfigError, match="arm_model"):
        load_machine_file(_machine_file(tmp_path, (tmp_path / "none.urdf").as_posix()))
    with pytest.raises(ConfigError, match="URDF"):
        load_machine_file(_machine_file(tmp_path, UR10.model.as_posix()))  # an MJCF
