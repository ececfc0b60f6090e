"""Faults by injection: NaN and stale observations, a failed QP, a solver time-out and a
controller crash each give the controlled stop (decelerating, arm held), level "fault",
latched until ``reset()``; the stop never sends the nominal nor re-sends a stale command.

The observations here are synthetic (the chassis "moves" while its attitude and arm
stay put), so the tracking checks of ``tipguard.supervision.tracking``, which would rightly call
them stuck, are off; ``tof_mpc`` runs with ``fallback_cycles = 0`` (the first unsolved
QP latches; the fallback is tested in tests/test_fault_injection.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import ControllerContext
from tipguard.control.load_model import LoadModel
from tipguard.control.mpc import QpResult, TofMpcConfig
from tipguard.control.passthrough import PassthroughConfig
from tipguard.control.safety import LAMBDA_FLOOR, stop_deceleration, stop_step
from tipguard.control.testing import make_observation
from tipguard.models import load_arm
from tipguard.observation import Command, Observation
from tipguard.supervision.supervisor import Supervisor

Q = np.array([0.0, 0.3, -0.5, 0.2])
MOVING = Command([0.8, 0.0, 0.2], [0.1, 0.05, 0.0, 0.1])


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def supervisor(models, config=None) -> Supervisor:
    machine, arm = models
    cfg = config if config is not None else TofMpcConfig(time_limit_ms=1e3, fallback_cycles=0)
    return Supervisor(machine, arm, cfg, tracking=False)


def drive(sup: Supervisor, steps: int, t0: float = 0.0, nominal: Command = MOVING):
    """Run to a steady motion; returns the last decision and the next time."""
    d = None
    t = t0
    for _ in range(steps):
        prev = sup._previous if sup._previous is not None else nominal
        obs = make_observation(t, twist=prev.twist, arm_q=Q, arm_qd=prev.arm_qd)
        d = sup.step(obs, nominal)
        t += 0.01
    return d, t


def nan_obs(t: float) -> Observation:
    obs = make_observation(t, twist=MOVING.twist, arm_q=Q)
    return Observation(obs.time, obs.rotation, obs.angular_velocity,
                       np.array([np.nan, 0.0, 0.0]), obs.accel_body,
                       obs.angular_acceleration, obs.arm_q, obs.arm_qd, obs.arm_qdd,
                       obs.payload_mass)


def assert_stop(d, previous: Command, nominal: Command) -> None:
    assert d.level == "fault" and d.fault
    assert np.all(d.command.arm_qd == 0.0)  # arm held
    # decelerating: every twist component shrinks towards 0 without changing sign
    assert np.all(np.abs(d.command.twist) <= np.abs(previous.twist) + 1e-12)
    assert np.all(d.command.twist * previous.twist >= 0.0)
    moving = np.abs(previous.twist) > 1e-6
    assert np.all(np.abs(d.command.twist[moving]) < np.abs(previous.twist[moving]))
    assert not np.allclose(d.command.twist, nominal.twist)


def assert_latched_then_reset(sup: Supervisor, t: float) -> None:
    prev = sup._previous
    for _ in range(5):  # good data does not clear the latch
        d = sup.step(make_observation(t, twist=prev.twist, arm_q=Q), MOVING)
        if np.any(prev.twist != 0):
            assert_stop(d, prev, MOVING)
        assert d.level == "fault"
        prev = d.command
        t += 0.01
    sup.reset()
    d = sup.step(make_observation(t, twist=prev.twist, arm_q=Q), MOVING)
    assert d.level != "fault" and d.fault is None


def test_nan_observation_stops_and_latches(models):
    sup = supervisor(models)
    d0, t = drive(sup, 30)
    assert d0.level != "fault"
    d = sup.step(nan_obs(t), MOVING)
    assert "not finite" in d.fault
    assert_stop(d, d0.command, MOVING)
    assert_latched_then_reset(sup, t + 0.01)


def test_nan_in_nominal_is_a_fault(models):
    sup = supervisor(models)
    d0, t = drive(sup, 10)
    d = sup.step(make_observation(t, twist=d0.command.twist, arm_q=Q),
                 Command([np.nan, 0, 0], [0, 0, 0, 0]))
    assert d.level == "fault" and "nominal" in d.fault


@pytest.mark.parametrize("kind", ["repeated", "old"])
def test_stale_observation_stops(models, kind):
    sup = supervisor(models)
    d0, t = drive(sup, 30)
    if kind == "repeated":
        obs_t = t - 0.01  # the same sample again: time does not advance
    else:
        obs_t = t - 0.01 + 1e-4  # advances a little, but the clock ran on
        for _ in range(sup.config.stale_periods + 2):
            sup._clock += sup.control_dt
    d = sup.step(make_observation(obs_t, twist=d0.command.twist, arm_q=Q), MOVING)
    assert "stale" in d.fault
    assert_stop(d, d0.command, MOVING)


def test_failed_qp_stops(models, monkeypatch):
    sup = supervisor(models)
    d0, t = drive(sup, 30)

    def infeasible(*args, **kwargs):
        return QpResult(False, "primal infeasible", None, None)

    monkeypatch.setattr(sup.controller.solver, "solve", infeasible)
    d = sup.step(make_observation(t, twist=d0.command.twist, arm_q=Q), MOVING)
    assert "primal infeasible" in d.fault
    assert_stop(d, d0.command, MOVING)
    monkeypatch.undo()
    assert_latched_then_reset(sup, t + 0.01)


def test_solver_time_out_stops(models):
    """A real OSQP run with a time limit no solve can meet (CPU time, measured)."""
    sup = supervisor(models, TofMpcConfig(time_limit_ms=1e-4, cold_time_limit_ms=1e3,
                                                fallback_cycles=0))
    d = None
    t = 0.0
    d, t = drive(sup, 1)  # the cold first solve has its own (large) limit
    assert d.level != "fault"
    d1 = sup.step(make_observation(t, twist=d.command.twist, arm_q=Q), MOVING)
    assert d1.level == "fault" and "time-out: CPU time" in d1.fault, d1.fault
    assert np.all(d1.command.arm_qd == 0.0)


def test_controller_crash_stops(models, monkeypatch):
    sup = supervisor(models)
    d0, t = drive(sup, 20)

    def boom(cycle):
        raise RuntimeError("injected")

    monkeypatch.setattr(sup.controller, "compute", boom)
    d = sup.step(make_observation(t, twist=d0.command.twist, arm_q=Q), MOVING)
    assert "injected" in d.fault
    assert_stop(d, d0.command, MOVING)


def test_stop_ramps_to_zero_without_data(models):
    """NaN forever: the fixed stop deceleration ramps the twist to exactly 0."""
    sup = supervisor(models)
    d0, t = drive(sup, 30)
    prev = d0.command
    decel = np.asarray(sup.config.stop_decel)
    for k in range(400):
        d = sup.step(nan_obs(t + 0.01 * k), MOVING)
        expected = np.sign(prev.twist) * np.maximum(np.abs(prev.twist) - decel * 0.01, 0.0)
        assert np.allclose(d.command.twist, expected)
        prev = d.command
    assert np.all(prev.twist == 0.0)


def test_stop_deceleration_respects_the_loads(models):
    """Downhill with a raised payload ahead: the loads allow less than a_max; the chosen
    deceleration keeps the predicted loads >= TOF_min (exact: loads are affine in ξ̇)."""
    machine, arm = models
    arm.set_payload(500.0)
    cfg = PassthroughConfig(tof_min=(1000.0,) * 4, a_max=(2.0, 0.5, 0.8))
    ctx = ControllerContext(machine, arm, 0.01, LoadModel(machine))
    from tipguard.physics.orientation import rotation_ground_from_chassis

    rot = rotation_ground_from_chassis(0.0, np.radians(8.0), 0.0)
    obs = make_observation(0.0, rotation=rot, twist=(1.5, 0, 0),
                           arm_q=[0.0, 0.61, -0.35, 0.8], payload_mass=500.0)
    decel, loads = stop_deceleration(ctx, cfg, obs, np.array([1.5, 0.0, 0.0]))
    assert loads is not None
    assert LAMBDA_FLOOR * 2.0 <= decel[0] < 2.0
    assert np.all(loads >= 1000.0 - 1e-6)
    # independently: the numpy loads at that deceleration
    from tipguard.physics.loads import wheel_loads
    from tipguard.physics.state import ChassisState

    w = arm.wrench_on_chassis(obs.arm_q, obs.arm_qd, obs.arm_qdd, rot, [0, 0, 0],
                              [1.5, 0, 0], [-decel[0], 0, 0], [0, 0, 0])
    ref = wheel_loads(machine, ChassisState.from_rotation(rot, [1.5, 0, 0],
                                                          [-decel[0], 0, 0]), w).total
    assert np.allclose(ref, loads, atol=1.0)
    step = stop_step(ctx, cfg, obs, Command([1.5, 0, 0], [0.1, 0, 0, 0]), 0.01)
    assert np.isclose(step.command.twist[0], 1.5 - decel[0] * 0.01)
    assert np.all(step.command.arm_qd == 0.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
       st.floats(0.001, 0.1))
def test_stop_step_never_accelerates(twist, dt):
    """Invariant: |ξ_stop| <= |ξ_prev| componentwise, same sign, strictly smaller when moving
    (fixed deceleration, no model needed)."""
    from tipguard.control.testing import PointMassArm
    from tipguard.physics.machine import Machine

    ctx = ControllerContext(Machine.table1(), PointMassArm(), 0.01)
    prev = Command(np.asarray(twist), np.ones(4))
    step = stop_step(ctx, PassthroughConfig(), None, prev, dt)
    assert np.all(np.abs(step.command.twist) <= np.abs(prev.twist))
    assert np.all(step.command.twist * prev.twist >= 0.0)
    moving = np.abs(prev.twist) > 0
    assert np.all(np.abs(step.command.twist[moving]) < np.abs(prev.twist[moving]))
    assert np.all(step.command.arm_qd == 0.0)


@pytest.mark.parametrize("field,value,fragment", [
    ("angular_velocity", np.array([1000.0, 0.0, 0.0]), "angular_velocity"),
    ("payload_mass", -1.0, "payload_mass"),
    ("payload_mass", 1e6, "payload_mass"),
    ("rotation", np.diag([1.0, 1.0, 1.01]), "orthonormal"),
    ("arm_q", np.array([0.0, 0.3, -0.5, 50.0]), "arm_q"),
])
def test_implausible_observation_stops(models, field, value, fragment):
    """A finite but impossible value is a sensor fault: latched stop, never an exception."""
    import dataclasses

    sup = supervisor(models)
    d0, t = drive(sup, 20)
    obs = make_observation(t, twist=d0.command.twist, arm_q=Q)
    d = sup.step(dataclasses.replace(obs, **{field: value}), MOVING)
    assert d.level == "fault" and fragment in d.fault
    assert_stop(d, d0.command, MOVING)
