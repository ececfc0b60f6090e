"""What the supervisor decided in one control cycle (``Decision``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tipguard.observation import Command
from tipguard.supervision.plausibility import all_finite

FloatArray = NDArray[np.float64]
Level = Literal["ok", "warn", "limit", "fault"]

TWIST_NAMES: tuple[str, ...] = ("v_x", "v_y", "psi_dot")
#: a command component differing from the nominal by more than this is "changed"
CHANGE_TOL = 1e-6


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


def dominant_terms(row: FloatArray, names: Sequence[str], n: int = 3
                   ) -> tuple[tuple[str, float], ...]:
    """The ``n`` ζ terms of one wheel's row (eqs. 68-111) that lower its load most, in
    ascending value [N], as (term name, value); empty when the row is not finite."""
    if not all_finite(row):
        return ()
    values = row.tolist()
    return tuple((names[j], values[j]) for j in row.argsort()[:n].tolist())


def command_changes(command: Command, nominal: Command | None, names: Sequence[str]
                    ) -> dict[str, float]:
    """command − nominal per component that differs by more than ``CHANGE_TOL`` (twist
    components [m/s, rad/s], then arm joints [rad/s, m/s]), keyed by ``names``."""
    if nominal is None:
        return {}
    delta = ((command.twist - nominal.twist).tolist()
             + (command.arm_qd - nominal.arm_qd).tolist())
    return {name: d for name, d in zip(names, delta, strict=True)
            if abs(d) > CHANGE_TOL and math.isfinite(d)}
