"""machine_from_model: the chassis parameters read from the MJCF equal MuJoCo's own numbers.

Each parameter is read by tipguard.models.mjcf from the compiled model's fields and checked here
against a different MuJoCo computation: the joint-space mass matrix (mj_fullM), forward
kinematics (xpos/site_xpos/xipos), subtree masses, and a settled simulation of the flat
scene for the COM height.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from tipguard.errors import ValidationError
from tipguard.models.mjcf import (
    CORNERS,
    chassis_parameters,
    default_model_path,
    machine_from_model,
    model_gravity,
    scene_path,
    set_mujoco_payload,
    static_suspension_qpos,
)
from tipguard.physics.orientation import rotation_ground_from_chassis


@pytest.fixture(scope="module")
def mj() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(default_model_path()))


@pytest.fixture(scope="module")
def params():
    return chassis_parameters()


def _body(m: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def test_paths() -> None:
    assert default_model_path().is_file()
    assert scene_path("flat").is_file()
    with pytest.raises(ValidationError) as exc:
        scene_path("moon")
    assert exc.value.field == "scene" and exc.value.value == "moon"
    with pytest.raises(ValidationError):
        chassis_parameters("/nonexistent/robot.xml")
    with pytest.raises(ValidationError):
        chassis_parameters(suspension="soft")  # type: ignore[arg-type]


def test_machine_fields_match_parameters(params) -> None:
    machine = machine_from_model(d_split=0.3)
    for name in ("m_bc", "l1", "l2", "w", "m_w", "r_w", "z_c", "x_ca", "y_ca", "z_ca", "g"):
        assert getattr(machine, name) == pytest.approx(getattr(params, name), abs=1e-12)
    np.testing.assert_allclose(machine.inertia, params.inertia, atol=1e-9)
    assert machine.d_split == 0.3


def test_chassis_mass_and_inertia_equal_mass_matrix(mj: mujoco.MjModel, params) -> None:
    """Chassis alone (every other body massless): the free joint's block of mj_fullM at a
    random orientation is [m I, ·; ·, I_o] with I_o = I_c + m(|p|²1 − ppᵀ) about the body
    origin in body axes (p = COM in the body frame)."""
    m = mujoco.MjModel.from_xml_path(str(default_model_path()))
    chassis = _body(m, "chassis")
    for b in range(1, m.nbody):
        if b != chassis:
            m.body_mass[b] = 0.0
            m.body_inertia[b] = 0.0
    d = mujoco.MjData(m)
    d.qpos[3:7] = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    mass = params.m_bc
    assert mass == pytest.approx(float(m.body_mass[chassis]))
    np.testing.assert_allclose(full[:3, :3], mass * np.eye(3), atol=1e-9)
    p = params.com_in_body
    i_origin = params.inertia + mass * (p @ p * np.eye(3) - np.outer(p, p))
    np.testing.assert_allclose(full[3:6, 3:6], i_origin, rtol=1e-10, atol=1e-8)
    # the product of inertia convention: I_xz as it appears in I·ω is the tensor entry
    assert params.inertia[0, 2] == pytest.approx(-120.0)


def test_wheel_positions_from_forward_kinematics(mj: mujoco.MjModel, params) -> None:
    """Wheel centres in {B_C} from mj_kinematics at a random chassis pose, with the
    suspension at the parameters' state; contact points at (±l, ±w, −z_c)."""
    d = mujoco.MjData(mj)
    rot = rotation_ground_from_chassis(0.2, -0.1, 1.3)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot).reshape(-1))
    d.qpos[:3] = (3.0, -2.0, 1.5)
    d.qpos[3:7] = quat
    for i, c in enumerate(CORNERS):
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, f"susp_{c}")
        d.qpos[mj.jnt_qposadr[j]] = params.susp_qpos[i]
    mujoco.mj_kinematics(mj, d)
    chassis = _body(mj, "chassis")
    r = d.xmat[chassis].reshape(3, 3)
    com = d.xipos[chassis]
    centres = np.array([r.T @ (d.xpos[_body(mj, f"wheel_{c}")] - com) for c in CORNERS])
    np.testing.assert_allclose(centres, params.wheel_centres, atol=1e-12)
    expected_xy = [(params.l2, params.w), (params.l2, -params.w),
                   (-params.l1, -params.w), (-params.l1, params.w)]
    np.testing.assert_allclose(centres[:, :2], expected_xy, atol=1e-12)
    np.testing.assert_allclose(-centres[:, 2] + params.r_w, params.z_c, atol=1e-12)
    site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "arm_mount")
    mount = r.T @ (d.site_xpos[site] - com)
    np.testing.assert_allclose(mount, [params.x_ca, params.y_ca, params.z_ca], atol=1e-12)


def test_corner_masses_radius_gravity(mj: mujoco.MjModel, params) -> None:
    for c in CORNERS:
        total = sum(float(mj.body_mass[_body(mj, f"{part}_{c}")])
                    for part in ("susp", "steer", "wheel"))
        assert params.m_w == pytest.approx(total, rel=1e-12)
        g = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, f"tyre_{c}")
        assert params.r_w == pytest.approx(float(mj.geom_size[g][0]))
    scene = mujoco.MjModel.from_xml_path(str(scene_path("flat")))
    assert params.g == pytest.approx(float(np.linalg.norm(scene.opt.gravity)))
    assert model_gravity() == params.g


def test_z_c_static_vs_settled_simulation(params) -> None:
    """z_c (static spring equilibrium) vs the chassis COM height of the flat scene after
    settling: they differ only by the tyre/ground penetration of the soft contact."""
    m = mujoco.MjModel.from_xml_path(str(scene_path("flat")))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(1000):
        mujoco.mj_step(m, d)
    chassis = _body(m, "chassis")
    assert np.max(np.abs(d.qvel[:6])) < 1e-3  # the chassis settled (the arm may sag)
    z_sim = float(d.xipos[chassis][2])
    assert abs(z_sim - params.z_c) < 2e-3
    # the suspension itself settled where static_suspension_qpos predicts
    susp = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"susp_{c}")]
            for c in CORNERS]
    assert np.mean(d.qpos[susp]) == pytest.approx(np.mean(params.susp_qpos), abs=2e-5)
    q0 = chassis_parameters(suspension="qpos0")
    expected = (_body_attr("chassis", "inertial_pos")[2] - _body_attr("susp_fl", "pos")[2]
                + params.r_w)
    assert q0.z_c == pytest.approx(expected, abs=1e-12)
    print(f"z_c static {params.z_c:.6f} m, qpos0 {q0.z_c:.6f} m, settled sim {z_sim:.6f} m")


def test_static_suspension_with_payload(mj: mujoco.MjModel) -> None:
    """Payload adds to the sprung weight: mean deflection grows by m g / (4 k)."""
    g = model_gravity()
    base = static_suspension_qpos(mj, g)
    heavy = static_suspension_qpos(mj, g, payload_mass=500.0)
    j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, "susp_fl")
    k = float(mj.jnt_stiffness[j])
    np.testing.assert_allclose(heavy - base, (500.0 - 0.001) * g / (4.0 * k), rtol=1e-9)


def test_set_mujoco_payload_matches_mujoco_and_plant() -> None:
    """Subtree masses as MuJoCo's mj_setConst recomputes them; the same model fields as
    Plant.set_payload; and the COM offset really moves the payload COM (xipos)."""
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    m = mujoco.MjModel.from_xml_path(str(default_model_path()))
    set_mujoco_payload(m, 300.0, (0.1, 0.0, -0.05))
    ours = m.body_subtreemass.copy()
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    np.testing.assert_allclose(ours, m.body_subtreemass, rtol=1e-12)
    mujoco.mj_kinematics(m, d)
    pay = _body(m, "payload")
    r = d.xmat[pay].reshape(3, 3)
    np.testing.assert_allclose(r.T @ (d.xipos[pay] - d.xpos[pay]), (0.1, 0.0, -0.05),
                               atol=1e-12)
    plant = Plant(PlantConfig(settle_time=0.0))
    plant.set_payload(300.0, (0.1, 0.0, -0.05))
    pp = _body(plant.model, "payload")
    for name in ("body_mass", "body_ipos", "body_iquat", "body_inertia"):
        np.testing.assert_allclose(getattr(plant.model, name)[pp], getattr(m, name)[pay],
                                   rtol=1e-12, err_msg=name)
    with pytest.raises(ValidationError):
        set_mujoco_payload(m, -1.0)


def _write_variant(tmp_path: Path, body: str, **attrs: str) -> Path:
    """The shipped robot MJCF with attributes of one body (or of its <inertial> for
    keys prefixed ``inertial_``) changed, written to tmp_path."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(default_model_path())
    elem = next(b for b in tree.getroot().iter("body") if b.get("name") == body)
    for key, value in attrs.items():
        if key.startswith("inertial_"):
            inertial = elem.find("inertial")
            assert inertial is not None
            inertial.set(key[len("inertial_"):], value)
        else:
            elem.set(key, value)
    path = tmp_path / "robot.xml"
    tree.write(path)
    return path


def _body_attr(body: str, key: str) -> np.ndarray:
    import xml.etree.ElementTree as ET

    root = ET.parse(default_model_path()).getroot()
    elem = next(b for b in root.iter("body") if b.get("name") == body)
    value = elem.get(key) if not key.startswith("inertial_") else \
        elem.find("inertial").get(key[len("inertial_"):])  # type: ignore[union-attr]
    return np.array([float(x) for x in str(value).split()])


def test_asymmetric_model_raises(tmp_path: Path) -> None:
    pos = _body_attr("susp_fl", "pos") + np.array([0.05, 0.0, 0.0])
    path = _write_variant(tmp_path, "susp_fl", pos=" ".join(map(str, pos)))
    with pytest.raises(ValidationError) as exc:
        chassis_parameters(path)
    assert "FL/FR x" in exc.value.field


def test_unequal_corner_mass_raises(tmp_path: Path) -> None:
    mass = _body_attr("wheel_rr", "inertial_mass")[0] + 1.0
    path = _write_variant(tmp_path, "wheel_rr", inertial_mass=str(mass))
    with pytest.raises(ValidationError, match="corner masses"):
        chassis_parameters(path)


def test_off_centre_chassis_com(tmp_path: Path) -> None:
    """A chassis COM away from the body origin moves every {B_C} coordinate by it."""
    base = chassis_parameters(suspension="qpos0")
    shift = np.array([0.05, 0.0, 0.02])
    com = _body_attr("chassis", "inertial_pos") + shift
    path = _write_variant(tmp_path, "chassis", inertial_pos=" ".join(map(str, com)))
    p = chassis_parameters(path, suspension="qpos0")
    assert p.l2 == pytest.approx(base.l2 - 0.05) and p.l1 == pytest.approx(base.l1 + 0.05)
    assert p.x_ca == pytest.approx(base.x_ca - 0.05)
    assert p.z_ca == pytest.approx(base.z_ca - 0.02)
    assert p.z_c == pytest.approx(base.z_c + 0.02)
