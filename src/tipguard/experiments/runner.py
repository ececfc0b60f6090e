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

The run is judged by :mod:`tipguard.experiments.metrics`.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time as _time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tipguard.control.rest_margins import rest_margins, warn_if_not_held
from tipguard.errors import ConfigError, ValidationError
from tipguard.experiments.metrics import (
    RunResult,
    centre_of_pressure,
    ground_normal,
    summarise,
)
from tipguard.experiments.report import write_report
from tipguard.experiments.scenario import Scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_machine, machine_from_model
from tipguard.models.contract_model import contract_model_path
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import scene_path
from tipguard.observation import Command
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig
from tipguard.simulation.scenes import scene_with_robot
from tipguard.supervision.supervisor import Supervisor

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
    m = scenario.machine
    if source is None:
        with tempfile.TemporaryDirectory(prefix="tipguard-variant-") as tmp:
            return variant_robot_xml(scenario, contract_model_path(describe(m.model), tmp))
    tree = ET.parse(source)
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
    """Build the MuJoCo plant of a scenario (``tipguard.simulation.plant.Plant``)."""
    return Plant(PlantConfig(**plant_config_kwargs(scenario, None if scene is None
                                                   else str(scene))))


def make_supervisor(scenario: Scenario, controller: str | Path,
                    robot: str | Path | None = None) -> Any:
    """``Supervisor.from_preset(controller, machine, arm)``: the machine and arm are read
    from ``robot`` (the variant's MJCF) when the scenario lets the supervisor know the
    variant, else from the shipped model; the drive limit from the scenario's machine
    file (its ``twist_limit``, what the plant's drives roll at most)."""
    machine, arm = supervisor_machine(scenario, robot)
    return Supervisor.from_preset(controller, machine, arm, control_dt=scenario.control_dt,
                                  drive_limit=describe(scenario.machine.model).twist_limit)


def supervisor_machine(scenario: Scenario, robot: str | Path | None = None
                       ) -> tuple[Any, Any]:
    """(``Machine``, ``ArmModel``) the supervisor of a scenario is built from: ``robot``
    (the variant's MJCF) when the scenario lets the supervisor know the variant, else the
    shipped model (``make_supervisor``)."""
    if robot is not None and scenario.machine.supervisor_knows_variant:
        return load_machine(robot, description=describe(scenario.machine.model))
    return load_machine()


def build_closed_loop(scenario: Scenario, controller: str | Path,
                      supervisor: Any | None = None) -> tuple[Any, Any]:
    """(plant, supervisor) of a scenario, machine variant applied to both (a given
    ``supervisor`` is used as is)."""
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
    machine = getattr(supervisor, "machine", None)  # a stand-in supervisor may have none
    if machine is None:
        machine = machine_from_model()
    return np.asarray(machine.p_wheels_in_chassis, dtype=float)[:, :2].copy()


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
        return WHEEL_NAMES.index(w) if w in WHEEL_NAMES else 0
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
        video: Render an MP4 offscreen into ``out_dir``. MuJoCo picks its OpenGL backend
            when it is first imported: on a machine without a display, set
            ``MUJOCO_GL=egl`` (or call :func:`tipguard.simulation.rendering.prepare_offscreen_gl`)
            before importing tipguard's simulator.
        progress: Show a tqdm progress bar (on a terminal only).
        duration: Run only the first ``duration`` [s] (a slice, e.g. for tests).
        plant_factory: Builds the plant from the scenario (default ``make_plant``).
        supervisor: A ready supervisor (default ``Supervisor.from_preset``).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    controller = str(controller_preset or scenario.default_controller)
    if duration is not None:
        scenario = dataclasses.replace(scenario, duration=min(scenario.duration, duration))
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
        result.files = write_report(result, out_dir, frames=frames if video else None)
    return result


def warn_margin_at_rest(scenario: Scenario, sup: Any) -> str:
    """Warn (``MarginWarning``) before the run when the supervisor's margins exceed what a
    wheel carries at rest in the scenario's start posture, payload and slope
    (``tipguard.control.rest_margins``); returns the warning text ("" if none or when
    the supervisor has no controller context)."""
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


@dataclass
class _Inputs:
    """What the runner last applied to the plant (events, payload, tool force)."""

    pending_friction: list[Any]
    payload_events: list[Any]
    payload: float
    planned: float = 0.0
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def of(cls, scenario: Scenario) -> _Inputs:
        return cls([ev for ev in scenario.events if ev.kind == "friction"],
                   [ev for ev in scenario.events if ev.kind == "payload"],
                   scenario.machine.payload_mass)

    def apply(self, scenario: Scenario, plant: Any, t: float) -> None:
        """Step 1 of the module docstring: the events, payload, planned payload and tool
        force due at t [s]."""
        while self.pending_friction and self.pending_friction[0].t <= t + 1e-12:
            plant.set_friction(self.pending_friction.pop(0).mu)
        mass = scenario.payload_at(t)
        if mass != self.payload:
            current = [ev for ev in self.payload_events if ev.t <= t + 1e-12][-1]
            declared = current.declared_mass
            if declared is not None and current.ramp > 0.0:
                declared = mass + (declared - current.mass)
            plant.set_payload(mass, np.asarray(current.com_offset, dtype=float),
                              None if declared is None else max(0.0, declared))
            self.payload = mass
        planned = scenario.planned_payload_at(t)
        if planned != self.planned:  # a planned lift announced (or gripped)
            plant.set_planned_payload(planned)
            self.planned = planned
        force = scenario.tool_force_at(t)
        if not np.array_equal(force, self.force):
            plant.set_tool_force(force)
            self.force = force


@dataclass
class _TipJudge:
    """The tip-over criteria of ``scenario.Criteria`` applied step by step."""

    criteria: Any
    below_run: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=int))
    two_lifted_since: float | None = None

    def verdict(self, loads: np.ndarray, tilt: float, t: float) -> str | None:
        """The tip reason at t [s] (tilt beyond ``tip_angle_deg``, or two wheels lifted
        for longer than ``tip_two_wheels_s``), or None."""
        crit = self.criteria
        self.below_run = np.where(loads < crit.lift_threshold_n, self.below_run + 1, 0)
        if int(np.sum(self.below_run >= crit.lift_min_steps)) >= 2:
            if self.two_lifted_since is None:
                self.two_lifted_since = t
        else:
            self.two_lifted_since = None
        if tilt > crit.tip_angle_deg:
            return f"tilt {tilt:.1f} deg"
        if self.two_lifted_since is not None and t - self.two_lifted_since > crit.tip_two_wheels_s:
            return "two wheels lifted"
        return None


def _record(cols: dict[str, list[Any]], meta: dict[str, Any], t: float, nominal: Command,
            decision: Any, obs: Any, gt: Any, n_arm: int, extra: dict[str, Any]) -> None:
    """Append one control step to the log columns (``LOG_FIELDS``)."""
    command = decision.command
    cols["time"].append(t)
    cols["nominal_twist"].append(nominal.twist)
    cols["nominal_arm_qd"].append(nominal.arm_qd)
    cols["command_twist"].append(np.asarray(command.twist, dtype=float))
    cols["command_arm_qd"].append(np.asarray(command.arm_qd, dtype=float)[:n_arm])
    cols["measured_twist"].append(np.asarray(obs.twist, dtype=float))
    cols["arm_q"].append(np.asarray(obs.arm_q, dtype=float)[:n_arm])
    cols["arm_qd"].append(np.asarray(obs.arm_qd, dtype=float)[:n_arm])
    cols["loads"].append(extra["loads"])
    cols["in_contact"].append(np.asarray(gt.in_contact, dtype=bool).reshape(4))
    cols["predicted_loads"].append(_vec4(getattr(decision, "predicted_loads", None)))
    cols["margins"].append(_vec4(getattr(decision, "margins", None)))
    cols["level"].append(str(getattr(decision, "level", "")))
    cols["changed"].append(bool(getattr(decision, "changed", False)))
    fault = getattr(decision, "fault", None)
    cols["fault"].append(bool(fault))
    if fault and not meta.get("first_fault"):
        meta["first_fault"] = f"t = {t:.2f} s: {fault}"
    cols["limiting_wheel"].append(extra["wheel"])
    cols["terms"].append(extra["terms"])
    cols["step_ms"].append(extra["step_ms"])
    cols["solve_ms"].append(float(getattr(decision, "solve_time_ms", np.nan) or 0.0))
    cols["chassis_position"].append(_position_of(gt))
    cols["tilt_deg"].append(extra["tilt"])
    cols["tool_force"].append(extra["force"])
    cols["payload_mass"].append(extra["payload"])


def _loop(
    scenario: Scenario, plant: Any, sup: Any, progress: bool, video: bool,
    frames: list[np.ndarray],
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Steps 1-4 of the module docstring until the end, a tip-over or an error."""
    names = TERM_NAMES
    n_steps = scenario.n_steps
    dt = scenario.control_dt
    n_arm = len(scenario.arm_q0)
    n_ground = ground_normal(math.radians(scenario.terrain.slope_phi_deg),
                             math.radians(scenario.terrain.slope_theta_deg))
    cols: dict[str, list[Any]] = {k: [] for k in LOG_FIELDS if k != "cop"}
    reset_out = plant.reset()
    obs = reset_out if reset_out is not None and hasattr(reset_out, "arm_q") else \
        plant.observation()
    inputs = _Inputs.of(scenario)
    judge = _TipJudge(scenario.criteria)
    previous = Command(np.asarray(obs.twist, dtype=float), np.zeros(n_arm))
    meta: dict[str, Any] = {"tipped_time": None, "tip_reason": "", "plant_error": "",
                            "supervisor_error": "",
                            "dt": dt, "term_names": names, "n_steps_planned": n_steps,
                            "arm_joints": tuple(scenario.arm_joints)}
    frame_every = max(1, round((1.0 / 25.0) / dt))
    bar = tqdm(total=n_steps, desc=f"{scenario.name}", unit="step", leave=False,
               disable=None) if progress else None  # None: no bar unless on a terminal
    try:
        for k in range(n_steps):
            t = round(k * dt, 9)
            inputs.apply(scenario, plant, t)
            nominal = Command(*scenario.command_at(t))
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
            _record(cols, meta, t, nominal, decision, obs, gt, n_arm,
                    {"loads": loads, "wheel": wheel, "terms": terms_row, "step_ms": step_ms,
                     "tilt": tilt, "force": inputs.force, "payload": inputs.payload})
            if video and k % frame_every == 0:
                note = _grab_frame(plant, frames)
                if note:
                    meta["video_note"] = note
                    video = False
            reason = judge.verdict(loads, tilt, t)
            if reason is not None:
                meta["tipped_time"], meta["tip_reason"] = t, reason
            if bar is not None:
                bar.update(1)
            if meta["tipped_time"] is not None:
                break
    finally:
        if bar is not None:
            bar.close()
    log = {k: _stack(v, k, n_arm, len(names)) for k, v in cols.items()}
    meta["nominal_full_twist"], meta["nominal_full_arm_qd"] = _planned_nominal(scenario, n_arm)
    return log, meta


def _planned_nominal(scenario: Scenario, n_arm: int) -> tuple[np.ndarray, np.ndarray]:
    """The nominal command over the whole planned duration (for completion)."""
    n_steps = scenario.n_steps
    times = np.arange(n_steps) * scenario.control_dt
    full = [scenario.command_at(t) for t in times]
    return (np.array([f[0] for f in full]).reshape(n_steps, 3),
            np.array([f[1] for f in full]).reshape(n_steps, n_arm))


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


