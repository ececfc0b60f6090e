"""A machine that slides: the slide check (eqs. S1, S2 of ``tipguard.supervision.tracking``)
and the stop that follows the slide (eqs. S3, S4 of ``tipguard.control.safety``), in unit
form and closed loop on ice then grip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.presets import repeatable_text
from tipguard.control.safety import SLIDE_TOLERANCE, still_sliding, stop_step
from tipguard.control.testing import make_observation
from tipguard.errors import ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.models import load_machine
from tipguard.observation import Command
from tipguard.supervision.supervisor import Supervisor
from tipguard.supervision.tracking import SlideDetector, TrackingLimits, TrackingMonitor

DT = 0.01
LIMITS = TrackingLimits()
N = round(LIMITS.slide_time / DT)


def _first_slide(measured, commanded, limits: TrackingLimits = LIMITS):
    """The sample index of the first slide the detector reports, or None."""
    det = SlideDetector(limits, DT)
    for k, (y, u) in enumerate(zip(measured, commanded, strict=True)):
        if det.update(y, u) is not None:
            return k
    return None


def test_a_slide_is_found_slide_time_after_the_departure_exceeds_d():
    """The machine slides sideways at a = 1 m/s² from sample 0 while the command (v_x 1.2,
    and a ψ̇ that changes every cycle: never steady) asks for v_y = 0: |d_y| = a k Δt
    exceeds D at k0 = floor(D / (a Δt)) + 1, and the slide is reported when it has lasted
    n samples, at k0 + n − 1 (the measurement moved a n Δt = 0.15 m/s > m away)."""
    a = 1.0
    k_all = np.arange(200)
    measured = [(1.2, -a * k * DT, 0.001 * k) for k in k_all]
    commanded = [(1.2, 0.0, 0.001 * k) for k in k_all]
    k0 = math.floor(LIMITS.slide_departure[1] / (a * DT)) + 1
    assert _first_slide(measured, commanded) == k0 + N - 1
    det = SlideDetector(LIMITS, DT)
    slide = next(s for y, u in zip(measured, commanded, strict=True)
                 if (s := det.update(y, u)) is not None)
    assert slide.component == 1 and slide.commanded == pytest.approx(0.0)
    assert slide.moved == pytest.approx(a * N * DT)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*(st.floats(-1.5, 1.5),) * 3), min_size=30, max_size=120),
       st.integers(0, 2**32 - 1))
def test_no_slide_while_the_measurement_is_the_command_within_d(commands, seed):
    """Any command sequence, measured within D of it (noise up to 0.99 D): never a slide
    (S1 never holds)."""
    rng = np.random.default_rng(seed)
    d = np.asarray(LIMITS.slide_departure)
    measured = [np.asarray(u) + 0.99 * d * rng.uniform(-1, 1, 3) for u in commands]
    assert _first_slide(measured, commands) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*(st.floats(-1.5, 1.5),) * 3), min_size=1, max_size=4),
       st.floats(0.02, 1.0), st.floats(-1.5, 1.5))
def test_a_drive_that_moves_towards_its_command_is_never_a_slide(targets, beta, start):
    """A drive lagging behind its command (first order, y_k+1 = y_k + β (u − y_k), any β,
    commands held for 80 samples each, any start): the departure may be far above D (a
    crab command the wheels have not started on), but the measurement moves towards the
    command, never away (S2 never holds)."""
    y = np.full(3, start)
    measured, commanded = [], []
    for u in targets:
        u = np.asarray(u)
        for _ in range(80):
            measured.append(y.copy())
            commanded.append(u)
            y = y + beta * (u - y)
    assert _first_slide(measured, commanded) is None


@settings(max_examples=40, deadline=None)
@given(st.floats(0.3, 3.0), st.sampled_from([0, 1, 2]), st.floats(-1.0, 1.0))
def test_every_sustained_departure_that_grows_is_a_slide(a, j, u0):
    """The measurement accelerating away from a held command at a ≥ 0.3 m/s² in any
    component: a slide in that component, reported exactly n − 1 samples after the
    departure first exceeds D."""
    k = np.arange(300)
    u = np.zeros(3)
    u[j] = u0
    measured = [u + np.eye(3)[j] * a * kk * DT * np.sign(u0 or 1.0) for kk in k]
    k0 = math.floor(LIMITS.slide_departure[j] / (a * DT) + 1e-9) + 1
    got = _first_slide(measured, [u] * len(k))
    assert got is not None and abs(got - (k0 + N - 1)) <= 1


def test_slide_time_zero_disables_the_slide_check():
    lim = TrackingLimits(slide_time=0.0)
    measured = [(0.0, -0.01 * k, 0.0) for k in range(200)]
    assert _first_slide(measured, [(0.0, 0.0, 0.0)] * 200, lim) is None


@pytest.mark.parametrize("field,value", [("slide_departure", (0.1, 0.1)),
                                         ("slide_departure", (0.1, 0.0, 0.1)),
                                         ("slide_motion", (0.1, -0.1, 0.1)),
                                         ("slide_time", -0.1), ("slide_time", math.nan)])
def test_bad_slide_limits_name_the_field(field, value):
    with pytest.raises(ValidationError) as err:
        TrackingLimits(**{field: value})
    assert field in str(err.value)


def test_the_monitor_reports_a_slide_as_lost_tracking_before_the_steady_check():
    """A command that changes every cycle is never judged by (T1); the slide check finds
    the slide all the same and marks the fault as a tracking fault (the stop follows)."""
    mon = TrackingMonitor(TrackingLimits(stuck_samples=0), DT)
    reason = None
    for k in range(200):
        cmd = Command([1.0 + 0.001 * k, 0.0, 0.0], [0.0] * 4)
        obs = make_observation(DT * k, twist=(1.0 + 0.001 * k, -0.8 * k * DT, 0.0))
        reason = mon.update(obs, cmd)
        if reason is not None:
            break
    assert reason is not None and "slides" in reason and "v_y" in reason
    assert mon.lost_tracking


def test_the_stop_brakes_at_the_declared_floor_while_the_machine_slides():
    """(S4): the same stop cycle decelerates at the load-allowed rate when the tyres
    follow and at exactly stop_decel_min while the machine slides."""
    machine, arm = load_machine()
    sup = Supervisor(machine, arm, "tof_gradient")
    obs = make_observation(0.0, twist=(1.0, -0.5, 0.1), arm_q=(0.0, 0.3, -0.5, 0.2))
    prev = Command([1.0, -0.5, 0.1], np.zeros(4))
    free = stop_step(sup.context, sup.config, obs, prev, DT)
    slid = stop_step(sup.context, sup.config, obs, prev, DT, sliding=True)
    floor = np.asarray(sup.config.stop_decel_min)
    np.testing.assert_allclose(slid.decel, floor)
    assert np.all(free.decel >= floor - 1e-12)
    np.testing.assert_allclose(prev.twist - slid.command.twist, floor * DT * np.sign(prev.twist))
    tol = np.asarray(SLIDE_TOLERANCE)
    assert not still_sliding(prev, prev.twist + 0.49 * tol)
    assert still_sliding(prev, prev.twist + np.array([0.0, -0.51, 0.0]) * tol)


@pytest.mark.slow
def test_on_ice_then_grip_the_operator_lifts_a_wheel_and_the_supervised_machine_does_not(
        tmp_path):
    """The shipped ice then grip, to 1.6 s after the grip: passthrough lifts a wheel when
    the tyres grip; tof_mpc and tof_gradient find the slide within 0.3 s of the ice
    (long before the grip at 4.2 s), follow it, and every wheel keeps a true load above
    500 N through the grip (plant contact forces; measured 1062 N and 866 N)."""
    duration = 5.8
    bare = run_scenario("ice_then_grip", "passthrough", progress=False, duration=duration)
    assert bare.summary["lifted"] and bare.summary["lift_off_time_s"] >= 4.2, bare.summary
    for controller in ("tof_mpc", "tof_gradient"):
        preset = tmp_path / f"{controller}.toml"
        preset.write_text(repeatable_text(controller))
        res = run_scenario("ice_then_grip", str(preset), progress=False, duration=duration)
        fault = res.meta.get("first_fault", "")
        assert "slides" in fault, fault
        t_fault = float(fault.split("t = ")[1].split(" s")[0])
        assert 2.8 < t_fault < 3.1, fault
        assert not res.summary["lifted"] and not res.summary["tipped"], res.summary
        assert float(np.min(res.log["loads"])) > 500.0, np.min(res.log["loads"], axis=0)
