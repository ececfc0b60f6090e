"""Perturbations: the declared distribution, the truth side and the sensing/actuation side."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import angles_from_rotation
from tipguard.errors import ValidationError
from tipguard.experiments.perturbation import (
    ActuationFilter,
    Fault,
    Perturbation,
    PerturbationRanges,
    PerturbedPlant,
    actual_payload,
    actual_robot_xml,
    biased_observation,
    composed_slope,
    draw_perturbation,
    perturbed_plant_config,
    write_scene,
)
from tipguard.observation import Command, Observation
from tipguard.physics.orientation import rotation_ground_from_chassis

RANGES = PerturbationRanges()


# --------------------------------------------------------------------------- distribution
@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 10_000))
def test_draws_stay_inside_the_declared_distribution(seed: int, variant: int) -> None:
    p = draw_perturbation([seed, variant], RANGES)
    assert abs(p.payload_mass_error) <= RANGES.payload_mass_rel
    assert all(abs(c) <= RANGES.payload_com for c in p.payload_com_error)
    assert abs(p.chassis_mass_scale - 1.0) <= RANGES.chassis_mass_rel
    assert abs(p.com_height_scale - 1.0) <= RANGES.com_height_rel
    assert max(abs(p.roll_bias), abs(p.pitch_bias)) <= math.radians(RANGES.attitude_bias_deg)
    assert p.attitude_noise == pytest.approx(math.radians(RANGES.attitude_noise_deg))
    assert p.delay_periods in range(RANGES.delay_periods_max + 1)
    assert 0.0 <= p.lag_time_constant <= RANGES.lag_max_s
    assert 0.0 <= p.slope <= math.radians(RANGES.slope_max_deg)
    assert 0.0 <= p.slope_direction < 2 * math.pi
    assert RANGES.friction_min <= p.friction <= RANGES.friction_max
    assert max(abs(b) for b in p.strut_bias) <= RANGES.strut_bias_n
    assert p.strut_noise == RANGES.strut_noise_n
    assert draw_perturbation([seed, variant], RANGES) == p  # deterministic


def test_distribution_moments_match_the_declaration() -> None:
    """Uniform draws: mean and variance of each component as declared (1000 draws,
    tolerances of ~5 standard errors)."""
    draws = [draw_perturbation([7, v]) for v in range(1000)]
    e_m = np.array([p.payload_mass_error for p in draws])
    r = RANGES.payload_mass_rel
    assert abs(e_m.mean()) < 5 * r / math.sqrt(3 * 1000)
    assert e_m.var() == pytest.approx(r**2 / 3, rel=0.15)
    delays = np.array([p.delay_periods for p in draws])
    assert set(delays.tolist()) == {0, 1, 2}
    assert np.bincount(delays).min() > 250
    mu = np.array([p.friction for p in draws])
    assert mu.mean() == pytest.approx(0.65, abs=0.02)
    beta = np.array([p.slope_direction for p in draws])
    assert abs(np.mean(np.exp(1j * beta))) < 0.1  # no preferred direction
    assert len({p.seed for p in draws}) == 1000


def test_degenerate_distribution_is_nominal() -> None:
    p = draw_perturbation(3, PerturbationRanges.none())
    assert p.payload_mass_error == 0.0 and p.chassis_mass_scale == 1.0
    assert p.delay_periods == 0 and p.slope == 0.0 and p.friction == 1.0


@pytest.mark.parametrize("kwargs,field", [
    ({"payload_mass_rel": -0.1}, "PerturbationRanges.payload_mass_rel"),
    ({"delay_periods_max": 1.5}, "PerturbationRanges.delay_periods_max"),
    ({"friction_min": 0.8, "friction_max": 0.5}, "PerturbationRanges.friction_max"),
    ({"slope_max_deg": float("nan")}, "PerturbationRanges.slope_max_deg"),
])
def test_bad_ranges_are_rejected(kwargs: dict, field: str) -> None:
    with pytest.raises(ValidationError) as exc:
        PerturbationRanges(**kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize("kwargs,field", [
    ({"payload_mass_error": -1.5}, "Perturbation.payload_mass_error"),
    ({"payload_com_error": (0.0, 0.0)}, "Perturbation.payload_com_error"),
    ({"delay_periods": -1}, "Perturbation.delay_periods"),
    ({"friction": float("inf")}, "Perturbation.friction"),
    ({"roll_bias": float("nan")}, "Perturbation.roll_bias"),
])
def test_bad_perturbations_are_rejected(kwargs: dict, field: str) -> None:
    with pytest.raises(ValidationError) as exc:
        Perturbation(**kwargs)
    assert exc.value.field == field


# --------------------------------------------------------------------------- terrain
@settings(max_examples=100, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.0, 0.27),
       st.floats(0.0, 2 * math.pi))
def test_composed_slope_equals_the_rotated_normal(phi: float, theta: float, alpha: float,
                                                  beta: float) -> None:
    """Two ways: the normal of eq. 8 from the composed (Φ', Θ') equals the scenario ground
    rotation applied to the extra slope's normal built as an axis-angle rotation."""
    phi2, theta2 = composed_slope(phi, theta, alpha, beta)
    n_composed = rotation_ground_from_chassis(phi2, theta2, 0.0)[:, 2]
    axis = np.array([-math.sin(beta), math.cos(beta), 0.0])  # tilts e_z towards beta
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    r_extra = np.eye(3) + math.sin(alpha) * k + (1 - math.cos(alpha)) * k @ k
    n_expected = rotation_ground_from_chassis(phi, theta, 0.0) @ r_extra @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(n_composed, n_expected, atol=1e-12)
    if phi == 0.0 and theta == 0.0:
        assert math.acos(min(1.0, n_composed[2])) == pytest.approx(alpha, abs=1e-9)


def test_slope_direction_conventions() -> None:
    a = math.radians(10.0)
    assert composed_slope(0.0, 0.0, a, 0.0) == pytest.approx((0.0, a))  # front lowered
    phi, theta = composed_slope(0.0, 0.0, a, math.pi / 2)  # falls to the left (+y)
    assert phi == pytest.approx(-a) and theta == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- payload
def test_actual_payload() -> None:
    """The scripted payload is the truth; the declaration is m / (1 + e_m), so the actual
    mass is the declared one × (1 + e_m) as the distribution states."""
    p = Perturbation(payload_mass_error=0.25, payload_com_error=(0.1, -0.05, 0.02))
    mass, declared, com = actual_payload(400.0, (0.0, 0.0, 0.1), p)
    assert mass == 400.0 and declared == pytest.approx(320.0)
    assert mass == pytest.approx(declared * (1.0 + p.payload_mass_error))
    assert com == pytest.approx((0.1, -0.05, 0.12))
    assert actual_payload(0.0, (0, 0, 0), p) == (0.0, 0.0, (0.0, 0.0, 0.0))
    light = Perturbation(payload_mass_error=-0.3)
    assert actual_payload(750.0, (0, 0, 0), light, 1000.0)[1] == 1000.0  # the plant's limit
    assert actual_payload(140.0, (0, 0, 0), light, 150.0)[1] == 150.0  # a lighter rating
    assert actual_payload(750.0, (0, 0, 0), light)[1] == pytest.approx(750.0 / 0.7)


# --------------------------------------------------------------------------- actuation
@settings(max_examples=50, deadline=None)
@given(st.integers(0, 4), st.lists(st.floats(-2, 2), min_size=3, max_size=20))
def test_delay_line_shifts_the_command_by_d_periods(delay: int, values: list[float]) -> None:
    filt = ActuationFilter(delay, 0.0, 0.01, Command.stop(4))
    out = [filt(Command([v, 0.0, 0.0], [v, 0, 0, 0])).twist[0] for v in values]
    expected = [0.0] * delay + values
    np.testing.assert_array_equal(out, expected[: len(values)])


@pytest.mark.parametrize("tau", [0.01, 0.03, 0.05])
def test_lag_step_response_is_the_exact_first_order_solution(tau: float) -> None:
    """y(k dt) = 1 − exp(−k dt / τ) for a unit step (exact zero-order-hold discretisation),
    after the d-period delay."""
    dt, delay = 0.01, 2
    filt = ActuationFilter(delay, tau, dt, Command.stop(4))
    ys = np.array([filt(Command([1.0, 0.0, 0.0], [0, 0, 0, 1.0])).twist[0]
                   for _ in range(30)])
    k = np.arange(1, 31) - delay
    expected = np.where(k > 0, 1.0 - np.exp(-np.maximum(k, 0) * dt / tau), 0.0)
    np.testing.assert_allclose(ys, expected, atol=1e-12)


# --------------------------------------------------------------------------- sensing
def _obs(rotation: np.ndarray) -> Observation:
    z3, z4 = np.zeros(3), np.zeros(4)
    return Observation(0.0, rotation, z3, z3, z3, z3, z4, z4, z4, 0.0)


@settings(max_examples=100, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-3.0, 3.0),
       st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_attitude_bias_adds_to_the_eq8_angles(phi: float, theta: float, psi: float,
                                              b_roll: float, b_pitch: float) -> None:
    obs = biased_observation(_obs(rotation_ground_from_chassis(phi, theta, psi)), b_roll, b_pitch)
    np.testing.assert_allclose(angles_from_rotation(obs.rotation),
                               [phi + b_roll, theta + b_pitch, psi], atol=1e-9)
    np.testing.assert_allclose(obs.rotation @ obs.rotation.T, np.eye(3), atol=1e-12)


# --------------------------------------------------------------------------- truth side
def test_actual_robot_has_the_scaled_chassis_mass_and_raised_com(tmp_path) -> None:
    import mujoco

    from tipguard.experiments.scenario_file import load_scenario
    from tipguard.models.mjcf import machine_from_model

    scenario = load_scenario("tool_snag")
    z_c = machine_from_model().z_c
    p = Perturbation(chassis_mass_scale=1.08, com_height_scale=0.93)
    robot = tmp_path / "robot.xml"
    robot.write_text(actual_robot_xml(scenario, p, z_c), encoding="utf-8")
    scene = write_scene(scenario, robot, tmp_path, "t")
    model = mujoco.MjModel.from_xml_path(str(scene))
    chassis = model.body("chassis").id
    assert model.body_mass[chassis] == pytest.approx(2200.0 * 1.08)
    assert model.body_ipos[chassis][2] == pytest.approx((0.93 - 1.0) * z_c)
    # the COM height seen from the ground: body origin at z_c above the contacts
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.xipos[chassis][2] - data.xpos[chassis][2] == pytest.approx(-0.07 * z_c)


def test_perturbed_plant_truth_and_sensing() -> None:
    """One plant: the scripted payload acts (sum of ground-truth loads = total mass × g at
    rest on level ground), the observation reports the mis-declared payload, the
    attitude is biased, and the actuation filter delays the command."""
    from tipguard.experiments.scenario_file import load_scenario
    from tipguard.models.mjcf import model_gravity
    from tipguard.simulation.plant import Plant

    scenario = load_scenario("tool_snag")  # flat, 300 kg declared
    p = Perturbation(payload_mass_error=0.2, roll_bias=math.radians(1.5), delay_periods=2,
                     friction=0.7, seed=5)
    cfg = perturbed_plant_config(scenario, p, "flat")
    assert cfg.payload_mass == 300.0 and cfg.friction == 0.7
    plant = PerturbedPlant(Plant(cfg), p)
    obs = plant.reset()
    assert obs.payload_mass == pytest.approx(250.0)
    assert float(plant.plant.model.body_mass[plant.plant.model.body("payload").id]) == 300.0
    total = float(plant.plant.model.body_subtreemass[plant.plant.model.body("chassis").id])
    g = model_gravity()
    loads = plant.ground_truth().wheel_loads
    assert loads.sum() == pytest.approx(total * g, rel=2e-3)
    truth = angles_from_rotation(plant.plant.observation().rotation)
    np.testing.assert_allclose(angles_from_rotation(obs.rotation)[:2],
                               truth[:2] + np.array([math.radians(1.5), 0.0]), atol=1e-9)
    cmd = Command([0.5, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0])
    plant.step(cmd)
    assert np.all(plant.applied.twist == 0.0)  # still the stop command (delay 2)
    plant.step(cmd)
    plant.step(cmd)
    np.testing.assert_array_equal(plant.applied.twist, cmd.twist)
    plant.set_payload(120.0, (0.0, 0.0, 0.0))  # a payload event: actual 120, declared 100
    assert plant.observation().payload_mass == pytest.approx(100.0)
    assert float(plant.plant.model.body_mass[plant.plant.model.body("payload").id]) == \
        pytest.approx(120.0)
    assert plant.observation().payload_planned == 0.0
    plant.set_planned_payload(600.0)  # announced with the declaration's error: 600 / 1.2
    assert plant.observation().payload_planned == pytest.approx(500.0)
    assert float(plant.plant.model.body_mass[plant.plant.model.body("payload").id]) == \
        pytest.approx(120.0)  # nothing is gripped by an announcement
    plant.close()


def test_sensor_noise_is_deterministic_per_seed() -> None:
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    p = Perturbation(attitude_noise=math.radians(0.5), seed=11)
    runs = []
    for _ in range(2):
        plant = PerturbedPlant(Plant(PlantConfig(settle_time=0.1)), p)
        angles = [angles_from_rotation(plant.reset().rotation)]
        for _ in range(5):
            angles.append(angles_from_rotation(plant.step(Command.stop(4)).rotation))
        runs.append(np.array(angles))
        plant.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.std(np.diff(runs[0][:, 0])) > 0.1 * math.radians(0.5)


def test_strut_sensors_get_their_bias_and_noise() -> None:
    """F̃ = F + b + n: the bias per strut exactly, the noise white with the declared σ,
    on a separate stream (the attitude noise is the same with and without it)."""
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    bias = (120.0, -80.0, 0.0, 40.0)
    noisy = Perturbation(attitude_noise=math.radians(0.5), strut_bias=bias, strut_noise=100.0,
                         seed=3)
    quiet = Perturbation(attitude_noise=math.radians(0.5), seed=3)
    err, rot = [], []
    for p in (noisy, quiet):
        plant = PerturbedPlant(Plant(PlantConfig(settle_time=0.5)), p)
        plant.reset()
        rows, rots = [], []
        for _ in range(400):
            obs = plant.step(Command.stop(4))
            rows.append(obs.strut_force - plant.plant.observation().strut_force)
            rots.append(obs.rotation)
        err.append(np.array(rows))
        rot.append(np.array(rots))
        plant.close()
    np.testing.assert_allclose(err[0].mean(axis=0), bias, atol=5 * 100.0 / math.sqrt(400))
    assert err[0].std(axis=0) == pytest.approx(np.full(4, 100.0), rel=0.15)
    np.testing.assert_array_equal(err[1], 0.0)
    np.testing.assert_array_equal(rot[0], rot[1])


def test_fault_validation() -> None:
    with pytest.raises(ValidationError) as exc:
        Fault("melt")
    assert exc.value.field == "Fault.kind"
    with pytest.raises(ValidationError):
        Fault("nan", field="no_such_field")
    with pytest.raises(ValidationError):
        Fault("wheel", wheel="XX")
    spike = Fault("spike", t_start=1.0)
    assert spike.active(1.0) and not spike.active(1.01) and not spike.active(0.99)
    window = Fault("nan", t_start=1.0, duration=0.5)
    assert window.active(1.2) and not window.active(1.5)
