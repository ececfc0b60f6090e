"""Payload estimation: the regressor against RNEA, exact recovery on synthetic data, and
convergence against the MuJoCo plant (ground truth = the payload set in the plant)."""

from __future__ import annotations

import math
from dataclasses import replace as dataclasses_replace

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.observation import Command, Observation
from tipguard.physics.arm import ArmModel
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.supervision.estimation import (
    PayloadEstimator,
    PayloadEstimatorConfig,
    corrected_observation,
)
from tipguard.supervision.payload_regressor import (
    PayloadRegressor,
    cube_inertia_params,
    payload_parameter_map,
)
from tipguard.supervision.robust import RobustSupervisor

NO_DAMPING = (0.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return load_arm()


@pytest.fixture(scope="module")
def regressor(arm: ArmModel) -> PayloadRegressor:
    return PayloadRegressor(arm)


def random_motion(rng: np.random.Generator, arm: ArmModel, still: bool = False) -> dict:
    lo = np.where(np.isfinite(arm.q_min), arm.q_min, -3.0) + 0.05
    hi = np.where(np.isfinite(arm.q_max), arm.q_max, 3.0) - 0.05
    scale = 0.0 if still else 1.0
    return dict(
        q=rng.uniform(lo, hi),
        qd=scale * rng.normal(size=4) * 0.3,
        qdd=scale * rng.normal(size=4) * 0.5,
        rotation=rotation_ground_from_chassis(*rng.uniform(-0.3, 0.3, 3)),
        angular_velocity=scale * rng.normal(size=3) * 0.2,
        linear_velocity=scale * rng.normal(size=3),
        accel_body=scale * rng.normal(size=3) * 0.5,
        angular_acceleration=scale * rng.normal(size=3) * 0.3,
    )


def observation_from(motion: dict, effort: np.ndarray, declared: float, t: float) -> Observation:
    return Observation(
        time=t, rotation=motion["rotation"], angular_velocity=motion["angular_velocity"],
        linear_velocity=motion["linear_velocity"], accel_body=motion["accel_body"],
        angular_acceleration=motion["angular_acceleration"], arm_q=motion["q"],
        arm_qd=motion["qd"], arm_qdd=motion["qdd"], payload_mass=declared,
        arm_effort=effort,
    )


def full_params(mass: float, com: np.ndarray) -> np.ndarray:
    pi4 = np.concatenate([[mass], mass * np.asarray(com)])
    return np.concatenate([pi4, cube_inertia_params(pi4)])


# ---------------------------------------------------------------------- the regressor
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), mass=st.floats(1.0, 900.0),
       com=st.tuples(*(st.floats(-0.3, 0.3),) * 3))
def test_regressor_equals_rnea_with_payload(arm, regressor, seed, mass, com):
    """τ_arm + Y_p π_p (regressor) == ArmModel's RNEA with the payload set (E1)."""
    rng = np.random.default_rng(seed)
    motion = random_motion(rng, arm)
    tau0, y_p = regressor.evaluate(**motion)
    pi = full_params(mass, np.array(com))
    arm.set_payload(mass, com)
    try:
        tau = arm.joint_torques(**motion)
        wrench = arm.wrench_on_chassis(**motion)
    finally:
        arm.set_payload(0.0)
    scale = 1.0 + np.abs(tau).max()
    np.testing.assert_allclose(tau0[6:] + y_p[6:] @ pi, tau, atol=1e-9 * scale)
    np.testing.assert_allclose(-(tau0[:6] + y_p[:6] @ pi), wrench,
                               atol=1e-9 * (1.0 + np.abs(wrench).max()))


def test_parameter_map_matches_pinocchio_placement():
    """T π (parallel-axis theorem, written out) == pinocchio SE3.act(Inertia)."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        placement = pin.SE3.Random()
        mass = rng.uniform(1.0, 500.0)
        lever = rng.normal(size=3) * 0.3
        a = rng.normal(size=(3, 3))
        inertia = pin.Inertia(mass, lever, a @ a.T + np.eye(3))
        expected = placement.act(inertia).toDynamicParameters()
        got = payload_parameter_map(placement.rotation, placement.translation) \
            @ inertia.toDynamicParameters()
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)


def test_regressor_snapshot_restores_arm_payload():
    arm = load_arm()
    arm.set_payload(123.0)
    PayloadRegressor(arm)
    assert arm.payload_mass == 123.0
    assert arm.total_mass == pytest.approx(load_arm().total_mass + 123.0)


# ---------------------------------------------------------------------- synthetic data
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), mass=st.floats(20.0, 900.0),
       com=st.tuples(*(st.floats(-0.25, 0.25),) * 3))
def test_exact_recovery_on_model_data(arm, seed, mass, com):
    """Noise-free data from the pinocchio model itself → π recovered to 1e-6 by (E1)-(E2)
    (the bias term (E3) off: its regressor uses the running estimate, see below)."""
    rng = np.random.default_rng(seed)
    cfg = PayloadEstimatorConfig(forgetting=1.0, joint_damping=NO_DAMPING,
                                 estimate_attitude_bias=False,
                                 prior_mass_std=1e5, prior_com_std=1e3, com_max=1.0,
                                 max_joint_acceleration=10.0, max_chassis_acceleration=10.0,
                                 joint_limit_margin=0.0, effort_noise=(1.0,) * 4,
                                 min_samples=10, max_jerk=math.inf)
    est = PayloadEstimator(arm, cfg)
    motions = [random_motion(rng, arm) for _ in range(30)]
    arm.set_payload(mass, com)
    try:
        efforts = [arm.joint_torques(**m) for m in motions]
    finally:
        arm.set_payload(0.0)
    for k, (m, tau) in enumerate(zip(motions, efforts, strict=True)):
        e = est.update(observation_from(m, tau, 0.7 * mass, 0.01 * k))
    for _ in range(5):  # settle the fixed point of (E2) on the same statistics
        e = est.update(observation_from(motions[0], efforts[0], 0.7 * mass, 1.0))
    assert abs(e.mass - mass) < 1e-6
    np.testing.assert_allclose(e.params[1:], mass * np.asarray(com), atol=1e-6)
    assert e.residual_rms < 1e-3
    assert e.converged


def test_static_data_identifies_mass_not_lateral_com(arm):
    """Still arm, level chassis: mass observable; h_y (out of the arm plane) is not."""
    rng = np.random.default_rng(7)
    cfg = PayloadEstimatorConfig(forgetting=1.0, joint_damping=NO_DAMPING,
                                 effort_noise=(10.0,) * 4)
    est = PayloadEstimator(arm, cfg)
    mass, com = 400.0, np.array([0.05, 0.08, -0.05])
    for k in range(20):  # several static poses on level ground
        m = random_motion(rng, arm, still=True)
        m["rotation"] = np.eye(3)
        arm.set_payload(mass, com)
        tau = arm.joint_torques(**m)
        arm.set_payload(0.0)
        e = est.update(observation_from(m, tau, 280.0, 0.01 * k))
    assert abs(e.mass - mass) < 0.5
    assert abs(e.com_offset[0] - com[0]) < 0.01
    assert abs(e.com_offset[2] - com[2]) < 0.01
    # lateral first moment: no information at all → stays at the prior (0), full prior std
    assert abs(e.params[2]) < 1e-6
    prior_h_std = (280.0 + cfg.prior_mass_std) * cfg.prior_com_std
    assert math.sqrt(e.covariance[2, 2]) == pytest.approx(prior_h_std, rel=1e-6)


def test_bounds_project_the_estimate(arm):
    rng = np.random.default_rng(11)
    cfg = PayloadEstimatorConfig(forgetting=1.0, joint_damping=NO_DAMPING, mass_max=300.0,
                                 com_max=0.05, max_jerk=math.inf)
    est = PayloadEstimator(arm, cfg)
    for k in range(20):
        m = random_motion(rng, arm)
        arm.set_payload(500.0, (0.2, 0.0, 0.0))
        tau = arm.joint_torques(**m)
        arm.set_payload(0.0)
        e = est.update(observation_from(m, tau, 280.0, 0.01 * k))
    assert e.mass == 300.0
    assert e.com_offset[0] == 0.05
    # the internal solution is unconstrained (ι is evaluated at the projected π: ~0.5 %)
    assert e.params[0] == pytest.approx(500.0, rel=1e-2)


def test_nan_and_missing_effort_are_skipped(arm):
    rng = np.random.default_rng(5)
    est = PayloadEstimator(arm, PayloadEstimatorConfig(joint_damping=NO_DAMPING))
    m = random_motion(rng, arm, still=True)
    arm.set_payload(300.0)
    tau = arm.joint_torques(**m)
    arm.set_payload(0.0)
    e1 = est.update(observation_from(m, tau, 250.0, 0.0))
    bad = tau.copy()
    bad[1] = np.nan
    e2 = est.update(observation_from(m, bad, 250.0, 0.01))
    e3 = est.update(observation_from(m, np.zeros(0), 250.0, 0.02))
    m_nan = dict(m, q=np.array([np.nan, 0.1, -1.0, 0.3]))
    e4 = est.update(observation_from(m_nan, tau, 250.0, 0.03))
    assert (e4.n_nan, e4.n_used) == (3, 1)
    assert e2.mass == e3.mass == e4.mass == e1.mass
    assert np.isfinite(e4.mass)


def test_fast_motion_is_gated(arm):
    rng = np.random.default_rng(6)
    est = PayloadEstimator(arm, PayloadEstimatorConfig(joint_damping=NO_DAMPING,
                                                       max_joint_acceleration=1.0))
    m = random_motion(rng, arm, still=True)
    m["qdd"] = np.array([0.0, 3.0, 0.0, 0.0])
    e = est.update(observation_from(m, np.ones(4), 250.0, 0.0))
    assert (e.n_gated, e.n_used) == (1, 0)
    assert e.mass == 250.0  # the prior mean: the declared mass


def test_corrected_observation(arm):
    rng = np.random.default_rng(8)
    cfg = PayloadEstimatorConfig(joint_damping=NO_DAMPING, min_samples=5)
    est = PayloadEstimator(arm, cfg)
    observations = []
    for k in range(10):  # static poses, different jib angles
        m = random_motion(rng, arm, still=True)
        arm.set_payload(410.0)
        tau = arm.joint_torques(**m)
        arm.set_payload(0.0)
        observations.append(observation_from(m, tau, 280.0, 0.01 * k))
    first = est.correct(observations[0])
    assert first is observations[0]  # not converged yet: declared mass kept
    for obs in observations[1:]:
        out = est.correct(obs)
    assert est.estimate is not None and est.estimate.converged
    assert out.payload_mass == pytest.approx(410.0, abs=1.0)
    assert out.payload_mass == est.estimate.mass
    assert out.time == obs.time
    np.testing.assert_array_equal(out.arm_effort, obs.arm_effort)
    assert corrected_observation(obs, None) is obs


def test_config_validation():
    with pytest.raises(ValidationError, match="forgetting"):
        PayloadEstimatorConfig(forgetting=0.0)
    with pytest.raises(ValidationError, match="effort_noise"):
        PayloadEstimatorConfig(effort_noise=(1.0, 1.0, 1.0))
    with pytest.raises(ValidationError, match="payload_inertia"):
        PayloadEstimatorConfig(payload_inertia="sphere")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="window"):
        PayloadEstimatorConfig.from_dict({"window": 3})
    cfg = PayloadEstimatorConfig.from_dict({"forgetting": 0.99, "mass_max": 800.0})
    assert (cfg.forgetting, cfg.mass_max) == (0.99, 800.0)
    err = None
    try:
        PayloadEstimatorConfig(mass_max=-1.0)
    except ValidationError as exc:
        err = exc
    assert err is not None and err.field.endswith("mass_max") and err.value == -1.0


# ---------------------------------------------------------------------- MuJoCo plant
def run_plant(true_mass: float, com: tuple[float, float, float], declared: float,
              seconds: float, moving: bool, estimator: PayloadEstimator) -> list:
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    plant = Plant(PlantConfig(arm_q0=(0.0, 0.8, -1.0, 0.3), payload_mass=true_mass,
                              payload_com=com))
    plant.reset()
    plant.set_payload(true_mass, com, declared_mass=declared)
    out = []
    for k in range(round(seconds / 0.01)):
        t = 0.01 * k
        if moving:
            qd = [0.3 * math.sin(1.5 * t), 0.15 * math.sin(t), 0.15 * math.sin(2 * t),
                  0.2 * math.cos(t)]
        else:
            qd = [0.0] * 4
        obs = plant.step(Command(np.zeros(3), np.array(qd)))
        assert plant.ground_truth().other_contacts == 0
        out.append(estimator.update(obs))
    plant.close()
    return out


def time_to_converge(history: list, true_mass: float, tol: float) -> float:
    """First time after which |m̂ − m| stays below tol [s]."""
    errors = np.array([abs(e.mass - true_mass) for e in history])
    bad = np.flatnonzero(errors >= tol)
    k = 0 if bad.size == 0 else int(bad[-1]) + 1
    return history[min(k, len(history) - 1)].time if k < len(history) else math.inf


def test_plant_wrong_declared_payload_converges(arm):
    """400 kg in the plant, 280 kg declared (−30 %), COM offset: slew/lift/tilt/extend."""
    com = (0.05, 0.03, -0.05)
    est = PayloadEstimator(arm)
    hist = run_plant(400.0, com, 280.0, 4.0, True, est)
    last = hist[-1]
    assert abs(last.mass - 400.0) < 2.0                      # [kg]
    assert time_to_converge(hist, 400.0, 5.0) < 1.0          # [s]
    assert abs(last.com_offset[0] - com[0]) < 0.01           # [m]
    assert abs(last.com_offset[2] - com[2]) < 0.02
    assert abs(last.com_offset[1] - com[1]) < 0.03           # weak (slew only)
    assert last.converged and last.n_nan == 0
    assert last.residual_rms < 50.0                          # [N·m]


def test_plant_static_only_mass_observable(arm):
    est = PayloadEstimator(arm)
    hist = run_plant(400.0, (0.0, 0.05, 0.0), 280.0, 0.5, False, est)
    last = hist[-1]
    assert abs(last.mass - 400.0) < 5.0
    # lateral COM: no information when still on level ground → std ≈ prior
    assert last.com_std[1] > 0.5 * est.config.prior_com_std


def _stream(arm, rng, masses, declared, t0=0.0, still=False):
    out = []
    for k, (mass, decl) in enumerate(zip(masses, declared, strict=True)):
        m = random_motion(rng, arm, still=still)
        arm.set_payload(mass)
        tau = arm.joint_torques(**m)
        arm.set_payload(0.0)
        out.append(observation_from(m, tau, decl, t0 + 0.01 * k))
    return out


def test_redeclared_payload_restarts(arm):
    rng = np.random.default_rng(21)
    cfg = PayloadEstimatorConfig(joint_damping=NO_DAMPING, max_jerk=math.inf)
    est = PayloadEstimator(arm, cfg)
    for obs in _stream(arm, rng, [300.0] * 30 + [650.0] * 30, [300.0] * 30 + [600.0] * 30):
        e = est.update(obs)
    assert e.n_restarts == 1
    assert e.n_used == 30
    assert abs(e.mass - 650.0) < 0.1  # prior (declared) weight after the restart


def test_undeclared_payload_change_is_detected(arm):
    """The true payload jumps 300 → 650 kg, the declaration stays: the innovation test
    restarts the estimator within change_samples samples."""
    rng = np.random.default_rng(22)
    cfg = PayloadEstimatorConfig(joint_damping=NO_DAMPING, max_jerk=math.inf,
                                 change_samples=5)
    est = PayloadEstimator(arm, cfg)
    history = [est.update(o) for o in _stream(arm, rng, [300.0] * 40 + [650.0] * 40,
                                              [300.0] * 80)]
    assert history[39].n_restarts == 0 and abs(history[39].mass - 300.0) < 1e-3
    assert history[44].n_restarts == 1
    assert abs(history[-1].mass - 650.0) < 0.1
    # and no restart at all on consistent data
    est2 = PayloadEstimator(arm, cfg)
    for o in _stream(arm, rng, [300.0] * 80, [300.0] * 80):
        e2 = est2.update(o)
    assert e2.n_restarts == 0


def test_jerk_gate(arm):
    rng = np.random.default_rng(23)
    est = PayloadEstimator(arm, PayloadEstimatorConfig(joint_damping=NO_DAMPING, max_jerk=5.0))
    obs = _stream(arm, rng, [300.0] * 2, [300.0] * 2, still=True)
    est.update(obs[0])
    # q̈ jumps by 0.5 rad/s² in 0.01 s: 50 rad/s³ > 5 → gated
    jumped = observation_from(
        dict(q=obs[1].arm_q, qd=obs[1].arm_qd, qdd=np.array([0.0, 0.5, 0.0, 0.0]),
             rotation=obs[1].rotation, angular_velocity=obs[1].angular_velocity,
             linear_velocity=obs[1].linear_velocity, accel_body=obs[1].accel_body,
             angular_acceleration=obs[1].angular_acceleration),
        obs[1].arm_effort, 300.0, 0.01)
    e = est.update(jumped)
    assert (e.n_gated, e.n_used) == (1, 1)


def _bias_rotation(dx: float, dy: float) -> np.ndarray:
    return pin.exp3(np.array([dx, dy, 0.0]))


@pytest.mark.parametrize("seed", range(4))
def test_the_shipped_estimator_learns_a_bias_three_times_the_declared_one(arm, seed):
    """The shipped settings (100 N·m assumed effort noise, change detection on) with a
    6° IMU bias — 3× the campaign's ±2° — in any direction and 30 N·m of real effort
    noise: no restart, converged, the bias to 0.05° and the 400 kg payload to 2 kg
    (measured: ≤ 0.03° and ≤ 0.5 kg over 12 seeds each at 1-6°)."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    delta = math.radians(6.0) * np.array([np.cos(angle), np.sin(angle)])
    est = PayloadEstimator(arm, PayloadEstimatorConfig(joint_damping=NO_DAMPING,
                                                       max_jerk=math.inf))
    bias_inv = _bias_rotation(*delta).T
    for k in range(100):
        m = random_motion(rng, arm)
        arm.set_payload(400.0, (0.05, 0.0, -0.05))
        tau = arm.joint_torques(**m) + rng.normal(size=4) * 30.0
        arm.set_payload(0.0)
        e = est.update(observation_from(dict(m, rotation=m["rotation"] @ bias_inv), tau,
                                        280.0, 0.01 * k))
    assert e.converged and e.n_restarts == 0, e
    assert np.degrees(np.hypot(*(np.asarray(e.attitude_bias) - delta))) < 0.05
    assert abs(e.mass - 400.0) < 2.0


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), dx=st.floats(-0.05, 0.05), dy=st.floats(-0.05, 0.05))
@example(seed=1375724, dx=-0.046875, dy=-0.046875)
def test_attitude_bias_is_estimated(arm, seed, dx, dy):
    """Efforts from the TRUE attitude, observation with R_meas = R_true exp(−[δ]×):
    δ and the payload are recovered (the payload part of (E3) uses the running estimate,
    so not to machine precision). Change detection is off (``change_samples = 0``): with
    1 N·m effort noise, the first, worst-linearised samples of a 2.7° bias are
    "inconsistent", and the example above restarted the estimator and ended 1 sample
    short of ``min_samples`` — accurate, but not converged."""
    rng = np.random.default_rng(seed)
    cfg = PayloadEstimatorConfig(joint_damping=NO_DAMPING, max_jerk=math.inf,
                                 effort_noise=(1.0,) * 4, forgetting=1.0, change_samples=0)
    est = PayloadEstimator(arm, cfg)
    bias_inv = _bias_rotation(dx, dy).T
    for k in range(60):
        m = random_motion(rng, arm)
        arm.set_payload(400.0, (0.05, 0.0, -0.05))
        tau = arm.joint_torques(**m)
        arm.set_payload(0.0)
        seen = dict(m, rotation=m["rotation"] @ bias_inv)
        e = est.update(observation_from(seen, tau, 280.0, 0.01 * k))
    # (E3) is an iterated linearisation (and λ = 1 keeps the first, worst-linearised
    # samples): ≈ 0.05-0.1 kg and 1e-4 rad at 2-3°, not machine precision
    assert e.converged and e.n_restarts == 0, e
    np.testing.assert_allclose(e.attitude_bias, [dx, dy], atol=5e-4)
    assert abs(e.mass - 400.0) < 1.0
    np.testing.assert_allclose(e.com_offset, (0.05, 0.0, -0.05), atol=5e-3)
    corrected = corrected_observation(seen_obs := observation_from(seen, tau, 280.0, 1.0), e,
                                      attitude=True)
    np.testing.assert_allclose(corrected.rotation, m["rotation"], atol=1e-3)
    assert corrected_observation(seen_obs, e).rotation is seen_obs.rotation
    # without the bias term the same data bias the mass (what (E3) is for)
    if max(abs(dx), abs(dy)) > 0.03:
        est4 = PayloadEstimator(arm, dataclasses_replace(cfg, estimate_attitude_bias=False))
        rng = np.random.default_rng(seed)
        for k in range(60):
            m = random_motion(rng, arm)
            arm.set_payload(400.0, (0.05, 0.0, -0.05))
            tau = arm.joint_torques(**m)
            arm.set_payload(0.0)
            e4 = est4.update(observation_from(dict(m, rotation=m["rotation"] @ bias_inv), tau,
                                              280.0, 0.01 * k))
        assert e4.residual_rms > 10.0 * max(e.residual_rms, 1e-3)


def test_plant_with_imu_bias_and_noise(arm):
    """2° pitch + 1° roll bias on the plant's attitude, 0.5° RMS attitude noise: mass
    within 1 %, bias recovered within 0.2°."""
    import dataclasses

    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    com = (0.05, 0.03, -0.05)
    plant = Plant(PlantConfig(arm_q0=(0.0, 0.8, -1.0, 0.3), payload_mass=400.0,
                              payload_com=com, attitude_noise=math.radians(0.5), seed=3))
    plant.reset()
    plant.set_payload(400.0, com, declared_mass=280.0)
    bias = _bias_rotation(math.radians(1.0), math.radians(2.0))
    est = PayloadEstimator(arm)
    for k in range(400):
        t = 0.01 * k
        qd = [0.3 * math.sin(1.5 * t), 0.15 * math.sin(t), 0.15 * math.sin(2 * t),
              0.2 * math.cos(t)]
        obs = plant.step(Command(np.zeros(3), np.array(qd)))
        e = est.update(dataclasses.replace(obs, rotation=obs.rotation @ bias))
    plant.close()
    assert abs(e.mass - 400.0) < 4.0
    np.testing.assert_allclose(e.attitude_bias, [-math.radians(1.0), -math.radians(2.0)],
                               atol=math.radians(0.2))


def test_robust_supervisor_wires_estimate_and_margins(arm):
    """With a real Supervisor (passthrough preset): after convergence the supervisor's arm
    holds the estimated mass and its TOF_min are the sized margins of that cycle."""
    from tipguard.models.mjcf import machine_from_model
    from tipguard.supervision.supervisor import Supervisor
    from tipguard.supervision.uncertainty import UncertaintyBounds, sized_margins

    machine = machine_from_model()
    own_arm = load_arm()
    sup = Supervisor(machine, own_arm, "passthrough")
    base = sup.tof_min.copy()
    bounds = UncertaintyBounds.campaign_default()
    robust = RobustSupervisor(sup, PayloadEstimator(own_arm, PayloadEstimatorConfig(
        joint_damping=NO_DAMPING)), uncertainty=bounds)
    rng = np.random.default_rng(30)
    observations = _stream(arm, rng, [420.0] * 30, [300.0] * 30, still=True)
    for obs in observations:
        decision = robust.step(obs, Command(np.zeros(3), np.zeros(4)))
    est = robust.estimate
    assert est is not None and est.converged and abs(est.mass - 420.0) < 1.0
    assert own_arm.payload_mass == est.mass
    corrected = corrected_observation(observations[-1], est)
    expected = sized_margins(base, machine, own_arm, bounds.with_estimate(est), corrected,
                             payload_com=est.com_offset)
    np.testing.assert_allclose(sup.tof_min, expected, rtol=1e-9)
    np.testing.assert_allclose(sup.last_margins.tof_min, expected, rtol=1e-9)
    np.testing.assert_array_equal(sup.controller.tof_min, base)  # never written into
    assert np.all(sup.tof_min > base)
    np.testing.assert_allclose(decision.margins, decision.predicted_loads - expected)
    assert robust.machine is machine  # attributes delegate to the supervisor
    # the tightened payload bounds give smaller margins than the declared-only ones
    wide = sized_margins(base, machine, own_arm, bounds, corrected)
    assert np.all(expected < wide)
