"""Property tests (hypothesis): bad input never crashes the supervisor and gives the fault
behaviour; physics invariants of the analytic loads (eqs. 57-111) on random states.

The supervisor properties run every shipped controller on synthetic observations (no
MuJoCo): a machine at rest or moving on a slope, posture inside the joint ranges.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from newton_euler import LOAD_INPUTS, MACHINE_PARAMS
from tipguard.models import load_arm
from tipguard.observation import Command, Observation
from tipguard.physics.loads import wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState

CONTROLLERS = ("passthrough", "tof_mpc", "tof_gradient", "itom_gradient", "fa_scaling")
DT = 0.01
FIELDS = ("time", "rotation", "angular_velocity", "linear_velocity", "accel_body",
          "angular_acceleration", "arm_q", "arm_qd", "arm_qdd", "payload_mass", "arm_effort",
          "strut_force")
SIZES = {"time": 1, "rotation": 9, "angular_velocity": 3, "linear_velocity": 3,
         "accel_body": 3, "angular_acceleration": 3, "arm_q": 4, "arm_qd": 4, "arm_qdd": 4,
         "payload_mass": 1, "arm_effort": 4, "strut_force": 4}
SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def supervisors():
    """One supervisor per shipped preset; tof_mpc with a 1 s solver time-out, so that a
    loaded test machine cannot trip a time-out fault before the injected input (the
    properties are about input handling, not timing)."""
    from tipguard.control.presets import load_preset
    from tipguard.models.mjcf import machine_from_model
    from tipguard.supervision.supervisor import Supervisor

    machine = machine_from_model()
    out = {}
    for c in CONTROLLERS:
        _, config = load_preset(c)
        if c == "tof_mpc":
            config = dataclasses.replace(config, time_limit_ms=1000.0,
                                         cold_time_limit_ms=1000.0)
        out[c] = Supervisor(machine, load_arm(), config, control_dt=DT)
    return out


@st.composite
def clean_observations(draw) -> Observation:
    """A plausible observation at t = 0: slope ≤ 0.2 rad, speed ≤ 1 m/s, posture in
    range, payload ≤ 500 kg."""
    f = st.floats
    phi, theta = draw(f(-0.2, 0.2)), draw(f(-0.2, 0.2))
    psi = draw(f(-math.pi, math.pi))
    vx, wz = draw(f(-1.0, 1.0)), draw(f(-0.3, 0.3))
    q = [draw(f(-1.0, 1.0)), draw(f(0.0, 1.0)), draw(f(-1.5, 0.0)), draw(f(0.0, 1.0))]
    return Observation(
        time=0.0, rotation=rotation_ground_from_chassis(phi, theta, psi),
        angular_velocity=np.array([0.0, 0.0, wz]), linear_velocity=np.array([vx, 0.0, 0.0]),
        accel_body=np.zeros(3), angular_acceleration=np.zeros(3), arm_q=np.array(q),
        arm_qd=np.zeros(4), arm_qdd=np.zeros(4), payload_mass=draw(f(0.0, 500.0)),
        arm_effort=np.zeros(4),
        strut_force=np.array([draw(f(0.0, 20000.0)) for _ in range(4)]))


NOMINAL = Command([0.8, 0.0, 0.1], [0.1, 0.05, -0.05, 0.1])


def _set(obs: Observation, field: str, index: int, value: float) -> Observation:
    if field in ("time", "payload_mass"):
        return dataclasses.replace(obs, **{field: value})
    arr = np.array(getattr(obs, field), dtype=float, copy=True)
    flat = arr.reshape(-1)
    flat[index % flat.size] = value
    return dataclasses.replace(obs, **{field: flat.reshape(arr.shape)})


def _at(obs: Observation, t: float) -> Observation:
    return dataclasses.replace(obs, time=t)


def _assert_stop(decision, previous: Command, nq: int = 4) -> None:
    assert decision.level == "fault"
    assert decision.fault
    cmd = decision.command
    assert np.all(np.isfinite(cmd.twist)) and np.all(np.isfinite(cmd.arm_qd))
    np.testing.assert_array_equal(cmd.arm_qd, np.zeros(nq))
    # the stop ramps each twist component towards 0 from the last sent command
    assert np.all(np.abs(cmd.twist) <= np.abs(previous.twist) + 1e-12)
    assert np.all(cmd.twist * previous.twist >= 0.0)


# --------------------------------------------------------------------------- non-finite
@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(), field=st.sampled_from(FIELDS), index=st.integers(0, 8),
       bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_observation_gives_a_latched_stop(supervisors, controller, obs, field,
                                                     index, bad) -> None:
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(obs, NOMINAL)
    assume(first.level != "fault")  # a first cycle that latched keeps its first reason
    d = sup.step(_set(_at(obs, DT), field, index, bad), NOMINAL)
    _assert_stop(d, first.command)
    assert "not finite" in d.fault
    again = sup.step(_at(obs, 2 * DT), NOMINAL)  # clean again: still latched
    _assert_stop(again, d.command)


@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(), index=st.integers(0, 6),
       bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_nominal_gives_a_latched_stop(supervisors, controller, obs, index,
                                                 bad) -> None:
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(obs, NOMINAL)
    assume(first.fault is None)  # a first cycle that latched keeps its first reason
    values = np.concatenate([NOMINAL.twist, NOMINAL.arm_qd])
    values[index] = bad
    d = sup.step(_at(obs, DT), Command(values[:3], values[3:]))
    _assert_stop(d, first.command)
    assert "nominal" in d.fault


@pytest.mark.parametrize("controller", ["tof_mpc", "tof_gradient"])
@pytest.mark.parametrize("bad", [None, "obs", {"time": 0.0}, 3.0])
def test_not_an_observation_gives_a_stop(supervisors, controller, bad) -> None:
    sup = supervisors[controller]
    sup.reset()
    d = sup.step(bad, NOMINAL)
    assert d.level == "fault" and "not an Observation" in d.fault
    np.testing.assert_array_equal(d.command.arm_qd, 0.0)
    np.testing.assert_array_equal(d.command.twist, 0.0)


@pytest.mark.parametrize("controller", ["tof_mpc", "tof_gradient"])
@pytest.mark.parametrize("field,shape", [("arm_q", 3), ("angular_velocity", 2),
                                         ("rotation", 4)])
def test_wrong_shapes_give_a_stop(supervisors, controller, field, shape) -> None:
    sup = supervisors[controller]
    sup.reset()
    obs = Observation(
        0.0, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
        np.array([0.0, 0.4, -1.0, 0.2]), np.zeros(4), np.zeros(4), 100.0)
    value = np.eye(2) if field == "rotation" else np.zeros(shape)
    d = sup.step(dataclasses.replace(obs, **{field: value}), NOMINAL)
    assert d.level == "fault" and "shape" in d.fault


# --------------------------------------------------------------------------- out of range
HUGE = st.one_of(st.floats(-1e12, -1e3), st.floats(1e3, 1e12))


@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(), field=st.sampled_from(FIELDS), index=st.integers(0, 8),
       value=HUGE)
def test_out_of_range_observation_never_crashes_and_stays_within_limits(
        supervisors, controller, obs, field, index, value) -> None:
    """A finite but absurd value anywhere: ``step`` returns (no exception) a finite
    command within |ξ| ≤ v_max and |q̇| ≤ qd_max of the arm. (A negative payload mass is
    the separate test below.)"""
    if field == "payload_mass":
        value = abs(value)
    sup = supervisors[controller]
    sup.reset()
    sup.step(obs, NOMINAL)
    d = sup.step(_set(_at(obs, DT), field, index, value), NOMINAL)
    cmd = d.command
    assert np.all(np.isfinite(cmd.twist)) and np.all(np.isfinite(cmd.arm_qd))
    assert np.all(np.abs(cmd.twist) <= np.asarray(sup.config.v_max) + 1e-9)
    assert np.all(np.abs(cmd.arm_qd) <= np.asarray(sup.arm.qd_max) + 1e-9)
    assert d.level in ("ok", "warn", "limit", "fault")


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("mass", [-1.0, -1e6])
def test_negative_payload_does_not_crash(supervisors, controller, mass) -> None:
    """Found by this suite (it raised ValidationError from ArmModel.set_payload); fixed by
    SUPERVISOR's plausibility check: now a latched stop."""
    obs = Observation(0.0, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                      np.array([0.0, 0.4, -1.0, 0.2]), np.zeros(4), np.zeros(4), 100.0)
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(obs, NOMINAL)
    assert first.level != "fault"
    d = sup.step(dataclasses.replace(_at(obs, DT), payload_mass=mass), NOMINAL)
    _assert_stop(d, first.command)


@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(),
       field=st.sampled_from(["angular_velocity", "accel_body", "angular_acceleration",
                              "arm_qd", "arm_qdd", "payload_mass"]),
       index=st.integers(0, 3), value=st.floats(1e5, 1e12))
def test_implausible_observation_gives_the_fault_behaviour(supervisors, controller, obs,
                                                           field, index, value) -> None:
    """Finite values far outside ``PlausibilityLimits`` -> latched stop."""
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(obs, NOMINAL)
    d = sup.step(_set(_at(obs, DT), field, index, value), NOMINAL)
    _assert_stop(d, first.command)


@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(), index=st.integers(0, 3), value=st.floats(2e6, 1e12),
       sign=st.sampled_from([-1.0, 1.0]))
def test_implausible_strut_force_gives_the_fault_behaviour(supervisors, controller, obs,
                                                          index, value, sign) -> None:
    """|strut force| beyond ``PlausibilityLimits.strut_force`` (1e6 N) -> latched stop,
    from a supervisor running without a fault (a first cycle that already latched a stop,
    e.g. tof_mpc on strut forces no plan can meet, keeps its first reason)."""
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(obs, NOMINAL)
    assume(first.fault is None)
    d = sup.step(_set(_at(obs, DT), "strut_force", index, sign * value), NOMINAL)
    _assert_stop(d, first.command)
    assert "strut_force" in d.fault


@pytest.mark.parametrize("controller", CONTROLLERS)
@SETTINGS
@given(obs=clean_observations(), index=st.integers(0, 6), value=HUGE)
def test_out_of_range_nominal_is_clipped(supervisors, controller, obs, index, value) -> None:
    sup = supervisors[controller]
    sup.reset()
    sup.step(obs, NOMINAL)
    values = np.concatenate([NOMINAL.twist, NOMINAL.arm_qd])
    values[index] = value
    d = sup.step(_at(obs, DT), Command(values[:3], values[3:]))
    assert np.all(np.abs(d.command.twist) <= np.asarray(sup.config.v_max) + 1e-9)
    assert np.all(np.abs(d.command.arm_qd) <= np.asarray(sup.arm.qd_max) + 1e-9)


@pytest.mark.parametrize("controller", ["tof_mpc", "tof_gradient"])
@SETTINGS
@given(obs=clean_observations(), back=st.floats(0.0, 10.0))
def test_time_going_back_is_a_stale_fault(supervisors, controller, obs, back) -> None:
    sup = supervisors[controller]
    sup.reset()
    first = sup.step(_at(obs, 1.0), NOMINAL)
    assume(first.fault is None)  # a first cycle that latched keeps its first reason
    d = sup.step(_at(obs, 1.0 - back), NOMINAL)
    _assert_stop(d, first.command)
    assert "stale" in d.fault


@pytest.mark.parametrize("controller", CONTROLLERS)
@settings(max_examples=5, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(first=clean_observations(), second=clean_observations())
def test_a_reset_supervisor_starts_as_a_new_one(supervisors, controller, first,
                                                second) -> None:
    """After ``reset()`` the supervisor (the MPC's solver included) gives, on the same
    observations, the commands of a supervisor built afresh, whatever it ran before: the
    same faults and levels, and commands equal to 1e-9 (pinocchio's work buffers of the
    arm model keep their last values, which moves the last bits of a few sums)."""
    from tipguard.models.mjcf import machine_from_model
    from tipguard.supervision.supervisor import Supervisor

    used = supervisors[controller]
    used.reset()
    for k in range(3):  # some history: solves, estimates, filters
        used.step(_at(second, k * DT), NOMINAL)
    used.reset()
    fresh = Supervisor(machine_from_model(), load_arm(), used.config, control_dt=DT)
    for k in range(3):
        a, b = used.step(_at(first, k * DT), NOMINAL), fresh.step(_at(first, k * DT), NOMINAL)
        assert a.fault == b.fault and a.level == b.level
        np.testing.assert_allclose(a.command.twist, b.command.twist, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.command.arm_qd, b.command.arm_qd, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- physics
def _state(orientation, xi, xi_dot) -> ChassisState:
    return ChassisState.from_vectors(orientation, xi, xi_dot)


@settings(max_examples=200, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_loads_sum_is_the_vertical_force_balance(params, inputs) -> None:
    """Σ TOF_i = (m_BC + 4 m_w) g r_33 − f_z: no vertical acceleration in the plane of
    the wheels, r_33 = cos Θ cos Φ of eq. 8 (computed here from the matrix)."""
    machine = Machine(**params)
    orientation, xi, xi_dot, wrench = inputs
    r33 = rotation_ground_from_chassis(*orientation)[2, 2]
    total = wheel_loads(machine, _state(orientation, xi, xi_dot), wrench).total
    expected = (machine.m_bc + 4 * machine.m_w) * machine.g * r33 - wrench[2]
    scale = (machine.m_bc + 4 * machine.m_w) * machine.g + np.abs(wrench).max()
    assert abs(float(np.sum(total)) - expected) <= 1e-9 * scale


@settings(max_examples=200, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_mirror_symmetry(params, inputs) -> None:
    """A machine symmetric about its x-z plane (y_CA = 0, I_xy = I_yz = 0) mirrored with
    S = diag(1, −1, 1): R -> S R S (Φ, Ψ -> −Φ, −Ψ), ξ -> (v_x, −v_y, −ψ̇), f -> S f, the
    moment (axial) -> −S m; the loads swap left and right: (FL, FR, RR, RL) -> (FR, FL,
    RL, RR)."""
    inertia = np.array(params["inertia"], dtype=float)
    inertia[0, 1] = inertia[1, 0] = inertia[1, 2] = inertia[2, 1] = 0.0
    if np.linalg.eigvalsh(inertia).min() <= 0.0:
        inertia = np.diag(np.diag(inertia))
    machine = Machine(**{**params, "y_ca": 0.0, "inertia": inertia})
    orientation, xi, xi_dot, wrench = inputs
    s = np.array([1.0, -1.0, 1.0])
    loads = wheel_loads(machine, _state(orientation, xi, xi_dot), wrench).total
    mirrored = wheel_loads(
        machine,
        _state(orientation * np.array([-1.0, 1.0, -1.0]), xi * np.array([1.0, -1.0, -1.0]),
               xi_dot * np.array([1.0, -1.0, -1.0])),
        np.concatenate([s * wrench[:3], -s * wrench[3:]])).total
    scale = (machine.m_bc + 4 * machine.m_w) * machine.g + np.abs(wrench).max()
    np.testing.assert_allclose(mirrored, loads[[1, 0, 3, 2]], atol=1e-9 * scale)


@settings(max_examples=100, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS, other=LOAD_INPUTS)
def test_loads_are_affine_in_the_arm_wrench(params, inputs, other) -> None:
    """TOF(w1 + w2) − TOF(w2) = TOF(w1) − TOF(0) (eq. 62 enters linearly)."""
    machine = Machine(**params)
    orientation, xi, xi_dot, w1 = inputs
    w2 = other[3]
    st_ = _state(orientation, xi, xi_dot)

    def tof(w):
        return wheel_loads(machine, st_, w).total

    scale = (machine.m_bc + 4 * machine.m_w) * machine.g + np.abs(w1).max() + np.abs(w2).max()
    np.testing.assert_allclose(tof(w1 + w2) - tof(w2), tof(w1) - tof(np.zeros(6)),
                               atol=1e-9 * scale)


@settings(max_examples=100, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS, d2=st.floats(0.0, 1.0))
def test_axle_sums_do_not_depend_on_the_split(params, inputs, d2) -> None:
    """D (eqs. 57, T1) only moves load between the diagonals: the front and rear axle
    sums and the roll moment w_f (FL − FR) + w_r (RL − RR) are the same for any D; the
    front axle's share of that moment is D, the rear's 1 − D."""
    orientation, xi, xi_dot, wrench = inputs
    st_ = _state(orientation, xi, xi_dot)
    a = wheel_loads(Machine(**params), st_, wrench).total
    b = wheel_loads(Machine(**{**params, "d_split": d2}), st_, wrench).total
    m = Machine(**params)
    w_f, w_r = params["w_front"], params["w"]
    scale = (m.m_bc + 4 * m.m_w) * m.g + np.abs(wrench).max()
    np.testing.assert_allclose([a[0] + a[1], a[2] + a[3]], [b[0] + b[1], b[2] + b[3]],
                               atol=1e-9 * scale)
    np.testing.assert_allclose(w_f * (a[0] - a[1]) + w_r * (a[3] - a[2]),
                               w_f * (b[0] - b[1]) + w_r * (b[3] - b[2]),
                               atol=1e-9 * scale * max(w_f, w_r))
    d1 = params["d_split"]
    np.testing.assert_allclose(w_f * (a[0] - a[1]) * (1.0 - d1), w_r * (a[3] - a[2]) * d1,
                               atol=1e-9 * scale * max(w_f, w_r))
