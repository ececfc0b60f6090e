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
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.errors import ConfigError
from tipguard.models.contract_model import arm_joint_kinds, contract_spec
from tipguard.models.machine_file import (
    FORMAT_PAYLOAD_BOUND_KG,
    MachineDescription,
    describe,
    models_dir,
    shipped_machines,
)
from tipguard.models.mjcf import SCENES, default_model_path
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


# --------------------------------------------------------------------------- validation


class _Reader:
    """Typed, range-checked access to one TOML table; every error names the file."""

    def __init__(self, path: Any, table: Mapping[str, Any], prefix: str) -> None:
        self.path = path
        self.table = table
        self.prefix = prefix
        self.used: set[str] = set()

    def _field(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, value: Any, allowed: str, detail: str = "") -> ConfigError:
        return ConfigError(self.path, self._field(key), value, allowed, detail)

    def has(self, key: str) -> bool:
        return key in self.table

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        unit: str = "",
        required: bool = False,
    ) -> float:
        self.used.add(key)
        if key not in self.table:
            if required or default is None:
                raise self.error(key, "<missing>", f"a number{_range_text(lo, hi, lo_open, unit)}")
            return float(default)
        value = self.table[key]
        return _check_number(self, key, value, lo, hi, lo_open, unit)

    def integer(self, key: str, default: int, *, lo: int, hi: int) -> int:
        self.used.add(key)
        if key not in self.table:
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.error(key, value, f"an integer in [{lo}, {hi}]")
        return int(value)

    def string(
        self, key: str, default: str | None = None, *, choices: Sequence[str] | None = None,
        pattern: re.Pattern[str] | None = None,
    ) -> str:
        self.used.add(key)
        allowed = (
            "one of " + ", ".join(repr(c) for c in choices) if choices else "a non-empty string"
        )
        if key not in self.table:
            if default is None:
                raise self.error(key, "<missing>", allowed)
            return default
        value = self.table[key]
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, value, allowed)
        if choices is not None and value not in choices:
            raise self.error(key, value, allowed)
        if pattern is not None and not pattern.match(value):
            raise self.error(key, value, "letters, digits, '_' or '-' only")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        self.used.add(key)
        if key not in self.table:
            return default
        value = self.table[key]
        if not isinstance(value, bool):
            raise self.error(key, value, "true or false")
        return value

    def vector(
        self, key: str, n: int, default: Sequence[float] | None, *, bound: float, unit: str = "",
    ) -> tuple[float, ...]:
        self.used.add(key)
        allowed = f"a list of {n} numbers, each in [{-bound:g}, {bound:g}]{unit}"
        if key not in self.table:
            if default is None:
                raise self.error(key, "<missing>", allowed)
            return tuple(float(v) for v in default)
        value = self.table[key]
        if not isinstance(value, list) or len(value) != n:
            raise self.error(key, value, allowed)
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.error(key, value, allowed)
            if abs(v) > bound:
                raise self.error(key, value, allowed)
            out.append(float(v))
        return tuple(out)

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            key = unknown[0]
            raise self.error(
                key, self.table[key], "one of the known keys: " + ", ".join(sorted(self.used))
                if self.used else "no keys here", "unknown key",
            )


def _range_text(lo: float | None, hi: float | None, lo_open: bool, unit: str) -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}{u}"
    if hi is not None:
        return f" <= {hi:g}{u}"
    return u


def _check_number(
    reader: _Reader, key: str, value: Any, lo: float | None, hi: float | None, lo_open: bool,
    unit: str,
) -> float:
    allowed = "a number" + _range_text(lo, hi, lo_open, unit)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise reader.error(key, value, allowed)
    v = float(value)
    if lo is not None and (v < lo or (lo_open and v <= lo)):
        raise reader.error(key, value, allowed)
    if hi is not None and v > hi:
        raise reader.error(key, value, allowed)
    return v


def _table(path: Any, doc: Mapping[str, Any], key: str, required: bool = False) -> dict:
    if key not in doc:
        if required:
            raise ConfigError(path, f"[{key}]", "<missing>", "a table")
        return {}
    value = doc[key]
    if not isinstance(value, dict):
        raise ConfigError(path, key, value, "a table [" + key + "]")
    return value


def _array_of_tables(path: Any, doc: Mapping[str, Any], key: str) -> list[dict]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ConfigError(path, key, value, f"an array of tables [[{key}]]")
    return value


_TOP_KEYS = ("scenario", "machine", "terrain", "arm", "timeline", "events", "task", "criteria")


def robot_body_names(model: Path | None) -> list[str]:
    """Names of the ``<body>`` elements of a robot MJCF (None = the shipped model)."""
    if model is None:
        model = default_model_path()
    try:
        root = ET.parse(model).getroot()
    except (OSError, ET.ParseError):
        return []
    return [b.get("name", "") for b in root.iter("body") if b.get("name")]


#: bodies a robot MJCF must have (docs/CONVENTIONS.md, Model files)
REQUIRED_BODIES: tuple[str, ...] = (
    "chassis", "susp_fl", "susp_fr", "susp_rr", "susp_rl", "slew", "boom", "jib",
    "telescope", "tool", "payload",
)


def _check_robot_file(r: _Reader, text: str, model: Path) -> None:

    try:
        root = ET.parse(model).getroot()
    except (OSError, ET.ParseError) as exc:
        raise r.error("model", text, "a well-formed MJCF (XML) file", str(exc)) from exc
    names = {b.get("name") for b in root.iter("body")}
    missing = [b for b in REQUIRED_BODIES if b not in names]
    if root.tag != "mujoco" or missing:
        raise r.error("model", text, "a robot MJCF with the bodies "
                      + ", ".join(REQUIRED_BODIES), "missing: " + ", ".join(missing))


def _machine_description(r: _Reader, model: Path | None) -> MachineDescription:
    """The description of the scenario's machine (``tipguard.models.machine_file.describe``), its
    names checked against the model (``contract_model.contract_spec``)."""
    try:
        desc = describe(model)
        if not desc.is_contract:
            contract_spec(desc)
    except ConfigError as exc:
        raise r.error("model", str(model), "a machine whose file names the parts of its "
                      "model", str(exc)) from exc
    return desc


#: bounds of the contract arm's start posture keys [deg or m]
_CONTRACT_POSTURE_BOUNDS: dict[str, tuple[float, float]] = {
    "slew": (-360.0, 360.0), "lift": (-90.0, 90.0), "tilt": (-180.0, 180.0),
    "extend": (0.0, 3.0),
}
#: bounds of any other arm's start posture keys: revolute [deg], prismatic [m]
_POSTURE_BOUNDS: dict[str, tuple[float, float]] = {"hinge": (-360.0, 360.0),
                                                   "slide": (-5.0, 5.0)}


def _arm_posture(r: _Reader, desc: MachineDescription) -> tuple[float, ...]:
    """The ``[arm]`` table: ``<joint>_deg`` for a revolute joint, ``<joint>_m`` for a
    prismatic one (the contract arm: ``slew_deg``, ``lift_deg``, ``tilt_deg``,
    ``extend_m``); a joint left out starts at 0. Returns radians and metres."""
    kinds = (("hinge", "hinge", "hinge", "slide") if desc.arm_joints == ARM_JOINTS
             else arm_joint_kinds(desc))
    q0 = []
    for name, kind in zip(desc.arm_joints, kinds, strict=True):
        lo, hi = _CONTRACT_POSTURE_BOUNDS.get(name, _POSTURE_BOUNDS[kind]) \
            if desc.arm_joints == ARM_JOINTS else _POSTURE_BOUNDS[kind]
        if kind == "hinge":
            q0.append(math.radians(r.number(f"{name}_deg", 0.0, lo=lo, hi=hi, unit="deg")))
        else:
            q0.append(r.number(f"{name}_m", 0.0, lo=lo, hi=hi, unit="m"))
    r.finish()
    return tuple(q0)


def _joint_rates(r: _Reader, joints: tuple[str, ...], previous: tuple[float, ...]
                 ) -> tuple[float, ...]:
    """``arm_qd`` of a timeline entry: a list of one rate per arm joint in order, or a
    table ``{joint = rate}`` whose joints left out keep the previous entry's rate
    [rad/s or m/s]."""
    value = r.table.get("arm_qd")
    if not isinstance(value, dict):
        return r.vector("arm_qd", len(joints), previous, bound=MAX_JOINT_RATE,
                        unit=f" [rad/s or m/s] ({', '.join(joints)})")
    r.used.add("arm_qd")
    out = list(previous)
    sub = _Reader(r.path, value, f"{r.prefix}.arm_qd")
    for name in value:
        if name not in joints:
            raise sub.error(name, value[name], "an arm joint: " + ", ".join(joints),
                            "unknown joint")
        out[joints.index(name)] = sub.number(name, lo=-MAX_JOINT_RATE, hi=MAX_JOINT_RATE,
                                             unit="rad/s or m/s")
    return tuple(out)


def _check_payload(path: Any, field: str, mass: float, desc: MachineDescription) -> None:
    """A payload above the machine's rating (or the format's bound) is an error."""
    limit = desc.payload_limit_kg
    if mass > limit:
        what = "the machine's rated payload" if desc.rated_payload_kg is not None \
            else "the format's bound"
        raise ConfigError(path, field, mass, f"0 to {limit:g} kg ({what})")


def _body_scales(path: Any, r: _Reader, model: Path | None) -> tuple[tuple[str, float], ...]:
    r.used.add("body_mass_scale")
    if "body_mass_scale" not in r.table:
        return ()
    table = r.table["body_mass_scale"]
    if not isinstance(table, dict):
        raise r.error("body_mass_scale", table, "a table {body = factor, ...}")
    names = robot_body_names(model)
    out = []
    sub = _Reader(path, table, f"{r.prefix}.body_mass_scale")
    for body in table:
        if names and body not in names:
            raise sub.error(body, table[body], "a body of the robot MJCF: " + ", ".join(names),
                            "unknown body")
        out.append((body, sub.number(body, lo=0.0, hi=10.0, lo_open=True)))
    return tuple(out)


def parse_scenario(doc: Mapping[str, Any], path: Any = "<scenario>") -> Scenario:
    """Validate a parsed TOML document and build a ``Scenario``.

    Args:
        doc: The TOML document as a dict (``tomllib.loads``).
        path: File name used in error messages; relative ``[machine] model`` paths are
            resolved against its folder.

    Raises:
        ConfigError: unknown key, wrong type or value out of range.
    """
    for key in doc:
        if key not in _TOP_KEYS:
            raise ConfigError(path, key, doc[key], "one of the tables " + ", ".join(_TOP_KEYS),
                              "unknown key")
    base = Path(path).parent if isinstance(path, str | Path) else Path.cwd()

    r = _Reader(path, _table(path, doc, "scenario", required=True), "scenario")
    name = r.string("name", pattern=_NAME_RE)
    description = r.string("description")
    stands_for = r.string("stands_for")
    duration = r.number("duration", lo=0.0, hi=MAX_DURATION_S, lo_open=True, unit="s",
                        required=True)
    seed = r.integer("seed", 0, lo=0, hi=2**31 - 1)
    default_controller = r.string("default_controller", "tof_mpc", pattern=_NAME_RE)
    control_dt = r.number("control_dt", 0.01, lo=0.001, hi=0.1, unit="s")
    settle_time = (
        r.number("settle_time", lo=0.0, hi=10.0, unit="s") if r.has("settle_time") else None
    )
    r.finish()

    r = _Reader(path, _table(path, doc, "machine"), "machine")
    model = None
    if r.has("model"):
        model_text = r.string("model")
        model = Path(model_text).expanduser()
        if model_text in shipped_machines():  # a shipped machine's name
            model = models_dir() / f"{model_text}.toml"
        elif not model.is_absolute():
            model = (base / model).resolve()
        if not model.is_file():
            raise r.error("model", model_text, "an existing MJCF, URDF or machine file",
                          f"resolved to {model}")
        if model.suffix.lower() == ".xml" and describe(model).is_contract:
            _check_robot_file(r, model_text, model)
    description = _machine_description(r, model)
    machine = MachineVariant(
        model=model,
        chassis_mass_scale=r.number("chassis_mass_scale", 1.0, lo=0.2, hi=5.0),
        payload_mass=r.number("payload_mass", 0.0, lo=0.0, hi=MAX_PAYLOAD_KG, unit="kg"),
        payload_com_offset=r.vector("payload_com_offset", 3, (0, 0, 0), bound=2.0, unit=" m"),  # type: ignore[arg-type]
        body_mass_scale=_body_scales(path, r, model),
        suspension_stiffness_scale=r.number("suspension_stiffness_scale", 1.0, lo=0.01,
                                            hi=100.0),
        supervisor_knows_variant=r.boolean("supervisor_knows_variant", True),
    )
    r.finish()
    _check_payload(path, "machine.payload_mass", machine.payload_mass, description)

    r = _Reader(path, _table(path, doc, "terrain"), "terrain")
    scene = r.string("scene", "flat", choices=tuple(SCENES))
    terrain = Terrain(
        scene=scene,
        slope_phi_deg=r.number("slope_phi_deg", 0.0, lo=-MAX_SLOPE_DEG, hi=MAX_SLOPE_DEG,
                               unit="deg"),
        slope_theta_deg=r.number("slope_theta_deg", 0.0, lo=-MAX_SLOPE_DEG, hi=MAX_SLOPE_DEG,
                                 unit="deg"),
        friction=(r.number("friction", lo=0.0, hi=2.0, lo_open=True)
                  if r.has("friction") else None),
    )
    if scene in ("flat", "kerb") and (terrain.slope_phi_deg or terrain.slope_theta_deg):
        key = "slope_phi_deg" if terrain.slope_phi_deg else "slope_theta_deg"
        raise r.error(key, getattr(terrain, key), "0 unless scene = 'slope' or 'low_friction'")
    r.finish()

    joints = description.arm_joints
    arm_q0 = _arm_posture(_Reader(path, _table(path, doc, "arm"), "arm"), description)

    timeline: list[TimelineEntry] = []
    prev_twist: tuple[float, ...] = (0.0, 0.0, 0.0)
    prev_qd: tuple[float, ...] = (0.0,) * len(joints)
    for i, entry in enumerate(_array_of_tables(path, doc, "timeline")):
        r = _Reader(path, entry, f"timeline[{i}]")
        t = r.number("t", lo=0.0, hi=duration, unit="s", required=True)
        if timeline and t <= timeline[-1].t:
            raise r.error("t", t, f"> {timeline[-1].t:g} s (times strictly increasing)")
        twist = r.vector("twist", 3, prev_twist, bound=MAX_SPEED, unit=" [m/s, m/s, rad/s]")
        if abs(twist[2]) > MAX_YAW_RATE:
            raise r.error("twist", list(twist), f"|psi_dot| <= {MAX_YAW_RATE:g} rad/s")
        arm_qd = _joint_rates(r, joints, prev_qd)
        ramp = r.boolean("ramp", False)
        if ramp and i == 0:
            raise r.error("ramp", ramp, "false on the first entry (nothing to ramp from)")
        r.finish()
        timeline.append(TimelineEntry(t, twist, arm_qd, ramp))  # type: ignore[arg-type]
        prev_twist, prev_qd = twist, arm_qd

    events: list[Event] = []
    for i, entry in enumerate(_array_of_tables(path, doc, "events")):
        r = _Reader(path, entry, f"events[{i}]")
        t = r.number("t", lo=0.0, hi=duration, unit="s", required=True)
        if events and t < events[-1].t:
            raise r.error("t", t, f">= {events[-1].t:g} s (events in time order)")
        kind = r.string("kind", choices=EVENT_KINDS)
        if kind == "payload":
            ev = Event(
                t, kind,
                mass=r.number("mass", lo=0.0, hi=MAX_PAYLOAD_KG, unit="kg", required=True),
                com_offset=r.vector("com_offset", 3, (0, 0, 0), bound=2.0, unit=" m"),  # type: ignore[arg-type]
                declared_mass=(r.number("declared_mass", lo=0.0, hi=MAX_PAYLOAD_KG, unit="kg")
                               if r.has("declared_mass") else None),
                ramp=r.number("ramp", 0.0, lo=0.0, hi=duration, unit="s"),
                announced=r.number("announced", 0.0, lo=0.0, hi=t, unit="s"),
            )
        elif kind == "tool_force":
            ev = Event(
                t, kind,
                force=r.vector("force", 3, None, bound=MAX_TOOL_FORCE_N, unit=" N"),  # type: ignore[arg-type]
                ramp=r.number("ramp", 0.0, lo=0.0, hi=duration, unit="s"),
            )
        else:
            ev = Event(t, kind, mu=r.number("mu", lo=0.0, hi=2.0, lo_open=True, required=True))
        r.finish()
        if kind == "payload":
            _check_payload(path, f"events[{i}].mass", ev.mass, description)
            if ev.declared_mass is not None:
                _check_payload(path, f"events[{i}].declared_mass", ev.declared_mass,
                               description)
        events.append(ev)

    r = _Reader(path, _table(path, doc, "task"), "task")
    task = Task(
        path_weight=r.number("path_weight", 1.0, lo=0.0, hi=100.0),
        heading_weight=r.number("heading_weight", 1.0, lo=0.0, hi=100.0),
        arm_weight=r.number("arm_weight", 1.0, lo=0.0, hi=100.0),
    )
    if task.path_weight + task.heading_weight + task.arm_weight <= 0.0:
        raise r.error("path_weight", 0.0, "at least one weight > 0")
    r.finish()

    r = _Reader(path, _table(path, doc, "criteria"), "criteria")
    criteria = Criteria(
        lift_threshold_n=r.number("lift_threshold_n", 1.0, lo=0.0, hi=5000.0, unit="N"),
        lift_min_steps=r.integer("lift_min_steps", 2, lo=1, hi=1000),
        tip_angle_deg=r.number("tip_angle_deg", 15.0, lo=1.0, hi=60.0, unit="deg"),
        tip_two_wheels_s=r.number("tip_two_wheels_s", 0.5, lo=0.0, hi=60.0, unit="s"),
    )
    r.finish()

    return Scenario(
        name=name, description=description, stands_for=stands_for, duration=duration,
        seed=seed, default_controller=default_controller, control_dt=control_dt,
        settle_time=settle_time, machine=machine, terrain=terrain, arm_q0=arm_q0,
        arm_joints=tuple(joints),
        timeline=tuple(timeline), events=tuple(events), task=task, criteria=criteria,
        source=Path(path) if isinstance(path, str | Path) else None,
    )


# --------------------------------------------------------------------------- loading


def _source_root_folder(kind: str) -> Path:
    return Path(__file__).resolve().parents[3] / kind


def _packaged_folder(kind: str) -> Path:
    return Path(__file__).resolve().parents[1] / "_data" / kind


def scenario_folders() -> list[Path]:
    """Folders searched for scenario names: repo-root ``scenarios/``, then the packaged
    copy ``tipguard/_data/scenarios``."""
    return [p for p in (_source_root_folder("scenarios"), _packaged_folder("scenarios"))
            if p.is_dir()]


def find_scenario(name_or_path: str | Path) -> Path:
    """Resolve a scenario name or path: a given path first, then the repo-root folder next
    to the source tree, then the packaged copy.

    Raises:
        ConfigError: nothing found under that name.
    """
    candidate = Path(name_or_path).expanduser()
    if candidate.is_file():
        return candidate
    if candidate.suffix != ".toml" and _NAME_RE.match(str(name_or_path)):
        for folder in scenario_folders():
            p = folder / f"{name_or_path}.toml"
            if p.is_file():
                return p
    raise ConfigError(
        name_or_path, "scenario", str(name_or_path),
        "a scenario file or one of: " + ", ".join(available_scenarios()),
        "not found",
    )


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped with tipguard (sorted)."""
    names: set[str] = set()
    for folder in scenario_folders():
        names.update(p.stem for p in folder.glob("*.toml"))
    return sorted(names)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario file (by name or path).

    Raises:
        ConfigError: file not found, not valid TOML, or any schema violation.
    """
    path = find_scenario(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "file", str(path), "a readable UTF-8 TOML file", str(exc)) from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "syntax", "<file>", "valid TOML", str(exc)) from exc
    return parse_scenario(doc, path)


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
