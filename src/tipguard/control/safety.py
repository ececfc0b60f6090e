"""The controlled stop and the fault latch.

On a fault (NaN or stale observation, a failed or timed-out QP, a controller error) the
supervisor stops the machine in a defined way and stays stopped until ``reset()``:

- arm: joint velocity commands 0 (hold the arm);
- chassis: each component of the twist ξ ramps to 0 at a deceleration
  a_j = max(λ a_max,j, a_min,j) with the largest λ ∈ [λ_floor, 1] whose predicted loads
  keep TOF_i ≥ TOF_min,i (a_min = ``stop_decel_min``, the declared floor). The loads
  are affine in ξ̇ (terms 7, 8, 11 directly, eqs. 92-99 and 108-111, and through the arm
  reaction ∂^{B_M}F/∂ξ̇), so TOF(λ) = TOF(0) + λ (TOF(1) − TOF(0)) is exact and the
  feasible λ is an interval. When no λ is feasible the one with the largest smallest
  margin is taken. When the loads cannot be evaluated (no finite observation) the fixed
  deceleration ``stop_decel`` is used.

The stop never sends the nominal command and never re-sends a stale one: each cycle's
stop command is computed from the previous *stop* command, ramping down.

A stop that knows it is sliding (``follow_the_slide``, ``still_sliding``). When the
fault is that the machine does not follow its command (``tipguard.supervision.tracking``:
a slide on ice, a locked wheel), the chassis is not where the stop command says: a stop
that commanded v_y = 0 against a sideways slide would steer the wheels straight and,
when the tyres grip again, arrest the slide at once — a lateral impulse m Δv at the
contact patches, at the new ground's friction μ g for Δv / (μ g), that trips the
machine over its downhill wheels (measured on an 8° side slope with 400 kg on the boom:
Δv = 0.2 m/s arrested at μ = 0.9 takes an uphill wheel to 0 N). The stop therefore matches
the wheels to the ground, so that Δv ≈ 0 whenever the grip returns. Each cycle it starts
from the measured twist in every component that departs from the command by more than
``SLIDE_TOLERANCE`` tol::

    ξ_start,j = ξ_meas,j   if |ξ_meas,j − ξ_prev,j| > tol_j,   else ξ_prev,j         (S3)

and decelerates it towards rest, arm held (unless the slide outruns the drives:
``tipguard.supervision.slide_stop``). While the machine still slides (some
|ξ_meas,j − ξ_prev,j| > tol_j / 2, the tyres not yet following the command) it
decelerates at the declared floor a_min (``stop_decel_min``) only::

    a_j = a_min,j  while sliding,   else the load-allowed a_j ≥ a_min,j above      (S4)

On low friction the tyres' whole grip μ N goes into the slide: braking the wheels harder
does not slow the machine (the ground does not follow them) but opens a slip Δv that the
grip arrests at once, and spends along the motion the friction that otherwise opposes
the slide's growth (measured on the shipped ice then grip: braking at the loads' rate,
the wheels lagged 0.2 m/s behind the slide at the grip and a wheel read 0 N; at a_min
every wheel kept ≥ 1000 N). Once the tyres follow again (every departure ≤ tol/2) the
stop brakes as fast as the loads allow. The measured twist is not clipped to the
preset's ``v_max`` (that bounds what the operator may ask for, not the motion the
machine already has); the drives' own limit bounds what the wheels can follow, and a
slide faster than the drives can roll (the shipped machine: |v_y| > 1 m/s) is arrested
by the difference when the tyres grip. A sensor fault (stuck, implausible, stale) never
follows: its measurement is not the motion.

Every stop of the operator honoured (``honour_slowdown``). Outside a fault the operator's
own slow-down or stop is honoured by every controller at no less than the declared
a_min: per twist component j, whenever the nominal is slower than the command sent last
cycle (|ξ_nom,j| < |ξ_prev,j|, or of the other sign),

    |ξ_j,k| ≤ max(|ξ_prev,j| − a_min,j Δt, |ξ_nom,j|)   (sign of ξ_prev,j; ξ_nom,j of
                                                         the other sign counts as 0)

so a controller that would hold a speed to protect a wheel (a gradient scheme in a turn,
where braking briefly unloads the inner rear wheel) still brings the machine to rest:
from 1.5 m/s at 0.5 m/s² within 2.25 m. A controller braking faster is left as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.control.base import ControllerConfig, ControllerContext, angles_from_rotation
from tipguard.observation import Command, Observation

#: smallest deceleration fraction of a_max the stop uses even when the loads object
LAMBDA_FLOOR = 0.1
#: a measured chassis velocity this far from the command sent is a slide, in the stop
#: of a machine that does not follow its command (v_x, v_y [m/s], ψ̇ [rad/s])
SLIDE_TOLERANCE = (0.1, 0.1, 0.1)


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
    decel = np.maximum(lam * a_max, np.minimum(np.asarray(config.stop_decel_min,
                                                          dtype=float), a_max))
    # TOF is affine in ξ̇: the loads at the floored deceleration, component by component
    loads = tof0 + d_tof_d_xidot @ (-np.sign(xi) * moving * decel)
    return decel, loads


def honour_slowdown(command: Command, nominal: Command, previous: Command,
                    decel_min: np.ndarray, control_dt: float) -> Command:
    """The command with every twist component the operator slows (|ξ_nom,j| <
    |ξ_prev,j|, or the other sign) brought towards the nominal at no less than
    ``decel_min`` [m/s², m/s², rad/s²] (module docstring); the arm command unchanged.
    Returns ``command`` itself when nothing is clipped."""
    prev = np.asarray(previous.twist, dtype=float)
    nom = np.asarray(nominal.twist, dtype=float)
    cmd = np.asarray(command.twist, dtype=float)
    sign = np.sign(prev)
    along_nom = nom * sign  # the nominal along the previous command's direction
    slowing = (sign != 0.0) & (along_nom < np.abs(prev))
    bound = np.maximum(np.abs(prev) - np.asarray(decel_min, dtype=float) * control_dt,
                       np.maximum(along_nom, 0.0))
    over = slowing & (cmd * sign > bound)
    if not over.any():
        return command
    return Command(np.where(over, sign * bound, cmd), command.arm_qd)


def stop_step(context: ControllerContext, config: ControllerConfig, obs: Observation | None,
              previous: Command, control_dt: float, sliding: bool = False) -> StopStep:
    """The next controlled-stop command from the previously sent one; ``sliding``: the
    machine still slides (``still_sliding``), decelerated at ``stop_decel_min`` only
    (eq. S4)."""
    twist = np.where(np.isfinite(previous.twist), previous.twist, 0.0)
    decel, loads = stop_deceleration(context, config, obs, twist)
    if sliding:
        decel = np.minimum(decel, np.asarray(config.stop_decel_min, dtype=float))
    step = decel * control_dt
    new_twist = np.sign(twist) * np.maximum(np.abs(twist) - step, 0.0)
    return StopStep(Command(new_twist, np.zeros(context.nq)), decel, loads)


def still_sliding(previous: Command, measured_twist: np.ndarray) -> bool:
    """True while some measured twist component departs from the command sent last
    cycle by more than half ``SLIDE_TOLERANCE`` (the tyres do not follow it yet, eq. S4)."""
    departure = np.abs(np.asarray(measured_twist, dtype=float)
                       - np.asarray(previous.twist, dtype=float))
    return bool(np.any(departure > 0.5 * np.asarray(SLIDE_TOLERANCE)))


def follow_the_slide(previous: Command, measured_twist: np.ndarray) -> Command:
    """The stop's starting command when the machine slides (eq. S3): each twist
    component whose measured value departs from ``previous`` by more than
    ``SLIDE_TOLERANCE`` is the measured one [m/s, m/s, rad/s]; the arm command unchanged.
    ``previous`` itself when none departs.

    The measured twist is not clipped to the preset's ``v_max``: that bounds what the
    operator may ask for, not the motion the machine already has. A slide faster than
    v_max followed only up to v_max would be arrested by the difference the moment the
    tyres grip; the drives' own limit bounds what the wheels can follow."""
    prev = np.asarray(previous.twist, dtype=float)
    meas = np.asarray(measured_twist, dtype=float)
    away = np.abs(meas - prev) > np.asarray(SLIDE_TOLERANCE)
    if not away.any():
        return previous
    return Command(np.where(away, meas, prev), previous.arm_qd)


def hold_command(n_arm: int) -> Command:
    """Zero twist, arm held (``Command.stop``)."""
    return Command.stop(n_arm)


__all__ = ["LAMBDA_FLOOR", "SLIDE_TOLERANCE", "FaultLatch", "StopStep", "follow_the_slide",
           "hold_command", "honour_slowdown", "still_sliding", "stop_deceleration", "stop_step"]
