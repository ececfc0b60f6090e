"""The paper's Section VIII experiment on our plant, a static check and a virtual tilt table.

Three checks of the analytic wheel loads (eqs. 64-111, TOF of eq. 112) against the MuJoCo
plant, all with the chassis parameters read from the robot MJCF
(:func:`tipguard.models.mjcf.machine_from_model`) and the arm wrench ^BM F (eqs. 56, 62) from
the pinocchio arm model (:class:`tipguard.physics.arm.ArmModel`) fed with what the plant's
sensors report (``Observation``; by default the plant's period-mean measurement, so the
accelerations and the ground-truth loads are both means over the 10 ms control period):

1. **Dynamic manoeuvre** (Petrović & Mattila 2022, Section VIII, Figs. 8-11): flat ground,
   the arm slewed π/4 towards the front-left wheel, the authors' joint excitation
   (docs/PHYSICS.md: lift = 20° + 10° sin t, tilt = θ_0 + 15° sin 2t, extension
   = 0.3 + 0.2 sin t m) tracked through the plant's velocity servos (command = derivative
   of the reference + a P correction), while the chassis drives, steers left/right and
   brakes (:class:`ManoeuvreConfig`); with the default 150 kg payload the rear-right
   wheel goes down to ≈ 18 % of its share. Errors (analytic − plant, per wheel) are taken
   over the samples where all four tyres touch the ground — the formula's domain. A
   second, heavier run (the *lift run*, 350 kg) goes on until RR actually lifts, as in
   the paper's Fig. 10. Our serial arm's tool would be 0.1 m below the ground at the
   authors' tilt mean −70°, so θ_0 = −15°; amplitudes and frequencies are theirs.
   The errors are also given with MuJoCo's own mount wrench in place of pinocchio's
   (arm-model error vs load-formula error) and with :func:`out_of_plane_correction`
   (the chassis roll/pitch/heave terms the planar formula leaves out).
2. **Static**: several arm poses and payloads at rest, level and on slopes; error as % of
   the static wheel share (total weight / 4).
3. **Tilt table** (the ISO 22915 idea): gravity is rotated slowly about the table's x axis
   (the ground stays level in MuJoCo's world; the chassis attitude w.r.t. gravity is
   R_x(α) ^W R_BC, eq. 8 with Φ = α), for several arm poses and headings. The analytic
   first-lift-off angle (the root of the lightest analytic load along the ramp, from the
   measured — sprung — chassis attitude) is compared with the plant's (first lasting
   tyre contact loss). The rigid prediction (model only, ground-plane attitude) is
   reported too. At each first single-wheel lift-off (lift run and tilt table) we record
   whether ITOM (Ding et al., :mod:`tipguard.physics.moments`) still reads "stable" (< 0) and
   whether TOF of that wheel had reached its margin (the Fig. 10-11 claim).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.control.base import ControllerConfig
from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command
from tipguard.physics.loads import WHEEL_NAMES, wheel_loads
from tipguard.physics.moments import tipover_moments
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.simulation.plant import Plant, PlantConfig

FloatArray = NDArray[np.float64]
#: per-wheel TOF margin used for "TOF detects the lift" [N] (if ControllerConfig is absent)
DEFAULT_TOF_MARGIN = 2500.0
#: payload of the lift run [kg]: the arm excitation alone lifts RR (150 kg: RR ≥ 1.5 kN)
LIFT_RUN_PAYLOAD = 350.0
#: a tyre contact loss shorter than this is a contact dropout, not a lift-off [s]
LIFT_PERSIST_S = 0.01
#: the same on the tilt table, where a real lift-off persists (the plant's contact
#: flickers for up to ~0.1 s below ~150 N before the tyre leaves for good) [s]
TILT_LIFT_PERSIST_S = 0.3


# ----------------------------------------------------------------------------- configs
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


# ----------------------------------------------------------------------------- helpers
def state_from_observation(obs: Any, rotation: FloatArray | None = None) -> Any:
    """ChassisState (eq. 8 angles, ξ, ξ̇) of an Observation; ``rotation`` overrides ^G R_BC."""
    rot = obs.rotation if rotation is None else rotation
    return ChassisState.from_rotation(rot, obs.twist, obs.twist_dot)


class _Models:
    """Machine, arm and load functions, built once."""

    def __init__(self) -> None:
        self.machine = machine_from_model()
        self.arm = load_arm()
        self.wheel_loads = wheel_loads
        self.tipover_moments = tipover_moments

    def evaluate(self, obs: Any, rotation: FloatArray | None = None,
                 wrench_override: FloatArray | None = None) -> tuple[FloatArray, float, FloatArray]:
        """(analytic loads [N] (4,), ITOM overall [N·m], arm wrench [N, N·m] (6,))."""
        state = state_from_observation(obs, rotation)
        if wrench_override is None:
            if rotation is not None:
                obs = dataclasses.replace(obs, rotation=rotation)
            wrench = self.arm.wrench_from_observation(obs)
        else:
            wrench = wrench_override
        loads = np.asarray(self.wheel_loads(self.machine, state, wrench).total, dtype=float)
        itom = float(self.tipover_moments(self.machine, state, wrench).itom_overall)
        return loads, itom, wrench

    def loads_only(self, obs: Any, wrench: FloatArray,
                   rotation: FloatArray | None = None) -> FloatArray:
        state = state_from_observation(obs, rotation)
        return np.asarray(self.wheel_loads(self.machine, state, wrench).total, dtype=float)


def out_of_plane_correction(machine: Any, obs: Any) -> FloatArray:
    """Equivalent arm wrench [N, N·m] (6,) that adds the chassis terms the planar formula
    drops (diagnostic only: it tells the formula's own error from the plant's).

    Eqs. 52-55 keep the chassis Euler moment and COM acceleration of planar motion only:
    E_p = (I_xz ψ̈ − I_yz ψ̇², I_yz ψ̈ + I_xz ψ̇², ·), a_p = (v̇_x − v_y ψ̇, v̇_y + v_x ψ̇, 0).
    With the full E = I ω̇ + ω × I ω and a = v̇ + ω × v, the right-hand sides of (59)-(61)
    change by Δb1 = ΔE_x − m_BC z_C Δa_y, Δb2 = ΔE_y + m_BC z_C Δa_x, Δb3 = m_BC Δa_z.
    Since b1 ∋ −y_CA f_z − m_x, b2 ∋ x_CA f_z − m_y and b3 ∋ −f_z, the same change is made
    by the wrench Δf_z = −Δb3, Δm_x = −Δb1 − y_CA Δf_z, Δm_y = x_CA Δf_z − Δb2.
    """
    inertia = np.asarray(machine.inertia, dtype=float)
    w = np.asarray(obs.angular_velocity, dtype=float)
    wd = np.asarray(obs.angular_acceleration, dtype=float)
    v = np.asarray(obs.linear_velocity, dtype=float)
    vd = np.asarray(obs.accel_body, dtype=float)
    e_full = inertia @ wd + np.cross(w, inertia @ w)
    r, rd = w[2], wd[2]
    e_planar = np.array([inertia[0, 2] * rd - inertia[1, 2] * r * r,
                         inertia[1, 2] * rd + inertia[0, 2] * r * r, 0.0])
    a_full = vd + np.cross(w, v)
    a_planar = np.array([vd[0] - v[1] * r, vd[1] + v[0] * r, 0.0])
    de, da = e_full - e_planar, a_full - a_planar
    m, zc = machine.m_bc, machine.z_c
    db1 = de[0] - m * zc * da[1]
    db2 = de[1] + m * zc * da[0]
    db3 = m * da[2]
    fz = -db3
    return np.array([0.0, 0.0, fz, -db1 - machine.y_ca * fz, machine.x_ca * fz - db2, 0.0])


def _measurement(kind: str) -> dict[str, str]:
    """``{"measurement": kind}`` if this PlantConfig has the field, else {}."""
    names = {f.name for f in dataclasses.fields(PlantConfig)}
    return {"measurement": kind} if "measurement" in names else {}


def _tof_margin() -> FloatArray:
    return np.asarray(ControllerConfig().tof_min, dtype=float)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class LiftEvent:
    """The first single-wheel lift-off seen in the plant.

    Attributes:
        source: "manoeuvre" or "tilt[i]".
        wheel: The wheel that lost contact first.
        time: Plant time of the first contact loss [s].
        itom: ITOM overall at that instant [N·m] (< 0 reads "stable").
        tof_at_lift: Analytic TOF of that wheel at that instant [N].
        tof_margin: Its margin TOF_min [N].
        tof_first_below_margin: Time the analytic TOF first went ≤ the margin [s]
            (NaN if never).
    """

    source: str
    wheel: str
    time: float
    itom: float
    tof_at_lift: float
    tof_margin: float
    tof_first_below_margin: float

    @property
    def itom_stable(self) -> bool:
        return self.itom < 0.0

    @property
    def tof_detects(self) -> bool:
        return bool(np.isfinite(self.tof_first_below_margin)
                    and self.tof_first_below_margin <= self.time + 1e-9)


@dataclass
class ManoeuvreResult:
    """Time series of the manoeuvre, one row per control step (t ≥ 0).

    Attributes:
        time [s] (n,); plant, analytic, analytic_mj_wrench, analytic_extended (with
        :func:`out_of_plane_correction`): loads [N] (n, 4), as ``PlantConfig.measurement``
        (period means by default: ``GroundTruth.wheel_loads`` and the observation's
        accelerations are both means over the control period);
        itom [N·m] (n,); in_contact (n, 4); wrench_arm, wrench_mj [N, N·m] (n, 6);
        twist (n, 3); other_contacts (n,); window: rows where all four tyres touch.
    """

    time: FloatArray
    plant: FloatArray
    analytic: FloatArray
    analytic_mj_wrench: FloatArray
    analytic_extended: FloatArray
    itom: FloatArray
    in_contact: NDArray[np.bool_]
    wrench_arm: FloatArray
    wrench_mj: FloatArray
    twist: FloatArray
    other_contacts: NDArray[np.int_]
    lift: LiftEvent | None = None

    @property
    def window(self) -> NDArray[np.bool_]:
        """Rows before the first lift-off (:func:`first_lift`) with all four tyres in
        contact (isolated contact dropouts of the plant are left out)."""
        ok = np.all(self.in_contact, axis=1)
        found = first_lift(self.time, self.in_contact)
        if found is not None:
            ok[found[0]:] = False
        return ok

    @property
    def dropouts(self) -> int:
        """Samples before the first lift-off where a tyre had no contact (dropouts)."""
        found = first_lift(self.time, self.in_contact)
        end = len(self.time) if found is None else found[0]
        return int(np.sum(~np.all(self.in_contact[:end], axis=1)))

    def errors(self, which: str = "arm") -> tuple[FloatArray, FloatArray]:
        """(max |error|, RMS error) per wheel [N] over :attr:`window`."""
        pred = {"arm": self.analytic, "mujoco": self.analytic_mj_wrench,
                "extended": self.analytic_extended}[which]
        err = (pred - self.plant)[self.window]
        if err.size == 0:
            return np.full(4, np.nan), np.full(4, np.nan)
        return np.max(np.abs(err), axis=0), np.sqrt(np.mean(err**2, axis=0))


@dataclass
class TiltResult:
    """One tilt-table run: table angle α [rad] per sample, loads, lift angles [rad]."""

    case: TiltCase
    alpha: FloatArray
    plant: FloatArray
    analytic: FloatArray
    plant_lift: float
    analytic_lift: float
    rigid_lift: float
    lift: LiftEvent | None

    @property
    def error_deg(self) -> float:
        return math.degrees(self.analytic_lift - self.plant_lift)

    @property
    def rigid_error_deg(self) -> float:
        return math.degrees(self.rigid_lift - self.plant_lift)


@dataclass
class StaticResult:
    """Static check: per case the plant and analytic loads [N] and the wheel share [N]."""

    cases: tuple[StaticCase, ...]
    plant: FloatArray
    analytic: FloatArray
    share: FloatArray

    @property
    def error_pct(self) -> FloatArray:
        """|analytic − plant| / share × 100, (n_cases, 4) [%]."""
        return np.abs(self.analytic - self.plant) / self.share[:, None] * 100.0


@dataclass
class ValidationReport:
    """Everything ``tipguard validate`` measured.

    Attributes:
        manoeuvre: The accuracy run (Section VIII manoeuvre, :class:`ManoeuvreConfig`).
        static: The static check.
        tilt: The tilt-table runs.
        config: The manoeuvre's configuration.
        quick: Whether the short version ran.
        lift_run: The same manoeuvre with a heavier payload (``LIFT_RUN_PAYLOAD``), run
            until RR lifts: the dynamic single-wheel lift-off of Figs. 10-11.
    """

    manoeuvre: ManoeuvreResult
    static: StaticResult
    tilt: list[TiltResult]
    config: ManoeuvreConfig
    quick: bool
    lift_run: ManoeuvreResult | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def lift_events(self) -> list[LiftEvent]:
        runs = [self.manoeuvre] + ([self.lift_run] if self.lift_run is not None else [])
        events = [r.lift for r in runs if r.lift is not None]
        return events + [t.lift for t in self.tilt if t.lift is not None]

    def summary(self) -> dict[str, Any]:
        """The ``--json`` content (required keys first, then extras)."""
        max_e, rms_e = self.manoeuvre.errors("arm")
        max_m, rms_m = self.manoeuvre.errors("mujoco")
        max_x, rms_x = self.manoeuvre.errors("extended")
        events = self.lift_events()
        tilt_err = [abs(t.error_deg) for t in self.tilt if np.isfinite(t.error_deg)]
        rigid_err = [abs(t.rigid_error_deg) for t in self.tilt
                     if np.isfinite(t.rigid_error_deg)]
        win = self.manoeuvre.window
        arm_err = np.abs(self.manoeuvre.wrench_arm - self.manoeuvre.wrench_mj)[win]
        out: dict[str, Any] = {
            "max_abs_error_n": dict(zip(WHEEL_NAMES, map(float, max_e), strict=True)),
            "rms_error_n": dict(zip(WHEEL_NAMES, map(float, rms_e), strict=True)),
            "static_error_pct": float(np.max(self.static.error_pct)),
            "tilt_lift_angle_error_deg": float(max(tilt_err)) if tilt_err else float("nan"),
            "itom_stable_at_single_lift": bool(events) and all(e.itom_stable for e in events),
            "tof_detects_single_lift": bool(events) and all(e.tof_detects for e in events),
            # extras
            "max_abs_error_mj_wrench_n": dict(zip(WHEEL_NAMES, map(float, max_m), strict=True)),
            "rms_error_mj_wrench_n": dict(zip(WHEEL_NAMES, map(float, rms_m), strict=True)),
            "max_abs_error_out_of_plane_n": dict(zip(WHEEL_NAMES, map(float, max_x), strict=True)),
            "rms_error_out_of_plane_n": dict(zip(WHEEL_NAMES, map(float, rms_x), strict=True)),
            "arm_wrench_vs_mujoco_max_abs": {
                "force_n": float(np.max(arm_err[:, :3])) if arm_err.size else float("nan"),
                "moment_nm": float(np.max(arm_err[:, 3:])) if arm_err.size else float("nan"),
            },
            "manoeuvre_duration_s": float(self.manoeuvre.time[-1]),
            "manoeuvre_window_s": float(self.manoeuvre.time[win][-1]) if np.any(win) else 0.0,
            "manoeuvre_min_plant_load_n": float(np.min(self.manoeuvre.plant[win])),
            "manoeuvre_other_contacts": int(np.max(self.manoeuvre.other_contacts)),
            "manoeuvre_contact_dropout_samples": self.manoeuvre.dropouts,
            "manoeuvre_samples": len(self.manoeuvre.time),
            "payload_mass_kg": self.config.payload_mass,
            "lift_run": None if self.lift_run is None else {
                "payload_mass_kg": LIFT_RUN_PAYLOAD,
                "max_abs_error_n": dict(zip(WHEEL_NAMES, map(float, self.lift_run.errors()[0]),
                                            strict=True)),
                "duration_s": float(self.lift_run.time[-1]),
            },
            "static_error_pct_per_case": [float(x) for x in np.max(self.static.error_pct, 1)],
            "tilt_lift_angle_error_rigid_deg": float(max(rigid_err)) if rigid_err else
            float("nan"),
            "tilt_cases": [
                {"heading_rad": t.case.heading, "arm_q": list(t.case.arm_q),
                 "payload_kg": t.case.payload_mass,
                 "plant_lift_deg": math.degrees(t.plant_lift),
                 "analytic_lift_deg": math.degrees(t.analytic_lift),
                 "rigid_lift_deg": math.degrees(t.rigid_lift),
                 "first_wheel": None if t.lift is None else t.lift.wheel}
                for t in self.tilt
            ],
            "lift_events": [
                {**dataclasses.asdict(e), "itom_stable": e.itom_stable,
                 "tof_detects": e.tof_detects,
                 "tof_warning_lead_s": e.time - e.tof_first_below_margin}
                for e in events
            ],
            "quick": self.quick,
        }
        out.update(self.extras)
        return out


# ----------------------------------------------------------------------------- runs
def first_lift(times: FloatArray, in_contact: NDArray[np.bool_],
               persist: float = LIFT_PERSIST_S) -> tuple[int, int] | None:
    """(sample, wheel) of the first contact loss that lasts ≥ ``persist`` [s] (or runs to
    the end of the record); shorter losses are contact dropouts, not lift-off."""
    times = np.asarray(times, dtype=float)
    best: tuple[int, int] | None = None
    for k in range(in_contact.shape[1]):
        lost = ~in_contact[:, k]
        i = 0
        n = lost.size
        while i < n:
            if not lost[i]:
                i += 1
                continue
            j = i
            while j + 1 < n and lost[j + 1]:
                j += 1
            if j == n - 1 or times[j + 1] - times[i] >= persist - 1e-12:
                if best is None or i < best[0]:
                    best = (i, k)
                break
            i = j + 1
    return best


def _lift_event(source: str, times: FloatArray, in_contact: NDArray[np.bool_],
                analytic: FloatArray, itom: FloatArray, margin: FloatArray,
                persist: float = LIFT_PERSIST_S) -> LiftEvent | None:
    found = first_lift(times, in_contact, persist)
    if found is None:
        return None
    i, k = found
    below = np.flatnonzero(analytic[: i + 1, k] <= margin[k])
    return LiftEvent(
        source=source, wheel=WHEEL_NAMES[k], time=float(times[i]), itom=float(itom[i]),
        tof_at_lift=float(analytic[i, k]), tof_margin=float(margin[k]),
        tof_first_below_margin=float(times[below[0]]) if below.size else float("nan"),
    )


def run_manoeuvre(config: ManoeuvreConfig | None = None, models: _Models | None = None,
                  progress: bool = False, stop_at_lift: bool = False,
                  source: str = "manoeuvre") -> ManoeuvreResult:
    """Run the Section VIII manoeuvre on scene "flat" (see module docstring).

    ``stop_at_lift``: end the run 0.1 s after the first lift-off (:func:`first_lift`).
    """
    cfg = config if config is not None else ManoeuvreConfig()
    models = models if models is not None else _Models()
    q0, _ = cfg.reference(0.0)
    plant = Plant(PlantConfig(
        scene="flat", payload_mass=cfg.payload_mass, arm_q0=tuple(float(x) for x in q0),
        arm_speed_limit=cfg.arm_speed_limit, arm_accel_limit=cfg.arm_accel_limit,
        settle_time=1.0, control_dt=cfg.control_dt, **_measurement(cfg.measurement),
    ))
    rows: dict[str, list[Any]] = {k: [] for k in (
        "time", "plant", "analytic", "analytic_mj", "analytic_ext", "itom", "in_contact",
        "w_arm", "w_mj", "twist", "other")}
    try:
        obs = plant.reset()
        dt = plant.config.control_dt
        n = round(cfg.duration / dt)
        for i in range(n + 1):
            gt = plant.ground_truth()
            loads, itom, wrench = models.evaluate(obs)
            rows["time"].append(obs.time)
            rows["plant"].append(gt.wheel_loads.copy())
            rows["analytic"].append(loads)
            rows["analytic_mj"].append(models.loads_only(obs, gt.wrench_arm_on_chassis))
            rows["analytic_ext"].append(models.loads_only(
                obs, wrench + out_of_plane_correction(models.machine, obs)))
            rows["itom"].append(itom)
            rows["in_contact"].append(gt.in_contact.copy())
            rows["w_arm"].append(wrench)
            rows["w_mj"].append(gt.wrench_arm_on_chassis.copy())
            rows["twist"].append(obs.twist)
            rows["other"].append(gt.other_contacts)
            if i == n:
                break
            if stop_at_lift and i % 5 == 0:
                found = first_lift(np.asarray(rows["time"]), np.asarray(rows["in_contact"]))
                if found is not None and obs.time > rows["time"][found[0]] + 0.1:
                    break
            t_next = obs.time + dt
            q_ref, qd_ref = cfg.reference(t_next)
            arm_qd = qd_ref + cfg.correction_gain(t_next) * (q_ref - obs.arm_q)
            obs = plant.step(Command(cfg.twist(obs.time), arm_qd))
            if progress and i % 200 == 0:
                print(f"  manoeuvre t = {obs.time:5.2f} s", flush=True)
    finally:
        plant.close()
    arr = {k: np.asarray(v) for k, v in rows.items()}
    result = ManoeuvreResult(
        time=arr["time"], plant=arr["plant"], analytic=arr["analytic"],
        analytic_mj_wrench=arr["analytic_mj"], analytic_extended=arr["analytic_ext"],
        itom=arr["itom"],
        in_contact=arr["in_contact"].astype(bool), wrench_arm=arr["w_arm"],
        wrench_mj=arr["w_mj"], twist=arr["twist"], other_contacts=arr["other"].astype(int),
    )
    result.lift = _lift_event(source, result.time, result.in_contact, result.analytic,
                              result.itom, _tof_margin())
    return result


def run_static(cases: tuple[StaticCase, ...] = DEFAULT_STATIC, models: _Models | None = None,
               settle_time: float = 2.0) -> StaticResult:
    """Analytic vs plant loads at rest for each case (after ``settle_time`` [s])."""
    models = models if models is not None else _Models()
    plant_rows, analytic_rows, shares = [], [], []
    for case in cases:
        plant = Plant(PlantConfig(
            scene="flat", payload_mass=case.payload_mass, arm_q0=case.arm_q,
            slope_phi=case.slope_phi, slope_theta=case.slope_theta, heading=case.heading,
            settle_time=settle_time,
        ))
        try:
            obs = plant.reset()
            gt = plant.ground_truth()
        finally:
            plant.close()
        loads, _, _ = models.evaluate(obs)
        plant_rows.append(gt.wheel_loads.copy())
        analytic_rows.append(loads)
        mass = models.machine.m_bc + 4 * models.machine.m_w + models.arm.total_mass
        shares.append(mass * models.machine.g / 4.0)
    return StaticResult(cases, np.array(plant_rows), np.array(analytic_rows), np.array(shares))


def rigid_lift_angle(models: _Models, case: TiltCase, alpha_max: float = 0.8) -> float:
    """First-lift-off table angle of the rigid model [rad]: the root in α of the lightest
    analytic load with ^G R_BC = R_x(α) R_z(ψ) (eq. 8, Φ = α, Θ = 0) at rest (bisection).
    NaN if no wheel unloads below ``alpha_max``."""
    arm = models.arm
    arm.set_payload(case.payload_mass)
    z3, z4 = np.zeros(3), np.zeros(4)

    def lightest(alpha: float) -> float:
        rot = np.asarray(rotation_ground_from_chassis(alpha, 0.0, case.heading))
        wrench = arm.wrench_on_chassis(np.asarray(case.arm_q), z4, z4, rot, z3, z3, z3, z3)
        state = ChassisState(phi=alpha, theta=0.0, psi=case.heading)
        return float(np.min(models.wheel_loads(models.machine, state, wrench).total))

    lo, hi = 0.0, alpha_max
    if lightest(lo) <= 0.0:
        return 0.0
    if lightest(hi) > 0.0:
        return float("nan")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lightest(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def _crossing(alpha: FloatArray, values: FloatArray) -> float:
    """First α where ``values`` reaches ≤ 0 (linear interpolation), NaN if never."""
    below = np.flatnonzero(values <= 0.0)
    if below.size == 0:
        return float("nan")
    i = int(below[0])
    if i == 0:
        return float(alpha[0])
    a0, a1, v0, v1 = alpha[i - 1], alpha[i], values[i - 1], values[i]
    return float(a0 + (a1 - a0) * v0 / (v0 - v1)) if v0 != v1 else float(a1)


def run_tilt(case: TiltCase, models: _Models | None = None, rate_deg_s: float = 1.0,
             lead_deg: float | None = None, overshoot_deg: float = 1.0, source: str = "tilt",
             ) -> TiltResult:
    """Tilt-table run: start at α = 0 (or ``lead_deg`` below the rigid prediction, settled
    there), ramp α at ``rate_deg_s`` until the plant has lost a contact for good
    (:data:`TILT_LIFT_PERSIST_S`) + ``overshoot_deg``.

    The gravity of the plant's model is rotated: g_W = −g R_x(−α) e_z; the chassis attitude
    w.r.t. gravity is R_x(α) ^W R_BC; loads are normal to the (level) ground.
    """
    models = models if models is not None else _Models()
    margin = _tof_margin()
    rigid = rigid_lift_angle(models, case)
    limit = math.radians(35.0)
    start = 0.0
    if lead_deg is not None and np.isfinite(rigid):
        start = max(0.0, rigid - math.radians(lead_deg))
    plant = Plant(PlantConfig(scene="flat", payload_mass=case.payload_mass,
                              arm_q0=case.arm_q, heading=case.heading, settle_time=1.5))
    g = float(np.linalg.norm(plant.model.opt.gravity))

    def set_alpha(alpha: float) -> None:
        tilt = rotation_ground_from_chassis(-alpha, 0.0, 0.0)
        plant.model.opt.gravity[:] = -g * (tilt @ np.array([0.0, 0.0, 1.0]))

    alphas, plant_loads, analytic, itoms, contact, times = [], [], [], [], [], []
    try:
        set_alpha(start)
        obs = plant.reset()
        dt = plant.config.control_dt
        rate = math.radians(rate_deg_s)
        alpha, lifted_at = start, None
        stop = Command.stop(plant.n_arm)
        while alpha < limit:
            gt = plant.ground_truth()
            rot = rotation_ground_from_chassis(alpha, 0.0, 0.0) @ obs.rotation
            loads, itom, _ = models.evaluate(obs, rotation=rot)
            alphas.append(alpha)
            plant_loads.append(gt.wheel_loads.copy())
            analytic.append(loads)
            itoms.append(itom)
            contact.append(gt.in_contact.copy())
            times.append(obs.time)
            if lifted_at is None and first_lift(np.asarray(times), np.asarray(contact),
                                                TILT_LIFT_PERSIST_S):
                lifted_at = alpha
            if lifted_at is not None and alpha > lifted_at + math.radians(overshoot_deg):
                break
            alpha += rate * dt
            set_alpha(alpha)
            obs = plant.step(stop)
    finally:
        plant.close()
    a = np.asarray(alphas)
    pl, an = np.asarray(plant_loads), np.asarray(analytic)
    cont = np.asarray(contact, dtype=bool)
    found = first_lift(np.asarray(times), cont, TILT_LIFT_PERSIST_S)
    plant_lift = float(a[found[0]]) if found is not None else float("nan")
    lift = _lift_event(source, np.asarray(times), cont, an, np.asarray(itoms), margin,
                       TILT_LIFT_PERSIST_S)
    return TiltResult(case=case, alpha=a, plant=pl, analytic=an, plant_lift=plant_lift,
                      analytic_lift=_crossing(a, np.min(an, axis=1)), rigid_lift=rigid,
                      lift=lift)


def validate(quick: bool = False, duration: float | None = None,
             progress: bool = False) -> ValidationReport:
    """All three checks.

    Full: 12 s manoeuvre, 5 static and 5 tilt cases (tilt from 0° at 1°/s).
    ``quick`` (CI): 10 s manoeuvre, 2 static and 2 tilt cases (tilt from 20° below the
    rigid prediction at 2°/s). Both run the lift run (stopped at the RR lift-off).
    """
    models = _Models()
    dur = duration if duration is not None else (10.0 if quick else 12.0)
    cfg = ManoeuvreConfig(duration=dur)
    if progress:
        print(f"manoeuvre ({dur:.1f} s)", flush=True)
    man = run_manoeuvre(cfg, models, progress=progress)
    if progress:
        print(f"lift run (payload {LIFT_RUN_PAYLOAD:.0f} kg, until RR lifts)", flush=True)
    lift_run = run_manoeuvre(dataclasses.replace(cfg, payload_mass=LIFT_RUN_PAYLOAD), models,
                             stop_at_lift=True, source="lift_run")
    static_cases = DEFAULT_STATIC[1:4:2] if quick else DEFAULT_STATIC
    if progress:
        print(f"static ({len(static_cases)} cases)", flush=True)
    static = run_static(static_cases, models, settle_time=1.5 if quick else 2.0)
    tilt_cases = DEFAULT_TILT[:2] if quick else DEFAULT_TILT
    tilts = []
    for i, case in enumerate(tilt_cases):
        if progress:
            print(f"tilt table case {i + 1}/{len(tilt_cases)}", flush=True)
        tilts.append(run_tilt(case, models, rate_deg_s=2.0 if quick else 1.0,
                              lead_deg=20.0 if quick else None, source=f"tilt[{i}]"))
    return ValidationReport(manoeuvre=man, static=static, tilt=tilts, config=cfg, quick=quick,
                            lift_run=lift_run)


# ----------------------------------------------------------------------------- output
def format_table(report: ValidationReport) -> str:
    """Plain-text table of the figures (what ``tipguard validate`` prints)."""
    s = report.summary()
    lines = [
        f"Dynamic manoeuvre (flat, payload {s['payload_mass_kg']:.0f} kg, "
        f"{s['manoeuvre_duration_s']:.1f} s, all tyres in contact for "
        f"{s['manoeuvre_window_s']:.2f} s)",
        "  wheel   max|err| [N]   RMS [N]   | with MuJoCo's mount wrench: max [N]   RMS [N]",
    ]
    for w in WHEEL_NAMES:
        lines.append(
            f"  {w:5s} {s['max_abs_error_n'][w]:12.1f} {s['rms_error_n'][w]:10.1f}   |"
            f"{s['max_abs_error_mj_wrench_n'][w]:36.1f} {s['rms_error_mj_wrench_n'][w]:9.1f}")
    aw = s["arm_wrench_vs_mujoco_max_abs"]
    lines.append(f"  arm wrench vs MuJoCo cfrc_int: max |Δf| {aw['force_n']:.3g} N, "
                 f"max |Δm| {aw['moment_nm']:.3g} N·m")
    lines.append(f"  lightest plant load in the window: {s['manoeuvre_min_plant_load_n']:.0f} N")
    lines.append(f"Static: max error {s['static_error_pct']:.3f} % of the wheel share "
                 f"(per case: {', '.join(f'{x:.3f}' for x in s['static_error_pct_per_case'])})")
    lines.append("Tilt table: first lift-off angle [deg]  plant / analytic / rigid model")
    for t in s["tilt_cases"]:
        lines.append(f"  heading {math.degrees(t['heading_rad']):7.1f}°  payload "
                     f"{t['payload_kg']:5.0f} kg  {t['plant_lift_deg']:7.2f} / "
                     f"{t['analytic_lift_deg']:7.2f} / {t['rigid_lift_deg']:7.2f}  "
                     f"first wheel {t['first_wheel']}")
    lines.append(f"  max |analytic − plant| = {s['tilt_lift_angle_error_deg']:.3f}°, "
                 f"rigid model {s['tilt_lift_angle_error_rigid_deg']:.3f}°")
    for e in s["lift_events"]:
        lines.append(f"Single-wheel lift ({e['source']}): {e['wheel']} at t = {e['time']:.2f} s,"
                     f" ITOM = {e['itom']:.0f} N·m ({'stable' if e['itom_stable'] else 'tip'}),"
                     f" TOF ≤ {e['tof_margin']:.0f} N from t = {e['tof_first_below_margin']:.2f}"
                     f" s ({'detected' if e['tof_detects'] else 'MISSED'})")
    lines.append(f"itom_stable_at_single_lift = {s['itom_stable_at_single_lift']}, "
                 f"tof_detects_single_lift = {s['tof_detects_single_lift']}")
    return "\n".join(lines)


