"""Every stop honoured: after the operator's stop the machine comes to rest, whatever the
controller would rather hold, at no less than the declared ``stop_decel_min``.

The slow-down bound of ``honour_slowdown`` as an invariant, the controlled stop's floor,
and in the plant, per supervised controller: a sharp turn at 1.5 m/s with the loaded boom
out to the side, then the operator's stop — at rest within 3 m, measured from the
chassis positions of the MuJoCo plant.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import ControllerConfig, ControllerContext
from tipguard.control.load_model import LoadModel
from tipguard.control.passthrough import PassthroughConfig
from tipguard.control.presets import repeatable_text
from tipguard.control.safety import SLIDE_TOLERANCE, honour_slowdown, stop_deceleration
from tipguard.control.testing import make_observation
from tipguard.errors import ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario import TimelineEntry
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_machine
from tipguard.observation import Command, Observation
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.supervision.supervisor import Supervisor

DT = 0.01
speeds = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(speeds, min_size=3, max_size=3), st.lists(speeds, min_size=3, max_size=3),
       st.lists(speeds, min_size=3, max_size=3))
def test_a_slow_down_is_honoured_at_the_declared_rate(prev, nominal, own):
    """Per component: where the nominal is slower than the previous command, the result
    is no faster (along the previous direction) than max(|prev| − a_min Δt, nominal);
    a controller that brakes harder, and every component the operator does not slow,
    is left exactly as it is."""
    a_min = np.array([0.5, 0.3, 0.3])
    p, n, c = np.array(prev), np.array(nominal), np.array(own)
    out = honour_slowdown(Command(c, np.zeros(4)), Command(n, np.zeros(4)),
                          Command(p, np.zeros(4)), a_min, DT).twist
    for j in range(3):
        s = np.sign(p[j])
        slowing = s != 0.0 and n[j] * s < abs(p[j])
        if not slowing:
            assert out[j] == c[j]
            continue
        bound = max(abs(p[j]) - a_min[j] * DT, max(n[j] * s, 0.0))
        assert out[j] * s <= bound + 1e-12
        if c[j] * s <= bound:
            assert out[j] == c[j]


def test_stop_decel_min_is_checked_against_a_max():
    with pytest.raises(ValidationError, match="stop_decel_min"):
        ControllerConfig(stop_decel_min=(2.0, 0.3, 0.3))
    with pytest.raises(ValidationError, match="stop_decel_min"):
        ControllerConfig(stop_decel_min=(0.0, 0.3, 0.3))


def test_the_controlled_stop_never_brakes_below_the_declared_minimum():
    """Downhill with a raised payload ahead every λ unloads the rear; the stop still
    brakes at ≥ stop_decel_min, and its reported loads are those of that deceleration
    (the loads are affine in ξ̇: two evaluations agree)."""
    machine, arm = load_machine()
    arm.set_payload(900.0)
    cfg = PassthroughConfig(tof_min=(9000.0,) * 4, tof_opt=(9000.0,) * 4,
                            stop_decel_min=(0.4, 0.3, 0.3))
    ctx = ControllerContext(machine, arm, DT, LoadModel(machine))
    rot = rotation_ground_from_chassis(0.0, np.radians(12.0), 0.0)
    obs = make_observation(0.0, rotation=rot, twist=(1.5, 0, 0),
                           arm_q=[0.0, 0.61, -0.35, 1.0], payload_mass=900.0)
    twist = np.array([1.5, 0.0, 0.0])
    decel, loads = stop_deceleration(ctx, cfg, obs, twist)
    assert decel[0] >= 0.4 - 1e-12
    lin = arm.linearise(obs.arm_q, obs.arm_qd, obs.arm_qdd, rot, twist,
                        np.array([-decel[0], 0.0, 0.0]))
    ref = ctx.loads.evaluate(np.array([0.0, np.radians(12.0), 0.0]), twist,
                             np.array([-decel[0], 0.0, 0.0]), lin.wrench).tof
    np.testing.assert_allclose(loads, ref, atol=1.0)


def _turn_then_stop(t_stop: float):
    """turn_at_speed until ``t_stop`` (in its sharp right turn at 1.5 m/s with 350 kg on
    the boom out to the left), then the operator's stop (nominal zero at once)."""
    sc = load_scenario("turn_at_speed")
    timeline = [e for e in sc.timeline if e.t < t_stop]
    timeline.append(TimelineEntry(t_stop, (0.0, 0.0, 0.0), (0.0,) * 4))
    return dataclasses.replace(sc, name="turn_then_stop", timeline=tuple(timeline),
                               duration=t_stop + 6.0)


def stopping_distance(log: dict, t_stop: float) -> tuple[float, float, float]:
    """(speed at the stop [m/s], path length from the stop to rest [m], time to rest
    [s]); rest: |v| < 0.02 m/s and |ψ̇| < 0.02 rad/s; inf when never at rest."""
    t = log["time"]
    k = int(np.searchsorted(t, t_stop))
    v = log["measured_twist"]
    speed = np.hypot(v[:, 0], v[:, 1])
    rest = np.flatnonzero((speed[k:] < 0.02) & (np.abs(v[k:, 2]) < 0.02))
    if not rest.size:
        return float(speed[k]), np.inf, np.inf
    end = k + int(rest[0])
    path = np.diff(log["chassis_position"][k:end + 1, :2], axis=0)
    return float(speed[k]), float(np.linalg.norm(path, axis=1).sum()), float(t[end] - t_stop)


@pytest.mark.slow
@pytest.mark.parametrize("controller,t_stop", [("tof_mpc", 6.5), ("tof_gradient", 6.5),
                                               ("itom_gradient", 6.5),
                                               ("fa_scaling", 5.6)])
def test_every_supervised_controller_stops_within_3_m_after_the_operators_stop(
        controller, t_stop, tmp_path):
    """fa_scaling is stopped earlier: by 6.5 s it has already slowed the turn to a halt."""
    preset = tmp_path / f"{controller}.toml"
    preset.write_text(repeatable_text(controller))
    res = run_scenario(_turn_then_stop(t_stop), str(preset), progress=False)
    v0, distance, t_rest = stopping_distance(res.log, t_stop)
    assert v0 > 0.8, v0  # moving when the operator stops
    assert distance <= 3.0, (distance, t_rest)
    assert not res.summary["tipped"]


def test_a_stop_on_a_slide_follows_the_measured_motion():
    """The machine slides sideways (measured v_y = −0.4 m/s against a command of 0) until
    the tracking check latches the stop: the stop command takes v_y from the measurement
    (the wheels steered along the slide) and brings it to 0 from there, at no less than
    stop_decel_min; v_x, which the machine follows, ramps down from its command. While
    the slide goes on, the stop's v_y stays within ``SLIDE_TOLERANCE`` of it."""
    machine, arm = load_machine()
    sup = Supervisor(machine, arm, "tof_gradient")
    nominal = Command([1.0, 0.0, 0.0], np.zeros(4))
    d = None
    def sliding(k: int, v_x: float) -> Observation:  # a live sensor: never bit-identical
        return make_observation(DT * k, twist=(v_x, -0.4, 0.0),
                                arm_q=(0.0, 0.3, -0.5, 0.2 + 1e-6 * k))

    for k in range(300):
        d = sup.step(sliding(k, 1.0), nominal)
        if d.fault:
            break
    assert d is not None and d.fault and "v_y" in d.fault
    assert d.command.twist[1] == pytest.approx(-0.4, abs=0.5 * DT + 1e-9)  # one decel step
    prev = d.command
    for j in range(k + 1, k + 50):
        d = sup.step(sliding(j, float(prev.twist[0])), nominal)
        # still sliding: the stop's v_y stays within SLIDE_TOLERANCE of the slide
        assert abs(d.command.twist[1] + 0.4) <= SLIDE_TOLERANCE[1] + 0.5 * DT
        assert d.command.twist[0] <= prev.twist[0] - 0.5 * DT + 1e-9
        prev = d.command


def test_a_stuck_sensor_is_never_followed():
    """A frozen observation reporting 1 m/s latches "stuck": the stop ramps its own
    command down and does not take the frozen velocity for the machine's motion."""
    machine, arm = load_machine()
    sup = Supervisor(machine, arm, "tof_gradient")
    nominal = Command([1.0, 0.0, 0.0], np.zeros(4))
    frozen = make_observation(0.0, twist=(1.0, 0.3, 0.0))
    d = sup.step(frozen, nominal)
    for k in range(1, 200):
        d = sup.step(dataclasses.replace(frozen, time=DT * k), nominal)
    assert d.fault and "stuck" in d.fault
    assert d.command.twist[1] == 0.0 and d.command.twist[0] < 0.5


ICE_THEN_GRIP = """
[scenario]
name = "ice_then_grip"
description = "8 degree side slope, 400 kg out front-left: a steady turn uphill; ice, then grip."
stands_for = "A forwarder turning uphill across a slope slides on an icy patch, then grips."
duration = 9.0
seed = 19

[machine]
payload_mass = 400.0

[terrain]
scene = "slope"
slope_phi_deg = 8.0

[arm]
slew_deg = 60.0
lift_deg = 40.0
tilt_deg = -60.0
extend_m = 0.5

[[timeline]]
t = 0.3
twist = [0.0, 0.0, 0.0]

[[timeline]]
t = 1.5
twist = [1.2, 0.0, 0.0]
ramp = true

[[timeline]]
t = 2.5
twist = [1.2, 0.0, 0.35]

[[timeline]]
t = 7.0
twist = [1.2, 0.0, 0.35]

[[timeline]]
t = 8.0
twist = [0.0, 0.0, 0.0]
ramp = true

[[events]]
t = 2.8
kind = "friction"
mu = 0.08

[[events]]
t = 5.0
kind = "friction"
mu = 0.9
"""


@pytest.mark.slow
def test_a_stop_latched_on_ice_does_not_trip_the_machine_when_the_tyres_grip(tmp_path):
    """On ice the machine slides downhill sideways (≈ 1.4 m/s) and the tracking check
    latches the stop; a stop commanding v_y = 0 against the slide lifted a wheel when
    the tyres gripped (measured with tof_mpc: 0 N at 5.1 s). Following the slide, the
    stop keeps every wheel down (contact forces)."""
    path = tmp_path / "ice_then_grip.toml"
    path.write_text(ICE_THEN_GRIP)
    preset = tmp_path / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"))
    res = run_scenario(str(path), str(preset), progress=False)
    assert res.meta.get("first_fault") and "v_y" in res.meta["first_fault"]
    assert not res.summary["lifted"] and not res.summary["tipped"], res.summary
