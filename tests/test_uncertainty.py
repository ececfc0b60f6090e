"""Uncertainty-sized margins: the margin covers the TRUE analytic loads (ArmModel RNEA with
the perturbed payload + the load formula with the perturbed machine and attitude) at
every vertex of the box and at sampled points; zero bounds → zero; monotone in each bound;
the delay term's load rate against finite differences along the motion."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Observation
from tipguard.physics.arm import ArmModel
from tipguard.physics.loads import wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.supervision.uncertainty import (
    UncertaintyBounds,
    margin_breakdown,
    margin_for_uncertainty,
    sized_margins,
)

DEG = math.pi / 180.0

#: (q, qd, qdd, orientation (Φ, Θ, Ψ), ξ, ξ̇, m̂, ĉ): level/sloped, still/moving
CASES = [
    dict(q=(0.0, 0.8, -1.0, 0.3), qd=(0.0,) * 4, qdd=(0.0,) * 4, orientation=(0.0, 0.0, 0.0),
         xi=(0.0, 0.0, 0.0), xi_dot=(0.0, 0.0, 0.0), m=400.0, c=(0.0, 0.0, 0.0)),
    dict(q=(0.7, 0.5, -0.6, 0.9), qd=(0.3, 0.1, -0.15, 0.2), qdd=(0.2, -0.3, 0.3, 0.4),
         orientation=(8 * DEG, -12 * DEG, 0.4), xi=(0.8, 0.1, 0.2), xi_dot=(0.5, -0.2, 0.1),
         m=300.0, c=(0.05, -0.02, 0.03)),
    dict(q=(-1.6, 1.1, -1.8, 1.1), qd=(-0.2, 0.15, 0.1, -0.2), qdd=(0.0, 0.1, -0.2, 0.3),
         orientation=(-15 * DEG, 5 * DEG, -1.2), xi=(0.0, 0.5, -0.3), xi_dot=(0.0, 0.6, -0.2),
         m=700.0, c=(0.0, 0.1, 0.0)),
]


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return load_arm()


@pytest.fixture(scope="module")
def machine() -> Machine:
    return machine_from_model()


def true_loads(machine: Machine, arm: ArmModel, case: dict, m: float, c, m_bc: float,
               z_c: float, phi: float, theta: float) -> np.ndarray:
    """Independent evaluation: RNEA with the payload set + the load formula [N] (4,)."""
    psi = case["orientation"][2]
    xi, xi_dot = np.asarray(case["xi"]), np.asarray(case["xi_dot"])
    rot = rotation_ground_from_chassis(phi, theta, psi)
    previous = arm.payload_mass
    arm.set_payload(m, c)
    try:
        wrench = arm.wrench_on_chassis(
            case["q"], case["qd"], case["qdd"], rot, [0.0, 0.0, xi[2]], [xi[0], xi[1], 0.0],
            [xi_dot[0], xi_dot[1], 0.0], [0.0, 0.0, xi_dot[2]])
    finally:
        arm.set_payload(previous)
    h = machine.z_ca + machine.z_c
    mach = machine.replace(m_bc=m_bc, z_c=z_c, z_ca=h - z_c)
    state = ChassisState.from_vectors((phi, theta, psi), xi, xi_dot)
    return np.asarray(wheel_loads(mach, state, wrench).total, dtype=float)


def breakdown(machine, arm, bounds, case):
    return margin_breakdown(machine, arm, bounds, case["q"], case["m"], payload_com=case["c"],
                            qd=case["qd"], qdd=case["qdd"], orientation=case["orientation"],
                            xi=case["xi"], xi_dot=case["xi_dot"])


def box(machine, bounds, case):
    m, c = case["m"], np.asarray(case["c"])
    wm = bounds.payload_mass_rel * m + bounds.payload_mass_abs
    wa = bounds.attitude_halfwidth
    phi, theta = case["orientation"][:2]
    return dict(
        m=(max(0.0, m - wm), m + wm),
        cx=(c[0] - bounds.payload_com, c[0] + bounds.payload_com),
        cy=(c[1] - bounds.payload_com, c[1] + bounds.payload_com),
        cz=(c[2] - bounds.payload_com, c[2] + bounds.payload_com),
        m_bc=(machine.m_bc * (1 - bounds.chassis_mass_rel),
              machine.m_bc * (1 + bounds.chassis_mass_rel)),
        z_c=(machine.z_c * (1 - bounds.com_height_rel), machine.z_c * (1 + bounds.com_height_rel)),
        phi=(phi - wa, phi + wa), theta=(theta - wa, theta + wa),
    )


@pytest.mark.parametrize("case", CASES)
def test_nominal_loads_match_independent_evaluation(machine, arm, case):
    r = breakdown(machine, arm, UncertaintyBounds.campaign_default(), case)
    phi, theta = case["orientation"][:2]
    ref = true_loads(machine, arm, case, case["m"], case["c"], machine.m_bc, machine.z_c,
                     phi, theta)
    np.testing.assert_allclose(r.nominal_loads, ref, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("case", CASES)
def test_margin_covers_every_vertex(machine, arm, case):
    """TOF_nom − Δ_param ≤ TOF_true at all 2^8 vertices (exact, no tolerance beyond
    round-off) — the linear/multilinear part is enumerated, not approximated."""
    bounds = UncertaintyBounds.campaign_default()
    r = breakdown(machine, arm, bounds, case)
    b = box(machine, bounds, case)
    lowest = np.full(4, np.inf)
    for m, cx, cy, cz, mbc, zc, phi, theta in itertools.product(*b.values()):
        loads = true_loads(machine, arm, case, m, (cx, cy, cz), mbc, zc, phi, theta)
        lowest = np.minimum(lowest, loads)
    assert np.all(r.nominal_loads - r.parametric <= lowest + 1e-6)
    # and the enumeration is tight: the vertex minimum IS the true vertex minimum, up to
    # the (bounded) payload rotational-inertia term held at its nominal value
    np.testing.assert_allclose(r.vertex_min_loads, lowest, atol=float(r.inertia.max()) + 1e-6)


@pytest.mark.parametrize("case", CASES)
def test_margin_covers_sampled_parameters(machine, arm, case):
    """Uniform samples in the box, and the attitude drawn as bias (uniform ±2°) + noise
    (Gaussian 0.5° RMS): ≥ 99.9 % covered (the box covers the noise to 3σ)."""
    bounds = UncertaintyBounds.campaign_default()
    r = breakdown(machine, arm, bounds, case)
    b = box(machine, bounds, case)
    rng = np.random.default_rng(42)
    n, covered, margin_left = 1000, 0, np.inf
    phi0, theta0 = case["orientation"][:2]
    for _ in range(n):
        p = {k: rng.uniform(*v) for k, v in b.items()}
        phi = phi0 + rng.uniform(-1, 1) * bounds.attitude_bias \
            + rng.normal() * bounds.attitude_noise
        theta = theta0 + rng.uniform(-1, 1) * bounds.attitude_bias \
            + rng.normal() * bounds.attitude_noise
        loads = true_loads(machine, arm, case, p["m"], (p["cx"], p["cy"], p["cz"]),
                           p["m_bc"], p["z_c"], phi, theta)
        slack = loads - (r.nominal_loads - r.parametric)
        covered += bool(np.all(slack >= -1e-6))
        margin_left = min(margin_left, float(slack.min()))
    assert covered / n >= 0.999
    assert margin_left > -50.0  # [N]


def test_zero_bounds_give_zero_margin(machine, arm):
    for case in CASES:
        r = breakdown(machine, arm, UncertaintyBounds.zero(), case)
        np.testing.assert_array_equal(r.total, np.zeros(4))


@settings(max_examples=20, deadline=None)
@given(case_idx=st.integers(0, len(CASES) - 1),
       field=st.sampled_from(["payload_mass_rel", "payload_mass_abs", "payload_com",
                              "chassis_mass_rel", "com_height_rel", "attitude_bias",
                              "attitude_noise", "delay_periods", "lag_time_constant"]),
       scale=st.floats(0.0, 1.0), more=st.floats(1.0, 3.0))
def test_margin_is_monotone_in_each_bound(machine, arm, case_idx, field, scale, more):
    base = UncertaintyBounds.campaign_default()
    base = base.replace(**{f: getattr(base, f) * scale for f in
                           ("payload_mass_rel", "payload_com", "chassis_mass_rel",
                            "com_height_rel", "attitude_bias", "attitude_noise",
                            "delay_periods", "lag_time_constant")})
    base = base.replace(payload_mass_abs=20.0 * scale)
    value = getattr(base, field)
    bigger = base.replace(**{field: min(value * more + 1e-3, _cap(field))})
    case = CASES[case_idx]
    small = breakdown(machine, arm, base, case).total
    large = breakdown(machine, arm, bigger, case).total
    assert np.all(large >= small - 1e-6)


def _cap(field: str) -> float:
    return {"payload_mass_rel": 1.0, "payload_mass_abs": 1e4, "payload_com": 2.0,
            "chassis_mass_rel": 0.9, "com_height_rel": 0.9, "attitude_bias": 0.5,
            "attitude_noise": 0.5, "delay_periods": 100.0, "lag_time_constant": 10.0}[field]


@pytest.mark.parametrize("case", CASES[1:])
def test_delay_rate_matches_finite_differences(machine, arm, case):
    """dTOF/dt (linearisation) vs a central difference of the true loads along the motion
    (q̈, ξ̇ constant over ±h)."""
    bounds = UncertaintyBounds(delay_periods=2.0, lag_time_constant=0.05)
    r = breakdown(machine, arm, bounds, case)
    h = 1e-4

    def at(t: float) -> np.ndarray:
        q = np.asarray(case["q"]) + np.asarray(case["qd"]) * t + 0.5 * np.asarray(case["qdd"]) \
            * t * t
        qd = np.asarray(case["qd"]) + np.asarray(case["qdd"]) * t
        xi = np.asarray(case["xi"]) + np.asarray(case["xi_dot"]) * t
        phi, theta, psi = case["orientation"]
        moved = dict(case, q=q, qd=qd, xi=xi, orientation=(phi, theta, psi + case["xi"][2] * t
                                                          + 0.5 * case["xi_dot"][2] * t * t))
        return true_loads(machine, arm, moved, case["m"], case["c"], machine.m_bc, machine.z_c,
                          phi, theta)

    fd = (at(h) - at(-h)) / (2 * h)
    np.testing.assert_allclose(r.load_rate, fd, rtol=1e-4, atol=0.05)
    np.testing.assert_allclose(r.delay, (2 * 0.01 + 0.05) * np.abs(fd), rtol=1e-4, atol=0.01)
    np.testing.assert_array_equal(r.parametric, np.zeros(4))


def test_sized_margins_from_observation(machine, arm):
    case = CASES[1]
    bounds = UncertaintyBounds.campaign_default()
    phi, theta, psi = case["orientation"]
    obs = Observation(
        time=0.0, rotation=rotation_ground_from_chassis(phi, theta, psi),
        angular_velocity=np.array([0.0, 0.0, case["xi"][2]]),
        linear_velocity=np.array([case["xi"][0], case["xi"][1], 0.0]),
        accel_body=np.array([case["xi_dot"][0], case["xi_dot"][1], 0.0]),
        angular_acceleration=np.array([0.0, 0.0, case["xi_dot"][2]]),
        arm_q=np.asarray(case["q"]), arm_qd=np.asarray(case["qd"]),
        arm_qdd=np.asarray(case["qdd"]), payload_mass=case["m"])
    base = np.array([500.0, 600.0, 700.0, 800.0])
    got = sized_margins(base, machine, arm, bounds, obs, payload_com=case["c"])
    expect = base + margin_for_uncertainty(
        machine, arm, bounds, case["q"], case["m"], payload_com=case["c"], qd=case["qd"],
        qdd=case["qdd"], orientation=case["orientation"], xi=case["xi"],
        xi_dot=case["xi_dot"])
    np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-6)
    assert np.all(got > base)
    scalar = sized_margins(500.0, machine, arm, bounds, obs, payload_com=case["c"])
    assert scalar.shape == (4,)


def test_bounds_validation_and_mapping(tmp_path: Path):
    d = UncertaintyBounds.campaign_default()
    assert d.payload_mass_rel == 0.3 and d.payload_com == 0.1
    assert d.chassis_mass_rel == 0.1 and d.com_height_rel == 0.1
    assert d.attitude_bias == pytest.approx(2 * DEG)
    assert d.attitude_noise == pytest.approx(0.5 * DEG)
    assert d.delay_periods == 2.0
    assert d.attitude_halfwidth == pytest.approx(3.5 * DEG)
    assert UncertaintyBounds.from_dict(d.to_dict()) == d
    deg = UncertaintyBounds.from_dict({"attitude_bias_deg": 2.0, "payload_mass_rel": 0.3})
    assert deg.attitude_bias == pytest.approx(2 * DEG)
    with pytest.raises(ValidationError, match="payload_mass_rel"):
        UncertaintyBounds(payload_mass_rel=-0.1)
    with pytest.raises(ValidationError, match="attitude_bias"):
        UncertaintyBounds(attitude_bias=float("nan"))
    with pytest.raises(ValidationError, match="slope"):
        UncertaintyBounds.from_dict({"slope": 0.1})
    f = tmp_path / "u.toml"
    f.write_text("[uncertainty]\npayload_mass_rel = 0.2\ndelay_periods = 1\n")
    t = UncertaintyBounds.from_toml(f)
    assert (t.payload_mass_rel, t.delay_periods) == (0.2, 1.0)


def test_with_estimate_tightens_payload_bounds(arm):
    from tipguard.supervision.estimation import PayloadEstimate

    est = PayloadEstimate(time=1.0, mass=400.0, com_offset=np.zeros(3), mass_std=2.0,
                          com_std=np.array([0.005, 0.02, 0.005]), covariance=np.eye(4),
                          params=np.array([400.0, 0, 0, 0]), converged=True,
                          residual_rms=5.0, n_used=100, n_nan=0, n_gated=0,
                          declared_mass=280.0)
    b = UncertaintyBounds.campaign_default().replace(payload_mass_abs=50.0)
    t = b.with_estimate(est)
    assert t.payload_mass_rel == pytest.approx(0.02)      # floor above 3σ/m = 1.5 %
    assert t.payload_com == pytest.approx(0.06)           # 3 × 0.02 m
    assert b.with_estimate(est, floor_rel=0.0).payload_mass_rel == pytest.approx(0.015)
    assert t.payload_mass_abs == 0.0
    assert b.with_estimate(PayloadEstimate(**{**est.__dict__, "converged": False})) is b


def test_bad_inputs_raise_validation_error(machine, arm):
    case = CASES[0]
    bounds = UncertaintyBounds.campaign_default()
    with pytest.raises(ValidationError, match="payload_mass"):
        margin_for_uncertainty(machine, arm, bounds, case["q"], -1.0)
    with pytest.raises(ValidationError, match="control_dt"):
        margin_for_uncertainty(machine, arm, bounds, case["q"], 100.0, control_dt=0.0)
    with pytest.raises(ValidationError, match="orientation"):
        margin_for_uncertainty(machine, arm, bounds, case["q"], 100.0, orientation=(0.0, 0.1))
    with pytest.raises(ValidationError, match="bounds"):
        margin_for_uncertainty(machine, arm, {"payload_mass_rel": 0.3}, case["q"], 100.0)
