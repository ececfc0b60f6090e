"""Shipped MJCF: robot-file rules, every scene steps cleanly, and an independent MuJoCo check."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tipguard.models.mjcf import CORNERS, SCENES
from tipguard.observation import Command
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

G = 9.8066
MODELS = Path(str(resources.files("tipguard") / "models"))
ROBOT = MODELS / "tipguard_machine.xml"
SCENE_CONFIGS = {
    "flat": {},
    "slope": {"slope_phi": 0.12, "slope_theta": -0.2},
    "kerb": {},
    "low_friction": {},
}


# --------------------------------------------------------------------- robot file rules
def test_robot_file_is_pinocchio_friendly():
    root = ET.parse(ROBOT).getroot()
    assert root.find(".//include") is None and root.find(".//frame") is None
    assert root.find(".//mesh") is None and root.find(".//hfield") is None
    assert root.find("compiler").get("inertiafromgeom") == "false"
    for body in root.iter("body"):
        assert body.find("inertial") is not None, body.get("name")
    for geom in root.iter("geom"):
        assert geom.get("mass") == "0" or geom.get("class") == "visual", geom.get("name")


def test_robot_names_and_masses():
    m = mujoco.MjModel.from_xml_path(str(ROBOT))
    names = {m.body(i).name for i in range(m.nbody)}
    expected = {"chassis", "slew", "boom", "jib", "telescope", "tool", "payload"}
    for w in CORNERS:
        expected |= {f"susp_{w}", f"steer_{w}", f"wheel_{w}"}
    assert expected <= names
    for joint in ["root", "slew", "lift", "tilt", "extend"] + [
        f"{k}_{w}" for w in CORNERS for k in ("susp", "steer", "drive")
    ]:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint) >= 0, joint
    actuators = {m.actuator(i).name for i in range(m.nu)}
    assert actuators == {f"{k}_{w}" for w in CORNERS for k in ("steer", "drive")} | {
        "slew", "lift", "tilt", "extend"}
    assert m.site("arm_mount").pos.tolist() == [0.5, 0.0, 0.25]
    assert m.body("chassis").mass[0] == 2200.0
    np.testing.assert_array_equal(m.body("chassis").ipos, 0.0)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    chassis = d.xipos[m.body("chassis").id]
    for w, (sx, sy) in zip(CORNERS, [(1, 1), (1, -1), (-1, -1), (-1, 1)], strict=True):
        group = [m.body(f"{k}_{w}").id for k in ("susp", "steer", "wheel")]
        assert sum(m.body_mass[b] for b in group) == pytest.approx(60.0)
        centre = d.xipos[group[0]]
        for b in group:  # every COM at the wheel centre
            np.testing.assert_allclose(d.xipos[b], centre, atol=1e-12)
        np.testing.assert_allclose(centre - chassis, [1.15 * sx, 0.875 * sy, 0.35 - 0.45])
        steer = m.joint(f"steer_{w}")
        np.testing.assert_allclose(d.xaxis[steer.id], [0, 0, 1])
        np.testing.assert_allclose(d.xanchor[steer.id], centre, atol=1e-12)
        assert m.geom(f"tyre_{w}").size[0] == 0.35
    # full inertia tensor with non-zero products, positive definite
    full = np.zeros(9)
    mujoco.mju_quat2Mat(full, m.body("chassis").iquat)
    rot = full.reshape(3, 3)
    inertia = rot @ np.diag(m.body("chassis").inertia) @ rot.T
    np.testing.assert_allclose(inertia, [[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]],
                               atol=1e-6)
    stiffness = {m.jnt_stiffness[m.joint(f"susp_{w}").id] for w in CORNERS}
    assert len(stiffness) == 1  # equal springs: the D = 0.5 case


def test_pinocchio_reads_the_robot_file():
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromMJCF(str(ROBOT))
    m = mujoco.MjModel.from_xml_path(str(ROBOT))
    assert model.nv == m.nv
    assert pin.computeTotalMass(model) == pytest.approx(float(np.sum(m.body_mass)))


# --------------------------------------------------------------------- every scene steps
@pytest.mark.parametrize("scene", sorted(SCENES))
@pytest.mark.parametrize(
    "twist", [(0.0, 0.0, 0.0), (0.8, 0.1, 0.15)], ids=["stationary", "driving"]
)
def test_every_scene_steps_one_second_cleanly(scene, twist):
    plant = Plant(PlantConfig(scene=scene, settle_time=0.5, **SCENE_CONFIGS[scene]))
    obs = plant.reset()
    cmd = Command(twist, (0.1, 0.05, -0.05, 0.05))
    for _ in range(100):  # PlantDivergence would be raised on any MuJoCo warning
        obs = plant.step(cmd)
    assert obs.is_finite()
    assert np.all(plant.data.warning.number == 0)
    gt = plant.ground_truth()
    assert gt.other_contacts == 0
    ratio = gt.total_load / (float(np.sum(plant.model.body_mass)) * G)
    # the kerb ramp is reached after ~0.8 s: climbing it loads the wheels dynamically
    assert (0.5 < ratio < 1.5) if scene == "kerb" else (0.9 < ratio < 1.1)
    if twist[0] > 0:
        assert obs.twist[0] > 0.3


def test_slope_in_any_direction_and_settle_drift():
    for phi, theta in [(0.2618, 0.0), (0.0, 0.2618), (-0.15, 0.2)]:
        plant = Plant(PlantConfig(scene="slope", slope_phi=phi, slope_theta=theta))
        obs = plant.reset()
        gt0 = plant.ground_truth()
        normal = rotation_ground_from_chassis(phi, theta, 0.0)[:, 2]
        assert gt0.tilt < 0.01
        np.testing.assert_allclose(obs.rotation[:, 2], normal, atol=0.01)
        for _ in range(100):
            plant.step(Command.stop(4))
        drift = np.linalg.norm(plant.ground_truth().chassis_position - gt0.chassis_position)
        assert drift < 2e-3  # [m] in 1 s on up to 15°


def test_kerb_lifts_the_right_side():
    plant = Plant(PlantConfig(scene="kerb", settle_time=0.5))
    plant.reset()
    rolls, other = [], 0
    for _ in range(700):
        obs = plant.step(Command((1.0, 0.0, 0.0), np.zeros(4)))
        gt = plant.ground_truth()
        rolls.append(math.asin(obs.rotation[2, 1]))  # r32 = cos Θ sin Φ
        other = max(other, gt.other_contacts)
    assert other == 0                       # the belly never touches the kerb
    assert min(rolls) < -0.05              # right side up: negative roll Φ
    assert abs(rolls[-1]) < 0.01           # back on level ground
    assert plant.ground_truth().chassis_position[0] > 5.5


def test_low_friction_limits_braking():
    def stopping(scene):
        plant = Plant(PlantConfig(scene=scene, settle_time=0.5,
                                  twist_accel_limit=(6.0, 6.0, 2.0)))
        plant.reset()
        for _ in range(150):
            obs = plant.step(Command((1.5, 0.0, 0.0), np.zeros(4)))
        v0 = obs.twist[0]
        x0 = plant.ground_truth().chassis_position[0]
        for _ in range(300):
            obs = plant.step(Command.stop(4))
        return v0, plant.ground_truth().chassis_position[0] - x0

    _, d_flat = stopping("flat")
    v_ice, d_ice = stopping("low_friction")
    mu = 0.25
    assert d_ice > 0.95 * v_ice**2 / (2 * mu * G)  # decel ≤ μ g
    assert d_ice > 1.5 * d_flat


# --------------------------------------------------------------------- independent check
def test_independent_raw_mujoco_equal_spring_split():
    """No tipguard code: load the shipped scene, pose and hold the arm, compare the contact
    forces with the equal-spring split from the machine's statics (D = 0.5)."""
    m = mujoco.MjModel.from_xml_path(str(MODELS / "scene_flat.xml"))
    d = mujoco.MjData(m)
    pose = {"slew": 0.9, "lift": 0.25, "tilt": -0.6, "extend": 0.6}
    payload = m.body("payload").id
    m.body_mass[payload] = 200.0
    m.body_inertia[payload] = 5.0
    mujoco.mj_setConst(m, mujoco.MjData(m))
    for name, q in pose.items():
        d.qpos[m.joint(name).qposadr[0]] = q
    mujoco.mj_forward(m, d)
    for _ in range(1500):  # 3 s, arm held by a P loop on the velocity servos
        for name, q in pose.items():
            j = m.joint(name)
            d.ctrl[m.actuator(name).id] = 10.0 * (q - d.qpos[j.qposadr[0]])
        mujoco.mj_step(m, d)
    assert np.all(d.warning.number == 0)
    loads, points = np.zeros(4), np.zeros((4, 2))
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        names = {m.geom(c.geom1).name, m.geom(c.geom2).name}
        tyre = [k for k, w in enumerate(CORNERS) if f"tyre_{w}" in names]
        assert tyre, names
        mujoco.mj_contactForce(m, d, i, f6)
        loads[tyre[0]] += f6[0] * abs(c.frame[2])
        points[tyre[0]] = c.pos[:2]
    mass = float(np.sum(m.body_mass))
    com = d.subtree_com[m.body("chassis").id]
    a = np.vstack([np.ones(4), points[:, 0], points[:, 1], [-0.5, 0.5, -0.5, 0.5]])
    split = np.linalg.solve(a, mass * G * np.array([1.0, com[0], com[1], 0.0]))
    share = mass * G / 4
    assert np.max(np.abs(loads - split)) < 2.0  # [N] (measured: 0.03 N of a 8.8 kN share)
    assert abs(loads.sum() - mass * G) < 1.0
    assert abs(loads[0] + loads[1] - split[0] - split[1]) < 1.0
    assert abs(loads[0] + loads[3] - split[0] - split[3]) < 1.0
    assert np.min(loads) > 0.1 * share  # a real test: the pose loads the wheels unevenly
    assert np.max(loads) > 1.5 * share
