"""Does the machine do what it was told? Stuck sensors, actuators that ignore commands, slides.

Three checks on consecutive observations, run by the supervisor every cycle (a failed
check is a fault: the controlled stop latches, as for any other sensor failure):

**Stuck observation.** A sensor whose values freeze while the machine moves: every value
field of the observation (attitude, rates, accelerations, arm q, q̇, q̈, efforts, strut
forces) bit-identical to the previous sample's for ``stuck_samples`` consecutive samples
while the observation itself reports motion (max |ξ|, |q̇| > ``moving_rate``). A machine
that moves changes its attitude, joint positions or at least their noise; a real sensor
never repeats itself exactly. (An observation repeated *with* its time stamp is already
the supervisor's "stale" fault.)

**Command tracking.** Steady-state innovation of the executed motion against the command
sent (an actuator that ignores it: a locked wheel, a stuck valve, the machine sliding
on low friction)::

    e_k = |u_{k−1} − y_k|   (u: the command sent last cycle, y: the measured ξ and q̇)
    ē_k = ē_{k−1} + β (e_k − ē_{k−1}),  β = 1 − exp(−Δt/τ)                           (T1)

evaluated only while the command has been steady (every component within
``steady_tolerance`` of its value ``steady_time`` ago; drives that are still
accelerating towards a new command are not a fault) and reset when it changes. A fault
when any component of ē exceeds its limit (``twist``, ``arm_qd``).

**Slide.** The steadiness gate of (T1) waits for a command that holds still, and a
supervised command rarely does while the loads change (the controller keeps adjusting
it); on ice the machine can slide for a second before (T1) counts. A slide is told
from a drive that lags behind its command by the direction the measurement moves: a
lagging drive moves *towards* the command, a sliding machine moves *away* from it. Per
twist component j, with the departure d_j,k = y_j,k − u_j,k−1 [m/s, rad/s]::

    |d_j,i| > D_j, sign(d_j,i) = sign(d_j,k)  for every i = k − n + 1 .. k          (S1)
    sign(d_j,k) (y_j,k − y_j,k−n) > m_j                                           (S2)

(n = ``slide_time``/Δt samples, D = ``slide_departure``, m = ``slide_motion``): a
departure larger than D, on one side of the command, that has lasted ``slide_time``
and grown, through the measurement, by more than m over it, whatever the command did.
No steadiness is asked for, so the stop latches within ``slide_time`` of the departure
reaching D (T1 needs ``steady_time`` of a still command first, and a supervised command
is rarely still).
D = 0.1 m/s (rad/s) is above what a drive lags behind a command that changes at the
presets' a_max (a_max (delay + lag) ≈ 1 m/s² × 0.07 s = 0.07 m/s for the drives the
campaign draws) and well below the slip at which a sudden grip trips a loaded machine
(measured on an 8° side slope with 400 kg on the boom: a lateral slip of 0.2 m/s
arrested at once takes a wheel to 0 N), so the stop has the slide's first 0.1 m/s plus
``slide_time`` (0.15 s) of it to catch up with. (S2) keeps a drive that has not
started yet (wheels still steering towards a crab command: the command runs away from a
measurement that stands still) from being taken for a slide, and the one side of (S1)
a drive that lags behind a reversed command (it moved away from the new command while
it still approached the old one, on the command's other side). The fault is a tracking
fault (``lost_tracking``): the stop follows the slide (``tipguard.control.safety``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from operator import attrgetter
from typing import Any

import numpy as np

from tipguard.errors import ValidationError, check_real, check_vector

_VALUE_FIELDS = ("rotation", "angular_velocity", "linear_velocity", "accel_body",
                 "angular_acceleration", "arm_q", "arm_qd", "arm_qdd", "arm_effort",
                 "strut_force")
#: the value fields of an observation, in ``_VALUE_FIELDS`` order
_value_fields = attrgetter(*_VALUE_FIELDS)


@dataclass(frozen=True)
class TrackingLimits:
    """Thresholds of :class:`TrackingMonitor` (eq. T1).

    Attributes:
        stuck_samples: consecutive identical samples of a moving machine that make a
            stuck sensor [-], 1..1000 (0 disables the check).
        moving_rate: |ξ| or |q̇| component above which the observation reports motion
            [m/s, rad/s].
        time_constant: τ of (T1) [s].
        twist: limits of ē for (v_x, v_y, ψ̇) [m/s, m/s, rad/s].
        arm_qd: limit of ē for every arm joint velocity [rad/s or m/s].
        steady_time: how long the command must have been steady before ē counts [s].
        steady_tolerance: the steadiness band of every command component [m/s, rad/s].
        slide_departure: D of (S1) for (v_x, v_y, ψ̇) [m/s, m/s, rad/s].
        slide_time: how long the departure must last, n Δt of (S1, S2) [s] (0 disables
            the slide check).
        slide_motion: m of (S2) for (v_x, v_y, ψ̇) [m/s, m/s, rad/s]: how far the
            measurement must have moved away from the command over ``slide_time``.
        enabled: False disables both checks.
    """

    stuck_samples: int = 3
    moving_rate: float = 1e-3
    time_constant: float = 0.3
    twist: tuple[float, float, float] = (0.2, 0.2, 0.2)
    arm_qd: float = 0.1
    steady_time: float = 0.5
    steady_tolerance: float = 0.02
    slide_departure: tuple[float, float, float] = (0.1, 0.1, 0.1)
    slide_time: float = 0.15
    slide_motion: tuple[float, float, float] = (0.02, 0.02, 0.02)
    enabled: bool = True

    def __post_init__(self) -> None:
        n = self.stuck_samples
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 1000:
            raise ValidationError("TrackingLimits.stuck_samples", n, "an integer 0..1000")
        for name, lo, hi, unit in (("moving_rate", 0.0, 10.0, "m/s, rad/s"),
                                   ("time_constant", 0.01, 10.0, "s"),
                                   ("arm_qd", 1e-3, 10.0, "rad/s, m/s"),
                                   ("steady_time", 0.0, 10.0, "s"),
                                   ("steady_tolerance", 0.0, 10.0, "m/s, rad/s"),
                                   ("slide_time", 0.0, 10.0, "s")):
            check_real(f"TrackingLimits.{name}", getattr(self, name), lo, hi,
                       f"{lo:g} to {hi:g} {unit}")
        # lo = the smallest positive float: "> 0" exactly
        object.__setattr__(self, "twist", check_vector(
            "TrackingLimits.twist", self.twist, 3, math.ulp(0.0), math.inf,
            "3 positive limits"))
        for name in ("slide_departure", "slide_motion"):
            object.__setattr__(self, name, check_vector(
                f"TrackingLimits.{name}", getattr(self, name), 3, math.ulp(0.0), math.inf,
                "3 positive values [m/s, m/s, rad/s]"))
        if not isinstance(self.enabled, bool):
            raise ValidationError("TrackingLimits.enabled", self.enabled, "true or false")


@dataclass(frozen=True)
class Slide:
    """A slide found by :class:`SlideDetector` (eqs. S1, S2).

    Attributes:
        component: the twist component that slides (0 v_x, 1 v_y, 2 ψ̇).
        commanded: u_j, the command sent last cycle [m/s or rad/s].
        measured: y_j [m/s or rad/s].
        moved: sign(d_j) (y_j,k − y_j,k−n), how far the measurement moved away from the
            command over ``slide_time`` [m/s or rad/s].
    """

    component: int
    commanded: float
    measured: float
    moved: float


class SlideDetector:
    """The slide check (S1, S2) of the module docstring, on the chassis twist only.

    Args:
        limits: :class:`TrackingLimits` (``slide_departure``, ``slide_time``,
            ``slide_motion``).
        control_dt: control period Δt [s].
    """

    def __init__(self, limits: TrackingLimits, control_dt: float) -> None:
        self.departure = np.asarray(limits.slide_departure, dtype=float)
        self.motion = np.asarray(limits.slide_motion, dtype=float)
        self._departure = self.departure.tolist()
        self._motion = self.motion.tolist()
        self.n = round(limits.slide_time / float(control_dt))
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self._over = [0, 0, 0]  # consecutive samples with |d_j| > D_j, on one side
        self._side = [0.0, 0.0, 0.0]  # sign(d_j) of the last sample
        self._measured: deque[list[float]] = deque(maxlen=self.n + 1)  # last n + 1 twists

    def update(self, measured: Any, commanded: Any) -> Slide | None:
        """One sample: the measured twist y_k and the command sent last cycle u_k−1
        [m/s, m/s, rad/s]. Returns the slide (the first component that slides) or None."""
        return self.update_floats(np.asarray(measured, dtype=float).reshape(3).tolist(),
                                  np.asarray(commanded, dtype=float).reshape(3).tolist())

    def update_floats(self, y: list[float], u: list[float]) -> Slide | None:
        """``update`` on the twists as three floats each (the same IEEE operations per
        component as on arrays, without their per-call cost)."""
        if self.n <= 0:
            return None
        d = [a - b for a, b in zip(y, u, strict=True)]
        side = [_sign(x) for x in d]
        self._over = [(over + 1 if s == last else 1) if abs(x) > lim else 0
                      for x, s, last, over, lim in zip(d, side, self._side, self._over,
                                                       self._departure, strict=True)]
        self._side = side
        self._measured.append(y)
        if len(self._measured) <= self.n:
            return None
        old = self._measured[0]
        for j in range(3):
            moved = side[j] * (y[j] - old[j])
            if self._over[j] >= self.n and moved > self._motion[j]:
                return Slide(j, y[j] - d[j], y[j], moved)
        return None


def _sign(x: float) -> float:
    """np.sign of a float: −1, 0 or 1 (NaN stays NaN)."""
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0 if x == 0.0 else x


class TrackingMonitor:
    """Stuck-observation and command-tracking checks (module docstring).

    Args:
        limits: :class:`TrackingLimits`.
        control_dt: control period Δt [s].
        q_min, q_max: the arm's joint limits [rad, m]: a joint held at a limit against
            its command is not a tracking error (within ``LIMIT_BAND``).
    """

    LIMIT_BAND = 0.01  # [rad, m]

    def __init__(self, limits: TrackingLimits | None = None, control_dt: float = 0.01,
                 q_min: Any = None, q_max: Any = None) -> None:
        self.limits = limits if limits is not None else TrackingLimits()
        self.q_min = None if q_min is None else np.asarray(q_min, dtype=float).reshape(-1)
        self.q_max = None if q_max is None else np.asarray(q_max, dtype=float).reshape(-1)
        self.dt = float(control_dt)
        self.beta = 1.0 - math.exp(-self.dt / self.limits.time_constant)
        self._steady_n = max(1, round(self.limits.steady_time / self.dt))
        self.slide = SlideDetector(self.limits, self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget the history (after the supervisor's reset)."""
        self._last: list[np.ndarray] | None = None
        self._same = 0
        # the last steady_n + 1 commands sent, as rows of a ring buffer (allocated on the
        # first command, when its width is known); _count of them are valid
        self._commands: np.ndarray | None = None
        self._count = 0
        self._next = 0
        self._err: np.ndarray | None = None
        self._limit: np.ndarray | None = None
        self.slide.reset()
        #: the last fault was a tracking error (the machine does not follow its command:
        #: a slide, a locked wheel), not a stuck sensor
        self.lost_tracking = False

    def _remember(self, u: np.ndarray) -> bool:
        """Store the command ``u`` in the window of the last ``steady_n`` + 1 commands;
        True when the window is full (the command has a history of ``steady_time``)."""
        rows = self._steady_n + 1
        if self._commands is None or self._commands.shape[1] != u.size:
            self._commands = np.empty((rows, u.size))
            self._count = self._next = 0
        self._commands[self._next] = u
        self._next = (self._next + 1) % rows
        self._count = min(self._count + 1, rows)
        return self._count == rows

    def _values(self, obs: Any) -> list[np.ndarray]:
        return [np.asarray(v, dtype=float) for v in _value_fields(obs)]

    def _stuck(self, values: list[np.ndarray]) -> bool:
        """Every value field bit-identical to the last sample's (same shapes, ``==``
        element by element: ``np.array_equal`` of float arrays)."""
        last = self._last
        return last is not None and all(a.shape == b.shape and bool((a == b).all())
                                        for a, b in zip(values, last, strict=True))

    def update(self, obs: Any, previous: Any) -> str | None:
        """Check one (finite, fresh) observation against the last one and the command sent
        last cycle (``previous``, or None on the first cycle). Returns the fault reason,
        or None."""
        lim = self.limits
        if not lim.enabled:
            return None
        values = self._values(obs)
        lin, ang = values[2].tolist(), values[1].tolist()
        measured = [lin[0], lin[1], ang[2], *values[6].tolist()]  # (ξ, q̇)
        self._same = self._same + 1 if lim.stuck_samples > 0 and self._stuck(values) else 0
        self._last = values
        if self._same >= lim.stuck_samples > 0 and max(map(abs, measured)) > lim.moving_rate:
            return (f"stuck observation: values frozen for {self._same} samples while the "
                    f"machine reports motion (max rate {max(map(abs, measured)):.3g})")
        if previous is None:
            return None
        u_list = (np.asarray(previous.twist, dtype=float).tolist()
                  + np.asarray(previous.arm_qd, dtype=float).tolist())
        slide = self.slide.update_floats(measured[:3], u_list[:3])
        if slide is not None:
            self.lost_tracking = True
            name = ("v_x", "v_y", "psi_dot")[slide.component]
            return (f"machine does not follow its command, it slides: {name} measured "
                    f"{slide.measured:.3g} departs from the commanded {slide.commanded:.3g} "
                    f"by more than {float(self.slide.departure[slide.component]):g} for "
                    f"{lim.slide_time:g} s and moved {slide.moved:.3g} away from it")
        u = np.array(u_list)
        steady = self._remember(u) and float(np.max(np.abs(
            self._commands - u[None, :]))) <= lim.steady_tolerance
        if not steady:
            self._err = None
            return None
        e = np.abs(u - np.array(measured))
        if self.q_min is not None and self.q_max is not None:
            q = np.asarray(obs.arm_q, dtype=float)
            qd_cmd = u[3:]
            held = (((q <= self.q_min + self.LIMIT_BAND) & (qd_cmd < 0.0))
                    | ((q >= self.q_max - self.LIMIT_BAND) & (qd_cmd > 0.0)))
            e[3:][held] = 0.0
        err = np.zeros_like(e) if self._err is None else self._err  # from 0 when steady
        self._err = err + self.beta * (e - err)
        if self._limit is None or self._limit.size != u.size:
            self._limit = np.concatenate([np.asarray(lim.twist, dtype=float),
                                          np.full(u.size - 3, lim.arm_qd)])
        limit = self._limit
        over = np.flatnonzero(self._err > limit)
        if over.size:
            j = int(over[0])
            self.lost_tracking = True
            names = ("v_x", "v_y", "psi_dot", *(f"arm_qd[{i}]" for i in range(u.size - 3)))
            return (f"machine does not follow its command: {names[j]} tracking error "
                    f"{float(self._err[j]):.3g} > {float(limit[j]):g} (commanded "
                    f"{float(u[j]):.3g}, measured {float(measured[j]):.3g}; a locked wheel, "
                    f"an actuator fault or sliding)")
        return None
