"""The machine file: what tipguard needs to know about a robot model, in a small TOML.

A machine is a robot model (MJCF or URDF, read by MuJoCo's own parser,
``mujoco.MjSpec.from_file``) plus a TOML file that names its parts and states its
ratings (docs/MACHINES.md)::

    model = "my_robot.xml"                 # MJCF or URDF, relative to this file
    arm_model = "my_arm.urdf"              # optional: pinocchio builds the arm from it

    [names]
    chassis = "chassis"                    # the body carrying the wheels and the arm
    wheels = ["wheel_fl", "wheel_fr", "wheel_rr", "wheel_rl"]   # FL FR RR RL
    suspension = ["susp_fl", "susp_fr", "susp_rr", "susp_rl"]   # slide joints
    arm_root = "slew"                      # first arm body (child of the chassis)
    arm_joints = ["slew", "lift", "tilt", "extend"]             # in order, root first
    tool = "tool"                          # the body carrying the payload

    [rating]
    payload_kg = 1000.0                    # rated payload [kg]

    [limits]
    twist = [2.0, 1.0, 0.8]                # |v_x|, |v_y| [m/s], |psi_dot| [rad/s]
    twist_accel = [3.0, 3.0, 2.0]          # [m/s², m/s², rad/s²]
    joint_speed = [0.4, 0.2, 0.2, 0.3]     # per arm joint [rad/s or m/s]
    joint_accel = [0.5, 0.4, 0.4, 0.6]     # [rad/s² or m/s²]

    [posture]
    arm_q0 = [0.0, 0.35, -1.2, 0.0]        # the arm at reset [rad or m], per joint

``arm_model`` (optional) is a URDF of the arm alone, from its root link — the mount
B_M with the chassis axes — to the tool and ``payload`` links: pinocchio builds the arm
model from it (``pinocchio.buildModelFromUrdf``) instead of from ``model``, whose arm the
plant simulates; its joint names must be those of ``names.arm_joints``. Limits, joint
damping and the mount point still come from ``model``.

Every key is optional except ``model``: a name left out is the one of the naming contract
(docs/CONVENTIONS.md), so a model written to that contract needs no machine file at all
(:func:`describe` of the model path gives the same description). Each wheel body's
parent is its steering body (hinge joint about the chassis z) and that one's parent
the suspension body (the suspension slide joint), whose parent is the chassis; the spin
(drive) joint sits on the wheel body and the tyre is the wheel body's colliding geom.

:func:`contract_spec` renames the chassis and corner elements of the model to the names
the plant and the chassis reader use (``chassis``, ``susp_fl``, ``steer_fl``,
``wheel_fl``, ``drive_fl``, ``tyre_fl``, ``touch_fl``, ...) and adds what a contract model
has and the given one may lack: the free joint of the chassis, the site ``arm_mount`` at
the arm root, the site ``tool_tip`` and the body ``payload`` (1 g placeholder) on the
tool. The arm keeps its own names.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tipguard.errors import ConfigError
from tipguard.physics.loads import WHEEL_NAMES

#: corner suffixes of the contract names, in the wheel order FL, FR, RR, RL
CORNERS: tuple[str, ...] = tuple(w.lower() for w in WHEEL_NAMES)
#: the arm of the naming contract
CONTRACT_ARM_JOINTS: tuple[str, ...] = ("slew", "lift", "tilt", "extend")
#: limits of a machine whose file does not state them (the shipped machine's hydraulics)
DEFAULT_TWIST_LIMIT: tuple[float, ...] = (2.0, 1.0, 0.8)
DEFAULT_TWIST_ACCEL_LIMIT: tuple[float, ...] = (3.0, 3.0, 2.0)
CONTRACT_JOINT_SPEED: tuple[float, ...] = (0.4, 0.2, 0.2, 0.3)
CONTRACT_JOINT_ACCEL: tuple[float, ...] = (0.5, 0.4, 0.4, 0.6)
#: per-joint limits of another arm whose file does not state them [rad/s (m/s), /s²]
DEFAULT_JOINT_SPEED: float = 0.4
DEFAULT_JOINT_ACCEL: float = 0.5
#: the scenario format's own bound on a payload [kg] (a machine without a rating)
FORMAT_PAYLOAD_BOUND_KG = 20000.0

#: the top-level keys of a machine file (besides its tables)
_KEYS: tuple[str, ...] = ("model", "arm_model")
_TABLES: dict[str, tuple[str, ...]] = {
    "names": ("chassis", "wheels", "suspension", "arm_root", "arm_joints", "tool"),
    "rating": ("payload_kg",),
    "limits": ("twist", "twist_accel", "joint_speed", "joint_accel"),
    "posture": ("arm_q0",),
}
#: the contract arm's posture at reset (slew, lift, tilt, extend) [rad, m]
CONTRACT_ARM_Q0: tuple[float, ...] = (0.0, 0.35, -1.2, 0.0)


@dataclass(frozen=True)
class MachineDescription:
    """A robot model and the names and ratings tipguard needs (module docstring).

    Attributes:
        model: The robot model file, MJCF (``.xml``) or URDF (``.urdf``).
        arm_model: A URDF of the arm alone the pinocchio arm is built from; None: the
            arm of ``model``.
        source: The machine file it was read from; None for a contract model.
        chassis: Chassis body.
        wheels: Wheel bodies FL, FR, RR, RL.
        suspension: Suspension slide joints FL, FR, RR, RL.
        arm_root: First arm body (a child of the chassis).
        arm_joints: Arm joints, root first (revolute or prismatic).
        tool: The body the payload hangs from.
        rated_payload_kg: Rated payload [kg]; None: not declared (the scenario format's
            bound :data:`FORMAT_PAYLOAD_BOUND_KG` applies).
        twist_limit: |v_x|, |v_y|, |ψ̇| limits of the drive [m/s, m/s, rad/s].
        twist_accel_limit: Limits of the change of the twist [m/s², m/s², rad/s²].
        joint_speed: Arm joint speed limits, one per joint [rad/s or m/s]; not stated:
            the shipped machine's for the contract arm, else
            :data:`DEFAULT_JOINT_SPEED` per joint.
        joint_accel: Arm joint acceleration limits [rad/s² or m/s²] (defaults alike).
        arm_q0: The arm posture at reset and of the machine report [rad or m]; not
            stated: :data:`CONTRACT_ARM_Q0` for the contract arm, zeros for another.
    """

    model: Path
    source: Path | None = None
    arm_model: Path | None = None
    chassis: str = "chassis"
    wheels: tuple[str, ...] = tuple(f"wheel_{c}" for c in CORNERS)
    suspension: tuple[str, ...] = tuple(f"susp_{c}" for c in CORNERS)
    arm_root: str = "slew"
    arm_joints: tuple[str, ...] = CONTRACT_ARM_JOINTS
    tool: str = "tool"
    rated_payload_kg: float | None = None
    twist_limit: tuple[float, ...] = DEFAULT_TWIST_LIMIT
    twist_accel_limit: tuple[float, ...] = DEFAULT_TWIST_ACCEL_LIMIT
    joint_speed: tuple[float, ...] = ()
    joint_accel: tuple[float, ...] = ()
    arm_q0: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.arm_joints)
        contract = tuple(self.arm_joints) == CONTRACT_ARM_JOINTS
        if not self.joint_speed:
            object.__setattr__(self, "joint_speed", CONTRACT_JOINT_SPEED if contract
                               else (DEFAULT_JOINT_SPEED,) * n)
        if not self.joint_accel:
            object.__setattr__(self, "joint_accel", CONTRACT_JOINT_ACCEL if contract
                               else (DEFAULT_JOINT_ACCEL,) * n)
        if not self.arm_q0:
            object.__setattr__(self, "arm_q0", CONTRACT_ARM_Q0 if contract else (0.0,) * n)

    @property
    def payload_limit_kg(self) -> float:
        """The largest payload a run may carry [kg]: the rating, else the format bound."""
        return FORMAT_PAYLOAD_BOUND_KG if self.rated_payload_kg is None \
            else self.rated_payload_kg

    @property
    def is_contract(self) -> bool:
        """True when the model already uses the contract's chassis and corner names."""
        return (self.chassis == "chassis"
                and self.wheels == tuple(f"wheel_{c}" for c in CORNERS)
                and self.suspension == tuple(f"susp_{c}" for c in CORNERS)
                and self.model.suffix.lower() == ".xml")


def _err(path: Any, field: str, value: Any, allowed: str, detail: str = "") -> ConfigError:
    return ConfigError(path, field, value, allowed, detail)


def _name(path: Path, field: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise _err(path, field, value, "a non-empty name of the model")
    return value


def _names(path: Path, field: str, value: Any, n: int | None) -> tuple[str, ...]:
    count = "4" if n == 4 else "1 or more"
    if not isinstance(value, list) or (n is not None and len(value) != n) or not value:
        raise _err(path, field, value, f"a list of {count} names of the model")
    out = tuple(_name(path, f"{field}[{i}]", v) for i, v in enumerate(value))
    if len(set(out)) != len(out):
        raise _err(path, field, value, "distinct names")
    return out


def _positive(path: Path, field: str, value: Any, n: int, hi: float) -> tuple[float, ...]:
    allowed = f"a list of {n} numbers in (0, {hi:g}]"
    if not isinstance(value, list) or len(value) != n:
        raise _err(path, field, value, allowed)
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not 0.0 < v <= hi:
            raise _err(path, field, value, allowed)
    return tuple(float(v) for v in value)


def _model_path(path: Path, field: str, text: Any, suffixes: tuple[str, ...]) -> Path:
    """The model file a machine file names (relative to it), checked to exist."""
    kinds = " or ".join({".xml": "MJCF (.xml)", ".urdf": "URDF (.urdf)"}[x] for x in suffixes)
    if not isinstance(text, str) or not text:
        raise _err(path, field, text, f"the path of an {kinds}")
    model = Path(text).expanduser()
    model = model if model.is_absolute() else (path.parent / model).resolve()
    if model.suffix.lower() not in suffixes or not model.is_file():
        raise _err(path, field, text, f"an existing {kinds} file", f"resolved to {model}")
    return model


def load_machine_file(path: str | Path) -> MachineDescription:
    """Read and check a machine file (module docstring); the model must exist.

    Raises:
        ConfigError: unknown table or key, a wrong type or count, a missing model file.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise _err(path, "<file>", str(path), "a readable machine file") from exc
    except tomllib.TOMLDecodeError as exc:
        raise _err(path, "<toml>", str(exc), "valid TOML") from exc
    for key in doc:
        if key not in _KEYS and key not in _TABLES:
            raise _err(path, key, doc[key],
                       f"{' or '.join(_KEYS)} or one of the tables {sorted(_TABLES)}",
                       "unknown key")
    for table, keys in _TABLES.items():
        t = doc.get(table, {})
        if not isinstance(t, dict):
            raise _err(path, table, t, "a table")
        for key in t:
            if key not in keys:
                raise _err(path, f"{table}.{key}", t[key], f"one of {list(keys)}",
                           "unknown key")
    model = _model_path(path, "model", doc.get("model"), (".xml", ".urdf"))
    kwargs: dict[str, Any] = {"model": model, "source": path}
    if "arm_model" in doc:
        kwargs["arm_model"] = _model_path(path, "arm_model", doc["arm_model"], (".urdf",))
    names, rating, limits, posture = (doc.get(t, {}) for t in
                                      ("names", "rating", "limits", "posture"))
    for key in ("chassis", "arm_root", "tool"):
        if key in names:
            kwargs[key] = _name(path, f"names.{key}", names[key])
    for key, n in (("wheels", 4), ("suspension", 4), ("arm_joints", None)):
        if key in names:
            kwargs[key] = _names(path, f"names.{key}", names[key], n)
    if "payload_kg" in rating:
        v = rating["payload_kg"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) \
                or not 0.0 <= v <= FORMAT_PAYLOAD_BOUND_KG:
            raise _err(path, "rating.payload_kg", v,
                       f"a number in [0, {FORMAT_PAYLOAD_BOUND_KG:g}] kg")
        kwargs["rated_payload_kg"] = float(v)
    n_arm = len(kwargs.get("arm_joints", CONTRACT_ARM_JOINTS))
    for key, field, n, hi in (("twist", "twist_limit", 3, 10.0),
                              ("twist_accel", "twist_accel_limit", 3, 100.0),
                              ("joint_speed", "joint_speed", n_arm, 10.0),
                              ("joint_accel", "joint_accel", n_arm, 100.0)):
        if key in limits:
            kwargs[field] = _positive(path, f"limits.{key}", limits[key], n, hi)
    if "arm_q0" in posture:
        q0 = posture["arm_q0"]
        if not isinstance(q0, list) or len(q0) != n_arm or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= 10.0
                for v in q0):
            raise _err(path, "posture.arm_q0", q0, f"a list of {n_arm} numbers in [-10, 10]")
        kwargs["arm_q0"] = tuple(float(v) for v in q0)
    return MachineDescription(**kwargs)


def models_dir() -> Path:
    """The folder of the shipped machines (this package, ``tipguard/models``)."""
    return Path(__file__).resolve().parent


def shipped_machines() -> list[str]:
    """Names of the shipped machines (their machine files' stems)."""
    return sorted(p.stem for p in models_dir().glob("*.toml"))


def describe(path: str | Path | None = None) -> MachineDescription:
    """The description of a machine file (``.toml``), of a shipped machine by name
    (:func:`shipped_machines`) or of a robot model: a model with a machine file of the
    same stem next to it is described by that file, any other model by the naming
    contract. None = the shipped reference machine.

    Raises:
        ConfigError: a bad machine file, a missing model.
    """
    if path is None:
        path = models_dir() / "tipguard_machine.toml"
    p = Path(path)
    if not p.suffix and str(path) in shipped_machines():
        p = models_dir() / f"{path}.toml"
    if p.suffix.lower() == ".toml":
        return load_machine_file(p)
    if not p.is_file():
        raise _err(p, "model", str(p), "an existing MJCF, URDF or machine (.toml) file, or "
                   f"a shipped machine: {', '.join(shipped_machines())}")
    sibling = p.with_suffix(".toml")
    if sibling.is_file():
        desc = load_machine_file(sibling)
        if desc.model.resolve() == p.resolve():
            return desc
    return MachineDescription(model=p.resolve())
