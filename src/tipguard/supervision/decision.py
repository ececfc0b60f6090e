"""What the supervisor decided in one control cycle (``Decision``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tipguard.observation import Command

FloatArray = NDArray[np.float64]
Level = Literal["ok", "warn", "limit", "fault"]


@dataclass(frozen=True)
class Decision:
    """What the supervisor decided in one control cycle.

    Attributes:
        command: the command to send.
        predicted_loads: TOF_i predicted for this command (eq. 112) [N], FL, FR, RR, RL.
        margins: TOF_i − TOF_min,i [N].
        limiting_wheel: the wheel with the smallest margin ("FL", "FR", "RR", "RL").
        dominant_terms: the three ζ terms (eqs. 68-111) of the limiting wheel that lower
            its load most (ascending value), as (term name, value [N]).
        level: "ok" | "warn" (margin < warn_margin) | "limit" (command changed to keep
            the loads) | "fault" (controlled stop, latched).
        changed: command − nominal per changed component (ξ names and arm joint names).
        solve_time_ms: controller time this cycle [ms].
        fault: the fault reason, or None.
        plan: predicted smallest wheel load per horizon node [N] (MPC), or None.
        info: controller diagnostics.
    """

    command: Command
    predicted_loads: FloatArray
    margins: FloatArray
    limiting_wheel: str
    dominant_terms: tuple[tuple[str, float], ...]
    level: Level
    changed: dict[str, float]
    solve_time_ms: float
    fault: str | None = None
    plan: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)
