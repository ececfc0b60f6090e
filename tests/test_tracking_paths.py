"""The tracking monitor on floats gives what the checks' array form gives, sample by sample.

``TrackingMonitor.update`` works on Python floats where the observation is a few numbers
(the slide check S1-S2, the stuck comparison, the measured and commanded vectors).
Here a reference written directly from the module's equations in array form (numpy
``sign``, ``where``, ``array_equal``, ``max``) runs beside it on random sequences that
contain slides, reversals, frozen sensors and steady commands that the machine does not
follow; every returned reason must be the same string and the filtered error ē the
same bytes. The tool clearance's unit clip is compared with ``np.clip`` bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.testing import make_observation
from tipguard.observation import Command
from tipguard.supervision.tool_clearance import _unit_clip
from tipguard.supervision.tracking import TrackingLimits, TrackingMonitor

DT = 0.01
LIMITS = TrackingLimits(steady_time=0.05, slide_time=0.03, stuck_samples=2, time_constant=0.05)
Q_MIN, Q_MAX = np.array([-1.0, -1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.0, 0.5])


class ArrayReference:
    """Stuck check, slide check (S1, S2) and filter (T1) in array form."""

    def __init__(self, lim: TrackingLimits) -> None:
        self.lim = lim
        self.n = round(lim.slide_time / DT)
        self.steady_n = max(1, round(lim.steady_time / DT))
        self.beta = 1.0 - math.exp(-DT / lim.time_constant)
        self.last, self.same, self.err = None, 0, None
        self.over, self.side = np.zeros(3, dtype=int), np.zeros(3)
        self.ys: deque[np.ndarray] = deque(maxlen=self.n + 1)
        self.us: deque[np.ndarray] = deque(maxlen=self.steady_n + 1)

    def update(self, obs, previous) -> str | None:
        lim = self.lim
        fields = ("rotation", "angular_velocity", "linear_velocity", "accel_body",
                  "angular_acceleration", "arm_q", "arm_qd", "arm_qdd", "arm_effort",
                  "strut_force")
        values = tuple(np.asarray(getattr(obs, f), dtype=float) for f in fields)
        y = np.concatenate([obs.twist, obs.arm_qd])
        same = self.last is not None and all(np.array_equal(a, b)
                                             for a, b in zip(values, self.last, strict=True))
        self.same = self.same + 1 if same else 0
        self.last = values
        rate = float(np.max(np.abs(y)))
        if self.same >= lim.stuck_samples and rate > lim.moving_rate:
            return (f"stuck observation: values frozen for {self.same} samples while the "
                    f"machine reports motion (max rate {rate:.3g})")
        if previous is None:
            return None
        u = np.concatenate([previous.twist, previous.arm_qd])
        d = y[:3] - u[:3]
        side = np.sign(d)
        away = np.abs(d) > np.asarray(lim.slide_departure)
        self.over = np.where(away, np.where(side == self.side, self.over + 1, 1), 0)
        self.side = side
        self.ys.append(y[:3])
        if len(self.ys) > self.n:
            moved = side * (y[:3] - self.ys[0])
            sliding = np.flatnonzero((self.over >= self.n)
                                     & (moved > np.asarray(lim.slide_motion)))
            if sliding.size:
                j = int(sliding[0])
                name = ("v_x", "v_y", "psi_dot")[j]
                return (f"machine does not follow its command, it slides: {name} measured "
                        f"{float(y[j]):.3g} departs from the commanded "
                        f"{float(y[j] - d[j]):.3g} by more than "
                        f"{float(lim.slide_departure[j]):g} for {lim.slide_time:g} s and "
                        f"moved {float(moved[j]):.3g} away from it")
        self.us.append(u)
        if len(self.us) <= self.steady_n or float(np.max(np.abs(
                np.array(self.us) - u))) > lim.steady_tolerance:
            self.err = None
            return None
        e = np.abs(u - y)
        q = np.asarray(obs.arm_q, dtype=float)
        e[3:][((q <= Q_MIN + 0.01) & (u[3:] < 0.0)) | ((q >= Q_MAX - 0.01) & (u[3:] > 0.0))] = 0
        err = np.zeros_like(e) if self.err is None else self.err
        self.err = err + self.beta * (e - err)
        limit = np.concatenate([lim.twist, np.full(u.size - 3, lim.arm_qd)])
        over = np.flatnonzero(self.err > limit)
        if over.size:
            j = int(over[0])
            names = ("v_x", "v_y", "psi_dot", *(f"arm_qd[{i}]" for i in range(u.size - 3)))
            return (f"machine does not follow its command: {names[j]} tracking error "
                    f"{float(self.err[j]):.3g} > {float(limit[j]):g} (commanded "
                    f"{float(u[j]):.3g}, measured {float(y[j]):.3g}; a locked wheel, "
                    f"an actuator fault or sliding)")
        return None


# one sample: (kind, value): kind 0 holds the command and moves the measurement by value,
# 1 changes the command by value, 2 repeats the last observation (a frozen sensor)
SAMPLES = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 6),
                             st.floats(-0.3, 0.3, allow_nan=False)),
                   min_size=5, max_size=100)


@settings(max_examples=300, deadline=None)
@given(SAMPLES)
def test_the_float_monitor_returns_what_the_array_form_returns(samples) -> None:
    mon = TrackingMonitor(LIMITS, DT, Q_MIN, Q_MAX)
    ref = ArrayReference(LIMITS)
    y = np.zeros(7)
    u = np.zeros(7)
    q = np.array([0.0, 0.2, -0.3, 0.1])
    previous = None
    obs = None
    for k, (kind, j, value) in enumerate(samples):
        if kind == 2 and obs is not None:
            obs = dataclasses.replace(obs, time=DT * k)
        else:
            if kind == 0:
                y[j] += value
            else:
                u[j] += value
            q = np.minimum(np.maximum(q + DT * y[3:], Q_MIN), Q_MAX)
            obs = make_observation(DT * k, twist=y[:3], arm_q=q, arm_qd=y[3:])
        got, want = mon.update(obs, previous), ref.update(obs, previous)
        assert got == want
        if got is not None:
            return
        same_err = (mon._err is None and ref.err is None) or (
            mon._err is not None and ref.err is not None
            and mon._err.tobytes() == ref.err.tobytes())
        assert same_err
        previous = Command(u[:3].copy(), u[3:].copy())


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_the_unit_clip_is_np_clip(x) -> None:
    assert np.float64(_unit_clip(x)).tobytes() == np.clip(np.float64(x), 0.0, 1.0).tobytes()
