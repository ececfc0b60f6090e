"""The controlled stop and the fault latch.

On a fault (NaN or stale observation, a failed or timed-out QP, a controller error) the
supervisor stops the machine in a defined way and stays stopped until ``reset()``:

- arm: joint velocity commands 0 (hold the arm);
- chassis: each component of the twist ξ ramps to 0 at a deceleration a = λ a_max with
  the largest λ ∈ [λ_floor, 1] whose predicted loads keep TOF_i ≥ TOF_min,i. The loads
  are affine in ξ̇ (terms 7, 8, 11 directly, eqs. 92-99 and 108-111, and through the arm
  reaction ∂^{B_M}F/∂ξ̇), so TOF(λ) = TOF(0) + λ (TOF(1) − TOF(0)) is exact and the
  feasible λ is an interval. When no λ is feasible the one with the largest smallest
  margin is taken. When the loads cannot be evaluated (no finite observation) the fixed
  deceleration ``stop_decel`` is used.

The stop never sends the nominal command and never re-sends a stale one: each cycle's
stop command is computed from the previous *stop* command, ramping down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.control.base import ControllerConfig, ControllerContext, angles_from_rotation
from tipguard.observation import Command, Observation

#: smallest deceleration fraction of a_max the stop uses even when the loads object
LAMBDA_FLOOR = 0.1


@dataclass(frozen=True)
class StopStep:
    """One cycle of the controlled stop.

    Attributes:
        command: the stop command (arm held, twist ramping to 0).
        decel: the chassis deceleration used per component [m/s², m/s², rad/s²].
        predicted_loads: TOF at that deceleration [N], or None without a model.
    """

    command: Command
    decel: np.ndarray
    predicted_loads: np.ndarray | None


class FaultLatch:
    """Latched fault state: the first reason is kept until ``reset()``."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self.count = 0

    @property
    def latched(self) -> bool:
        return self.reason is not None

    def trip(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason
        self.count += 1

    def reset(self) -> None:
        self.reason = None


def stop_deceleration(context: ControllerContext, config: ControllerConfig,
                      obs: Observation | None, twist: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray | None]:
    """The stop deceleration magnitudes per ξ component and the predicted loads.

    Args:
        obs: a finite observation (or None: fixed ``stop_decel``).
        twist: the twist currently commanded [m/s, m/s, rad/s].
    """
    a_max = np.asarray(config.a_max, dtype=float)
    fixed = np.minimum(np.asarray(config.stop_decel, dtype=float), a_max)
    moving = np.abs(twist) > 1e-9
    if obs is None or not obs.is_finite() or not np.any(moving):
        return fixed, None
    try:
        orientation = angles_from_rotation(obs.rotation)
        xi = np.asarray(twist, dtype=float)
        lin = context.arm.linearise(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation,
                                    xi, np.zeros(3))
        ev = context.loads.evaluate(orientation, xi, np.zeros(3), lin.wrench)
        d_tof_d_xidot = ev.d_xi_dot + ev.d_wrench @ np.asarray(lin.d_xi_dot)
        direction = -np.sign(xi) * moving * a_max  # ξ̇ at λ = 1
        tof0 = np.asarray(ev.tof, dtype=float)
        slope = d_tof_d_xidot @ direction
    except Exception:  # the stop must not fail: fall back to the fixed deceleration
        return fixed, None
    if not np.all(np.isfinite(tof0)) or not np.all(np.isfinite(slope)):
        return fixed, None
    tof_min = np.asarray(config.tof_min, dtype=float)
    lambdas = np.linspace(LAMBDA_FLOOR, 1.0, 19)
    margins = (tof0[None, :] + lambdas[:, None] * slope[None, :]) - tof_min[None, :]
    worst = margins.min(axis=1)
    feasible = np.nonzero(worst >= 0.0)[0]
    k = int(feasible[-1]) if feasible.size else int(np.argmax(worst))
    lam = float(lambdas[k])
    return lam * a_max, tof0 + lam * slope


def stop_step(context: ControllerContext, config: ControllerConfig, obs: Observation | None,
              previous: Command, control_dt: float) -> StopStep:
    """The next controlled-stop command from the previously sent one."""
    twist = np.where(np.isfinite(previous.twist), previous.twist, 0.0)
    decel, loads = stop_deceleration(context, config, obs, twist)
    step = decel * control_dt
    new_twist = np.sign(twist) * np.maximum(np.abs(twist) - step, 0.0)
    return StopStep(Command(new_twist, np.zeros(context.nq)), decel, loads)


def hold_command(n_arm: int) -> Command:
    """Zero twist, arm held (``Command.stop``)."""
    return Command.stop(n_arm)


__all__ = ["LAMBDA_FLOOR", "FaultLatch", "StopStep", "hold_command", "stop_deceleration",
           "stop_step"]
