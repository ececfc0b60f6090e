"""The stuck-observation and command-tracking checks (``tipguard.supervision.tracking``, eq. T1)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tipguard.control.testing import make_observation
from tipguard.errors import ValidationError
from tipguard.observation import Command
from tipguard.supervision.tracking import TrackingLimits, TrackingMonitor

DT = 0.01


def _moving(t: float, vx: float = 0.8, q=(0.0, 0.3, -0.5, 0.2), qd=(0.0, 0.0, 0.0, 0.0)):
    return make_observation(t, twist=(vx, 0.0, 0.0), arm_q=q, arm_qd=qd)


def test_frozen_values_of_a_moving_machine_are_stuck_after_n_samples() -> None:
    mon = TrackingMonitor(TrackingLimits(stuck_samples=3))
    cmd = Command([0.8, 0.0, 0.0], [0.0] * 4)
    frozen = _moving(0.0)
    reasons = [mon.update(dataclasses.replace(frozen, time=DT * k), cmd) for k in range(5)]
    assert reasons[:3] == [None, None, None]
    assert reasons[3] is not None and "stuck observation" in reasons[3]


def test_changing_values_are_never_stuck() -> None:
    mon = TrackingMonitor()
    cmd = Command([0.8, 0.0, 0.0], [0.0] * 4)
    for k in range(100):
        q = (0.0, 0.3, -0.5, 0.2 + 1e-9 * k)
        assert mon.update(_moving(DT * k, q=q), cmd) is None


def test_steady_tracking_error_is_a_fault_after_the_filter() -> None:
    """Command 1.0 m/s, measured 0.7 m/s, steady: ē follows (T1) and crosses 0.2 m/s
    at k = ceil(ln(1 − 0.2/0.3) / ln(1 − β)) samples after the command is steady."""
    lim = TrackingLimits(stuck_samples=0)
    mon = TrackingMonitor(lim, DT)
    cmd = Command([1.0, 0.0, 0.0], [0.0] * 4)
    beta = 1.0 - math.exp(-DT / lim.time_constant)
    n_steady = round(lim.steady_time / DT)
    expected = n_steady + math.ceil(math.log(1.0 - 0.2 / 0.3) / math.log(1.0 - beta))
    first = None
    for k in range(200):
        r = mon.update(_moving(DT * k, vx=0.7), cmd)
        if r is not None:
            first = k
            assert "v_x tracking error" in r and "commanded 1" in r
            break
    assert first is not None and abs(first - expected) <= 1


def test_a_changing_command_is_not_judged() -> None:
    """Drives accelerating towards a new command (a ramp: the command changes every
    cycle) lag behind it: no fault, however large the error."""
    mon = TrackingMonitor(TrackingLimits(stuck_samples=0))
    for k in range(300):
        cmd = Command([0.005 * k, 0.0, 0.0], [0.0] * 4)
        assert mon.update(_moving(DT * k, vx=0.0), cmd) is None


def test_a_joint_held_at_its_limit_is_not_a_tracking_error() -> None:
    q_max = np.array([3.0, 1.4, 1.0, 1.2])
    mon = TrackingMonitor(TrackingLimits(stuck_samples=0), DT, -q_max, q_max)
    cmd = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.3])  # extend against the end stop
    for k in range(200):
        obs = _moving(DT * k, vx=0.0, q=(0.0, 0.3, -0.5, 1.2))
        assert mon.update(obs, cmd) is None
    mon.reset()
    inside = [mon.update(_moving(DT * k, vx=0.0, q=(0.0, 0.3, -0.5, 0.6)), cmd)
              for k in range(200)]
    assert any(r is not None and "arm_qd[3]" in r for r in inside)


def test_disabled_monitor_never_reports() -> None:
    mon = TrackingMonitor(TrackingLimits(enabled=False))
    cmd = Command([1.0, 0.0, 0.0], [0.0] * 4)
    frozen = _moving(0.0, vx=0.2)
    assert all(mon.update(dataclasses.replace(frozen, time=DT * k), cmd) is None
               for k in range(200))


@pytest.mark.parametrize("field,value", [("stuck_samples", -1), ("stuck_samples", 2.5),
                                         ("time_constant", 0.0), ("twist", (0.1, 0.2)),
                                         ("twist", (0.1, -0.2, 0.1)), ("arm_qd", math.inf),
                                         ("enabled", "yes")])
def test_bad_limits_name_the_field(field, value) -> None:
    with pytest.raises(ValidationError) as err:
        TrackingLimits(**{field: value})
    assert field in str(err.value)


def test_supervisor_latches_the_stop_on_a_tracking_fault() -> None:
    from tipguard.control.testing import PointMassArm
    from tipguard.physics.machine import Machine
    from tipguard.supervision.supervisor import Supervisor

    sup = Supervisor(Machine.table1(), PointMassArm(), "tof_gradient")
    nominal = Command([0.5, 0.0, 0.0], [0.0] * 4)
    levels = []
    for k in range(150):  # the machine never moves although the command is steady
        d = sup.step(make_observation(DT * k, arm_q=(0.0, 0.3, -0.5, 0.0)), nominal)
        levels.append(d.level)
    assert "fault" in levels and sup.faulted
    assert "does not follow its command" in sup.latch.reason
    off = Supervisor(Machine.table1(), PointMassArm(), "tof_gradient", tracking=False)
    for k in range(150):
        d = off.step(make_observation(DT * k, arm_q=(0.0, 0.3, -0.5, 0.0)), nominal)
    assert not off.faulted
