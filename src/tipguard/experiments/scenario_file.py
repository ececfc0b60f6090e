"""Scenario files: finding them, reading and checking their TOML (``parse_scenario``).

Every key is checked before anything runs: an unknown key, a wrong type or a value out
of range is a ``ConfigError`` naming the file, the key, the value and the allowed range.
"""

from __future__ import annotations

import math
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tipguard.errors import ConfigError
from tipguard.experiments.scenario import (
    _NAME_RE,
    EVENT_KINDS,
    MAX_DURATION_S,
    MAX_JOINT_RATE,
    MAX_PAYLOAD_KG,
    MAX_SLOPE_DEG,
    MAX_SPEED,
    MAX_TOOL_FORCE_N,
    MAX_YAW_RATE,
    Criteria,
    Event,
    MachineVariant,
    Scenario,
    Task,
    Terrain,
    TimelineEntry,
)
from tipguard.models.contract_model import arm_joint_kinds, contract_spec
from tipguard.models.machine_file import (
    MachineDescription,
    describe,
    models_dir,
    shipped_machines,
)
from tipguard.models.mjcf import SCENES, default_model_path
from tipguard.physics.arm import ARM_JOINTS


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
    head = _parse_header(path, doc)
    duration = head["duration"]
    machine, desc = _parse_machine(path, doc, base)
    terrain = _parse_terrain(path, doc)
    joints = desc.arm_joints
    arm_q0 = _arm_posture(_Reader(path, _table(path, doc, "arm"), "arm"), desc)
    return Scenario(
        **head, machine=machine, terrain=terrain, arm_q0=arm_q0, arm_joints=tuple(joints),
        timeline=_parse_timeline(path, doc, duration, joints),
        events=_parse_events(path, doc, duration, desc), task=_parse_task(path, doc),
        criteria=_parse_criteria(path, doc),
        source=Path(path) if isinstance(path, str | Path) else None,
    )


def _parse_header(path: Any, doc: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[scenario]`` table: name, texts, duration, seed, controller, timing."""
    r = _Reader(path, _table(path, doc, "scenario", required=True), "scenario")
    head = {
        "name": r.string("name", pattern=_NAME_RE),
        "description": r.string("description"),
        "stands_for": r.string("stands_for"),
        "duration": r.number("duration", lo=0.0, hi=MAX_DURATION_S, lo_open=True, unit="s",
                             required=True),
        "seed": r.integer("seed", 0, lo=0, hi=2**31 - 1),
        "default_controller": r.string("default_controller", "tof_mpc", pattern=_NAME_RE),
        "control_dt": r.number("control_dt", 0.01, lo=0.001, hi=0.1, unit="s"),
        "settle_time": (r.number("settle_time", lo=0.0, hi=10.0, unit="s")
                        if r.has("settle_time") else None),
    }
    r.finish()
    return head


def _parse_machine(path: Any, doc: Mapping[str, Any], base: Path
                   ) -> tuple[MachineVariant, MachineDescription]:
    """The ``[machine]`` table (relative ``model`` paths resolved against ``base``) and
    the description of its machine."""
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
    desc = _machine_description(r, model)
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
    _check_payload(path, "machine.payload_mass", machine.payload_mass, desc)
    return machine, desc


def _parse_terrain(path: Any, doc: Mapping[str, Any]) -> Terrain:
    """The ``[terrain]`` table: scene, slope and friction."""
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
    return terrain


def _parse_timeline(path: Any, doc: Mapping[str, Any], duration: float,
                    joints: tuple[str, ...]) -> tuple[TimelineEntry, ...]:
    """The ``[[timeline]]`` entries: the nominal command, times strictly increasing."""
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
    return tuple(timeline)


def _parse_events(path: Any, doc: Mapping[str, Any], duration: float,
                  desc: MachineDescription) -> tuple[Event, ...]:
    """The ``[[events]]`` entries (payload, tool force, friction), in time order."""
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
            _check_payload(path, f"events[{i}].mass", ev.mass, desc)
            if ev.declared_mass is not None:
                _check_payload(path, f"events[{i}].declared_mass", ev.declared_mass,
                               desc)
        events.append(ev)
    return tuple(events)


def _parse_task(path: Any, doc: Mapping[str, Any]) -> Task:
    """The ``[task]`` table: the completion weights."""
    r = _Reader(path, _table(path, doc, "task"), "task")
    task = Task(
        path_weight=r.number("path_weight", 1.0, lo=0.0, hi=100.0),
        heading_weight=r.number("heading_weight", 1.0, lo=0.0, hi=100.0),
        arm_weight=r.number("arm_weight", 1.0, lo=0.0, hi=100.0),
    )
    if task.path_weight + task.heading_weight + task.arm_weight <= 0.0:
        raise r.error("path_weight", 0.0, "at least one weight > 0")
    r.finish()
    return task


def _parse_criteria(path: Any, doc: Mapping[str, Any]) -> Criteria:
    """The ``[criteria]`` table: lift-off and tip-over thresholds."""
    r = _Reader(path, _table(path, doc, "criteria"), "criteria")
    criteria = Criteria(
        lift_threshold_n=r.number("lift_threshold_n", 1.0, lo=0.0, hi=5000.0, unit="N"),
        lift_min_steps=r.integer("lift_min_steps", 2, lo=1, hi=1000),
        tip_angle_deg=r.number("tip_angle_deg", 15.0, lo=1.0, hi=60.0, unit="deg"),
        tip_two_wheels_s=r.number("tip_two_wheels_s", 0.5, lo=0.0, hi=60.0, unit="s"),
    )
    r.finish()
    return criteria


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
