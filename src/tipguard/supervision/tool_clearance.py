"""The tool stays above the ground: no posture in which the machine lifts itself on it.

A tool driven into the ground becomes a support: the boom's cylinder (120 kN·m on the
shipped lift joint) then jacks the chassis up on it, the way an excavator lifts its
front on the bucket, and the wheels nearest the tool leave the ground within a few
centimetres of travel (measured: front loads 11.5 kN → 0 in 0.08 s of boom lowering).
No load margin sees this coming — the analytic model has no ground under the tool — and
once the tool bears, stopping the arm (at q̈_max) comes too late. So the supervisor
checks the posture every arm command leads to.

The ground under the machine is the plane of the tyre contacts, z = −z_C in {B_C}
(``Machine.z_c``; the chassis is parallel to it, on a slope too). The tool's working
point p(q) (site ``tool_tip`` of the ``tool`` body, else the body origin) has the height
h(q) = p_z(q) + z_C above it; its rate under the arm command q̇ is the directional
derivative ḣ = (h(q + ε q̇) − h(q))/ε. A command that lowers the tool (ḣ < 0) is scaled
— every joint by one common factor, so the posture stays on the path that was
commanded, never a posture nobody asked for — such that the tool approaches the
clearance h_c no faster than with the time constant T_a::

    λ = clip((h − h_c) / (T_a (−ḣ)), 0, 1),   q̇ ← λ q̇                              (C1)

A command that raises the tool, or one far from the ground, is left as it is; a tool
already below h_c may only rise. The chassis command is never changed here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import check_real
from tipguard.physics.arm import tool_height

FloatArray = NDArray[np.float64]

#: step ε of the directional derivative [s] (q + ε q̇)
_EPS = 0.01


@dataclass(frozen=True)
class ToolClearanceConfig:
    """Settings of (C1).

    Attributes:
        clearance: h_c [m], 0 to 2: the height above the ground plane the tool's working
            point keeps.
        approach_time: T_a [s], 0.05 to 5: the time constant of its approach to h_c.
    """

    clearance: float = 0.15
    approach_time: float = 0.5

    def __post_init__(self) -> None:
        for name, lo, hi, unit in (("clearance", 0.0, 2.0, "m"),
                                   ("approach_time", 0.05, 5.0, "s")):
            object.__setattr__(self, name, check_real(
                f"ToolClearanceConfig.{name}", getattr(self, name), lo, hi,
                f"{lo:g} to {hi:g} {unit}"))


def clearance_scale(arm: Any, q: Any, qd: Any, z_c: float,
                    config: ToolClearanceConfig) -> float:
    """λ of (C1) for the arm command ``qd`` at the posture ``q`` [-], 1 when the arm
    model has no tool point (``tool_tip_position``) or the command does not lower it."""
    if not hasattr(arm, "tool_tip_position"):
        return 1.0
    qd = np.asarray(qd, dtype=float)
    if not any(qd.tolist()):
        return 1.0
    q = np.asarray(q, dtype=float)
    h = tool_height(arm, q, z_c)
    h_rate = (tool_height(arm, q + _EPS * qd, z_c) - h) / _EPS
    if h_rate >= 0.0:
        return 1.0
    return _unit_clip((h - config.clearance) / (config.approach_time * -h_rate))


def _unit_clip(x: float) -> float:
    """np.clip(x, 0, 1) of a float, branch for branch (NaN and −0 pass through)."""
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
