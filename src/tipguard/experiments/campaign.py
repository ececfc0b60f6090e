"""Reliability campaign: randomised mismatched variants of the hazardous scenarios.

A variant v = (scenario s_v, perturbation p_v, seed) is drawn from the declared
distribution ``tipguard.experiments.perturbation.PerturbationRanges`` (docs/CAMPAIGN.md); the
scenarios are taken in turn (s_v = scenarios[v mod S]) and p_v = draw([seed, v]), so a
campaign is reproducible from (scenarios, N, seed, severity) alone. The severity s
multiplies the scripted payload masses and tool forces (``intensify``) so that >= 90 % of
the variants are hazardous (``DEFAULT_SEVERITY``). The distribution is conditioned on
draws a command-shaping supervisor can save (``standing_variant``): one whose machine
cannot stand at rest, or that lifts a wheel left idle (every command zero, the scripted
grip or pull still applied: ``idle_lifts``), is redrawn. Every variant runs closed loop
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.control.presets import load_preset, preset_text, repeatable_text
from tipguard.errors import ValidationError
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
    write_scene,
)
from tipguard.experiments.report import jsonable
from tipguard.experiments.report import write_json as write_report_json
from tipguard.experiments.runner import make_supervisor, run_scenario, variant_robot_xml
from tipguard.experiments.scenario import Scenario, TimelineEntry, load_scenario
from tipguard.models.mjcf import default_model_path, machine_from_model
from tipguard.simulation.plant import Plant
from tipguard.supervision.estimation import PayloadEstimator
from tipguard.supervision.robust import RobustSupervisor
from tipguard.supervision.uncertainty import UncertaintyBounds

#: hazards of driving and reaching (each lifts a wheel with passthrough as written)
REACH_AND_DRIVE_SCENARIOS: tuple[str, ...] = (
    "diagonal_reach_turn", "downhill_brake", "kerb_strike", "overreach_pickup",
    "side_slope_slew", "tool_snag", "turn_at_speed",
)
#: hazards of contact and of forces the model does not contain: the tool driven into the
#: ground, a posture nobody commanded, a support or pull that vanishes at once
CONTACT_SCENARIOS: tuple[str, ...] = (
    "tool_into_ground", "downhill_unfold", "support_released",
)
#: the shipped hazardous scenarios, the campaign's default
HAZARDOUS_SCENARIOS: tuple[str, ...] = REACH_AND_DRIVE_SCENARIOS + CONTACT_SCENARIOS
#: ``--quick`` slices [s]: the nominal passthrough lift-off time + 1.5 s (measured:
#: 3.92, 4.67, 2.69, 8.28, 3.47, 6.43, 6.05 s; 1.8, 4.2, 5.2 s for the contact
#: scenarios), or the whole scenario
QUICK_DURATIONS: dict[str, float] = {
    "diagonal_reach_turn": 5.5, "downhill_brake": 6.2, "kerb_strike": 4.2,
    "overreach_pickup": 9.0, "side_slope_slew": 5.0, "tool_snag": 8.0, "turn_at_speed": 7.5,
    "tool_into_ground": 3.5, "downhill_unfold": 7.0, "support_released": 7.0,
}
#: the unsupervised reference run of every variant
REFERENCE = "passthrough"
#: suffix of a controller run with the payload estimator
ESTIMATOR_SUFFIX = "+est"
#: default severity: hazardous share (passthrough lifts a wheel) measured over 70 variants,
#: seed 0: 0.64 at s = 1.0, 0.87 at 1.25, 0.93 at 1.4
DEFAULT_SEVERITY = 1.4
#: the issue's minimum share of hazardous variants
MIN_HAZARDOUS_SHARE = 0.9


# --------------------------------------------------------------------------- statistics
def _binom_cdf(k: int, n: int, p: float) -> float:
    """P[Bin(n, p) <= k], summed in log space (exact for the n of a campaign)."""
    if p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 1.0 if k >= n else 0.0
    lp, lq = math.log(p), math.log1p(-p)
    terms = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp
             + (n - j) * lq for j in range(k + 1)]
    top = max(terms)
    return min(1.0, math.exp(top) * sum(math.exp(t - top) for t in terms))


def clopper_pearson_upper(failures: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound on a failure probability [-].

    The p_ub with P[Bin(n, p_ub) <= failures] = 1 − confidence (bisection on the exact
    binomial CDF, 60 halvings); k = n gives 1; k = 0 has the closed form
    1 − (1 − confidence)^(1/n).

    Raises:
        ValidationError: n < 1, failures outside 0..n, confidence outside (0, 1).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValidationError("n", n, "an integer >= 1")
    if isinstance(failures, bool) or not isinstance(failures, (int, np.integer)) \
            or not 0 <= failures <= n:
        raise ValidationError("failures", failures, f"an integer 0..{n}")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValidationError("confidence", confidence, "in (0, 1)")
    k, n = int(failures), int(n)
    if k == n:
        return 1.0
    alpha = 1.0 - confidence
    lo, hi = k / n, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _binom_cdf(k, n, mid) > alpha:
            lo = mid
        else:
            hi = mid
    return hi


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs.

    Attributes:
        scenarios: scenario names or paths, taken in turn.
        controllers: supervised controller presets (``passthrough`` always runs too).
        variants: N, the number of variants (>= 1).
        seed: campaign seed; variant v draws its perturbation from ``[seed, v]``.
        ranges: the declared distribution.
        estimator: "off", "on" (controllers run through the payload estimator,
            ``tipguard.supervision.estimation.RobustSupervisor``) or "both" (each controller twice;
            the estimator runs are reported as ``<controller>+est``).
        sized_margins: also size TOF_min per cycle for the declared uncertainty
            (``tipguard.supervision.uncertainty.sized_margins``,
            ``UncertaintyBounds.campaign_default``)
            in the estimator runs.
        quick: run the ``QUICK_DURATIONS`` slice of each scenario.
        first_variant: index of the first variant (a long campaign can run in chunks
            v in [first_variant, first_variant + variants) and be merged).
        severity: factor s on every scripted payload mass and tool force of the scenarios
            (``intensify``; payloads clipped to the plant's 1000 kg): the shipped
            scenarios lift a wheel only just, and the perturbations (lower friction,
            actuation lag, slopes) remove that hazard in a third of the variants at s = 1;
            s is raised until >= 90 % of the variants are hazardous (``DEFAULT_SEVERITY``,
            docs/CAMPAIGN.md).
        redraw_static: condition the distribution on a machine that stands at rest
            (``standing_variant``: a draw with a wheel lifted at t = 0 is redrawn).
        redraw_idle: (with ``redraw_static``) also on a machine that survives its
            scenario while idle (``idle_lifts``: a draw that lifts a wheel with every
            command zero — a gripped payload, a tool pull, or a machine that barely
            stands — is redrawn).
        repeatable: run the presets on the solver's iteration budget alone (no CPU
            deadline or time-out: ``presets.repeatable_text``): every run is then a
            function of its draw, the same on any machine and under any load, but the
            real-time budget is not enforced. Off (the default): the presets as shipped.
    """

    scenarios: tuple[str, ...] = HAZARDOUS_SCENARIOS
    controllers: tuple[str, ...] = ("tof_mpc",)
    variants: int = 30
    seed: int = 0
    ranges: PerturbationRanges = field(default_factory=PerturbationRanges)
    estimator: str = "off"
    sized_margins: bool = False
    quick: bool = False
    first_variant: int = 0
    severity: float = DEFAULT_SEVERITY
    redraw_static: bool = True
    redraw_idle: bool = True
    repeatable: bool = False

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValidationError("CampaignConfig.scenarios", self.scenarios,
                                  "at least one scenario")
        object.__setattr__(self, "scenarios", tuple(str(s) for s in self.scenarios))
        object.__setattr__(self, "controllers", tuple(str(c) for c in self.controllers))
        v = self.variants
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 10**6:
            raise ValidationError("CampaignConfig.variants", v, "an integer 1..1e6")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValidationError("CampaignConfig.seed", self.seed, "an integer >= 0")
        f = self.first_variant
        if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or f < 0:
            raise ValidationError("CampaignConfig.first_variant", f, "an integer >= 0")
        if self.estimator not in ("off", "on", "both"):
            raise ValidationError("CampaignConfig.estimator", self.estimator,
                                  "'off', 'on' or 'both'")
        sev = self.severity
        if isinstance(sev, bool) or not isinstance(sev, (int, float)) or not (
                math.isfinite(sev) and 0.5 <= sev <= 3.0):
            raise ValidationError("CampaignConfig.severity", sev, "0.5 to 3")
        for key in ("sized_margins", "quick", "redraw_static", "redraw_idle", "repeatable"):
            if not isinstance(getattr(self, key), bool):
                raise ValidationError(f"CampaignConfig.{key}", getattr(self, key),
                                      "True or False")
        if not isinstance(self.ranges, PerturbationRanges):
            raise ValidationError("CampaignConfig.ranges", self.ranges, "PerturbationRanges")

    def variant(self, index: int) -> tuple[str, Perturbation]:
        """(scenario, perturbation) of variant ``index``."""
        return (self.scenarios[index % len(self.scenarios)],
                draw_perturbation([self.seed, index], self.ranges))

    @property
    def indices(self) -> range:
        """The variant indices of this campaign."""
        return range(self.first_variant, self.first_variant + self.variants)

    def run_labels(self) -> tuple[str, ...]:
        """Result keys: passthrough, then each controller (and ``+est`` twins)."""
        labels = [REFERENCE]
        for c in self.controllers:
            if c == REFERENCE:
                continue
            if self.estimator in ("off", "both"):
                labels.append(c)
            if self.estimator in ("on", "both"):
                labels.append(c + ESTIMATOR_SUFFIX)
        return tuple(labels)


# --------------------------------------------------------------------------- one run
def intensify(scenario: Any, severity: float) -> Any:
    """The scenario with every scripted payload mass × s (clipped to 1000 kg, the plant's
    limit; declared masses scaled alike) and every tool force × s [N]."""
    if severity == 1.0:
        return scenario

    def mass(m: float) -> float:
        return min(1000.0, m * severity)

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
        if scenario.is_variant:
            declared = folder / "robot_declared.xml"
            declared.write_text(variant_robot_xml(scenario), encoding="utf-8")
        else:
            declared = Path(scenario.machine.model or default_model_path()).resolve()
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


def idle_lifts(scenario: Any, perturbation: Perturbation) -> bool:
    """Whether the perturbed machine, idle (``idle_scenario``, unsupervised), has a wheel
    lifted — by the scenario's scripted disturbances alone, or because it barely stands:
    the runner's lift criterion (ground-truth load < 1 N for >= 2 steps) on the plant's
    contact forces. Runs on a plant of its own (``run_scenario`` closes the plant)."""
    idle = idle_scenario(scenario)
    plant = build_variant_plant(idle, perturbation)
    result = run_scenario(idle, REFERENCE, progress=False, plant_factory=lambda _s: plant)
    return bool(result.summary["lifted"])


def unfit_reason(scenario: Any, perturbation: Perturbation, plant: Any,
                 idle: bool = True) -> str | None:
    """Why a draw is no test of a supervisor that shapes the operator's commands, or
    None: "static" (a wheel < ``STANDING_MIN_LOAD_N`` at rest, before any command) or
    "idle" (with ``idle``: ``idle_lifts``, a wheel lifted with every command zero: by the
    scripted payload or tool force, or a machine that barely stands)."""
    if rest_min_load(plant) < STANDING_MIN_LOAD_N:
        return "static"
    if idle and idle_lifts(scenario, perturbation):
        return "idle"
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
    plant = build_variant_plant(scenario, perturbation)
    reasons: list[str] = []
    while len(reasons) < MAX_REDRAWS:
        reason = unfit_reason(scenario, perturbation, plant, idle)
        if reason is None:
            break
        reasons.append(reason)
        perturbation = draw_perturbation([*key, len(reasons)], ranges)
        plant.close()
        plant = build_variant_plant(scenario, perturbation)
    return perturbation, len(reasons), plant, tuple(reasons)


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
        declared = None
        if scenario.is_variant:
            declared = Path(tmp) / "robot_declared.xml"
            declared.write_text(variant_robot_xml(scenario), encoding="utf-8")
        sup = make_supervisor(scenario, controller, declared)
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


def _preset_tof_min(controller: str | Path) -> float:
    try:
        _, config = load_preset(controller)
        return float(np.min(np.asarray(config.tof_min, dtype=float)))
    except Exception:  # a custom controller without tof_min: report against 2 kN
        return 2000.0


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
        plant, sup = build_variant_loop(scenario, perturbation, controller,
                                        estimator=job.estimator,
                                        sized_margins=job.sized_margins, plant=built)
        tof_min = _preset_tof_min(controller)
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
        "first_fault": s.get("first_fault", ""),
        "error": error,
        "duration_s": float(s["duration_s"]),
        "p99_step_ms": float(s["p99_step_ms"]),
        "wall_s": time.perf_counter() - t0,
        "perturbation": perturbation.to_dict(),
        "redraws": redraws,
        "redraw_reasons": list(reasons),
        "held_at_lift": held,
    }
    estimate = getattr(sup, "estimate", None)
    if estimate is not None and hasattr(estimate, "mass"):
        record["payload_estimate_kg"] = float(estimate.mass)
    return record


#: how long the sent command must have been zero before a lift-off for ``held_at_lift`` [s]
HELD_WINDOW_S = 0.5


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
    reference_margin = _reference_margin(config.controllers, snapshot)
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
                                    reference_margin if label == REFERENCE else None))
    return jobs


def _reference_margin(controllers: Sequence[str], snapshot: Mapping[str, str]
                      ) -> float | None:
    """The lowest TOF_min [N] of the supervised presets (their snapshot texts where
    given): the margin of the passthrough's ``completion_to_margin``; None when only
    passthrough runs (its own reporting TOF_min then)."""
    margins = []
    with tempfile.TemporaryDirectory(prefix="tipguard-preset-") as tmp:
        for c in controllers:
            if c == REFERENCE:
                continue
            path: str | Path = c
            if snapshot.get(c):
                path = Path(tmp) / f"{Path(c).stem}.toml"
                path.write_text(snapshot[c], encoding="utf-8")
            margins.append(_preset_tof_min(path))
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


# --------------------------------------------------------------------------- statistics
def _setup_error(rec: Mapping[str, Any]) -> bool:
    """A job that could not even build its loop (bad scenario file, missing model): not a
    controller outcome; the variant is excluded from every controller's statistics."""
    return "traceback" in rec or str(rec.get("error", "")).startswith("missing")


def _failed(rec: Mapping[str, Any]) -> bool:
    return bool(rec.get("lifted")) or bool(rec.get("tipped")) or bool(rec.get("error"))


def summarise_campaign(records: Sequence[Mapping[str, Any]], config: CampaignConfig
                       ) -> dict[str, Any]:
    """The campaign JSON: {"variants", "hazardous_share", "results": {controller: {...}}}
    plus extras (distribution, counts over the hazardous variants only, per scenario)."""
    by_label: dict[str, dict[int, Mapping[str, Any]]] = {}
    for rec in records:
        label = str(rec.get("controller", "?"))
        by_label.setdefault(label, {})[int(rec.get("variant", -1))] = rec
    excluded = sorted({v for v in config.indices for label in config.run_labels()
                       if _setup_error(by_label.get(label, {}).get(
                           v, {"error": "missing result"}))})
    valid = [v for v in config.indices if v not in set(excluded)]
    n = len(valid)
    ref = by_label.get(REFERENCE, {})
    hazardous = {v for v in valid if ref[v].get("lifted") and not ref[v].get("error")}
    static = {v for v in hazardous if ref[v].get("lift_off_time_s") == 0.0}
    redrawn = sorted(v for v in valid if int(ref[v].get("redraws", 0) or 0) > 0)
    reasons = [str(x) for v in valid for x in ref[v].get("redraw_reasons", ()) or ()]
    share = len(hazardous) / n if n else float("nan")
    results: dict[str, Any] = {}
    for label in config.run_labels():
        recs = by_label.get(label, {})
        rows = [recs[v] for v in valid]
        lifted = sum(bool(r.get("lifted")) for r in rows)
        tipped = sum(bool(r.get("tipped")) for r in rows)
        errors = sum(bool(r.get("error")) for r in rows)
        failures = sum(_failed(r) for r in rows)
        comp = np.array([r.get("completion", np.nan) for r in rows], dtype=float)
        comp_lift = _completion_to_lift(rows)
        comp_margin = np.array([r.get("completion_to_margin", np.nan) for r in rows],
                               dtype=float)
        cons = np.array([r.get("margin_consumed", np.nan) for r in rows], dtype=float)
        mins = np.array([r.get("min_load_n", np.nan) for r in rows], dtype=float)
        haz_rows = [r for r in rows if int(r.get("variant", -1)) in hazardous]
        haz_fail = sum(_failed(r) for r in haz_rows)
        faulted = sum(bool(r.get("first_fault")) for r in rows)
        held = sum(bool(r.get("held_at_lift")) for r in rows)
        dyn_rows = [r for r in rows if int(r.get("variant", -1)) not in static]
        dyn_fail = sum(_failed(r) for r in dyn_rows)
        per_scenario: dict[str, dict[str, Any]] = {}
        for key in sorted({str(r.get("scenario", "?")) for r in rows}):
            sc_rows = [r for r in rows if str(r.get("scenario", "?")) == key]
            sc_comp = np.array([r.get("completion", np.nan) for r in sc_rows], dtype=float)
            per_scenario[key] = {
                "runs": len(sc_rows),
                "lifted": sum(bool(r.get("lifted")) for r in sc_rows),
                "tipped": sum(bool(r.get("tipped")) for r in sc_rows),
                "completion_mean": _nan_stat(np.nanmean, sc_comp),
                "completion_to_lift_mean": _mean_of_all(_completion_to_lift(sc_rows)),
                "completion_to_margin_mean": _mean_of_all(np.array(
                    [r.get("completion_to_margin", np.nan) for r in sc_rows], dtype=float)),
            }
        results[label] = {
            "lifted": int(lifted),
            "tipped": int(tipped),
            "failure_rate_ub95": clopper_pearson_upper(int(failures), n) if n else None,
            "completion_mean": float(np.nanmean(comp)) if np.isfinite(comp).any() else None,
            "failures": int(failures),
            "errors": int(errors),
            "failure_rate": failures / n if n else None,
            "completion_min": float(np.nanmin(comp)) if np.isfinite(comp).any() else None,
            "completion_to_lift_mean": _mean_of_all(comp_lift),
            "completion_to_margin_mean": _mean_of_all(comp_margin),
            "margin_consumed_mean": _nan_stat(np.nanmean, cons),
            "margin_consumed_max": _nan_stat(np.nanmax, cons),
            "min_load_n_min": _nan_stat(np.nanmin, mins),
            "min_load_n_p05": _nan_stat(lambda a: np.nanpercentile(a, 5), mins),
            "latched_fault_runs": int(faulted),
            "lifted_while_held": int(held),
            "hazardous_variants": len(haz_rows),
            "hazardous_failures": int(haz_fail),
            "hazardous_failure_rate_ub95": (clopper_pearson_upper(int(haz_fail),
                                                                  len(haz_rows))
                                            if haz_rows else None),
            "static_variants": len(static),
            "failures_excluding_static": int(dyn_fail),
            "failure_rate_ub95_excluding_static": (clopper_pearson_upper(
                int(dyn_fail), len(dyn_rows)) if dyn_rows else None),
            "per_scenario": per_scenario,
        }
    reference = results.get(REFERENCE, {})
    return {
        "variants": n,
        "hazardous_share": share,
        "reference_completion": reference.get("completion_to_lift_mean"),
        "margin_reference_completion": reference.get("completion_to_margin_mean"),
        "variants_requested": config.variants,
        "excluded_variants": excluded,
        "redrawn_variants": len(redrawn),
        "redraws_total": int(sum(int(ref[v].get("redraws", 0) or 0) for v in valid)),
        "redraws_static": reasons.count("static"),
        "redraws_idle": reasons.count("idle"),
        "results": results,
        "counts": share >= MIN_HAZARDOUS_SHARE,
        "config": {
            "scenarios": list(config.scenarios), "controllers": list(config.controllers),
            "seed": config.seed, "estimator": config.estimator,
            "sized_margins": config.sized_margins, "quick": config.quick,
            "first_variant": config.first_variant, "severity": config.severity,
            "redraw_static": config.redraw_static, "redraw_idle": config.redraw_idle,
            "repeatable": config.repeatable,
        },
        "distribution": dataclasses.asdict(config.ranges),
        "distribution_text": config.ranges.describe(),
    }


def _nan_stat(fn: Any, arr: np.ndarray) -> float | None:
    return float(fn(arr)) if np.isfinite(arr).any() else None


def _mean_of_all(arr: np.ndarray) -> float | None:
    """The mean, or None unless every value is known (finite)."""
    return float(np.mean(arr)) if arr.size and np.isfinite(arr).all() else None


def _completion_to_lift(rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """Completion before the first lift-off of each record (its completion when it did
    not lift; NaN for a record written before the field existed that did lift)."""
    out = []
    for r in rows:
        value = r.get("completion_to_lift")
        if value is None:
            value = r.get("completion", np.nan) if not r.get("lifted") else np.nan
        out.append(value)
    return np.array(out, dtype=float)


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


#: What the columns of :func:`format_table` mean, printed under it.
COLUMN_NOTES: tuple[str, ...] = (
    "  lifted / tipped / errors: runs with a wheel lifted / tipped over / cut short",
    f"  held: of the lifted runs, those whose command was zero for {HELD_WINDOW_S:g} s "
    "before the lift-off (nothing the supervisor slows could have caused it)",
    "  ub95: one-sided 95 % upper bound on the failure rate (Clopper-Pearson)",
    "  compl. %: mean task completion; to lift %: the same counted up to the first "
    "lift-off",
    "  consumed: mean share of TOF_min used, (TOF_min - lowest load) / TOF_min "
    "(1 = a wheel at 0 N)",
    "  min N: the lowest ground-truth wheel load of all runs [N]",
    "  by scenario: reference = passthrough's completion up to its first lift-off; "
    "at margin = up to a true load's first fall below TOF_min",
)


def format_table(summary: Mapping[str, Any]) -> str:
    """A plain-text table of the per-controller figures."""
    lines = [
        f"variants {summary['variants']}, hazardous share "
        f"{summary['hazardous_share']:.3f} (>= {MIN_HAZARDOUS_SHARE} to count: "
        f"{'yes' if summary.get('counts') else 'NO'}); "
        f"{summary.get('redrawn_variants', 0)} variants redrawn "
        f"({summary.get('redraws_static', 0)} draws that cannot stand at rest, "
        f"{summary.get('redraws_idle', 0)} lifted while idle); "
        f"{'controller':<22}{'lifted':>7}{'held':>6}{'tipped':>7}{'errors':>7}{'ub95':>8}"
        f"{'compl. %':>9}{'to lift %':>10}{'consumed':>10}{'min N':>9}",
    ]
    for label, r in summary["results"].items():
        comp = r["completion_mean"]
        cons = r["margin_consumed_mean"]
        mn = r["min_load_n_min"]
        ub = r["failure_rate_ub95"]
        lines.append(
            f"{label:<22}{r['lifted']:>7}{r.get('lifted_while_held', 0):>6}"
            f"{r['tipped']:>7}{r['errors']:>7}"
            f"{(ub if ub is not None else math.nan):>8.3f}"
            f"{100 * (comp if comp is not None else math.nan):>9.1f}"
            f"{100 * _or_nan(r.get('completion_to_lift_mean')):>10.1f}"
            f"{(cons if cons is not None else math.nan):>10.3f}"
            f"{(mn if mn is not None else math.nan):>9.0f}")
    lines += COLUMN_NOTES
    ref = summary.get("reference_completion")
    if ref is not None:
        lines.append(
            f"{REFERENCE} completes {100 * ref:.1f} % of the task before its first "
            "lift-off: what stopping every motion at that very instant would keep")
    at_margin = summary.get("margin_reference_completion")
    if at_margin is not None:
        lines.append(
            f"{REFERENCE} completes {100 * at_margin:.1f} % of the task before a wheel's "
            "true load first falls below its TOF_min: what stopping every motion there "
            "would keep")
    lines += _scenario_completion_lines(summary["results"])
    return "\n".join(lines)


def _scenario_completion_lines(results: Mapping[str, Any]) -> list[str]:
    """Mean completion per scenario and controller, next to the passthrough's completion
    before its first lift-off ("reference") and before a true load first fell below
    TOF_min ("at margin")."""
    scenarios = sorted({name for r in results.values() for name in r.get("per_scenario", {})})
    if len(scenarios) < 2:
        return []
    labels = [label for label in results if label != REFERENCE]
    head = f"{'completion [%] by scenario':<27}{'runs':>2}{'reference':>11}{'at margin':>11}"
    head += "".join(f"{label:>{max(len(label) + 2, 9)}}" for label in labels)
    lines = [head]
    for name in scenarios:
        ref = results.get(REFERENCE, {}).get("per_scenario", {}).get(name, {})
        runs = max(int(r.get("per_scenario", {}).get(name, {}).get("runs", 0))
                   for r in results.values())
        row = (f"{name:<24}{runs:>5}"
               f"{100 * _or_nan(ref.get('completion_to_lift_mean')):>11.1f}"
               f"{100 * _or_nan(ref.get('completion_to_margin_mean')):>11.1f}")
        for label in labels:
            value = results[label].get("per_scenario", {}).get(name, {}).get("completion_mean")
            row += f"{100 * _or_nan(value):>{max(len(label) + 2, 9)}.1f}"
        lines.append(row)
    return lines


def _or_nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def write_json(summary: Mapping[str, Any], path: str | Path, *, include_runs: bool = True
               ) -> Path:
    """Write the campaign JSON (``runs`` included unless ``include_runs`` is False)."""
    return write_report_json({k: v for k, v in summary.items() if include_runs or k != "runs"},
                             path)


__all__ = [
    "HAZARDOUS_SCENARIOS",
    "QUICK_DURATIONS",
    "CampaignConfig",
    "CampaignJob",
    "build_variant_loop",
    "campaign_jobs",
    "clopper_pearson_upper",
    "format_table",
    "intensify",
    "load_records",
    "margin_consumed",
    "preset_snapshot",
    "run_campaign",
    "run_variant",
    "summarise_campaign",
    "write_json",
]
