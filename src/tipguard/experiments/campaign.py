"""Reliability campaign: randomised mismatched variants of the hazardous scenarios.

A variant v = (scenario s_v, perturbation p_v, seed) is drawn from the declared
distribution ``tipguard.experiments.perturbation.PerturbationRanges`` (docs/CAMPAIGN.md); the
scenarios are taken in turn (s_v = scenarios[v mod S]) and p_v = draw([seed, v]), so a
campaign is reproducible from (scenarios, N, seed, severity) alone. The severity s
multiplies the scripted payload masses and tool forces (``intensify``) so that >= 90 % of
the variants are hazardous (``DEFAULT_SEVERITY``). The distribution is conditioned on
draws a command-shaping supervisor can save (``standing_variant``): one whose machine
cannot stand at rest, that lifts a wheel left idle (every command zero, the scripted
grip or pull still applied: ``idle_lifts``), or that slides left idle (``idle_drift``),
is redrawn. Every variant runs closed loop
(``tipguard.experiments.runner.run_scenario`` on a ``PerturbedPlant``) once without supervision
(``passthrough``: is the variant hazardous?) and once per controller. The truth side of
the mismatch is hidden from the supervisor: it keeps the scenario's declared machine,
payload and COM, and sees the plant through the biased, noisy IMU and the delayed,
lagged actuators.

Statistics per controller over the N variants:

- lifted / tipped counts (the runner's criteria: ground-truth load < 1 N for >= 2 steps;
  tilt > 15° or two wheels lifted for > 0.5 s), errors (a run cut short by a plant
  divergence or a supervisor exception; counted as failures, conservatively); a variant
  whose loop could not be built at all (a job exception: bad scenario file, ...) is
  excluded from N for every controller and listed under ``excluded_variants``;
- failures k = lifted or tipped or error; the one-sided 95 % Clopper-Pearson upper bound
  p_ub on the failure rate: the p with P[Bin(N, p) <= k] = 0.05, i.e. the 0.95 quantile
  of Beta(k + 1, N − k) (for k = 0, p_ub = 1 − 0.05^(1/N) ≈ 3/N);
- margin consumed c = (TOF_min − min_t min_i N_i) / TOF_min [-] with N_i the ground-truth
  loads [N] and TOF_min the preset's nominal margin (c <= 0: the margin was never
  touched; c = 1: a wheel reached 0 N);
- task completion (``tipguard.experiments.runner.completion``), mean over the variants, and the
  completion before the first lift-off; the passthrough's mean of the latter is the
  ``reference_completion``: the share of the task the operator gets done unsupervised
  before a wheel lifts, i.e. what a supervisor that only slows or stops the operator's
  motions would keep if it stopped every one of them at that very instant (no margin,
  no stopping distance). A supervisor may beat it (slowing a turn instead of stopping
  it), but a completion goal above it asks for more than stopping in time;
- the hazardous share: the fraction of variants whose ``passthrough`` run lifts a wheel
  (>= 0.9 or the campaign does not count);
- static variants: those whose passthrough run has a wheel lifted already at t = 0 (the
  perturbed machine cannot stand there before any command: slope + payload); the
  failure counts are also given without them (``*_excluding_static``).

Runs go through ``tipguard.experiments.engine.run_many`` (local process pool or Dask), as ``tune``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.control.base import arm_mass_without_payload
from tipguard.control.presets import load_preset, preset_text, repeatable_text
from tipguard.errors import ValidationError
from tipguard.experiments.campaign_config import (
    ESTIMATOR_SUFFIX,
    HELD_WINDOW_S,
    QUICK_DURATIONS,
    REFERENCE,
    CampaignConfig,
)
from tipguard.experiments.campaign_summary import (
    summarise_campaign,
)
from tipguard.experiments.engine import run_many
from tipguard.experiments.metrics import completion_until
from tipguard.experiments.perturbation import (
    Fault,
    Perturbation,
    PerturbationRanges,
    PerturbedPlant,
    actual_robot_xml,
    draw_perturbation,
    perturbed_plant_config,
    scripted_variant,
    write_scene,
)
from tipguard.experiments.report import jsonable
from tipguard.experiments.report import write_json as write_report_json
from tipguard.experiments.runner import (
    make_supervisor,
    run_scenario,
    supervisor_machine,
    variant_robot_xml,
)
from tipguard.experiments.scenario import Scenario, TimelineEntry
from tipguard.experiments.scenario_file import load_scenario
from tipguard.experiments.slide_bound import slide_bound
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import default_model_path, machine_from_model
from tipguard.simulation.plant import Plant
from tipguard.supervision.estimation import PayloadEstimator
from tipguard.supervision.robust import RobustSupervisor
from tipguard.supervision.uncertainty import UncertaintyBounds


# --------------------------------------------------------------------------- one run
def intensify(scenario: Any, severity: float) -> Any:
    """The scenario with every scripted payload mass × s (clipped to the machine's
    payload limit, that of the plant: ``MachineDescription.payload_limit_kg``; declared
    masses scaled alike) and every tool force × s [N]."""
    if severity == 1.0:
        return scenario
    limit = describe(scenario.machine.model).payload_limit_kg

    def mass(m: float) -> float:
        return min(limit, m * severity)

    events = []
    for ev in scenario.events:
        if ev.kind == "payload":
            ev = dataclasses.replace(ev, mass=mass(ev.mass), declared_mass=None
                                     if ev.declared_mass is None else mass(ev.declared_mass))
        elif ev.kind == "tool_force":
            ev = dataclasses.replace(ev, force=tuple(severity * f for f in ev.force))
        events.append(ev)
    machine = dataclasses.replace(scenario.machine,
                                  payload_mass=mass(scenario.machine.payload_mass))
    return dataclasses.replace(scenario, machine=machine, events=tuple(events))


#: a variant must stand at rest: every wheel carries at least this after settling [N]
STANDING_MIN_LOAD_N = 1.0
#: redraws allowed before a variant that cannot stand is kept (and counted) anyway
MAX_REDRAWS = 20


def build_variant_plant(scenario: Any, perturbation: Perturbation, *,
                        faults: tuple[Fault, ...] = ()) -> PerturbedPlant:
    """The perturbed plant of one variant (``actual_robot_xml``,
    ``perturbed_plant_config``), wrapped in its sensing/actuation side."""
    with tempfile.TemporaryDirectory(prefix="tipguard-campaign-") as tmp:
        folder = Path(tmp)
        declared = _declared_robot(scenario, folder) or default_model_path()
        z_c = float(machine_from_model(declared).z_c)
        actual = folder / "robot_actual.xml"
        actual.write_text(actual_robot_xml(scenario, perturbation, z_c), encoding="utf-8")
        scene = write_scene(scenario, actual, folder, "actual")
        plant = Plant(perturbed_plant_config(scenario, perturbation, scene))
    return PerturbedPlant(plant, perturbation, faults=faults)


def rest_min_load(plant: Any) -> float:
    """Smallest ground-truth wheel load of ``plant`` at rest after ``reset`` [N] (the
    initial posture and payload, settled with a zero command)."""
    plant.reset()
    return float(np.min(np.asarray(plant.ground_truth().wheel_loads, dtype=float)))


#: scripted events that load a machine whatever its operator does (a payload gripped, a
#: tool pulled): the disturbances an idle machine must survive (``idle_lifts``)
DISTURBANCE_EVENTS: tuple[str, ...] = ("payload", "tool_force")
#: idle run of a scenario without disturbance events [s]: the settled machine left alone
#: (a draw that barely stands lifts within a fraction of a second: measured 0.15 s)
IDLE_WITHOUT_EVENTS_S = 1.0


def idle_scenario(scenario: Any) -> Any:
    """``scenario`` with every command zero from t = 0 and its events kept: the machine
    left alone by its operator (the whole duration with ``DISTURBANCE_EVENTS``, else the
    first ``IDLE_WITHOUT_EVENTS_S``)."""
    rest = TimelineEntry(0.0, (0.0, 0.0, 0.0), tuple(0.0 for _ in scenario.arm_q0))
    duration = scenario.duration
    if not any(ev.kind in DISTURBANCE_EVENTS for ev in scenario.events):
        duration = min(duration, IDLE_WITHOUT_EVENTS_S)
    return dataclasses.replace(scenario, timeline=(rest,), duration=duration)


def idle_run(scenario: Any, perturbation: Perturbation) -> Any:
    """The perturbed machine left idle (``idle_scenario``, unsupervised): its RunResult.
    Runs on a plant of its own (``run_scenario`` closes the plant)."""
    idle = idle_scenario(scenario)
    plant = build_variant_plant(idle, perturbation)
    return run_scenario(idle, REFERENCE, progress=False, plant_factory=lambda _s: plant)


def idle_lifts(scenario: Any, perturbation: Perturbation) -> bool:
    """Whether the perturbed machine, idle (``idle_run``), has a wheel lifted — by the
    scenario's scripted disturbances alone, or because it barely stands: the runner's
    lift criterion (ground-truth load < 1 N for >= 2 steps) on the plant's contact
    forces."""
    return bool(idle_run(scenario, perturbation).summary["lifted"])


def idle_drift(result: Any, scenario: Any) -> float:
    """How far the idle machine's chassis moved over the ground [m] (the horizontal
    distance of its COM from where it stood at t = 0, largest over the run) before the
    scenario's first scripted friction change: with every command zero, a machine that
    stands moves millimetres (its springs settle); one whose tyres cannot hold it on the
    slope slides (extra slope beyond the friction's angle, μ < tan α)."""
    position = np.asarray(result.log["chassis_position"], dtype=float)
    t = np.asarray(result.log["time"], dtype=float)
    changes = [ev.t for ev in scenario.events if ev.kind == "friction"]
    keep = t < min(changes) if changes else np.ones(t.size, dtype=bool)
    if position.shape[0] == 0 or not keep.any():
        return 0.0
    moved = position[keep, :2] - position[0, :2]
    return float(np.max(np.linalg.norm(moved, axis=1)))


#: drift of the idle machine that makes a draw one that slides at rest [m]
#: (``idle_drift``; a standing machine moves a few millimetres)
IDLE_SLIDE_M = 0.1


def unfit_reason(scenario: Any, perturbation: Perturbation, plant: Any,
                 idle: bool = True) -> str | None:
    """Why a draw is no test of a supervisor that shapes the operator's commands, or
    None: "static" (a wheel < ``STANDING_MIN_LOAD_N`` at rest, before any command);
    with ``idle`` (``idle_run``, every command zero) "idle" (a wheel lifted: by the
    scripted payload or tool force, or a machine that barely stands) or "slides" (the
    chassis moved more than ``IDLE_SLIDE_M`` before any scripted friction change: its
    tyres cannot hold it on the drawn slope, so no command keeps it in place)."""
    if rest_min_load(plant) < STANDING_MIN_LOAD_N:
        return "static"
    if idle:
        result = idle_run(scenario, perturbation)
        if result.summary["lifted"]:
            return "idle"
        if idle_drift(result, scenario) > IDLE_SLIDE_M:
            return "slides"
    return None


def standing_variant(scenario: Any, perturbation: Perturbation, key: Sequence[int],
                     ranges: PerturbationRanges, *, idle: bool = False
                     ) -> tuple[Perturbation, int, Any, tuple[str, ...]]:
    """The declared distribution conditioned on a machine that stands (``unfit_reason``).

    A perturbed machine that already has a wheel below ``STANDING_MIN_LOAD_N`` at t = 0,
    before any command (steep extra slope + heavy payload) — and, with ``idle``, one
    that the scenario's scripted disturbances lift while it stands idle (a 1000 kg log
    gripped on a 14° slope, a 2.1 kN pull on the tool) — is no test of a supervisor that
    only slows or holds the operator's motions: whatever it does with the commands, the
    wheel lifts. The draw is rejected and redrawn from ``[*key, a]``, a = 1, 2, ... (at
    most ``MAX_REDRAWS``; after that the last draw is kept and fails as it will).
    Returns (perturbation, redraws a, its plant, the reason of each redraw).
    """
    variant = scripted_variant(scenario, perturbation)
    plant = build_variant_plant(variant, perturbation)
    reasons: list[str] = []
    while len(reasons) < MAX_REDRAWS:
        reason = unfit_reason(variant, perturbation, plant, idle)
        if reason is None:
            break
        reasons.append(reason)
        perturbation = draw_perturbation([*key, len(reasons)], ranges)
        variant = scripted_variant(scenario, perturbation)
        plant.close()
        plant = build_variant_plant(variant, perturbation)
    return perturbation, len(reasons), plant, tuple(reasons)


def _declared_robot(scenario: Any, folder: Path) -> Path | None:
    """The declared machine's variant MJCF written to ``folder`` (``variant_robot_xml``);
    None for the shipped machine as it is."""
    if not scenario.is_variant:
        return None
    declared = folder / "robot_declared.xml"
    declared.write_text(variant_robot_xml(scenario), encoding="utf-8")
    return declared


def build_variant_loop(scenario: Any, perturbation: Perturbation, controller: str | Path,
                       *, estimator: bool = False, sized_margins: bool = False,
                       faults: tuple[Fault, ...] = (), plant: Any = None
                       ) -> tuple[PerturbedPlant, Any]:
    """(perturbed plant, supervisor) of one variant (``plant``: one already built by
    ``build_variant_plant`` for this perturbation).

    The supervisor is built from the scenario's declared machine (its own variant MJCF
    when ``supervisor_knows_variant``, else the shipped model); the plant from the
    perturbed machine (``actual_robot_xml``) and ``perturbed_plant_config``.
    """
    wrapped = plant if plant is not None else build_variant_plant(scenario, perturbation,
                                                                  faults=faults)
    with tempfile.TemporaryDirectory(prefix="tipguard-campaign-") as tmp:
        sup = make_supervisor(scenario, controller, _declared_robot(scenario, Path(tmp)))
    if estimator:
        bounds = None
        if sized_margins:
            bounds = UncertaintyBounds.campaign_default()
        sup = RobustSupervisor(sup, PayloadEstimator(sup.arm), uncertainty=bounds)
    return wrapped, sup


def margin_consumed(min_load: float, tof_min: float) -> float:
    """(TOF_min − min load) / TOF_min [-] (module docstring)."""
    if not (math.isfinite(min_load) and tof_min > 0.0):
        return float("nan")
    return (tof_min - min_load) / tof_min


#: the margin a run of a controller without ``tof_min`` is reported against [N]
UNKNOWN_MARGIN_N = 2000.0


def preset_margin(controller: str | Path, static_wheel_load: float) -> float:
    """The lowest TOF_min,i [N] of a preset on a machine of static wheel load W̄ [N]:
    its margins resolved for the machine (``ControllerConfig.for_machine``), as the
    controller built from it keeps them; ``UNKNOWN_MARGIN_N`` for a custom controller
    without ``tof_min``."""
    try:
        _, config = load_preset(controller)
        return float(np.min(np.asarray(config.for_machine(static_wheel_load).tof_min,
                                       dtype=float)))
    except Exception:  # a custom controller without tof_min
        return UNKNOWN_MARGIN_N


def supervisor_margin(sup: Any) -> float:
    """The lowest TOF_min,i [N] a built supervisor's controller keeps before any cycle
    moves it (``Supervisor.tof_min0``: the preset's margins resolved for the machine);
    ``UNKNOWN_MARGIN_N`` for a supervisor without one."""
    margin = getattr(sup, "tof_min0", None)
    if margin is None:
        return UNKNOWN_MARGIN_N
    return float(np.min(np.asarray(margin, dtype=float)))


def declared_wheel_load(scenario: Any) -> float:
    """W̄ [N] of the machine a scenario's supervisor is built from (``build_variant_loop``):
    g (machine + arm mass) / 4 (``Machine.static_wheel_load``)."""
    with tempfile.TemporaryDirectory(prefix="tipguard-campaign-") as tmp:
        machine, arm = supervisor_machine(scenario, _declared_robot(scenario, Path(tmp)))
    return float(machine.static_wheel_load(arm_mass_without_payload(arm)))


@dataclass(frozen=True)
class CampaignJob:
    """One closed-loop run of one variant with one controller (picklable, callable)."""

    index: int
    scenario: Any  # a Scenario (snapshot taken when planned) or a scenario name/path
    perturbation: Perturbation
    controller: str
    estimator: bool = False
    sized_margins: bool = False
    duration: float | None = None
    label: str = ""
    severity: float = 1.0
    preset_text: str = ""
    redraw_key: tuple[int, ...] | None = None
    ranges: PerturbationRanges | None = None
    redraw_idle: bool = False
    redraws: int = 0
    redraw_reasons: tuple[str, ...] = ()
    #: the TOF_min [N] ``completion_to_margin`` is measured against (None: the preset's
    #: own); the passthrough job carries the supervised presets' lowest
    margin_n: float | None = None

    def __call__(self) -> dict[str, Any]:
        return run_variant(self)


@dataclass(frozen=True)
class ConditionJob:
    """The conditioning of one variant (``standing_variant``), run once for all of its
    jobs (``conditioned_variants``); returns (perturbation, redraws, reasons)."""

    index: int
    scenario: Any  # a Scenario
    perturbation: Perturbation
    key: tuple[int, ...]
    ranges: PerturbationRanges
    idle: bool
    severity: float

    def __call__(self) -> tuple[Perturbation, int, tuple[str, ...]]:
        scenario = intensify(self.scenario, self.severity)
        p, redraws, plant, reasons = standing_variant(scenario, self.perturbation, self.key,
                                                      self.ranges, idle=self.idle)
        plant.close()
        return p, redraws, reasons


def run_variant(job: CampaignJob) -> dict[str, Any]:
    """Run one job in this process; returns its record (summary subset + variant)."""
    t0 = time.perf_counter()
    base = job.scenario if isinstance(job.scenario, Scenario) else load_scenario(job.scenario)
    scenario = intensify(base, job.severity)
    with tempfile.TemporaryDirectory(prefix="tipguard-preset-") as tmp:
        controller: str | Path = job.controller
        if job.preset_text:  # the snapshot taken when the campaign was planned
            controller = Path(tmp) / f"{Path(job.controller).stem}.toml"
            controller.write_text(job.preset_text, encoding="utf-8")
        perturbation, redraws, built, reasons = (job.perturbation, job.redraws, None,
                                                 job.redraw_reasons)
        if job.redraw_key is not None:
            perturbation, redraws, built, reasons = standing_variant(
                scenario, job.perturbation, job.redraw_key,
                job.ranges if job.ranges is not None else PerturbationRanges(),
                idle=job.redraw_idle)
        scenario = scripted_variant(scenario, perturbation)
        plant, sup = build_variant_loop(scenario, perturbation, controller,
                                        estimator=job.estimator,
                                        sized_margins=job.sized_margins, plant=built)
        tof_min = supervisor_margin(sup)
    result = run_scenario(scenario, job.controller, progress=False, duration=job.duration,
                          plant_factory=lambda _s: plant, supervisor=sup)
    s = result.summary
    # the progress made before a wheel's true load first fell below the margin
    margin = tof_min if job.margin_n is None else float(job.margin_n)
    below = np.flatnonzero(np.min(result.log["loads"], axis=1) < margin)
    to_margin, _ = completion_until(
        result, int(below[0]) if below.size else result.log["loads"].shape[0])
    held = held_before(result.log, s["lift_off_time_s"]) if s["lifted"] else None
    error = s.get("plant_error") or s.get("supervisor_error") or ""
    record: dict[str, Any] = {
        "variant": job.index,
        "scenario": scenario.name,
        "controller": job.label or job.controller,
        "lifted": bool(s["lifted"]),
        "tipped": bool(s["tipped"]),
        "lift_off_time_s": s["lift_off_time_s"],
        "min_load_n": float(s["min_load_n"]),
        "margin_consumed": margin_consumed(float(s["min_load_n"]), tof_min),
        "completion": float(s["completion"]),
        "completion_to_lift": float(s["completion_to_lift"]),
        "completion_to_margin": float(to_margin),
        "ok_while_lifted_steps": int(s.get("ok_while_lifted_steps", 0)),
        "first_fault": s.get("first_fault", ""),
        "error": error,
        "duration_s": float(s["duration_s"]),
        "p99_step_ms": float(s["p99_step_ms"]),
        "wall_s": time.perf_counter() - t0,
        "perturbation": perturbation.to_dict(),
        "redraws": redraws,
        "redraw_reasons": list(reasons),
        "held_at_lift": held,
        "slide_bound": slide_bound(base, perturbation).to_dict(),
    }
    estimate = getattr(sup, "estimate", None)
    if estimate is not None and hasattr(estimate, "mass"):
        record["payload_estimate_kg"] = float(estimate.mass)
    return record


def held_before(log: Mapping[str, Any], t_lift: float | None,
                window: float = HELD_WINDOW_S) -> bool | None:
    """True when every command sent in the ``window`` before ``t_lift`` was zero (|ξ|,
    |q̇| < 1e-3): the wheel lifted with the machine held still, driven by something no
    slowing or holding of the operator's motion could change (a payload picked up, a
    tool pull, the terrain). None without a lift-off time."""
    if t_lift is None:
        return None
    t = np.asarray(log["time"], dtype=float)
    k = int(np.searchsorted(t, float(t_lift) - 1e-9))
    lo = max(0, k - round(window / max(float(t[1] - t[0]), 1e-9))) if t.size > 1 else 0
    if k - lo < 1:
        return False
    cmd = np.hstack([np.asarray(log["command_twist"], dtype=float)[lo:k],
                     np.asarray(log["command_arm_qd"], dtype=float)[lo:k]])
    return bool(np.all(np.abs(cmd) < 1e-3))


def preset_snapshot(controllers: Sequence[str], repeatable: bool = False
                    ) -> dict[str, str]:
    """The TOML text of each controller preset now, its ``base`` resolved (jobs carry it,
    so a preset edited while a campaign runs cannot mix two versions into one figure,
    and a worker needs no other file); ``repeatable``: on the solver's iteration budget
    alone (``presets.repeatable_text``)."""
    text = repeatable_text if repeatable else preset_text
    names = {REFERENCE, *controllers}
    return {c: text(c) for c in names}


def preset_digests(snapshot: Mapping[str, str]) -> dict[str, str]:
    """sha256 (first 12 hex digits) of each preset snapshot, for the report."""
    return {k: hashlib.sha256(v.encode()).hexdigest()[:12] for k, v in snapshot.items()}


def campaign_jobs(config: CampaignConfig, snapshot: Mapping[str, str] | None = None,
                  conditioned: Mapping[int, tuple[Perturbation, int, tuple[str, ...]]]
                  | None = None) -> list[CampaignJob]:
    """All jobs of a campaign: variant-major, labels in ``config.run_labels()`` order;
    ``snapshot`` (``preset_snapshot``) pins the preset texts (default: those of now,
    ``config.repeatable`` applied); ``conditioned`` (``conditioned_variants``) gives the
    already conditioned draws — a variant missing from it is conditioned in each of its
    jobs (``redraw_key``)."""
    if snapshot is None:
        snapshot = preset_snapshot(config.controllers, config.repeatable)
    conditioned = conditioned or {}
    scenarios = {s: load_scenario(s) for s in config.scenarios}
    reference_margin = {name: _reference_margin(config.controllers, snapshot, scenario)
                        for name, scenario in scenarios.items()}
    jobs = []
    for v in config.indices:
        name, p = config.variant(v)
        scenario = scenarios[name]
        duration = QUICK_DURATIONS.get(scenario.name) if config.quick else None
        key = (config.seed, v) if config.redraw_static else None
        redraws, reasons = 0, ()
        if key is not None and v in conditioned:
            p, redraws, reasons = conditioned[v]
            key = None
        for label in config.run_labels():
            est = label.endswith(ESTIMATOR_SUFFIX)
            controller = label[: -len(ESTIMATOR_SUFFIX)] if est else label
            jobs.append(CampaignJob(v, scenario, p, controller, est,
                                    config.sized_margins and est, duration, label,
                                    config.severity, snapshot.get(controller, ""), key,
                                    config.ranges,
                                    config.redraw_static and config.redraw_idle,
                                    redraws, tuple(reasons),
                                    reference_margin[name] if label == REFERENCE
                                    else None))
    return jobs


def _reference_margin(controllers: Sequence[str], snapshot: Mapping[str, str],
                      scenario: Any) -> float | None:
    """The lowest TOF_min [N] of the supervised presets (their snapshot texts where
    given), resolved for the scenario's declared machine (``preset_margin``): the margin
    of the passthrough's ``completion_to_margin``; None when only passthrough runs (its
    own reporting TOF_min then)."""
    if all(c == REFERENCE for c in controllers):
        return None
    wheel_load = declared_wheel_load(scenario)
    margins = []
    with tempfile.TemporaryDirectory(prefix="tipguard-preset-") as tmp:
        for c in controllers:
            if c == REFERENCE:
                continue
            path: str | Path = c
            if snapshot.get(c):
                path = Path(tmp) / f"{Path(c).stem}.toml"
                path.write_text(snapshot[c], encoding="utf-8")
            margins.append(preset_margin(path, wheel_load))
    return min(margins) if margins else None


def conditioned_variants(config: CampaignConfig, *, engine: str = "local",
                         address: str | None = None, workers: int = 2
                         ) -> dict[int, tuple[Perturbation, int, tuple[str, ...]]]:
    """The conditioned draw of every variant (``standing_variant``), computed once per
    variant through ``tipguard.experiments.engine.run_many`` (each job would otherwise repeat the
    idle run). Empty without ``redraw_static``; a variant whose conditioning failed is
    left out (its jobs then condition it themselves and report the error)."""
    if not config.redraw_static:
        return {}
    scenarios = {s: load_scenario(s) for s in config.scenarios}
    jobs = []
    for v in config.indices:
        name, p = config.variant(v)
        jobs.append(ConditionJob(v, scenarios[name], p, (config.seed, v), config.ranges,
                                 config.redraw_idle, config.severity))
    out = run_many(jobs, engine=engine, address=address, workers=workers)
    return {job.index: (r[0], int(r[1]), tuple(r[2])) for job, r in zip(jobs, out, strict=True)
            if isinstance(r, tuple | list) and len(r) == 3}


def run_campaign(config: CampaignConfig, *, engine: str = "local", address: str | None = None,
                 workers: int = 2, progress: bool = False,
                 records_path: str | Path | None = None) -> dict[str, Any]:
    """Run a campaign through ``tipguard.experiments.engine.run_many``; returns the summary dict
    with
    the per-run records under ``"runs"`` (also written as JSON lines to
    ``records_path`` when given)."""
    snapshot = preset_snapshot(config.controllers, config.repeatable)
    t0 = time.perf_counter()
    conditioned = conditioned_variants(config, engine=engine, address=address,
                                       workers=workers)
    jobs = campaign_jobs(config, snapshot, conditioned)
    out = run_many(jobs, engine=engine, address=address, workers=workers, progress=progress)
    records: list[dict[str, Any]] = []
    for job, rec in zip(jobs, out, strict=True):
        rec = dict(rec) if isinstance(rec, Mapping) else {"error": repr(rec)}
        rec.setdefault("variant", job.index)
        rec.setdefault("controller", job.label)
        rec.setdefault("scenario", getattr(job.scenario, "name", str(job.scenario)))
        records.append(rec)
    summary = summarise_campaign(records, config)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["engine"] = engine
    summary["presets_sha256"] = preset_digests(snapshot)
    summary["runs"] = records
    if records_path is not None:
        path = Path(records_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(json.dumps(jsonable(r)) + "\n" for r in records),
                        encoding="utf-8")
    return summary


def load_records(paths: Sequence[str | Path]) -> list[dict[str, Any]]:
    """Read run records from ``runs.jsonl`` files (or folders containing one)."""
    records: list[dict[str, Any]] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            path = path / "runs.jsonl"
        if not path.is_file():
            raise ValidationError("runs file", str(p), "a runs.jsonl file or its folder")
        records.extend(json.loads(line) for line in path.read_text(encoding="utf-8")
                       .splitlines() if line.strip())
    return records


def write_json(summary: Mapping[str, Any], path: str | Path, *, include_runs: bool = True
               ) -> Path:
    """Write the campaign JSON (``runs`` included unless ``include_runs`` is False)."""
    return write_report_json({k: v for k, v in summary.items() if include_runs or k != "runs"},
                             path)


__all__ = [
    "CampaignJob",
    "build_variant_loop",
    "campaign_jobs",
    "intensify",
    "load_records",
    "margin_consumed",
    "preset_snapshot",
    "run_campaign",
    "run_variant",
    "write_json",
]
