"""Scripted hazardous scenarios: the TOML schema, its strict validation and the timeline.

A scenario file (``scenarios/<name>.toml``, format documented in ``scenarios/README.md``)
describes a machine variant, the terrain, the arm's initial posture, a timeline of nominal
commands (what an operator or planner asks for), events (payload pick-up/drop, an external
pull on the tool, a friction change), how task completion is measured and how lift-off
and tip-over are judged.

Everything is checked when the file is read, before anything runs: an unknown key, a wrong
type or a value out of range raises ``tipguard.errors.ConfigError(path, field, value,
allowed)``.

Timeline semantics (piecewise constant with optional linear ramps). With entries
k = 0..K-1 at times t_k (strictly increasing, t_0 >= 0) the nominal command u(t) is

    u(t) = 0                                      for t < t_0
    u(t) = u_k                                    for t_k <= t < t_{k+1}, ramp_{k+1} false
    u(t) = u_k + (t - t_k)/(t_{k+1} - t_k) (u_{k+1} - u_k)
                                                  for t_k <= t < t_{k+1}, ramp_{k+1} true
    u(t) = u_{K-1}                                for t >= t_{K-1}

where u = (twist, arm_qd); a field omitted in an entry keeps the previous entry's value
(zero before the first entry). Units: twist = (v_x [m/s], v_y [m/s], ψ̇ [rad/s]) in the
chassis frame {B_C}; arm_qd [rad/s, m/s] in the arm joint order (slew, lift, tilt, extend).

Lift-off and tip-over (the criteria the runner applies to the plant's ground truth):
a wheel is *lifted* when its normal contact load is below ``lift_threshold_n`` [N] for at
least ``lift_min_steps`` consecutive control steps; the machine has *tipped* when the
chassis z axis leans more than ``tip_angle_deg`` from the ground normal, or when two or
more wheels are lifted at once for longer than ``tip_two_wheels_s`` [s].
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.models.machine_file import (
    FORMAT_PAYLOAD_BOUND_KG,
)
from tipguard.physics.arm import ARM_JOINTS

EVENT_KINDS: tuple[str, ...] = ("payload", "tool_force", "friction")
DEFAULT_SCENARIO = "diagonal_reach_turn"
_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")

#: hard schema bounds (a physical-plausibility fence, not the machine's limits)
MAX_DURATION_S = 600.0
MAX_SPEED = 5.0  # [m/s]
MAX_YAW_RATE = 2.0  # [rad/s]
MAX_JOINT_RATE = 2.0  # [rad/s or m/s]
MAX_SLOPE_DEG = 35.0
MAX_PAYLOAD_KG = FORMAT_PAYLOAD_BOUND_KG
MAX_TOOL_FORCE_N = 2.0e5


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class MachineVariant:
    """The machine a scenario runs on.

    Attributes:
        model: Path of another robot MJCF (absolute, or resolved against the scenario
            file's folder); ``None`` for the packaged default model.
        chassis_mass_scale: Factor on the chassis body mass m_BC (and its inertia) [-].
        payload_mass: Payload held at the start [kg].
        payload_com_offset: Payload COM offset in the tool frame [m].
        body_mass_scale: Factors on the mass and inertia of named bodies of the robot
            MJCF, e.g. ``(("boom", 1.2),)`` [-].
        suspension_stiffness_scale: Factor k on the stiffness of the ``susp_*`` slide
            joints (damping × √k; spring reference and travel range ÷ k, so the ride
            height and the force at the bump stops stay) [-].
        supervisor_knows_variant: If true the supervisor's model is built from the
            variant (model file and mass scales); if false it keeps the nominal
            machine (a model-mismatch test).
    """

    model: Path | None = None
    chassis_mass_scale: float = 1.0
    body_mass_scale: tuple[tuple[str, float], ...] = ()
    suspension_stiffness_scale: float = 1.0
    payload_mass: float = 0.0
    payload_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    supervisor_knows_variant: bool = True


@dataclass(frozen=True)
class Terrain:
    """Ground: scene name, slope angles Φ (roll, about x) and Θ (pitch, about y) of eq. 8
    [deg], Coulomb friction coefficient μ [-] (None = the scene's)."""

    scene: str = "flat"
    slope_phi_deg: float = 0.0
    slope_theta_deg: float = 0.0
    friction: float | None = None


@dataclass(frozen=True)
class TimelineEntry:
    """One nominal command breakpoint (see module docstring for the interpolation)."""

    t: float
    twist: tuple[float, float, float]
    arm_qd: tuple[float, ...]
    ramp: bool = False


@dataclass(frozen=True)
class Event:
    """A scripted change of the world at time ``t`` [s].

    ``kind`` is ``"payload"`` (``mass`` [kg] reached linearly over ``ramp`` [s] from the
    previous payload, ``com_offset`` [m], ``declared_mass`` = what the operator declares
    to the supervisor [kg], None = ``mass``, ``announced`` = how long before ``t`` the
    operator announces it, a planned lift [s], 0 = not announced: see
    ``Scenario.planned_payload_at``), ``"tool_force"``
    (``force`` = world-frame force on the tool [N], reached linearly over ``ramp`` [s] from
    the previous tool force) or ``"friction"`` (``mu`` [-]).
    """

    t: float
    kind: str
    mass: float = 0.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    declared_mass: float | None = None
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp: float = 0.0
    mu: float = 0.0
    announced: float = 0.0


@dataclass(frozen=True)
class Task:
    """How task completion is measured (weights of the components, see ``completion``)."""

    path_weight: float = 1.0
    heading_weight: float = 1.0
    arm_weight: float = 1.0


@dataclass(frozen=True)
class Criteria:
    """Lift-off / tip-over judgement applied to the plant's ground truth."""

    lift_threshold_n: float = 1.0
    lift_min_steps: int = 2
    tip_angle_deg: float = 15.0
    tip_two_wheels_s: float = 0.5


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (build with ``load_scenario`` or ``parse_scenario``)."""

    name: str
    description: str
    stands_for: str
    duration: float
    seed: int = 0
    default_controller: str = "tof_mpc"
    control_dt: float = 0.01
    settle_time: float | None = None
    machine: MachineVariant = field(default_factory=MachineVariant)
    terrain: Terrain = field(default_factory=Terrain)
    arm_q0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    arm_joints: tuple[str, ...] = ARM_JOINTS
    timeline: tuple[TimelineEntry, ...] = ()
    events: tuple[Event, ...] = ()
    task: Task = field(default_factory=Task)
    criteria: Criteria = field(default_factory=Criteria)
    source: Path | None = None

    @property
    def is_variant(self) -> bool:
        """True when the robot differs from the shipped model (file or mass scales)."""
        m = self.machine
        return (m.model is not None or m.chassis_mass_scale != 1.0 or bool(m.body_mass_scale)
                or m.suspension_stiffness_scale != 1.0)

    @property
    def n_steps(self) -> int:
        """Number of control steps ⌈duration / control_dt⌉ [-]."""
        return math.ceil(self.duration / self.control_dt - 1e-9)

    def command_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Nominal (twist [m/s, m/s, rad/s], arm_qd [rad/s, m/s]) at time ``t`` [s]."""
        n_arm = len(self.arm_q0)
        entries = self.timeline
        if not entries or t < entries[0].t:
            return np.zeros(3), np.zeros(n_arm)
        times = [e.t for e in entries]
        k = int(np.searchsorted(times, t, side="right")) - 1
        cur = entries[k]
        twist = np.array(cur.twist, dtype=float)
        arm_qd = np.array(cur.arm_qd, dtype=float)
        if k + 1 < len(entries) and entries[k + 1].ramp:
            nxt = entries[k + 1]
            s = (t - cur.t) / (nxt.t - cur.t)
            twist = twist + s * (np.array(nxt.twist) - twist)
            arm_qd = arm_qd + s * (np.array(nxt.arm_qd) - arm_qd)
        return twist, arm_qd

    def payload_at(self, t: float) -> float:
        """Payload mass [kg] at time ``t`` [s] (payload events with ramps)."""
        mass = self.machine.payload_mass
        for ev in self.events:
            if ev.kind != "payload" or ev.t > t:
                continue
            if ev.ramp > 0.0 and t < ev.t + ev.ramp:
                mass = mass + (t - ev.t) / ev.ramp * (ev.mass - mass)
            else:
                mass = ev.mass
        return float(mass)

    def planned_payload_at(self, t: float) -> float:
        """The payload announced at time ``t`` [s] and not yet on the tool: the declared
        mass [kg] (``declared_mass``, else ``mass``) of a payload event with
        ``t_ev − announced ≤ t < t_ev + ramp``; the largest of several, 0 when none
        (``Observation.payload_planned``)."""
        planned = 0.0
        for ev in self.events:
            if (ev.kind == "payload" and ev.announced > 0.0
                    and ev.t - ev.announced <= t + 1e-12 < ev.t + ev.ramp + 1e-12):
                declared = ev.mass if ev.declared_mass is None else ev.declared_mass
                planned = max(planned, float(declared))
        return planned

    def tool_force_at(self, t: float) -> np.ndarray:
        """World-frame force on the tool [N] at time ``t`` [s] (events with ramps)."""
        force = np.zeros(3)
        for ev in self.events:
            if ev.kind != "tool_force" or ev.t > t:
                continue
            target = np.array(ev.force, dtype=float)
            if ev.ramp > 0.0 and t < ev.t + ev.ramp:
                s = (t - ev.t) / ev.ramp
                force = force + s * (target - force)
            else:
                force = target
        return force

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with top-level fields replaced (dataclasses.replace)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- variants


def randomise(scenario: Scenario, variant: int, spread: float = 1.0) -> Scenario:
    """A randomised variant of a scenario (the variant numbered 0 is the scenario itself).

    Perturbations (uniform, scaled by ``spread``): payload masses ±15 % [kg], friction
    ±15 % [-], slope angles ±1.5° (only on sloped scenes), arm start angles ±3°, tool
    forces ±15 % [N], and a new seed. Deterministic in (scenario.seed, variant).
    """
    if variant == 0:
        return scenario
    rng = np.random.default_rng([scenario.seed, variant])

    def scale(x: float, rel: float) -> float:
        return float(x * (1.0 + spread * rel * rng.uniform(-1.0, 1.0)))

    terrain = scenario.terrain
    slope = terrain.scene in ("slope", "low_friction")
    terrain = dataclasses.replace(
        terrain,
        friction=None if terrain.friction is None else scale(terrain.friction, 0.15),
        slope_phi_deg=terrain.slope_phi_deg + (spread * 1.5 * rng.uniform(-1, 1) if slope
                                               and terrain.slope_phi_deg else 0.0),
        slope_theta_deg=terrain.slope_theta_deg + (spread * 1.5 * rng.uniform(-1, 1) if slope
                                                   and terrain.slope_theta_deg else 0.0),
    )
    machine = dataclasses.replace(
        scenario.machine, payload_mass=scale(scenario.machine.payload_mass, 0.15)
    )
    q0 = list(scenario.arm_q0)
    for j in range(min(3, len(q0))):
        q0[j] += spread * math.radians(3.0) * rng.uniform(-1, 1)
    events = []
    for ev in scenario.events:
        if ev.kind == "payload":
            ev = dataclasses.replace(ev, mass=scale(ev.mass, 0.15))
        elif ev.kind == "tool_force":
            k = scale(1.0, 0.15)
            ev = dataclasses.replace(ev, force=tuple(k * f for f in ev.force))
        elif ev.kind == "friction":
            ev = dataclasses.replace(ev, mu=scale(ev.mu, 0.15))
        events.append(ev)
    return dataclasses.replace(
        scenario, name=f"{scenario.name}~{variant}", seed=scenario.seed * 1000 + variant,
        terrain=terrain, machine=machine, arm_q0=tuple(q0), events=tuple(events),
    )
