"""Arms of any length: the six-axis UR10 machine through the arm model, plant and scenarios."""

from __future__ import annotations

import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tipguard.control.base import per_joint
from tipguard.errors import ConfigError, ValidationError
from tipguard.experiments.scenario_file import load_scenario, parse_scenario
from tipguard.models.arm import load_arm
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import (
    model_gravity,
    mount_wrench_from_mujoco,
    set_chassis_motion,
    set_mujoco_payload,
)
from tipguard.observation import Command
from tipguard.physics.arm import ArmModel
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

UR10 = describe("tipguard_ur10")


@pytest.fixture(scope="module")
def ur10_arm() -> ArmModel:
    return load_arm(UR10.model, description=UR10)


def test_the_ur10_arm_has_six_joints_and_the_published_masses(ur10_arm: ArmModel) -> None:
    assert ur10_arm.joint_names == UR10.arm_joints and ur10_arm.nq == 6
    # 7.1 + 12.7 + 4.27 + 2.0 + 2.0 + 0.365 kg (UR10 table) + the 1 kg gripper
    assert ur10_arm.total_mass - ur10_arm.payload_mass == pytest.approx(29.435, abs=1e-9)
    np.testing.assert_allclose(ur10_arm.qd_max, UR10.joint_speed)


def test_the_ur10_wrench_on_the_chassis_matches_mujoco(ur10_arm: ArmModel) -> None:
    """Pinocchio's RNEA on the floating mount against MuJoCo's inverse dynamics of the
    whole robot (cfrc_int at the arm root), moving chassis, random postures and rates."""
    m = mujoco.MjModel.from_xml_path(str(UR10.model))
    m.opt.gravity[:] = (0.0, 0.0, -model_gravity(UR10.model))
    d = mujoco.MjData(m)
    set_mujoco_payload(m, 7.0, (0.01, -0.02, 0.03))
    ur10_arm.set_payload(7.0, (0.01, -0.02, 0.03))
    adr = [int(m.jnt_qposadr[m.joint(n).id]) for n in UR10.arm_joints]
    vadr = [int(m.jnt_dofadr[m.joint(n).id]) for n in UR10.arm_joints]
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-3.0, 3.0, 6)
        qd, qdd = rng.uniform(-2.0, 2.0, 6), rng.uniform(-4.0, 4.0, 6)
        rot = np.asarray(rotation_ground_from_chassis(*rng.uniform(-0.3, 0.3, 2),
                                                      rng.uniform(-np.pi, np.pi)))
        w, v = rng.normal(size=3) * 0.5, rng.normal(size=3)
        a, wd = rng.normal(size=3), rng.normal(size=3) * 0.5
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        set_chassis_motion(m, d, rot, w, v, a, wd)
        d.qpos[adr], d.qvel[vadr], d.qacc[vadr] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        expected = mount_wrench_from_mujoco(m, d, UR10.arm_root)
        got = ur10_arm.wrench_on_chassis(q, qd, qdd, rot, w, v, a, wd)
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert float(np.max(np.abs(got - expected))) <= 1e-6 * scale


def test_the_plant_runs_the_six_axis_arm_within_the_machine_limits() -> None:
    plant = Plant(PlantConfig(machine="tipguard_ur10", settle_time=0.5))
    obs = plant.reset()
    assert obs.arm_q.shape == (6,) and plant.n_arm == 6
    np.testing.assert_allclose(obs.arm_q, UR10.arm_q0, atol=0.02)
    with pytest.raises(ValidationError, match="arm_qd"):
        plant.step(Command(np.zeros(3), np.zeros(4)))
    peak = np.zeros(6)
    for _ in range(100):
        obs = plant.step(Command(np.zeros(3), np.full(6, 3.0)))  # above every limit
        peak = np.maximum(peak, np.abs(obs.arm_qd))
    assert np.all(peak <= np.asarray(UR10.joint_speed) * 1.05 + 1e-3)
    assert peak[0] > 0.9 * UR10.joint_speed[0]
    plant.close()
    with pytest.raises(ValidationError, match="rated payload"):
        Plant(PlantConfig(machine="tipguard_ur10", payload_mass=12.0))


SCENARIO = """
[scenario]
name = "ur10_test"
description = "d"
stands_for = "s"
duration = 1.0

[machine]
model = "tipguard_ur10"

[arm]
shoulder_pan_deg = 90.0
elbow_deg = -45.0

[[timeline]]
t = 0.0
arm_qd = { shoulder_lift = 0.5 }

[[timeline]]
t = 0.5
arm_qd = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]

[[timeline]]
t = 0.8
arm_qd = { wrist_3 = -0.6 }
"""


def test_a_scenario_names_the_joints_of_any_arm() -> None:
    s = parse_scenario(tomllib.loads(SCENARIO))
    assert s.arm_joints == UR10.arm_joints
    np.testing.assert_allclose(s.arm_q0, np.radians([90.0, 0.0, -45.0, 0.0, 0.0, 0.0]))
    assert s.timeline[0].arm_qd == (0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    assert s.timeline[2].arm_qd == (0.1, 0.2, 0.3, 0.4, 0.5, -0.6)  # the others kept
    bad = SCENARIO.replace("{ shoulder_lift = 0.5 }", "{ slew = 0.5 }")
    with pytest.raises(ConfigError, match=r"timeline\[0\]\.arm_qd\.slew .*shoulder_pan"):
        parse_scenario(tomllib.loads(bad))
    bad = SCENARIO.replace("elbow_deg", "lift_deg")
    with pytest.raises(ConfigError, match=r"arm\.lift_deg .*unknown key"):
        parse_scenario(tomllib.loads(bad))
    bad = SCENARIO.replace("[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]", "[0.1, 0.2, 0.3, 0.4]")
    with pytest.raises(ConfigError, match=r"timeline\[1\]\.arm_qd .*6 numbers"):
        parse_scenario(tomllib.loads(bad))


def test_per_joint_preset_values_fit_any_arm() -> None:
    np.testing.assert_array_equal(per_joint("w_arm", (40.0,) * 4, 6), np.full(6, 40.0))
    np.testing.assert_array_equal(per_joint("w_arm", (1.0, 2.0), 2), [1.0, 2.0])
    with pytest.raises(ValidationError, match="one per arm joint"):
        per_joint("w_arm", (1.0, 2.0, 3.0, 4.0), 6)
@pytest.mark.parametrize("name", ["ur10_slope_reach", "ur10_slope_swing"])
def test_the_shipped_ur10_scenarios_read(name: str) -> None:
    s = load_scenario(name)
    assert len(s.arm_q0) == 6 and s.arm_joints == UR10.arm_joints
    assert Path(str(s.machine.model)).name == "tipguard_ur10.toml"
