"""Can the machine hold its margins at rest? The check made before a run starts.

A margin TOF_min,i above what wheel i carries with the machine standing still (its start
posture, payload and slope) cannot be kept by any command: a supervisor would hold the
machine for the whole run. :func:`rest_margins` evaluates the analytic loads (eqs. 64-112)
of the machine at rest,

    TOF_i^rest = TOF_i(φ, θ, ψ; ξ = 0, ξ̇ = 0; ^BM F(q_0, q̇ = 0, q̈ = 0, payload)),

and :func:`warn_if_not_held` raises a :class:`MarginWarning` naming the wheels whose rest
load lies below their margin, before anything runs.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tipguard.control.base import ControllerContext, static_wheel_load
from tipguard.physics.loads import WHEEL_NAMES
from tipguard.physics.orientation import rotation_ground_from_chassis

FloatArray = NDArray[np.float64]



class MarginWarning(UserWarning):
    """A preset's margin the machine cannot hold at rest (the run would be held)."""


@dataclass(frozen=True)
class RestMargins:
    """Wheel loads at rest against the margins.

    Attributes:
        loads: TOF_i^rest [N] (4,), FL FR RR RL.
        tof_min: TOF_min,i [N] (4,).
        static_wheel_load: W̄ = g (machine + arm mass) / 4 [N].
    """

    loads: FloatArray
    tof_min: FloatArray
    static_wheel_load: float

    @property
    def short(self) -> tuple[str, ...]:
        """Names of the wheels whose rest load is below their margin."""
        return tuple(n for n, f, m in zip(WHEEL_NAMES, self.loads, self.tof_min, strict=True)
                     if f < m)

    def message(self) -> str:
        """One line naming the short wheels, their loads and margins; "" if none."""
        if not self.short:
            return ""
        parts = ", ".join(f"{n} {self.loads[i]:.0f} N < TOF_min {self.tof_min[i]:.0f} N"
                          for i, n in enumerate(WHEEL_NAMES) if n in self.short)
        return (f"the margin cannot be held at rest ({parts}; static wheel load "
                f"{self.static_wheel_load:.0f} N): the supervisor will hold the machine; "
                "lower margin_share / margin_floor_n (or tof_min) of the preset")


def rest_margins(context: ControllerContext, tof_min: Sequence[float], arm_q: Sequence[float],
                 payload_mass: float = 0.0,
                 orientation: Sequence[float] = (0.0, 0.0, 0.0)) -> RestMargins:
    """Analytic wheel loads of the machine at rest and the margins they must keep.

    Args:
        context: The controller's machine, arm and load model.
        tof_min: TOF_min,i [N] (4,) (a controller's, margins already in newtons).
        arm_q: Arm joint positions at rest [rad, m] (nq,), clipped to the arm's range.
        payload_mass: Payload on the tool [kg].
        orientation: (φ, θ, ψ) of eq. 8 [rad] (the slope and heading).
    """
    arm = context.arm
    q = np.clip(np.asarray(arm_q, dtype=float), arm.q_min, arm.q_max)
    o = np.asarray(orientation, dtype=float).reshape(3)
    before = float(getattr(arm, "payload_mass", 0.0))
    arm.set_payload(float(payload_mass))
    try:
        zero, nq0 = np.zeros(3), np.zeros(context.nq)
        wrench = arm.wrench_on_chassis(q, nq0, nq0, rotation_ground_from_chassis(*o), zero, zero,
                                       zero, zero)
    finally:
        arm.set_payload(before)
    tof = np.asarray(context.loads.evaluate(o, zero, zero, np.asarray(wrench)).tof,
                     dtype=float)
    return RestMargins(tof, np.asarray(tof_min, dtype=float).reshape(4),
                       static_wheel_load(context))


def warn_if_not_held(margins: RestMargins, what: str = "") -> bool:
    """Issue a :class:`MarginWarning` when a wheel's rest load is below its margin.

    Returns:
        True when the warning was issued.
    """
    text = margins.message()
    if not text:
        return False
    warnings.warn(f"{what}: {text}" if what else text, MarginWarning, stacklevel=2)
    return True
