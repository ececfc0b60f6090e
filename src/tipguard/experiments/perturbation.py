"""Model mismatch, sensing/actuation imperfections and faults, injected into the loop.

A reliability campaign (``tipguard.experiments.campaign``) runs the hazardous scenarios on machines
that are not what the supervisor believes. One drawn variant is a :class:`Perturbation`;
the declared distribution it is drawn from is :class:`PerturbationRanges` (documented in
docs/CAMPAIGN.md). A perturbation acts on two sides of the loop:

Truth side (the MuJoCo plant; the supervisor keeps its nominal model):

- payload: the scripted payload m is the truth and the operator declares
  m_decl = m / (1 + e_m) (so m = m_decl (1 + e_m)); actual COM c = c_script + e_c in the
  payload body frame [kg, m]; ``Observation.payload_mass`` = m_decl;
- chassis: mass m_BC × s_m (inertia × s_m) and COM height z_C × s_z, realised as a robot
  MJCF whose chassis ``<inertial pos>`` is raised by (s_z − 1) z_C [m] (the chassis body
  frame, which the IMU and the supervisor use, stays where it was);
- terrain: an extra slope of α [deg] falling towards the direction β [rad] of the
  scenario's ground frame, composed with the scenario's own slope; friction μ [-].

Sensing / actuation side (:class:`PerturbedPlant`, a wrapper of
``tipguard.simulation.plant.Plant``):

- attitude: (Φ̃, Θ̃) = (Φ + b_Φ + n_Φ, Θ + b_Θ + n_Θ), n ~ N(0, σ²) per sample, the
  observed rotation rebuilt with eq. 8, ^G R̃_BC = R_y(Θ̃) R_x(Φ̃) R_z(Ψ);
- strut force sensors (``Observation.strut_force``, the input of
  ``tipguard.supervision.load_feedback``): F̃_i = F_i + b_i + n_i, b_i drawn once, n_i ~ N(0, σ_F²)
  per sample (a separate noise stream, so the attitude noise is unchanged);
- actuation: a delay line of d control periods followed by a first-order lag of time
  constant τ [s], discretised exactly for a piecewise-constant input::

      u_d,k = u_{k−d}                      (u_{j<0} = the stop command)
      y_k   = y_{k−1} + α (u_d,k − y_{k−1}),   α = 1 − exp(−Δt/τ)   (α = 1 for τ = 0)

  applied to the twist ξ and the arm joint velocities alike (hydraulic valves).

Everything is deterministic in ``Perturbation.seed``.

Faults (:class:`Fault`), injected by :class:`PerturbedPlant` (observation and wheel side)
or :func:`inject_solver_failure` (supervisor side). The behaviour each one gets from
``tipguard.supervision.supervisor.Supervisor`` was measured (tests/test_fault_injection.py asserts
it;
docs/CAMPAIGN.md lists it):

- ``"nan"`` / ``"inf"``: a non-finite value in an observation field -> level "fault",
  reason "observation not finite", controlled stop latched until ``reset()``;
- ``"stale"``: the whole observation repeated, time included -> "stale observation: time
  does not advance" on the first repeat, stop latched;
- ``"stuck"``: the sensor values frozen while the time stamp advances -> "stuck
  observation" once ``TrackingLimits.stuck_samples`` identical samples of a machine that
  reports motion have arrived (``tipguard.supervision.tracking``), stop latched; a machine at rest
  that repeats its values is not a fault;
- ``"spike"``: one huge finite value for one sample -> "implausible observation" (the
  supervisor's ``PlausibilityLimits``), stop latched; a time-stamp spike is caught one
  sample later as "does not advance";
- ``"solver"``: the QP of ``tof_mpc`` reports a failure -> the last plan, shifted and
  re-checked on the current state, stands in (level "limit") for up to
  ``fallback_cycles`` cycles, then "QP not solved", stop latched (at once with
  ``fallback_cycles = 0`` or when the old plan's loads fall below half of TOF_min);
  for controllers without a QP the controller raises -> "controller error", stop latched;
- ``"wheel"``: one wheel's drive and/or steering servo ignores its command and holds its
  joint still (valve stuck closed) -> the machine is dragged below its steady command and
  the command-tracking check (``tipguard.supervision.tracking``, eq. T1) reports "machine does not
  follow its command", stop latched (≈ 1.2 s after the fault at 1 m/s, measured).
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.control.base import angles_from_rotation
from tipguard.errors import ValidationError, check_vector
from tipguard.errors import check_real as _real
from tipguard.experiments.faults import (
    FAULT_KINDS,
    OBSERVATION_FIELDS,
    Fault,
    disable_wheel_actuator,
    inject_solver_failure,
    with_value,
)
from tipguard.experiments.runner import plant_config_kwargs, variant_robot_xml
from tipguard.models.mjcf import default_model_path, scene_path
from tipguard.observation import Command, Observation
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.simulation.plant_config import PlantConfig
from tipguard.simulation.scenes import scene_with_robot

FloatArray = NDArray[np.float64]



# --------------------------------------------------------------------------- distribution
@dataclass(frozen=True)
class PerturbationRanges:
    """The declared distribution of a campaign. All draws independent.

    Attributes:
        payload_mass_rel: e_m ~ U(−r, r): actual payload = declared × (1 + e_m) [-].
        payload_com: each axis of e_c ~ U(−r, r) in the payload body frame [m].
        chassis_mass_rel: s_m ~ U(1 − r, 1 + r) on m_BC and the chassis inertia [-].
        com_height_rel: s_z ~ U(1 − r, 1 + r) on the chassis COM height z_C [-].
        attitude_bias_deg: b_Φ, b_Θ ~ U(−r, r) [deg].
        attitude_noise_deg: σ of the white roll/pitch noise, per sample [deg] (fixed).
        delay_periods_max: d ~ U{0, ..., r} control periods [-].
        lag_max_s: τ ~ U(0, r) of the first-order actuation lag [s].
        slope_max_deg: α ~ U(0, r) [deg], direction β ~ U(0, 2π) [rad].
        friction_min, friction_max: μ ~ U(min, max) [-].
        strut_bias_n: b_i ~ U(−r, r) per strut force sensor [N] (not in the issue's list:
            the sensor of ``tipguard.supervision.load_feedback``).
        strut_noise_n: σ of the white strut force noise, per sample [N] (fixed).
        hidden_mass_rel: e_h ~ U(−r, r) on the excess of the body mass factors a
            scenario hides from the supervisor (``supervisor_knows_variant = false``):
            s' = 1 + (s − 1)(1 + e_h) (``scripted_variant``) [-].
        friction_event_rel: s_f ~ U(1 − r, 1 + r) on the μ of every scripted friction
            change (the ice and the grip of a slide) [-].
    """

    payload_mass_rel: float = 0.30
    payload_com: float = 0.10
    chassis_mass_rel: float = 0.10
    com_height_rel: float = 0.10
    attitude_bias_deg: float = 2.0
    attitude_noise_deg: float = 0.5
    delay_periods_max: int = 2
    lag_max_s: float = 0.05
    slope_max_deg: float = 15.0
    friction_min: float = 0.3
    friction_max: float = 1.0
    strut_bias_n: float = 150.0
    strut_noise_n: float = 100.0
    hidden_mass_rel: float = 0.5
    friction_event_rel: float = 0.3

    def __post_init__(self) -> None:
        for name, hi, unit in (("strut_bias_n", 1e4, "N"), ("strut_noise_n", 1e4, "N"),
                               ("hidden_mass_rel", 1.0, "[-]"),
                               ("friction_event_rel", 0.9, "[-]"),
                               ("payload_mass_rel", 0.9, "[-]"), ("payload_com", 1.0, "m"),
                               ("chassis_mass_rel", 0.9, "[-]"), ("com_height_rel", 0.9, "[-]"),
                               ("attitude_bias_deg", 20.0, "deg"),
                               ("attitude_noise_deg", 10.0, "deg"), ("lag_max_s", 1.0, "s"),
                               ("slope_max_deg", 20.0, "deg")):
            _real(f"PerturbationRanges.{name}", getattr(self, name), 0.0, hi,
                  f"0 to {hi} {unit}")
        d = self.delay_periods_max
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= 20:
            raise ValidationError("PerturbationRanges.delay_periods_max", d, "an integer 0..20")
        lo = _real("PerturbationRanges.friction_min", self.friction_min, 0.01, 3.0,
                   "0.01 to 3")
        _real("PerturbationRanges.friction_max", self.friction_max, lo, 3.0,
              f"friction_min ({lo}) to 3")

    @classmethod
    def none(cls) -> PerturbationRanges:
        """A degenerate distribution: every draw is the nominal machine (μ = 1)."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)

    def describe(self) -> str:
        """One line per component, for ``--help`` and reports."""
        return (
            f"payload mass x (1 + U(-{self.payload_mass_rel:g}, {self.payload_mass_rel:g})); "
            f"payload COM + U(-{self.payload_com:g}, {self.payload_com:g}) m per axis; "
            f"chassis mass and COM height x U(1 -/+ {self.chassis_mass_rel:g}), "
            f"(1 -/+ {self.com_height_rel:g}); "
            f"IMU roll/pitch bias U(-{self.attitude_bias_deg:g}, {self.attitude_bias_deg:g}) "
            f"deg + {self.attitude_noise_deg:g} deg RMS noise; actuation delay "
            f"U{{0..{self.delay_periods_max}}} periods + first-order lag tau U(0, "
            f"{self.lag_max_s:g}) s; extra slope U(0, {self.slope_max_deg:g}) deg towards "
            f"U(0, 360) deg; friction U({self.friction_min:g}, {self.friction_max:g}); "
            f"strut force sensors bias U(-{self.strut_bias_n:g}, {self.strut_bias_n:g}) N + "
            f"{self.strut_noise_n:g} N RMS noise; hidden body mass excess x (1 + "
            f"U(-{self.hidden_mass_rel:g}, {self.hidden_mass_rel:g})); scripted friction "
            f"changes x U(1 -/+ {self.friction_event_rel:g})"
        )


@dataclass(frozen=True)
class Perturbation:
    """One drawn variant (see module docstring for how each field acts).

    Attributes:
        payload_mass_error: e_m, actual/declared − 1 [-].
        payload_com_error: e_c in the payload body frame [m] (3,).
        chassis_mass_scale: s_m [-].
        com_height_scale: s_z [-].
        roll_bias, pitch_bias: b_Φ, b_Θ [rad].
        attitude_noise: σ per sample [rad].
        delay_periods: d [control periods].
        lag_time_constant: τ [s].
        slope: extra slope α [rad]; slope_direction: β [rad] (0 = falls towards +x).
        friction: μ [-], or None to keep the scenario's.
        seed: seed of the sensor noise.
        strut_bias: bias of each strut force sensor FL, FR, RR, RL [N] (4,).
        strut_noise: σ of the strut force noise per sample [N].
        hidden_mass_error: e_h on the hidden body mass excess [-] (``scripted_variant``).
        friction_event_scale: s_f on the μ of the scripted friction changes [-].
    """

    payload_mass_error: float = 0.0
    payload_com_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    chassis_mass_scale: float = 1.0
    com_height_scale: float = 1.0
    roll_bias: float = 0.0
    pitch_bias: float = 0.0
    attitude_noise: float = 0.0
    delay_periods: int = 0
    lag_time_constant: float = 0.0
    slope: float = 0.0
    slope_direction: float = 0.0
    friction: float | None = None
    seed: int = 0
    strut_bias: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    strut_noise: float = 0.0
    hidden_mass_error: float = 0.0
    friction_event_scale: float = 1.0

    def __post_init__(self) -> None:
        _real("Perturbation.payload_mass_error", self.payload_mass_error, -0.99, 10.0,
              "> -1 [-]")
        object.__setattr__(self, "payload_com_error", check_vector(
            "Perturbation.payload_com_error", self.payload_com_error, 3, -1.0, 1.0,
            "3 finite values, |.| <= 1 m"))
        _real("Perturbation.chassis_mass_scale", self.chassis_mass_scale, 0.2, 5.0, "0.2 to 5")
        _real("Perturbation.com_height_scale", self.com_height_scale, 0.2, 3.0, "0.2 to 3")
        for name in ("roll_bias", "pitch_bias"):
            _real(f"Perturbation.{name}", getattr(self, name), -0.5, 0.5, "|.| <= 0.5 rad")
        _real("Perturbation.attitude_noise", self.attitude_noise, 0.0, 0.2, "0 to 0.2 rad")
        d = self.delay_periods
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= 50:
            raise ValidationError("Perturbation.delay_periods", d, "an integer 0..50")
        object.__setattr__(self, "delay_periods", int(d))
        _real("Perturbation.lag_time_constant", self.lag_time_constant, 0.0, 5.0, "0 to 5 s")
        _real("Perturbation.slope", self.slope, 0.0, 0.5, "0 to 0.5 rad")
        _real("Perturbation.slope_direction", self.slope_direction, -4 * math.pi,
              4 * math.pi, "|.| <= 4 pi rad")
        if self.friction is not None:
            _real("Perturbation.friction", self.friction, 1e-3, 3.0, "0.001 to 3")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValidationError("Perturbation.seed", self.seed, "an integer")
        object.__setattr__(self, "strut_bias", check_vector(
            "Perturbation.strut_bias", self.strut_bias, 4, -1e5, 1e5,
            "4 finite values, |.| <= 1e5 N"))
        _real("Perturbation.strut_noise", self.strut_noise, 0.0, 1e5, "0 to 1e5 N")
        _real("Perturbation.hidden_mass_error", self.hidden_mass_error, -1.0, 1.0,
              "-1 to 1 [-]")
        _real("Perturbation.friction_event_scale", self.friction_event_scale, 0.1, 1.9,
              "0.1 to 1.9 [-]")

    @property
    def is_nominal(self) -> bool:
        """True when nothing is perturbed (the friction is the scenario's)."""
        return self == Perturbation(seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dict (angles in degrees, suffix ``_deg``)."""
        return {
            "payload_mass_error": self.payload_mass_error,
            "payload_com_error_m": list(self.payload_com_error),
            "chassis_mass_scale": self.chassis_mass_scale,
            "com_height_scale": self.com_height_scale,
            "roll_bias_deg": math.degrees(self.roll_bias),
            "pitch_bias_deg": math.degrees(self.pitch_bias),
            "attitude_noise_deg": math.degrees(self.attitude_noise),
            "delay_periods": self.delay_periods,
            "lag_time_constant_s": self.lag_time_constant,
            "slope_deg": math.degrees(self.slope),
            "slope_direction_deg": math.degrees(self.slope_direction),
            "friction": self.friction,
            "seed": self.seed,
            "strut_bias_n": list(self.strut_bias),
            "strut_noise_n": self.strut_noise,
            "hidden_mass_error": self.hidden_mass_error,
            "friction_event_scale": self.friction_event_scale,
        }


def draw_perturbation(seed: int | np.random.SeedSequence | list[int],
                      ranges: PerturbationRanges | None = None) -> Perturbation:
    """Draw one :class:`Perturbation` from ``ranges`` (deterministic in ``seed``)."""
    r = ranges if ranges is not None else PerturbationRanges()
    rng = np.random.default_rng(seed)
    u = rng.uniform
    noise_seed = int(rng.integers(0, 2**31 - 1))
    drawn = Perturbation(
        payload_mass_error=float(u(-r.payload_mass_rel, r.payload_mass_rel)),
        payload_com_error=tuple(float(x) for x in u(-r.payload_com, r.payload_com, 3)),
        chassis_mass_scale=float(u(1.0 - r.chassis_mass_rel, 1.0 + r.chassis_mass_rel)),
        com_height_scale=float(u(1.0 - r.com_height_rel, 1.0 + r.com_height_rel)),
        roll_bias=math.radians(float(u(-r.attitude_bias_deg, r.attitude_bias_deg))),
        pitch_bias=math.radians(float(u(-r.attitude_bias_deg, r.attitude_bias_deg))),
        attitude_noise=math.radians(r.attitude_noise_deg),
        delay_periods=int(rng.integers(0, r.delay_periods_max + 1)),
        lag_time_constant=float(u(0.0, r.lag_max_s)),
        slope=math.radians(float(u(0.0, r.slope_max_deg))),
        slope_direction=float(u(0.0, 2.0 * math.pi)),
        friction=float(u(r.friction_min, r.friction_max)),
        seed=noise_seed,
    )
    # each group drawn after the earlier ones, so adding it left their draws unchanged
    drawn = dataclasses.replace(
        drawn, strut_bias=tuple(float(x) for x in u(-r.strut_bias_n, r.strut_bias_n, 4)),
        strut_noise=float(r.strut_noise_n))
    return dataclasses.replace(
        drawn, hidden_mass_error=float(u(-r.hidden_mass_rel, r.hidden_mass_rel)),
        friction_event_scale=float(u(1.0 - r.friction_event_rel, 1.0 + r.friction_event_rel)))


def scripted_variant(scenario: Any, perturbation: Perturbation) -> Any:
    """The scenario with its own scripted quantities drawn (the parameters of its hazard
    family), both sides of the loop alike:

    - a hidden machine variant (``supervisor_knows_variant = false``: a heavier boom than
      the model knows): each body mass factor s → 1 + (s − 1)(1 + e_h), so the excess
      the supervisor does not know varies (the supervisor keeps the shipped model);
    - every scripted friction change μ → min(2, s_f μ) (the ice and the grip of a slide).

    A scenario without either is returned unchanged.
    """
    m = scenario.machine
    machine = m
    if not m.supervisor_knows_variant and m.body_mass_scale:
        e = perturbation.hidden_mass_error
        machine = dataclasses.replace(m, body_mass_scale=tuple(
            (name, max(0.05, 1.0 + (k - 1.0) * (1.0 + e))) for name, k in m.body_mass_scale))
    events = tuple(dataclasses.replace(ev, mu=min(2.0, perturbation.friction_event_scale
                                                  * ev.mu))
                   if ev.kind == "friction" else ev for ev in scenario.events)
    if machine == m and events == scenario.events:
        return scenario
    return dataclasses.replace(scenario, machine=machine, events=events)


# --------------------------------------------------------------------------- geometry
def composed_slope(phi: float, theta: float, slope: float, direction: float
                   ) -> tuple[float, float]:
    """(Φ, Θ) [rad] of the scenario ground (Φ, Θ) tilted further by ``slope`` α [rad]
    falling towards ``direction`` β [rad] of that ground's frame.

    The extra tilt's normal in the scenario ground frame is
    n_e = (sin α cos β, sin α sin β, cos α) (β = 0: the front lowered, like Θ > 0); the
    total normal n = R_y(Θ) R_x(Φ) n_e, and eq. 8 with Ψ = 0 gives n = (sin Θ cos Φ,
    −sin Φ, cos Θ cos Φ), so Φ' = −asin n_y, Θ' = atan2(n_x, n_z).
    """
    n_e = np.array([math.sin(slope) * math.cos(direction),
                    math.sin(slope) * math.sin(direction), math.cos(slope)])
    n = rotation_ground_from_chassis(phi, theta, 0.0) @ n_e
    return -math.asin(max(-1.0, min(1.0, float(n[1])))), math.atan2(float(n[0]), float(n[2]))


# --------------------------------------------------------------------------- truth side
def _declared_robot_xml(scenario: Any) -> str:
    if scenario.is_variant:
        return variant_robot_xml(scenario)
    return Path(scenario.machine.model or default_model_path()).read_text(encoding="utf-8")


def actual_robot_xml(scenario: Any, perturbation: Perturbation, z_c: float) -> str:
    """The robot MJCF of the perturbed machine: the scenario's variant with the chassis
    mass (and inertia) × s_m and the chassis COM raised by (s_z − 1) z_C [m]."""
    m = scenario.machine
    scaled = dataclasses.replace(
        scenario, machine=dataclasses.replace(
            m, chassis_mass_scale=m.chassis_mass_scale * perturbation.chassis_mass_scale))
    root = ET.fromstring(variant_robot_xml(scaled))
    for body in root.iter("body"):
        if body.get("name") != "chassis":
            continue
        inertial = body.find("inertial")
        if inertial is None:
            raise ValidationError("robot chassis", "no <inertial>", "an explicit <inertial>")
        pos = [float(v) for v in (inertial.get("pos") or "0 0 0").split()]
        pos[2] += (perturbation.com_height_scale - 1.0) * z_c
        inertial.set("pos", " ".join(repr(v) for v in pos))
        break
    else:
        raise ValidationError("robot", "no body 'chassis'", "the tipguard machine")
    return ET.tostring(root, encoding="unicode")


def write_scene(scenario: Any, robot: Path, folder: Path, tag: str) -> Path:
    """A copy of the scenario's terrain scene whose ``<include>`` points at ``robot``."""
    return scene_with_robot(scene_path(scenario.terrain.scene), robot, folder,
                            f"scene_{tag}.xml")


def perturbed_plant_config(scenario: Any, perturbation: Perturbation, scene: str | Path
                           ) -> Any:
    """``PlantConfig`` of the perturbed truth: scene, composed slope, friction, the
    scripted payload with its COM + e_c (``actual_payload``)."""
    kwargs = plant_config_kwargs(scenario, str(scene))
    phi, theta = composed_slope(kwargs["slope_phi"], kwargs["slope_theta"],
                                perturbation.slope, perturbation.slope_direction)
    kwargs["slope_phi"], kwargs["slope_theta"] = phi, theta
    if perturbation.friction is not None:
        kwargs["friction"] = perturbation.friction
    mass, _declared, com = actual_payload(kwargs["payload_mass"], kwargs["payload_com"],
                                          perturbation)
    kwargs["payload_mass"], kwargs["payload_com"] = mass, com
    return PlantConfig(**kwargs)


def actual_payload(mass: float, com: Any, perturbation: Perturbation,
                   limit: float = math.inf
                   ) -> tuple[float, float, tuple[float, float, float]]:
    """(actual mass [kg], declared mass [kg], actual COM [m]) of a scripted payload.

    The truth is the scenario's payload (so the scripted hazard stays physically the
    same); the operator's declaration is off: m_decl = m / (1 + e_m), i.e. the actual
    mass is m_decl (1 + e_m) as the distribution states. The actual COM is the scripted
    one + e_c (the supervisor assumes the payload frame origin). A scripted 0 kg stays
    0 kg, declared 0 kg, COM unchanged (nothing in the tool, nothing mis-declared).
    The declaration is clipped to ``limit``, the largest the plant accepts [kg]
    (``Plant.payload_limit``: the machine's rating).
    """
    mass = float(mass)
    c = np.asarray(com, dtype=float).reshape(3)
    if mass > 0.0:
        c = c + np.asarray(perturbation.payload_com_error)
    declared = min(limit, mass / (1.0 + perturbation.payload_mass_error))
    return mass, declared, (float(c[0]), float(c[1]), float(c[2]))


# --------------------------------------------------------------------------- sensing side
class ActuationFilter:
    """Delay line of d periods + first-order lag τ on every command component (module
    docstring); the state starts at ``initial`` (default: the stop command)."""

    def __init__(self, delay_periods: int, lag_time_constant: float, control_dt: float,
                 initial: Command) -> None:
        self.delay = int(delay_periods)
        self.alpha = 1.0 if lag_time_constant <= 0.0 else \
            1.0 - math.exp(-control_dt / lag_time_constant)
        self._initial = initial
        self.reset(initial)

    def reset(self, initial: Command | None = None) -> None:
        init = initial if initial is not None else self._initial
        self._line: deque[Command] = deque([init] * self.delay)
        self._y = np.concatenate([init.twist, init.arm_qd]).astype(float)

    def __call__(self, command: Command) -> Command:
        self._line.append(command)
        delayed = self._line.popleft()
        u = np.concatenate([delayed.twist, delayed.arm_qd])
        self._y = u.astype(float) if self.alpha == 1.0 else self._y + self.alpha * (u - self._y)
        return Command(self._y[:3].copy(), self._y[3:].copy())


def biased_observation(obs: Observation, roll: float, pitch: float) -> Observation:
    """The observation with its attitude (Φ, Θ) shifted by (roll, pitch) [rad] (eq. 8:
    ^G R̃_BC = R_y(Θ + pitch) R_x(Φ + roll) R_z(Ψ)); the other fields unchanged."""
    phi, theta, psi = angles_from_rotation(obs.rotation)
    return dataclasses.replace(obs, rotation=rotation_ground_from_chassis(phi + roll, theta + pitch,
                                                                  psi))


class PerturbedPlant:
    """A ``tipguard.simulation.plant.Plant`` seen through imperfect sensors and actuators.

    ``reset``/``step``/``observation`` apply the perturbation's sensing and actuation side
    and the observation/wheel faults; ``reset`` and ``set_payload`` (the runner's payload
    events) apply the payload mismatch of ``actual_payload`` (the observation reports
    m_decl = m / (1 + e_m)). Everything else is the wrapped plant's.

    Args:
        plant: The plant (built from ``perturbed_plant_config``).
        perturbation: The variant.
        faults: Observation / wheel faults to inject.
    """

    def __init__(self, plant: Any, perturbation: Perturbation, *,
                 faults: tuple[Fault, ...] = ()) -> None:
        self.plant = plant
        self.perturbation = perturbation
        self.faults = tuple(faults)
        self.control_dt = float(plant.config.control_dt)
        self.actuation = ActuationFilter(perturbation.delay_periods,
                                         perturbation.lag_time_constant, self.control_dt,
                                         Command.stop(plant.n_arm))
        self._seed_noise(None)
        self._cache: tuple[float, Observation] | None = None
        self._frozen: Observation | None = None
        self._stale: Observation | None = None
        self.applied: Command | None = None
        self._wheel_done = False

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plant, name)

    # ------------------------------------------------------------------ loop
    def reset(self, seed: int | None = None) -> Observation:
        self.plant.reset(seed)
        self._seed_noise(seed)
        self.actuation.reset()
        self._cache = self._frozen = self._stale = None
        cfg = self.plant.config
        if cfg.payload_mass > 0.0 and self.perturbation.payload_mass_error != 0.0:
            self.plant.set_payload(cfg.payload_mass, cfg.payload_com,
                                   actual_payload(cfg.payload_mass, (0, 0, 0),
                                                  self.perturbation,
                                                  self.plant.payload_limit)[1])
        self._wheel_done = False
        self._apply_wheel_faults()
        return self.observation()

    def _seed_noise(self, seed: int | None) -> None:
        """The attitude and strut-force noise streams from ``seed`` (default the
        perturbation's own; the strut stream is separate, so the attitude noise does not
        depend on whether the struts are read)."""
        seed = self.perturbation.seed if seed is None else seed
        self._rng = np.random.default_rng(seed)
        self._strut_rng = np.random.default_rng([seed, 1])

    def step(self, command: Command) -> Observation:
        self.applied = self.actuation(command)
        self.plant.step(self.applied)
        self._apply_wheel_faults()
        return self.observation()

    def observation(self) -> Observation:
        raw = self.plant.observation()
        t = float(raw.time)
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1]
        obs = self._sense(raw)
        obs = self._inject(obs, t)
        self._cache = (t, obs)
        return obs

    def set_payload(self, mass: float, com_offset: Any = (0.0, 0.0, 0.0),
                    declared_mass: float | None = None) -> None:
        limit = self.plant.payload_limit
        actual, declared, com = actual_payload(mass, com_offset, self.perturbation, limit)
        if declared_mass is not None:  # a scripted mis-declaration on top
            declared = min(limit, float(declared_mass)
                           / (1.0 + self.perturbation.payload_mass_error))
        self.plant.set_payload(actual, com, declared)
        self._cache = None

    def set_planned_payload(self, mass: float) -> None:
        """Announce a scripted payload about to be picked up: the operator declares it
        with the same error as when it is gripped, m_decl = m / (1 + e_m)."""
        self.plant.set_planned_payload(actual_payload(mass, (0.0, 0.0, 0.0),
                                                      self.perturbation,
                                                      self.plant.payload_limit)[1])
        self._cache = None

    # ------------------------------------------------------------------ internals
    def _sense(self, obs: Observation) -> Observation:
        p = self.perturbation
        strut = np.asarray(obs.strut_force, dtype=float)
        if strut.size == 4 and (p.strut_noise > 0.0 or any(p.strut_bias)):
            noise = (self._strut_rng.normal(0.0, p.strut_noise, 4) if p.strut_noise > 0
                     else np.zeros(4))
            obs = dataclasses.replace(obs, strut_force=strut + np.asarray(p.strut_bias)
                                      + noise)
        if p.roll_bias == 0.0 and p.pitch_bias == 0.0 and p.attitude_noise == 0.0:
            return obs
        noise = self._rng.normal(0.0, p.attitude_noise, 2) if p.attitude_noise > 0 else \
            np.zeros(2)
        return biased_observation(obs, p.roll_bias + noise[0], p.pitch_bias + noise[1])

    def _inject(self, obs: Observation, t: float) -> Observation:
        """Apply the active observation faults; ``self._cache`` still holds the previous
        delivered sample (what a stale/stuck sensor repeats)."""
        last = self._cache[1] if self._cache is not None else obs
        for f in self.faults:
            active = f.active(t)
            if f.kind == "stale":
                self._stale = (self._stale or last) if active else None
            elif f.kind == "stuck":
                self._frozen = (self._frozen or last) if active else None
            if not active or f.kind in ("solver", "wheel"):
                continue
            if f.kind == "nan":
                obs = with_value(obs, f.field, f.index, lambda _x: math.nan)
            elif f.kind == "inf":
                obs = with_value(obs, f.field, f.index, lambda _x: math.inf)
            elif f.kind == "spike":
                obs = with_value(obs, f.field, f.index, lambda x, v=f.value: x + float(v))
            elif f.kind == "stale" and self._stale is not None:
                obs = self._stale
            elif f.kind == "stuck" and self._frozen is not None:
                obs = dataclasses.replace(self._frozen, time=obs.time)
        return obs

    def _apply_wheel_faults(self) -> None:
        if self._wheel_done:
            return
        t = float(self.plant.time)
        for f in self.faults:
            if f.kind == "wheel" and f.active(t):
                disable_wheel_actuator(self.plant, f.wheel, f.actuator)
                self._wheel_done = True


__all__ = [
    "FAULT_KINDS", "OBSERVATION_FIELDS", "ActuationFilter", "Fault", "Perturbation",
    "PerturbationRanges", "PerturbedPlant", "actual_payload", "actual_robot_xml",
    "biased_observation", "composed_slope", "disable_wheel_actuator", "draw_perturbation",
    "inject_solver_failure", "perturbed_plant_config", "scripted_variant", "write_scene",
]
