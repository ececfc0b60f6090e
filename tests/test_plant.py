"""The MuJoCo plant: statics against the analytic split, measurements, limits, divergence."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from tipguard.errors import TipguardError, ValidationError
from tipguard.observation import Command, Observation
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import GroundTruth, PlantConfig, PlantDivergence

G = 9.8066
M_BC, M_W, R_W, L1, L2, W, Z_C = 2200.0, 60.0, 0.35, 1.15, 1.15, 0.875, 0.45
X_CA, Y_CA, Z_CA = 0.5, 0.0, 0.25


def equal_spring_split(rotation: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Static normal loads (FL, FR, RR, RL) of eq. 58 with D = 0.5 and b_1..b_3 of eqs. 59-61.

    Written here from the paper, independently of ``tipguard.physics.loads`` (velocities and
    accelerations zero). ``wrench`` = arm on chassis at B_M in {B_C} axes.
    """
    fx, fy, fz, mx, my, _ = wrench
    r31, r32, r33 = rotation[2]
    b1 = (Z_CA + Z_C) * fy - Y_CA * fz - mx - G * (M_BC * Z_C + 4 * M_W * R_W) * r32
    b2 = (-(Z_CA + Z_C) * fx + X_CA * fz - my + G * (M_BC * Z_C + 4 * M_W * R_W) * r31
          + 2 * G * (L1 - L2) * M_W * r33)
    b3 = G * (M_BC + 4 * M_W) * r33 - fz
    a = np.array([[W, -W, -W, W], [-L2, -L2, L1, L1], [1, 1, 1, 1], [-0.5, 0.5, -0.5, 0.5]])
    return np.linalg.solve(a, [b1, b2, b3, 0.0])


def world_statics(plant: Plant, gt: GroundTruth) -> np.ndarray:
    """Loads from the machine's own equilibrium on level ground, D = 0.5.

    Σ N = M g, Σ N x_i = M g x_G, Σ N y_i = M g y_G with the measured contact points and
    MuJoCo's total mass and COM (subtree of the chassis), plus FL − FR = RL − RR.
    """
    m, d = plant.model, plant.data
    chassis = m.body("chassis").id
    mass = float(np.sum(m.body_mass))
    com = d.subtree_com[chassis]
    pts = (gt.chassis_rotation @ gt.contact_points.T).T + gt.chassis_position
    a = np.vstack([np.ones(4), pts[:, 0], pts[:, 1], [-0.5, 0.5, -0.5, 0.5]])
    return np.linalg.solve(a, mass * G * np.array([1.0, com[0], com[1], 0.0]))


POSES = [
    ((0.0, 0.35, -1.2, 0.0), 0.0),
    ((0.785, 0.3, -0.5, 0.6), 300.0),
    ((1.571, 0.0, 0.0, 1.2), 300.0),
    ((-2.4, 0.5, -1.0, 0.8), 600.0),
]


@pytest.fixture(scope="module")
def flat_plant():
    plant = Plant(PlantConfig(settle_time=1.0))
    yield plant
    plant.close()


@pytest.mark.parametrize(("arm_q", "payload"), POSES)
def test_level_ground_loads_match_equal_spring_split(arm_q, payload):
    plant = Plant(PlantConfig(arm_q0=arm_q, payload_mass=payload, settle_time=3.0))
    plant.reset()
    gt = plant.ground_truth()
    assert gt.in_contact.all() and gt.other_contacts == 0
    share = gt.total_load / 4
    # 1. analytic D = 0.5 formula with MuJoCo's own mount wrench: within 0.5 % of the share
    analytic = equal_spring_split(gt.chassis_rotation, gt.wrench_arm_on_chassis)
    assert np.max(np.abs(gt.wheel_loads - analytic)) < 0.005 * share
    # 2. the machine's own statics (measured contact points, MuJoCo COM): sums within ~1 N
    statics = world_statics(plant, gt)
    loads = gt.wheel_loads
    assert abs(loads.sum() - statics.sum()) < 1.0
    assert abs(loads[0] + loads[1] - statics[0] - statics[1]) < 1.5   # front
    assert abs(loads[0] + loads[3] - statics[0] - statics[3]) < 1.5   # left
    # 3. the equal-spring relation itself, FL − FR = RL − RR (D = 0.5)
    assert abs(loads[0] - loads[1] - loads[3] + loads[2]) < 2.0
    # the period-averaged loads agree with the instantaneous ones at rest
    np.testing.assert_allclose(gt.wheel_loads_mean, loads, atol=0.002 * share)


@pytest.mark.parametrize(
    ("phi", "theta", "heading"), [(0.2618, 0.0, 0.0), (0.0, 0.15, 0.0), (0.12, -0.12, 0.7)]
)
def test_sloped_ground_loads_match_equal_spring_split(phi, theta, heading):
    plant = Plant(PlantConfig(scene="slope", slope_phi=phi, slope_theta=theta, heading=heading,
                              arm_q0=(0.785, 0.3, -0.5, 0.6), payload_mass=200.0,
                              settle_time=3.0))
    plant.reset()
    gt = plant.ground_truth()
    assert gt.in_contact.all()
    normal = rotation_ground_from_chassis(phi, theta, 0.0)[:, 2]
    np.testing.assert_allclose(gt.ground_normal, normal)
    analytic = equal_spring_split(gt.chassis_rotation, gt.wrench_arm_on_chassis)
    assert np.max(np.abs(gt.wheel_loads - analytic)) < 0.005 * gt.total_load / 4
    # total load = weight component along the ground normal
    mass = float(np.sum(plant.model.body_mass))
    assert abs(gt.total_load - mass * G * gt.ground_normal[2]) < 2.0


def test_mount_wrench_two_ways(flat_plant):
    """cfrc_int-derived wrench = weight of the arm subtree acting at its COM (static)."""
    flat_plant.reset()
    gt = flat_plant.ground_truth()
    rot = gt.chassis_rotation
    weight_in_chassis = rot.T @ np.array([0.0, 0.0, -gt.arm_mass * G])
    lever = gt.arm_com - np.array([X_CA, Y_CA, Z_CA])
    np.testing.assert_allclose(gt.wrench_arm_on_chassis[:3], weight_in_chassis, atol=1.0)
    np.testing.assert_allclose(gt.wrench_arm_on_chassis[3:], np.cross(lever, weight_in_chassis),
                               atol=2.0)
    # a static arm pulls down: f_z ≈ −m g r33
    assert gt.wrench_arm_on_chassis[2] == pytest.approx(-gt.arm_mass * G * rot[2, 2], abs=1.0)


def test_contact_points_at_the_corners(flat_plant):
    flat_plant.reset()
    gt = flat_plant.ground_truth()
    corners = np.array([[L2, W, -Z_C], [L2, -W, -Z_C], [-L1, -W, -Z_C], [-L1, W, -Z_C]])
    np.testing.assert_allclose(gt.contact_points, corners, atol=0.01)


def test_heavy_payload_at_side_reach_lifts_a_wheel():
    plant = Plant(PlantConfig(arm_q0=(math.pi / 2, 0.0, 0.0, 1.2), payload_mass=400.0))
    plant.reset()
    gt = plant.ground_truth()
    assert not gt.in_contact.all()
    assert gt.min_load == 0.0
    # the same pose without payload stands on four wheels
    plant.set_payload(0.0)
    plant2 = Plant(PlantConfig(arm_q0=(math.pi / 2, 0.0, 0.0, 1.2), payload_mass=0.0))
    plant2.reset()
    assert plant2.ground_truth().in_contact.all()


def test_payload_and_tool_force_change_the_total_load(flat_plant):
    flat_plant.reset()
    base = flat_plant.ground_truth().total_load
    flat_plant.set_payload(250.0)
    for _ in range(150):
        obs = flat_plant.step(Command.stop(4))
    assert obs.payload_mass == 250.0
    gt = flat_plant.ground_truth()
    assert gt.total_load - base == pytest.approx(250.0 * G, abs=2.0)
    assert gt.arm_mass == pytest.approx(937.0 + 250.0)
    flat_plant.set_tool_force((0.0, 0.0, -3000.0))
    for _ in range(150):
        flat_plant.step(Command.stop(4))
    gt2 = flat_plant.ground_truth()
    assert gt2.total_load - gt.total_load == pytest.approx(3000.0, abs=2.0)
    assert gt2.wrench_arm_on_chassis[2] - gt.wrench_arm_on_chassis[2] == pytest.approx(
        -3000.0, abs=3.0)
    flat_plant.apply_tool_force((0.0, 0.0, -3000.0), duration=0.05)
    for _ in range(150):
        flat_plant.step(Command.stop(4))
    assert flat_plant.ground_truth().total_load == pytest.approx(gt.total_load, abs=2.0)
    flat_plant.set_payload(100.0, declared_mass=0.0)
    assert flat_plant.observation().payload_mass == 0.0
    flat_plant.set_payload(0.0)


def _record(plant: Plant, commands: list[Command]) -> list[Observation]:
    return [plant.step(c) for c in commands]


def test_observation_derivatives_are_consistent():
    """accel_body is d/dt of the body-frame velocity components; ω matches the rotation."""
    plant = Plant(PlantConfig())
    plant.reset()
    cmds = [Command((0.8 * min(1.0, k / 50), 0.2, 0.25 * min(1.0, k / 80)), (0.2, 0.1, -0.1, 0.1))
            for k in range(250)]
    obs, pos = [], []
    for c in cmds:
        obs.append(plant.step(c))
        pos.append(plant.ground_truth().chassis_position)
    dt = plant.config.control_dt
    v = np.array([o.linear_velocity for o in obs])
    a = np.array([o.accel_body for o in obs])
    np.testing.assert_allclose(a[1:], np.diff(v, axis=0) / dt, atol=1e-9)  # period means
    qd = np.array([o.arm_qd for o in obs])
    np.testing.assert_allclose(np.array([o.arm_qdd for o in obs])[1:], np.diff(qd, axis=0) / dt,
                               atol=1e-9)
    for k in range(40, 240, 10):
        dr = obs[k].rotation.T @ obs[k + 1].rotation
        omega_fd = np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]])
        omega_fd /= 2 * dt
        mean = 0.5 * (obs[k].angular_velocity + obs[k + 1].angular_velocity)
        np.testing.assert_allclose(omega_fd, mean, atol=0.02)
    # steady turn: body-frame components constant (accel_body ≈ 0) while the inertial
    # acceleration from the positions (second difference) is ω × v
    k = 220
    assert np.all(np.abs(np.mean(a[k - 20:k + 20], axis=0)[:2]) < 0.02)
    p = np.array(pos)
    acc_world = np.mean((p[k - 19:k + 21] - 2 * p[k - 20:k + 20] + p[k - 21:k + 19]) / dt**2,
                        axis=0)
    o = obs[k]
    expected = o.rotation @ np.cross(o.angular_velocity, o.linear_velocity)
    np.testing.assert_allclose(acc_world[:2], expected[:2], atol=0.02)
    assert np.linalg.norm(expected[:2]) > 0.15
    # the twist follows the command once the wheels are aligned
    np.testing.assert_allclose(obs[-1].twist, cmds[-1].twist, atol=0.03)


def test_arm_speed_and_acceleration_limits():
    cfg = PlantConfig()
    plant = Plant(cfg)
    plant.reset()
    big = Command(np.zeros(3), (5.0, 5.0, 5.0, 5.0))  # away from the ground
    first = plant.step(big)
    limit = np.array(plant.description.joint_speed)  # the machine file's limits
    accel = np.array(plant.description.joint_accel)
    np.testing.assert_array_equal(plant.arm_speed_limit, limit)
    assert np.all(np.abs(first.arm_qd) <= accel * cfg.control_dt * 1.5 + 1e-3)
    peak = np.zeros(4)
    for _ in range(300):
        obs = plant.step(big)
        peak = np.maximum(peak, np.abs(obs.arm_qd))
    assert np.all(peak <= limit * 1.05 + 1e-3)
    assert np.all(peak[:3] >= 0.9 * limit[:3])
    lo = plant.model.jnt_range[plant.model.joint("extend").id]
    assert obs.arm_q[3] <= lo[1] + 0.01


def test_twist_is_limited():
    cfg = PlantConfig()
    plant = Plant(cfg)
    plant.reset()
    for _ in range(300):
        obs = plant.step(Command((10.0, 0.0, 0.0), np.zeros(4)))
    assert obs.twist[0] == pytest.approx(plant.twist_limit[0], abs=0.05)
    assert plant.twist_limit[0] == Plant(cfg).description.twist_limit[0]


def test_deterministic_for_a_seed():
    cfg = PlantConfig(gyro_noise=0.01, accel_noise=0.05, attitude_noise=0.002, joint_noise=1e-3,
                      seed=7)
    cmds = [Command((0.5, 0.1, 0.2), (0.1, 0.05, 0.0, 0.05))] * 60

    def run(seed=None):
        plant = Plant(cfg)
        plant.reset(seed=seed)
        obs = _record(plant, cmds)
        return (np.array([o.accel_body for o in obs]), np.array([o.arm_q for o in obs]),
                plant.ground_truth().wheel_loads, plant.data.qpos.copy())

    a, b = run(), run()
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = run(seed=8)
    assert not np.array_equal(a[0], c[0])            # other sensor noise
    np.testing.assert_array_equal(a[2], c[2])          # same physics
    np.testing.assert_array_equal(a[3], c[3])


def test_divergence_raises_instead_of_continuing(flat_plant):
    flat_plant.reset()
    flat_plant.data.qvel[:] = 1e12
    with pytest.raises(PlantDivergence, match=r"BADQVEL|non-finite|speed"):
        flat_plant.step(Command.stop(4))
    with pytest.raises(PlantDivergence, match="reset"):  # no silent continuation
        flat_plant.step(Command.stop(4))
    flat_plant.reset()  # usable again after a reset
    assert flat_plant.observation().is_finite()
    flat_plant.data.qvel[0] = 80.0
    with pytest.raises(PlantDivergence, match="max_speed"):
        flat_plant.step(Command.stop(4))
    flat_plant.reset()


def test_friction_decides_sliding_on_a_slope():
    def drift(mu):
        plant = Plant(PlantConfig(scene="slope", slope_theta=0.2, friction=mu, settle_time=1.0))
        obs0 = plant.reset()
        p0 = plant.ground_truth().chassis_position
        for _ in range(50):
            plant.step(Command.stop(4))
        assert obs0.is_finite()
        return float(np.linalg.norm(plant.ground_truth().chassis_position - p0))

    assert drift(0.8) < 1e-3
    assert drift(0.1) > 0.05


def test_validation_errors():
    with pytest.raises(ValidationError, match="scene"):
        PlantConfig(scene="moon")
    with pytest.raises(ValidationError, match="slope_phi"):
        PlantConfig(slope_phi=1.2)
    with pytest.raises(ValidationError, match="payload_mass"):
        PlantConfig(payload_mass=-1.0)
    with pytest.raises(ValidationError, match="timestep"):
        PlantConfig(timestep=0.003)
    with pytest.raises(ValidationError, match="integrator"):
        PlantConfig(integrator="leapfrog")
    with pytest.raises(ValidationError, match="arm_speed_limit"):  # 3 for a 4-joint arm
        Plant(PlantConfig(arm_speed_limit=(0.1, 0.1, 0.1)))
    with pytest.raises(ValidationError, match=r"payload_mass.*rated payload"):
        Plant(PlantConfig(payload_mass=1500.0))  # the shipped machine is rated 1000 kg
    plant = Plant(PlantConfig(settle_time=0.0))
    plant.reset()
    with pytest.raises(ValidationError, match="arm_qd"):
        plant.step(Command(np.zeros(3), np.zeros(3)))
    with pytest.raises(ValidationError, match="payload_mass"):
        plant.set_payload(5000.0)
    with pytest.raises(ValidationError, match="friction"):
        plant.set_friction(0.0)
    plant.close()
    with pytest.raises(TipguardError, match="closed"):
        plant.step(Command.stop(4))


_RENDER_PROBE = """
import numpy as np
from tipguard.simulation.rendering import gl_available, prepare_offscreen_gl
prepare_offscreen_gl()
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig
assert gl_available()
plant = Plant(PlantConfig(settle_time=0.0))
plant.reset()
try:
    img = plant.render(160, 120)
except Exception as exc:
    print("NO-GL", type(exc).__name__, exc)
    raise SystemExit(0)
print("shape", img.shape, img.dtype, "std", float(img.std()))
"""


def test_render():
    """Off-screen rendering in a fresh process with the backend the CLI selects (EGL),
    as `tipguard run --video` does; skipped only where no GL context can be created."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    p = subprocess.run([sys.executable, "-c", _RENDER_PROBE], capture_output=True, text=True,
                       env=env, timeout=300, check=False)
    assert p.returncode == 0, p.stderr
    if p.stdout.startswith("NO-GL"):
        pytest.skip(f"no off-screen GL context on this machine: {p.stdout.strip()}")
    assert "shape (120, 160, 3) uint8" in p.stdout
    assert float(p.stdout.split("std")[1]) > 1.0


def _sinusoid(k: int) -> Command:
    t = 0.01 * k
    return Command((0.6 if k > 50 else 0.0, 0.0, 0.3 if k > 100 else 0.0),
                   (0.3 * math.cos(t), 0.17 * math.cos(t), 0.5 * math.cos(2 * t),
                    0.2 * math.cos(t)))


def test_mean_wrench_is_the_arm_momentum_balance():
    """Period-mean mount force (RNE per substep) = Δ(arm momentum)/T − m_arm g."""
    import mujoco

    plant = Plant(PlantConfig(arm_speed_limit=(1, 1, 1, 1), arm_accel_limit=(3, 3, 3, 3)))
    plant.reset()
    m, d = plant.model, plant.data
    slew = m.body("slew").id
    mass = plant.ground_truth().arm_mass
    dt = plant.config.control_dt
    worst = 0.0
    for k in range(150):
        mujoco.mj_subtreeVel(m, d)
        p0 = mass * d.subtree_linvel[slew].copy()
        plant.step(_sinusoid(k))
        mujoco.mj_subtreeVel(m, d)
        p1 = mass * d.subtree_linvel[slew].copy()
        gt = plant.ground_truth()
        f_on_arm = (p1 - p0) / dt - mass * m.opt.gravity
        expected = -(gt.chassis_rotation.T @ f_on_arm)
        worst = max(worst, float(np.max(np.abs(gt.wrench_mean[:3] - expected))))
    assert worst < 15.0, worst  # [N] (measured 4.9 N on a 9.2 kN arm weight)


def test_measurement_modes():
    for mode in ("period_mean", "instant"):
        plant = Plant(PlantConfig(measurement=mode))
        plant.reset()
        for k in range(60):
            obs = plant.step(_sinusoid(k))
        gt = plant.ground_truth()
        if mode == "instant":
            np.testing.assert_array_equal(obs.arm_qdd, plant.data.qacc[plant._arm_vadr])
            np.testing.assert_array_equal(gt.wheel_loads, gt.wheel_loads_instant)
            np.testing.assert_array_equal(gt.wrench_arm_on_chassis, gt.wrench_instant)
        else:
            np.testing.assert_array_equal(obs.arm_qdd, plant.period_mean_accelerations[6:])
            np.testing.assert_array_equal(gt.wheel_loads, gt.wheel_loads_mean)
            np.testing.assert_array_equal(gt.wrench_arm_on_chassis, gt.wrench_mean)
        # smooth set-points: the sample and the period mean differ little
        assert np.max(np.abs(gt.wrench_mean[:3] - gt.wrench_instant[:3])) < 300.0
    with pytest.raises(ValidationError, match="measurement"):
        PlantConfig(measurement="sometimes")


def test_servos_hold_800_kg_at_full_reach_which_tips_the_machine():
    plant = Plant(PlantConfig(arm_q0=(0.0, 0.0, 0.0, 1.2), payload_mass=800.0, settle_time=2.0))
    obs = plant.reset()
    np.testing.assert_allclose(obs.arm_q, (0.0, 0.0, 0.0, 1.2), atol=0.01)  # no creep
    force = np.abs(plant.data.actuator_force[plant._act_arm])
    limit = plant.model.actuator_forcerange[plant._act_arm, 1]
    assert np.all(force < 0.5 * limit)
    gt = plant.ground_truth()
    assert not gt.in_contact[2] and not gt.in_contact[3]  # statically unstable: tips forward


def test_hard_braking_lifts_a_rear_wheel():
    """Dynamic tip-proneness: stable at rest, a 3 m/s² stop from 2 m/s lifts a rear wheel."""
    plant = Plant(PlantConfig(arm_q0=(0.0, 0.5, -0.2, 1.2), payload_mass=500.0))
    plant.reset()
    gt = plant.ground_truth()
    assert gt.in_contact.all() and gt.min_load > 1000.0
    for _ in range(150):
        plant.step(Command((2.0, 0.0, 0.0), np.zeros(4)))
    lifted = np.zeros(4, dtype=bool)
    for _ in range(150):
        plant.step(Command.stop(4))
        lifted |= ~plant.ground_truth().in_contact
    assert lifted[2] or lifted[3]
    assert not (lifted[0] or lifted[1])
    for _ in range(150):
        plant.step(Command.stop(4))
    assert plant.ground_truth().in_contact.all()


@pytest.mark.parametrize(("yaw_rate", "lifts"), [(-0.8, True), (-0.2, False)])
def test_sharp_turn_lifts_the_inner_rear_wheel(yaw_rate, lifts):
    """Arm out to the left, 2 m/s: a sharp right turn (1.6 m/s² lateral) lifts RR, a gentle
    one does not; at rest the machine stands firmly on four wheels."""
    plant = Plant(PlantConfig(arm_q0=(math.pi / 2, 0.5, -0.2, 1.0), payload_mass=300.0))
    plant.reset()
    assert plant.ground_truth().min_load > 1000.0
    for _ in range(150):
        plant.step(Command((2.0, 0.0, 0.0), np.zeros(4)))
    lifted = np.zeros(4, dtype=bool)
    for _ in range(200):
        plant.step(Command((2.0, 0.0, yaw_rate), np.zeros(4)))
        lifted |= ~plant.ground_truth().in_contact
    assert lifted[2] == lifts
    assert not (lifted[0] or lifted[3])
