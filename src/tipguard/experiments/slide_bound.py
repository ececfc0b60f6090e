"""Does a draw's ice slide provably outrun the drives? A bound from the draw's parameters.

On a scripted patch of low friction μ (the lowest scripted friction change, after the
draw's ``friction_event_scale``) of duration t_ice (until the next scripted friction
change, or the end of the scenario) on a ground of slope θ (the scenario's slope composed
with the draw's extra slope, ``composed_slope``; θ = acos(cos Φ cos Θ)), Coulomb's law
bounds the friction the tyres can exert at μ N whatever the wheels do, so the machine's
speed along the fall line grows during the patch by at least (eq. S5)

    v_fall = g max(0, sin θ − μ cos θ) t_ice   [m/s]                               (S9)

Entering the patch no faster than the nominal ever commands, v_nom = max_k |(v_x, v_y)_k|
over the scenario's timeline [m/s], its speed at the grip is at least v_fall − v_nom.
The drives roll at most v_drive = |(v_x,max, v_y,max)| in any direction of the chassis
plane (the corner of the box |v_x| ≤ v_x,max, |v_y| ≤ v_y,max of the machine file's
``twist_limit``) [m/s]. A draw with

    v_fall − v_nom > v_drive                                                        (S10)

slides faster than its drives can roll in some chassis axis when the tyres grip, whatever
any controller commands: the grip arrests the excess (eq. S6) and no chassis command can
prevent it. The campaign marks such draws ``beyond_drives`` before running them (no
simulation: the bound uses the draw and the scenario only). The bound is sufficient, not
necessary: a draw not marked may still outrun its drives (a yaw slide, a machine entering
the ice faster than the nominal, a dynamic load on the slope).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tipguard.experiments.perturbation import Perturbation, composed_slope
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import machine_from_model


@dataclass(frozen=True)
class SlideBound:
    """The bound (S9, S10) of one draw.

    Attributes:
        slope_deg: θ, the composed slope [deg].
        mu_ice: the lowest scripted friction after the draw's scale [-], None without one.
        ice_s: t_ice [s].
        v_fall: (S9) [m/s].
        v_nominal: v_nom [m/s].
        v_drive: v_drive [m/s].
        beyond_drives: (S10).
    """

    slope_deg: float
    mu_ice: float | None
    ice_s: float
    v_fall: float
    v_nominal: float
    v_drive: float
    beyond_drives: bool

    def to_dict(self) -> dict[str, Any]:
        """The record's fields (speeds [m/s], slope [deg], duration [s])."""
        return {"slope_deg": self.slope_deg, "mu_ice": self.mu_ice, "ice_s": self.ice_s,
                "v_fall_mps": self.v_fall, "v_nominal_mps": self.v_nominal,
                "v_drive_mps": self.v_drive, "beyond_drives": self.beyond_drives}


def slide_bound(scenario: Any, perturbation: Perturbation) -> SlideBound:
    """(S9, S10) of ``scenario`` (as loaded, friction changes unscaled) under the draw
    ``perturbation``."""
    phi, theta = composed_slope(math.radians(scenario.terrain.slope_phi_deg),
                                math.radians(getattr(scenario.terrain, "slope_theta_deg",
                                                     0.0)),
                                perturbation.slope, perturbation.slope_direction)
    slope = math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta))))
    changes = sorted((ev for ev in scenario.events if ev.kind == "friction"),
                     key=lambda ev: ev.t)
    mu_ice, ice_s = None, 0.0
    for k, ev in enumerate(changes):
        mu = min(2.0, perturbation.friction_event_scale * ev.mu)
        if mu_ice is None or mu < mu_ice:
            end = changes[k + 1].t if k + 1 < len(changes) else scenario.duration
            mu_ice, ice_s = mu, max(0.0, float(end) - float(ev.t))
    v_fall = 0.0
    if mu_ice is not None:
        g = machine_from_model(scenario.machine.model).g  # the model's gravity [m/s²]
        v_fall = g * max(0.0, math.sin(slope) - mu_ice * math.cos(slope)) * ice_s
    v_nominal = max((math.hypot(float(p.twist[0]), float(p.twist[1]))
                     for p in scenario.timeline), default=0.0)
    limit = describe(scenario.machine.model).twist_limit
    v_drive = math.hypot(float(limit[0]), float(limit[1]))
    return SlideBound(math.degrees(slope), mu_ice, ice_s, v_fall, v_nominal, v_drive,
                      v_fall - v_nominal > v_drive)


__all__ = ["SlideBound", "slide_bound"]
