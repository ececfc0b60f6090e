"""What a randomised reliability campaign runs (``CampaignConfig``) and its constants."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tipguard.errors import ValidationError
from tipguard.experiments.perturbation import Perturbation, PerturbationRanges, draw_perturbation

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
#: hazards of conditions the model does not foresee: ground that grips again under a
#: sliding machine, a slope crossed while slewing the load, a boom heavier than modelled
CONDITION_SCENARIOS: tuple[str, ...] = (
    "ice_then_grip", "slope_crossing_slew", "heavy_boom_reach",
)
#: the shipped hazardous scenarios, the campaign's default
HAZARDOUS_SCENARIOS: tuple[str, ...] = (REACH_AND_DRIVE_SCENARIOS + CONTACT_SCENARIOS
                                        + CONDITION_SCENARIOS)
#: ``--quick`` slices [s]: the nominal passthrough lift-off time + 1.5 s (measured:
#: 3.92, 4.67, 2.69, 8.28, 3.47, 6.43, 6.05 s; 1.8, 4.2, 5.2 s for the contact
#: scenarios; 4.21, 7.83, 4.98 s for the condition scenarios), or the whole scenario
QUICK_DURATIONS: dict[str, float] = {
    "diagonal_reach_turn": 5.5, "downhill_brake": 6.2, "kerb_strike": 4.2,
    "overreach_pickup": 9.0, "side_slope_slew": 5.0, "tool_snag": 8.0, "turn_at_speed": 7.5,
    "tool_into_ground": 3.5, "downhill_unfold": 7.0, "support_released": 7.0,
    "ice_then_grip": 5.8, "slope_crossing_slew": 9.4, "heavy_boom_reach": 6.5,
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


#: how long the sent command must have been zero before a lift-off for ``held_at_lift`` [s]
HELD_WINDOW_S = 0.5
