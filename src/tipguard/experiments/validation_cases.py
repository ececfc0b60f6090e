"""What ``tipguard validate`` runs: the manoeuvre, the static cases and the tilt-table cases."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError

FloatArray = NDArray[np.float64]


#: payload of the lift run [kg]: the arm excitation alone lifts RR (150 kg: RR ≥ 1.5 kN)
LIFT_RUN_PAYLOAD = 350.0


#: a tyre contact loss shorter than this is a contact dropout, not a lift-off [s]
LIFT_PERSIST_S = 0.01


#: the same on the tilt table, where a real lift-off persists (the plant's contact
#: flickers for up to ~0.1 s below ~150 N before the tyre leaves for good) [s]
TILT_LIFT_PERSIST_S = 0.3


@dataclass(frozen=True)
class ManoeuvreConfig:
    """The dynamic manoeuvre (Section VIII).

    Attributes:
        duration: Length [s] (> 0); the chassis timeline scales with it.
        payload_mass: Payload [kg].
        slew: Arm base yaw [rad] (π/4 = towards FL).
        lift_deg: (mean, amplitude) of lift = mean + amp sin t [deg].
        tilt_deg: (mean, amplitude) of tilt = mean + amp sin 2t [deg].
        extend_m: (mean, amplitude) of extension = mean + amp sin t [m].
        p_gain: P correction of the joint command on the reference [1/s].
        speed: Forward speed of the drive phases [m/s].
        yaw_rate: |ψ̇| of the abrupt steering phases [rad/s].
        ramp_time: Raised-cosine blend of each twist change [s] (0 = steps). Faster
            steering than the plant's steering-rate limit makes the tyres slip sideways, and
            MuJoCo's soft contacts then micro-hop (load spikes of ±1-4 kN, measured with
            1 s blends); a step in acceleration also rings the suspension's pitch and roll
            modes, which the planar formula (eqs. 52-53: ψ terms only) does not model.
        brake_time: Blend time of the final brake to standstill [s] (the plant limits the
            deceleration to ``PlantConfig.twist_accel_limit``).
        fade_in: Fade-in time of the joint excitation [s] (see :meth:`reference`).
        control_dt: Plant control period = sample time [s] (the paper's 0.01 s). The plant
            ramps the servo set-points over the substeps and reports period-mean loads and
            accelerations, so both sides of the comparison are period means.
        measurement: ``PlantConfig.measurement``: "period_mean" (default) or "instant"
            (loads, mount wrench and accelerations at the sample instant; pinocchio then
            reproduces MuJoCo's mount wrench to machine precision).
        arm_speed_limit, arm_accel_limit: Plant hydraulic limits for this run
            [rad/s, m/s], [rad/s², m/s²] (raised above the defaults so the authors'
            excitation is not clipped: tilt needs 0.52 rad/s and 1.05 rad/s²).
    """

    duration: float = 12.0
    payload_mass: float = 150.0
    slew: float = math.pi / 4
    lift_deg: tuple[float, float] = (20.0, 10.0)
    tilt_deg: tuple[float, float] = (-15.0, 15.0)
    extend_m: tuple[float, float] = (0.3, 0.2)
    p_gain: float = 2.0
    speed: float = 1.2
    yaw_rate: float = 0.35
    ramp_time: float = 2.0
    brake_time: float = 1.5
    fade_in: float = 2.0
    control_dt: float = 0.01
    measurement: str = "period_mean"
    arm_speed_limit: tuple[float, float, float, float] = (0.5, 0.5, 0.8, 0.5)
    arm_accel_limit: tuple[float, float, float, float] = (1.5, 1.5, 2.0, 1.5)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and 0.5 <= self.duration <= 600.0):
            raise ValidationError("duration", self.duration, "0.5 to 600 s")
        if not (math.isfinite(self.payload_mass) and 0.0 <= self.payload_mass <= 1000.0):
            raise ValidationError("payload_mass", self.payload_mass, "0 to 1000 kg")
        if not (math.isfinite(self.ramp_time) and 0.0 <= self.ramp_time <= 5.0):
            raise ValidationError("ramp_time", self.ramp_time, "0 to 5 s")
        if not (math.isfinite(self.brake_time) and 0.0 <= self.brake_time <= 5.0):
            raise ValidationError("brake_time", self.brake_time, "0 to 5 s")
        if self.measurement not in ("period_mean", "instant"):
            raise ValidationError("measurement", self.measurement, "'period_mean' or 'instant'")
        if not (math.isfinite(self.fade_in) and 0.0 <= self.fade_in <= 10.0):
            raise ValidationError("fade_in", self.fade_in, "0 to 10 s")
        if not (math.isfinite(self.control_dt) and 0.0 < self.control_dt <= 0.05):
            raise ValidationError("control_dt", self.control_dt, "0 to 0.05 s")

    def reference(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Joint reference q_ref(t) and its derivative [rad, m], [rad/s, m/s].

        q = mean + e(t) · amp · sin(k t) per joint (k = 1, 2, 1 for lift, tilt, extension),
        e = 10 s³ − 15 s⁴ + 6 s⁵, s = t / T_fade, for t < T_fade, else 1: a C² fade-in so
        the arm neither starts with a velocity step (the authors' excitation has
        q̇(0) ≠ 0) nor jerks at the end of the fade (a jerk rings the suspension's pitch
        and roll modes, which the planar formula does not model).
        """
        (l0, la), (t0, ta), (e0, ea) = self.lift_deg, self.tilt_deg, self.extend_m
        d = math.radians
        fade = self.fade_in
        if fade > 0.0 and t < fade:
            x = t / fade
            env = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
            env_dot = 30.0 * x * x * (1.0 - x) ** 2 / fade
        else:
            env, env_dot = 1.0, 0.0
        amp = np.array([0.0, d(la), d(ta), ea])
        k = np.array([0.0, 1.0, 2.0, 1.0])
        sin, cos = np.sin(k * t), np.cos(k * t)
        q = np.array([self.slew, d(l0), d(t0), e0]) + env * amp * sin
        qd = env_dot * amp * sin + env * amp * k * cos
        return q, qd

    def correction_gain(self, t: float) -> float:
        """P gain of the joint command at time t [1/s]: ``p_gain`` faded in like the
        excitation, so the settled servo offset under gravity is not taken as a step."""
        if self.fade_in <= 0.0 or t >= self.fade_in:
            return self.p_gain
        x = t / self.fade_in
        return self.p_gain * x**3 * (10.0 - 15.0 * x + 6.0 * x * x)

    def phases(self) -> tuple[tuple[float, float, float, float], ...]:
        """(start [s], v_x [m/s], ψ̇ [rad/s], blend time [s]) of each chassis phase: still,
        drive, abrupt left / right / left / right steering, straight, then a hard brake
        (the arm towards FL: braking unloads the rear, RR first)."""
        v, r, d, b = self.speed, self.yaw_rate, self.duration, self.ramp_time
        table = ((0.0, 0.0, 0.0, b), (0.12, v, 0.0, b), (0.28, v, r, b), (0.42, v, -r, b),
                 (0.56, v, r, b), (0.70, v, -r, b), (0.84, v, 0.0, b),
                 (0.94, 0.0, 0.0, self.brake_time))
        return tuple((f * d, vx, yaw, ramp) for f, vx, yaw, ramp in table)

    def twist(self, t: float) -> FloatArray:
        """Chassis twist command ξ(t) = (v_x, v_y, ψ̇) [m/s, m/s, rad/s]: the phases of
        :meth:`phases`, each change a raised-cosine blend from the command at the phase
        start (blend 0 = a step; the plant's rate limits still apply)."""
        value = np.zeros(3)
        phases = self.phases()
        for i, (start, vx, yaw, ramp) in enumerate(phases):
            if t < start:
                break
            end = phases[i + 1][0] if i + 1 < len(phases) else math.inf
            target = np.array([vx, 0.0, yaw])
            tau = min(t, end) - start
            if ramp > 0.0 and tau < ramp:
                s = 0.5 - 0.5 * math.cos(math.pi * tau / ramp)
                value = value + s * (target - value)
            else:
                value = target
        return value


@dataclass(frozen=True)
class StaticCase:
    """One static pose: arm q [rad, m], payload [kg], ground slope Φ, Θ [rad], heading [rad]."""

    arm_q: tuple[float, float, float, float]
    payload_mass: float = 0.0
    slope_phi: float = 0.0
    slope_theta: float = 0.0
    heading: float = 0.0


@dataclass(frozen=True)
class TiltCase:
    """One tilt-table run: arm q [rad, m], payload [kg], heading on the table [rad]."""

    arm_q: tuple[float, float, float, float]
    payload_mass: float
    heading: float


DEFAULT_STATIC: tuple[StaticCase, ...] = (
    StaticCase((0.0, 0.0, 0.0, 0.0)),
    StaticCase((math.pi / 4, 0.35, -0.26, 0.3), 250.0),
    StaticCase((-math.pi / 2, 0.6, -0.5, 1.0), 300.0),
    StaticCase((2.5, 0.2, -0.2, 0.6), 150.0, slope_phi=0.12),
    StaticCase((1.0, 0.5, -0.6, 0.5), 200.0, slope_phi=-0.08, slope_theta=0.15, heading=0.6),
)


DEFAULT_TILT: tuple[TiltCase, ...] = (
    # rigid-model lift-off angles 13.6°, 22.9°, 25.1°, 22.7°, 11.8° (tyre friction 0.8
    # holds the machine up to 38.7°)
    TiltCase((-math.pi / 2, 0.3, -0.3, 0.8), 300.0, 0.0),
    TiltCase((-math.pi / 4, 0.3, -0.3, 0.8), 0.0, -math.pi / 3),
    TiltCase((0.0, 0.3, -0.3, 0.8), 300.0, 0.0),
    TiltCase((-3 * math.pi / 4, 0.3, -0.3, 0.8), 300.0, 0.0),
    TiltCase((-math.pi / 2, 0.3, -0.3, 0.8), 300.0, -math.pi / 3),
)
