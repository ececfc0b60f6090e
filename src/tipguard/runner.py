"""The closed loop: plant + supervisor + scenario timeline -> log and summary.

At every control step k (t_k = k·dt, dt = ``scenario.control_dt`` [s]) the runner

1. applies the scenario's events due at t_k (payload, friction), the tool force
   ``scenario.tool_force_at(t_k)`` [N, world frame] and the announced payload
   ``scenario.planned_payload_at(t_k)`` [kg] (``Observation.payload_planned``);
2. reads the nominal command u_nom(t_k) from the timeline (``Scenario.command_at``);
3. asks the supervisor for the supervised command (wall time of ``Supervisor.step`` is the
   step time [ms]);
4. steps the plant and records its ground truth (contact normal loads [N], contact flags,
   chassis pose) next to the supervisor's predicted loads, margins, level and the term
   breakdown of the limiting wheel (eqs. 64-111, TERM_NAMES order).

Judgement (``scenario.Criteria``): a wheel is lifted when its ground-truth normal load
is below ``lift_threshold_n`` for ``lift_min_steps`` consecutive steps; the machine has
tipped when the chassis z axis leans more than ``tip_angle_deg`` from the ground normal
n_G = R_y(Θ) R_x(Φ) e_z (eq. 8 with Ψ = 0), or when >= 2 wheels are lifted at once for
more than ``tip_two_wheels_s``. The run stops at the tip-over time.

Task completion (``scenario.Task``) compares what the machine achieved with what the
nominal command asked for, counting motion only in the nominal direction:

    path    = Σ_k max(0, v_xy,k · û_k) dt / Σ_k ‖v_nom,xy,k‖ dt
    heading = Σ_k max(0, ψ̇_k s_ψ,k) dt / Σ_k |ψ̇_nom,k| dt
    arm     = mean_j Σ_k max(0, q̇_j,k s_j,k) dt / Σ_k |q̇_nom,j,k| dt

where û_k, s_ψ,k, s_j,k are the direction (unit vector, sign) of the nominal at step k,
held through pauses of the nominal (so the drives' lag after a stop counts as progress
in the direction last asked for); each part is clipped to [0, 1] and completion is their
weighted mean over the components the nominal task contains (non-zero denominator).

Completion before the first lift-off (``completion_to_lift``) is the same figure with
the progress counted only up to the first step at which a wheel is lifted (the whole
run when none is): for the unsupervised run (passthrough) it is the share of the task an
operator gets done before the machine lifts a wheel — what a supervisor that stopped
every motion at that very instant (no margin, no stopping distance) would keep, the
reference ``tipguard campaign`` reports its controllers' completion against.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.errors import ConfigError, ValidationError
from tipguard.scenario import Scenario, load_scenario

WHEELS: tuple[str, ...] = ("FL", "FR", "RR", "RL")


@dataclass
class RunResult:
    """Outcome of one closed-loop run.

    Attributes:
        scenario: Scenario name.
        controller: Controller preset name (or path) used.
        log: Arrays, one row per control step (see ``LOG_FIELDS``).
        summary: Summary dict (see ``summarise``).
        files: Files written by the report (name -> path), when ``out_dir`` was given.
    """

    scenario: str
    controller: str
    log: dict[str, np.ndarray]
    summary: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


#: log field -> (description, unit)
LOG_FIELDS: dict[str, tuple[str, str]] = {
    "time": ("scenario time t_k", "s"),
    "nominal_twist": ("nominal ξ = (v_x, v_y, ψ̇)", "m/s, m/s, rad/s"),
    "nominal_arm_qd": ("nominal arm joint velocities", "rad/s, m/s"),
    "command_twist": ("supervised ξ", "m/s, m/s, rad/s"),
    "command_arm_qd": ("supervised arm joint velocities", "rad/s, m/s"),
    "measured_twist": ("measured ξ (observation)", "m/s, m/s, rad/s"),
    "arm_q": ("measured arm joint positions", "rad, m"),
    "arm_qd": ("measured arm joint velocities", "rad/s, m/s"),
    "loads": ("ground-truth wheel normal loads FL, FR, RR, RL", "N"),
    "in_contact": ("ground-truth contact flags", "-"),
    "predicted_loads": ("supervisor's predicted loads", "N"),
    "margins": ("predicted load minus margin per wheel", "N"),
    "level": ("supervisor intervention level", "-"),
    "changed": ("supervisor changed the nominal command", "-"),
    "fault": ("supervisor reported a fault", "-"),
    "limiting_wheel": ("index of the limiting wheel", "-"),
    "terms": ("term breakdown of the limiting wheel (TERM_NAMES order)", "N"),
    "step_ms": ("wall time of Supervisor.step", "ms"),
    "solve_ms": ("solver time reported by the supervisor", "ms"),
    "cop": ("centre of pressure in {B_C} (x, y)", "m"),
    "chassis_position": ("chassis COM position in {G}", "m"),
    "tilt_deg": ("angle between chassis z and the ground normal", "deg"),
    "tool_force": ("external force applied on the tool in {G}", "N"),
    "payload_mass": ("payload mass on the tool", "kg"),
}


# --------------------------------------------------------------------------- helpers


def ground_normal(phi: float, theta: float) -> np.ndarray:
    """Unit ground normal in {G}: n = R_y(Θ) R_x(Φ) e_z (eq. 8 third column with Ψ = 0).

    Args:
        phi: Slope roll Φ [rad]. theta: Slope pitch Θ [rad].
    """
    return np.array([
        math.sin(theta) * math.cos(phi),
        -math.sin(phi),
        math.cos(theta) * math.cos(phi),
    ])


def centre_of_pressure(loads: np.ndarray, contacts_xy: np.ndarray) -> np.ndarray:
    """Centre of pressure of the normal loads in {B_C}: Σ N_i p_i / Σ N_i [m].

    Args:
        loads: (..., 4) normal loads [N]; negative values are clipped to 0.
        contacts_xy: (4, 2) contact points (x, y) in {B_C} [m], order FL, FR, RR, RL.
    Returns:
        (..., 2) [m]; NaN where the total load is zero.
    """
    n = np.clip(np.asarray(loads, dtype=float), 0.0, None)
    total = n.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, (n @ contacts_xy) / np.where(total > 0, total, 1.0), np.nan)


def lift_mask(loads: np.ndarray, threshold_n: float, min_steps: int) -> np.ndarray:
    """Boolean (N, 4): wheel lifted at step k = its load < threshold for the run of
    >= ``min_steps`` consecutive steps that contains k."""
    below = np.asarray(loads) < threshold_n
    out = np.zeros_like(below, dtype=bool)
    n_steps = below.shape[0]
    for j in range(below.shape[1]):
        k = 0
        while k < n_steps:
            if below[k, j]:
                start = k
                while k < n_steps and below[k, j]:
                    k += 1
                if k - start >= min_steps:
                    out[start:k, j] = True
            else:
                k += 1
    return out


def _held(x: np.ndarray, eps: float) -> np.ndarray:
    """Rows of ``x`` with (near-)zero rows replaced by the last non-zero row before them
    (zero before the first) — the direction last asked for."""
    out = np.array(x, dtype=float, copy=True)
    last = np.zeros(out.shape[1:])
    for k in range(out.shape[0]):
        if np.max(np.abs(out[k])) > eps:
            last = out[k]
        else:
            out[k] = last
    return out


def completion(
    nominal_twist: np.ndarray,
    nominal_arm_qd: np.ndarray,
    measured_twist: np.ndarray,
    measured_arm_qd: np.ndarray,
    dt: float,
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0),
    eps: float = 1e-6,
) -> tuple[float, dict[str, float]]:
    """Task completion in [0, 1] (module docstring) and its components.

    Arrays are per step: twists (N, 3) [m/s, m/s, rad/s], joint rates (N, n) [rad/s, m/s];
    measured rows may be fewer than nominal rows (a run stopped at tip-over): the missing
    steps count as no progress. Progress is motion along the direction last asked for
    (held through pauses, so the drives' lag after a stop still counts), and each part is
    capped at the nominal amount.
    """
    m = measured_twist.shape[0]
    v_nom = nominal_twist[:, :2]
    speed_nom = np.linalg.norm(v_nom, axis=1)
    parts: dict[str, float] = {}
    denom = speed_nom.sum() * dt
    if denom > eps:
        unit = np.zeros_like(v_nom)
        moving = speed_nom > eps
        unit[moving] = v_nom[moving] / speed_nom[moving, None]
        unit = _held(unit, 0.5)
        ach = np.clip(np.sum(measured_twist[:, :2] * unit[:m], axis=1), 0, None).sum() * dt
        parts["path"] = float(min(1.0, ach / denom))
    yaw_sign = _held(np.sign(nominal_twist[:, 2:3]) * (np.abs(nominal_twist[:, 2:3]) > eps),
                     0.5)[:, 0]
    denom = np.abs(nominal_twist[:, 2]).sum() * dt
    if denom > eps:
        ach = np.clip(measured_twist[:, 2] * yaw_sign[:m], 0, None).sum() * dt
        parts["heading"] = float(min(1.0, ach / denom))
    fractions = []
    for j in range(nominal_arm_qd.shape[1]):
        qd_nom = nominal_arm_qd[:, j:j + 1]
        denom = np.abs(qd_nom).sum() * dt
        if denom > eps:
            sign = _held(np.sign(qd_nom) * (np.abs(qd_nom) > eps), 0.5)[:, 0]
            ach = np.clip(measured_arm_qd[:, j] * sign[:m], 0, None).sum() * dt
            fractions.append(min(1.0, ach / denom))
    if fractions:
        parts["arm"] = float(np.mean(fractions))
    w = dict(zip(("path", "heading", "arm"), weights, strict=True))
    total_w = sum(w[k] for k in parts)
    if total_w <= 0.0:
        return 1.0, parts
    return float(sum(w[k] * parts[k] for k in parts) / total_w), parts


def _term_names() -> tuple[str, ...]:
    try:
        from tipguard.loads import TERM_NAMES

        return tuple(TERM_NAMES)
    except ImportError:
        return tuple(f"term{i}" for i in range(1, 12))


# --------------------------------------------------------------------------- setup


def plant_config_kwargs(scenario: Scenario, scene: str | None = None) -> dict[str, Any]:
    """``PlantConfig`` keyword arguments of a scenario (``scene`` overrides the scene
    name, e.g. with the path of a generated variant scene)."""
    t = scenario.terrain
    m = scenario.machine
    kwargs: dict[str, Any] = {
        "scene": scene or t.scene,
        "slope_phi": math.radians(t.slope_phi_deg),
        "slope_theta": math.radians(t.slope_theta_deg),
        "friction": t.friction,
        "payload_mass": m.payload_mass,
        "payload_com": tuple(m.payload_com_offset),
        "control_dt": scenario.control_dt,
        "seed": scenario.seed,
        "arm_q0": tuple(scenario.arm_q0),
        "machine": None if m.model is None else str(m.model),
    }
    if scenario.settle_time is not None:
        kwargs["settle_time"] = scenario.settle_time
    return kwargs


def variant_robot_xml(scenario: Scenario, source: Path | None = None) -> str:
    """The robot MJCF text of the scenario's machine variant: ``source`` (default: the
    ``[machine] model`` file or the shipped one; a described machine's model in the
    contract's names, ``contract_model.contract_model_path``) with
    ``chassis_mass_scale`` and ``body_mass_scale`` applied to the mass and inertia of the
    named bodies' ``<inertial>``."""
    import xml.etree.ElementTree as ET

    from tipguard.model import default_model_path

    m = scenario.machine
    src = source if source is not None else (
        m.model if m.model is not None else default_model_path())
    tree = ET.parse(src)
    scales = dict(m.body_mass_scale)
    if m.chassis_mass_scale != 1.0:
        scales["chassis"] = scales.get("chassis", 1.0) * m.chassis_mass_scale
    for body in tree.getroot().iter("body"):
        k = scales.get(body.get("name", ""))
        if k is None:
            continue
        inertial = body.find("inertial")
        if inertial is None or inertial.get("mass") is None:
            raise ConfigError(scenario.source or scenario.name, "machine.body_mass_scale",
                              body.get("name"), "a body with an explicit <inertial mass>")
        inertial.set("mass", repr(float(inertial.get("mass")) * k))
        for attr in ("diaginertia", "fullinertia"):
            if inertial.get(attr):
                vals = [float(v) * k for v in inertial.get(attr).split()]
                inertial.set(attr, " ".join(repr(v) for v in vals))
    k = m.suspension_stiffness_scale
    if k != 1.0:
        found = 0
        for joint in tree.getroot().iter("joint"):
            if not joint.get("name", "").startswith("susp_"):
                continue
            found += 1
            for attr, factor in (("stiffness", k), ("damping", math.sqrt(k)),
                                 ("springref", 1.0 / k), ("range", 1.0 / k)):
                if joint.get(attr) is not None:
                    vals = [float(v) * factor for v in joint.get(attr).split()]
                    joint.set(attr, " ".join(repr(v) for v in vals))
        if not found:
            raise ConfigError(scenario.source or scenario.name,
                              "machine.suspension_stiffness_scale", k,
                              "a robot with susp_* slide joints")
    return ET.tostring(tree.getroot(), encoding="unicode")


def prepare_variant(scenario: Scenario, folder: str | Path) -> tuple[Path, Path]:
    """Write the variant robot MJCF and a scene that includes it into ``folder``.

    Returns:
        (robot path, scene path); the scene is the scenario's terrain scene with its
        ``<include>`` pointing at the variant robot.
    """
    from tipguard.contract_model import contract_model_path
    from tipguard.machine_file import describe
    from tipguard.model import scene_path
    from tipguard.plant import scene_with_robot

    folder = Path(folder)
    m = scenario.machine
    base = contract_model_path(describe(m.model), folder).resolve()
    if m.chassis_mass_scale != 1.0 or m.body_mass_scale or m.suspension_stiffness_scale != 1.0:
        robot = folder / "robot_variant.xml"
        robot.write_text(variant_robot_xml(scenario, base), encoding="utf-8")
    else:
        robot = base
    scene_src = scene_path(scenario.terrain.scene)
    try:
        scene = scene_with_robot(scene_src, robot, folder)
    except ValidationError as exc:
        raise ConfigError(scene_src, "include", "<none>", exc.allowed) from exc
    return robot, scene


def make_plant(scenario: Scenario, scene: str | Path | None = None) -> Any:
    """Build the MuJoCo plant of a scenario (``tipguard.plant.Plant``)."""
    from tipguard.plant import Plant, PlantConfig

    return Plant(PlantConfig(**plant_config_kwargs(scenario, None if scene is None
                                                   else str(scene))))


def make_supervisor(scenario: Scenario, controller: str | Path,
                    robot: str | Path | None = None) -> Any:
    """``Supervisor.from_preset(controller, machine, arm)``: the machine and arm are read
    from ``robot`` (the variant's MJCF) when the scenario lets the supervisor know the
    variant, else from the shipped model."""
    from tipguard.supervisor import Supervisor

    machine = arm = None
    if robot is not None and scenario.machine.supervisor_knows_variant:
        from tipguard.arm import ArmModel
        from tipguard.machine_file import describe
        from tipguard.model import machine_from_model

        machine = machine_from_model(robot)
        arm = ArmModel.from_model(robot, description=describe(scenario.machine.model))
    return Supervisor.from_preset(controller, machine=machine, arm=arm,
                                  control_dt=scenario.control_dt)


def build_closed_loop(scenario: Scenario, controller: str | Path,
                      supervisor: Any | None = None) -> tuple[Any, Any]:
    """(plant, supervisor) of a scenario, machine variant applied to both (a given
    ``supervisor`` is used as is)."""
    import tempfile

    if not scenario.is_variant:
        sup = supervisor if supervisor is not None else make_supervisor(scenario, controller)
        return make_plant(scenario), sup
    with tempfile.TemporaryDirectory(prefix="tipguard-variant-") as tmp:
        robot, scene = prepare_variant(scenario, tmp)
        try:
            plant = make_plant(scenario, scene)
            sup = supervisor if supervisor is not None else make_supervisor(
                scenario, controller, robot)
        except ConfigError:
            raise
        except Exception as exc:  # a variant MuJoCo/pinocchio cannot build
            raise ConfigError(scenario.source or scenario.name, "machine",
                              str(scenario.machine.model or "variant"),
                              "a machine variant MuJoCo and pinocchio can build",
                              f"{type(exc).__name__}: {exc}") from exc
        return plant, sup


def _contacts_xy(supervisor: Any, plant: Any) -> np.ndarray:
    machine = getattr(supervisor, "machine", None)
    if machine is None:
        try:
            from tipguard.model import default_model_path, machine_from_model

            machine = machine_from_model(default_model_path())
        except Exception:  # geometry is only used for the CoP plot
            machine = None
    if machine is not None and hasattr(machine, "p_wheels_in_chassis"):
        return np.asarray(machine.p_wheels_in_chassis, dtype=float)[:, :2].copy()
    l1, l2, w = 1.15, 1.15, 0.875
    return np.array([[l2, w], [l2, -w], [-l1, -w], [-l1, w]])


def _decision_terms(decision: Any, names: tuple[str, ...], wheel: int) -> np.ndarray:
    out = np.full(len(names), np.nan)
    terms = getattr(decision, "terms", None)
    if terms is not None:
        arr = np.asarray(terms, dtype=float)
        if arr.ndim == 2 and arr.shape[0] == 4:
            arr = arr[wheel]
        if arr.ndim == 1 and arr.size == len(names):
            return arr
    dom = getattr(decision, "dominant_terms", None)
    if isinstance(dom, Mapping):
        items = list(dom.items())
    elif isinstance(dom, list | tuple):
        items = [d for d in dom if isinstance(d, list | tuple) and len(d) == 2]
    else:
        items = []
    for key, value in items:
        if key in names:
            try:
                out[names.index(key)] = float(value)
            except (TypeError, ValueError):
                pass
    return out


def _wheel_index(w: Any) -> int:
    if isinstance(w, str):
        return WHEELS.index(w) if w in WHEELS else 0
    try:
        return int(w) if 0 <= int(w) < 4 else 0
    except (TypeError, ValueError):
        return 0


def _terms_from_supervisor(sup: Any, obs: Any, command: Any, previous: Any, wheel: int,
                           fallback: np.ndarray) -> np.ndarray:
    """The 11 ζ terms (eqs. 68-111) of ``wheel`` for the sent command, from the
    supervisor's own load model (outside the timed step)."""
    predict = getattr(sup, "predict_loads", None)
    if predict is None:
        return fallback
    try:
        evaluation = predict(obs, command, previous)
        terms = np.asarray(evaluation.terms, dtype=float).reshape(4, -1)[wheel]
    except Exception:  # diagnostics only: keep the dominant terms
        return fallback
    return terms if terms.size == fallback.size else fallback


def _tilt_deg(gt: Any, obs: Any, n_ground: np.ndarray) -> float:
    """Angle between the chassis z axis and the ground normal [deg] (ground truth)."""
    tilt = getattr(gt, "tilt", None)
    if tilt is not None:
        return math.degrees(float(tilt))
    rot = getattr(gt, "chassis_rotation", None)
    rot = np.asarray(obs.rotation if rot is None else rot, dtype=float).reshape(3, 3)
    normal = getattr(gt, "ground_normal", None)
    normal = n_ground if normal is None else np.asarray(normal, dtype=float)
    return math.degrees(math.acos(float(np.clip(rot[:, 2] @ normal, -1.0, 1.0))))


def _position_of(gt: Any) -> np.ndarray:
    for name in ("chassis_position", "position", "chassis_pos"):
        p = getattr(gt, name, None)
        if p is not None:
            return np.asarray(p, dtype=float).reshape(3)
    return np.full(3, np.nan)


# --------------------------------------------------------------------------- the loop


def run_scenario(
    scenario: Scenario | str | Path,
    controller_preset: str | Path | None = None,
    *,
    out_dir: str | Path | None = None,
    video: bool = False,
    progress: bool = True,
    duration: float | None = None,
    plant_factory: Callable[[Scenario], Any] | None = None,
    supervisor: Any | None = None,
) -> RunResult:
    """Run one scenario closed loop and (optionally) write the report.

    Args:
        scenario: A ``Scenario`` or a scenario name/path.
        controller_preset: Preset name or path (``controllers/<name>.toml``); default the
            scenario's ``default_controller``.
        out_dir: If given, write summary JSON, npz + CSV log, PNG plots (and MP4).
        video: Render an MP4 offscreen (MUJOCO_GL=egl) into ``out_dir``.
        progress: Show a tqdm progress bar.
        duration: Run only the first ``duration`` [s] (a slice, e.g. for tests).
        plant_factory: Builds the plant from the scenario (default ``make_plant``).
        supervisor: A ready supervisor (default ``Supervisor.from_preset``).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    controller = str(controller_preset or scenario.default_controller)
    if duration is not None:
        scenario = dataclasses.replace(scenario, duration=min(scenario.duration, duration))
    if video:
        from tipguard.report import prepare_offscreen_gl

        prepare_offscreen_gl()
    if plant_factory is not None:
        plant = plant_factory(scenario)
        sup = supervisor if supervisor is not None else make_supervisor(scenario, controller)
    else:
        plant, sup = build_closed_loop(scenario, controller, supervisor)
    rest_warning = warn_margin_at_rest(scenario, sup)
    frames: list[np.ndarray] = []
    video_note = ""
    try:
        log, meta = _loop(scenario, plant, sup, progress, video, frames)
        if video:
            video_note = meta.pop("video_note", "")
    finally:
        close = getattr(plant, "close", None)
        if close is not None:
            close()
    meta["contacts_xy"] = _contacts_xy(sup, plant)
    log["cop"] = centre_of_pressure(log["loads"], meta["contacts_xy"])
    result = RunResult(scenario.name, controller, log, {}, meta=meta)
    result.meta["scenario"] = scenario
    result.summary = summarise(result, scenario)
    if rest_warning:
        result.summary["margin_warning"] = rest_warning
    if video_note:
        result.summary["video"] = video_note
    if out_dir is not None:
        from tipguard.report import write_report

        result.files = write_report(result, out_dir, frames=frames if video else None)
    return result


def warn_margin_at_rest(scenario: Scenario, sup: Any) -> str:
    """Warn (``MarginWarning``) before the run when the supervisor's margins exceed what a
    wheel carries at rest in the scenario's start posture, payload and slope
    (``tipguard.control.rest_margins``); returns the warning text ("" if none or when
    the supervisor has no controller context)."""
    from tipguard.control.rest_margins import rest_margins, warn_if_not_held

    context = getattr(sup, "context", None)
    tof_min = getattr(sup, "tof_min", None)
    if context is None or tof_min is None or len(scenario.arm_q0) != context.nq:
        return ""
    t = scenario.terrain
    margins = rest_margins(context, tof_min, scenario.arm_q0, scenario.machine.payload_mass,
                           (math.radians(t.slope_phi_deg), math.radians(t.slope_theta_deg),
                            0.0))
    warn_if_not_held(margins, f"scenario {scenario.name}")
    return margins.message()


def _loop(
    scenario: Scenario, plant: Any, sup: Any, progress: bool, video: bool,
    frames: list[np.ndarray],
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    from tipguard.observation import Command

    names = _term_names()
    n_steps = scenario.n_steps
    dt = scenario.control_dt
    n_arm = len(scenario.arm_q0)
    crit = scenario.criteria
    n_ground = ground_normal(math.radians(scenario.terrain.slope_phi_deg),
                             math.radians(scenario.terrain.slope_theta_deg))
    cols: dict[str, list[Any]] = {k: [] for k in LOG_FIELDS if k != "cop"}
    reset_out = plant.reset()
    obs = reset_out if reset_out is not None and hasattr(reset_out, "arm_q") else \
        plant.observation()
    pending = [ev for ev in scenario.events if ev.kind == "friction"]
    payload_events = [ev for ev in scenario.events if ev.kind == "payload"]
    previous = Command(np.asarray(obs.twist, dtype=float), np.zeros(n_arm))
    payload = scenario.machine.payload_mass
    last_force = np.zeros(3)
    last_planned = 0.0
    below_run = np.zeros(4, dtype=int)
    two_lifted_since: float | None = None
    meta: dict[str, Any] = {"tipped_time": None, "tip_reason": "", "plant_error": "",
                            "supervisor_error": "",
                            "dt": dt, "term_names": names, "n_steps_planned": n_steps,
                            "arm_joints": tuple(scenario.arm_joints)}
    frame_every = max(1, round((1.0 / 25.0) / dt))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, desc=f"{scenario.name}", unit="step", leave=False)
    try:
        for k in range(n_steps):
            t = round(k * dt, 9)
            while pending and pending[0].t <= t + 1e-12:
                plant.set_friction(pending.pop(0).mu)
            mass = scenario.payload_at(t)
            if mass != payload:
                current = [ev for ev in payload_events if ev.t <= t + 1e-12][-1]
                declared = current.declared_mass
                if declared is not None and current.ramp > 0.0:
                    declared = mass + (declared - current.mass)
                plant.set_payload(mass, np.asarray(current.com_offset, dtype=float),
                                  None if declared is None else max(0.0, declared))
                payload = mass
            planned = scenario.planned_payload_at(t)
            if planned != last_planned:  # a planned lift announced (or gripped)
                plant.set_planned_payload(planned)
                last_planned = planned
            force = scenario.tool_force_at(t)
            if not np.array_equal(force, last_force):
                plant.set_tool_force(force)
                last_force = force
            twist_nom, qd_nom = scenario.command_at(t)
            nominal = Command(twist_nom, qd_nom)
            obs_before = obs
            t0 = _time.perf_counter()
            try:
                decision = sup.step(obs, nominal)
            except Exception as exc:  # a supervisor bug ends the run, recorded
                meta["supervisor_error"] = f"t = {t:.2f} s: {type(exc).__name__}: {exc}"
                break
            step_ms = (_time.perf_counter() - t0) * 1e3
            command = decision.command
            try:
                plant.step(command)
            except Exception as exc:  # a diverged plant ends the run, recorded
                meta["plant_error"] = f"{type(exc).__name__}: {exc}"
                break
            obs = plant.observation()
            gt = plant.ground_truth()
            loads = np.asarray(gt.wheel_loads, dtype=float).reshape(4)
            tilt = _tilt_deg(gt, obs, n_ground)
            wheel = _wheel_index(getattr(decision, "limiting_wheel", 0))
            terms_row = _decision_terms(decision, names, wheel)
            if not np.isfinite(terms_row).all():
                terms_row = _terms_from_supervisor(sup, obs_before, command, previous, wheel,
                                                   terms_row)
            previous = command
            cols["time"].append(t)
            cols["nominal_twist"].append(twist_nom)
            cols["nominal_arm_qd"].append(qd_nom)
            cols["command_twist"].append(np.asarray(command.twist, dtype=float))
            cols["command_arm_qd"].append(np.asarray(command.arm_qd, dtype=float)[:n_arm])
            cols["measured_twist"].append(np.asarray(obs.twist, dtype=float))
            cols["arm_q"].append(np.asarray(obs.arm_q, dtype=float)[:n_arm])
            cols["arm_qd"].append(np.asarray(obs.arm_qd, dtype=float)[:n_arm])
            cols["loads"].append(loads)
            cols["in_contact"].append(np.asarray(gt.in_contact, dtype=bool).reshape(4))
            cols["predicted_loads"].append(_vec4(getattr(decision, "predicted_loads", None)))
            cols["margins"].append(_vec4(getattr(decision, "margins", None)))
            cols["level"].append(str(getattr(decision, "level", "")))
            cols["changed"].append(bool(getattr(decision, "changed", False)))
            fault = getattr(decision, "fault", None)
            cols["fault"].append(bool(fault))
            if fault and not meta.get("first_fault"):
                meta["first_fault"] = f"t = {t:.2f} s: {fault}"
            cols["limiting_wheel"].append(wheel)
            cols["terms"].append(terms_row)
            cols["step_ms"].append(step_ms)
            cols["solve_ms"].append(float(getattr(decision, "solve_time_ms", np.nan) or 0.0))
            cols["chassis_position"].append(_position_of(gt))
            cols["tilt_deg"].append(tilt)
            cols["tool_force"].append(force)
            cols["payload_mass"].append(payload)
            if video and k % frame_every == 0:
                note = _grab_frame(plant, frames)
                if note:
                    meta["video_note"] = note
                    video = False
            below = loads < crit.lift_threshold_n
            below_run = np.where(below, below_run + 1, 0)
            lifted_now = int(np.sum(below_run >= crit.lift_min_steps))
            if lifted_now >= 2:
                if two_lifted_since is None:
                    two_lifted_since = t
            else:
                two_lifted_since = None
            if tilt > crit.tip_angle_deg:
                meta["tipped_time"], meta["tip_reason"] = t, f"tilt {tilt:.1f} deg"
            elif two_lifted_since is not None and t - two_lifted_since > crit.tip_two_wheels_s:
                meta["tipped_time"], meta["tip_reason"] = t, "two wheels lifted"
            if bar is not None:
                bar.update(1)
            if meta["tipped_time"] is not None:
                break
    finally:
        if bar is not None:
            bar.close()
    log = {k: _stack(v, k, n_arm, len(names)) for k, v in cols.items()}
    # the nominal command over the whole planned duration, for completion
    times = np.arange(n_steps) * dt
    full = [scenario.command_at(t) for t in times]
    meta["nominal_full_twist"] = np.array([f[0] for f in full]).reshape(n_steps, 3)
    meta["nominal_full_arm_qd"] = np.array([f[1] for f in full]).reshape(n_steps, n_arm)
    return log, meta


def _vec4(x: Any) -> np.ndarray:
    if x is None:
        return np.full(4, np.nan)
    arr = np.asarray(getattr(x, "loads", x), dtype=float).reshape(-1)
    return arr[:4] if arr.size >= 4 else np.full(4, np.nan)


def _stack(rows: list[Any], key: str, n_arm: int, n_terms: int) -> np.ndarray:
    widths = {
        "nominal_twist": 3, "command_twist": 3, "measured_twist": 3, "nominal_arm_qd": n_arm,
        "command_arm_qd": n_arm, "arm_q": n_arm, "arm_qd": n_arm, "loads": 4,
        "in_contact": 4, "predicted_loads": 4, "margins": 4, "terms": n_terms,
        "chassis_position": 3, "tool_force": 3,
    }
    if key == "level":
        return np.array(rows, dtype=str) if rows else np.zeros(0, dtype=str)
    if key in ("changed", "fault"):
        return np.array(rows, dtype=bool)
    if key == "limiting_wheel":
        return np.array(rows, dtype=int)
    if key == "in_contact":
        return np.array(rows, dtype=bool).reshape(-1, 4)
    if key in widths:
        return np.array(rows, dtype=float).reshape(-1, widths[key])
    return np.array(rows, dtype=float)


def _grab_frame(plant: Any, frames: list[np.ndarray]) -> str:
    try:
        frame = plant.render(width=640, height=480)
    except TypeError:
        try:
            frame = plant.render()
        except Exception as exc:  # video is optional
            return f"video skipped: offscreen rendering unavailable ({exc})"
    except Exception as exc:  # video is optional
        return f"video skipped: offscreen rendering unavailable ({exc})"
    if frame is None:
        return "video skipped: the plant returned no frame"
    frames.append(np.asarray(frame))
    return ""


# --------------------------------------------------------------------------- summary


def completion_until(result: RunResult, steps: int, scenario: Scenario | None = None
                     ) -> tuple[float, dict[str, float]]:
    """Task completion (``completion``) of the progress a run made in its first ``steps``
    control steps, against the nominal of the whole planned duration: e.g. up to its
    first lift-off (``completion_to_lift``), or up to the first step at which a wheel's
    true load fell below a margin."""
    scenario = scenario or result.meta.get("scenario")
    log, meta = result.log, result.meta
    k = max(0, min(int(steps), log["measured_twist"].shape[0]))
    weights = ((scenario.task.path_weight, scenario.task.heading_weight,
                scenario.task.arm_weight) if scenario is not None else (1.0, 1.0, 1.0))
    return completion(meta.get("nominal_full_twist", log["nominal_twist"]),
                      meta.get("nominal_full_arm_qd", log["nominal_arm_qd"]),
                      log["measured_twist"][:k], log["arm_qd"][:k],
                      float(meta.get("dt", 0.01)), weights)


def summarise(result: RunResult, scenario: Scenario | None = None) -> dict[str, Any]:
    """Summary dict of a run: min load per wheel [N], lift-off (first time [s], wheels),
    tipped (time, reason), task completion [0-1] (also ``completion_to_lift``: the
    progress made before the first lift-off), intervention share [0-1], step times [ms]
    (mean, p50, p99, max), max tilt [deg]."""
    scenario = scenario or result.meta.get("scenario")
    log = result.log
    meta = result.meta
    crit = scenario.criteria if scenario is not None else None
    thr = crit.lift_threshold_n if crit else 1.0
    min_steps = crit.lift_min_steps if crit else 2
    loads = log["loads"]
    n = loads.shape[0]
    dt = float(meta.get("dt", 0.01))
    lifted = lift_mask(loads, thr, min_steps) if n else np.zeros((0, 4), bool)
    any_lift = lifted.any(axis=1)
    first_lift = round(float(log["time"][np.argmax(any_lift)]), 6) if any_lift.any() else None
    lift_wheel_time = {
        w: (round(float(log["time"][np.argmax(lifted[:, j])]), 6) if lifted[:, j].any()
            else None)
        for j, w in enumerate(WHEELS)
    }
    comp, parts = completion_until(result, n, scenario)
    # the progress made before the first lift-off (module docstring); the whole run if none
    comp_lift, _ = completion_until(result, int(np.argmax(any_lift)) if any_lift.any() else n,
                                    scenario)
    step = log["step_ms"]
    finite_pred = log["predicted_loads"][np.isfinite(log["predicted_loads"]).all(axis=1)] \
        if n else np.zeros((0, 4))
    err = None
    if finite_pred.shape[0] == n and n:
        err = float(np.max(np.abs(log["predicted_loads"] - loads)))
    return {
        "scenario": result.scenario,
        "controller": result.controller,
        "duration_s": float(n * dt),
        "planned_duration_s": float(meta.get("n_steps_planned", n) * dt),
        "steps": int(n),
        "min_load_n": float(loads.min()) if n else float("nan"),
        "min_load_per_wheel_n": {w: float(loads[:, j].min()) if n else float("nan")
                                 for j, w in enumerate(WHEELS)},
        "lifted": bool(any_lift.any()),
        "lift_off_time_s": first_lift,
        "lift_off_time_per_wheel_s": lift_wheel_time,
        "lifted_time_s": float(any_lift.sum() * dt),
        "tipped": meta.get("tipped_time") is not None,
        "tip_time_s": meta.get("tipped_time"),
        "tip_reason": meta.get("tip_reason", ""),
        "max_tilt_deg": float(np.max(log["tilt_deg"])) if n else float("nan"),
        "completion": comp,
        "completion_parts": parts,
        "completion_to_lift": comp_lift,
        "intervention_share": float(np.mean(log["changed"])) if n else 0.0,
        "faults": int(np.sum(log["fault"])) if n else 0,
        "step_ms_mean": float(np.mean(step)) if n else float("nan"),
        "step_ms_p50": float(np.percentile(step, 50)) if n else float("nan"),
        "p99_step_ms": float(np.percentile(step, 99)) if n else float("nan"),
        "step_ms_max": float(np.max(step)) if n else float("nan"),
        "max_prediction_error_n": err,
        "plant_error": meta.get("plant_error", ""),
        "first_fault": meta.get("first_fault", ""),
        "supervisor_error": meta.get("supervisor_error", ""),
    }


def compare_record(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The compare JSON record {scenario, controller, lifted, tipped, min_load_n,
    completion, p99_step_ms} of a summary, plus "error" when the run was cut short by a
    plant divergence or a supervisor exception (the numbers then cover the run so far)."""
    record = {k: summary[k] for k in ("scenario", "controller", "lifted", "tipped",
                                      "min_load_n", "completion", "p99_step_ms")}
    error = summary.get("supervisor_error") or summary.get("plant_error")
    if error:
        record["error"] = error
    return record
