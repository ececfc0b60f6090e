"""Low-level wheel controller: chassis twist ξ → steering angles and wheel speeds.

Implements the kinematics of Petrović & Mattila 2022, eqs. 15-34, for a four-wheel
independently steered and driven chassis (numpy only, no MuJoCo). With the wheel contact
point i at (x_i, y_i) in {B_C} (FL (l2, w), FR (l2, −w), RR (−l1, −w), RL (−l1, w)) and
ξ = (v_x, v_y, ψ̇), the rigid-body velocity of the contact point is v + ω × r:

    V_i cos β_i = v_x − y_i ψ̇,   V_i sin β_i = v_y + x_i ψ̇            (eqs. 16-23)
    β_i = atan2(v_y + x_i ψ̇, v_x − y_i ψ̇)                             (eqs. 28-31)

(with y_FL = w, y_FR = −w, ... this is exactly eqs. 16-23 of the paper). The steering
angle δ_i is the wheel heading; the tyre slip angle is α_i = β_i − δ_i (eq. 34).

Practical care, beyond the paper:

- steering range |δ_i| ≤ δ_max: the heading β_i and β_i ± π are equivalent if the wheel
  speed changes sign, so the candidate inside the range closest to the previous angle is
  chosen (no flip-flop around ±90°);
- at standstill (|V_i| below a threshold) the last angle is held;
- steering is rate-limited (|δ̇_i| ≤ δ̇_max) when a time step is given, and the wheel speed is
  the projection of the wanted contact velocity onto the actual heading,
  ω_i = V_i cos(β_i − δ_i) / R_w [rad/s], so a wheel that is still turning does not fight
  the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import FINITE_MAX, POSITIVE_MIN, ValidationError, check_real

FloatArray = NDArray[np.float64]



def _wrap(angle: FloatArray | float) -> FloatArray:
    """Wrap angles to (−π, π] [rad]."""
    a = np.asarray(angle, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@dataclass(frozen=True)
class WheelGeometry:
    """Where the wheels are and how fast they may steer.

    Attributes:
        positions: Contact points (x_i, y_i) in {B_C} [m], shape (4, 2), order FL, FR, RR, RL.
        radius: Wheel radius R_w [m].
        steer_limit: δ_max, the steering range |δ_i| ≤ δ_max [rad], in [π/2, π].
        steer_rate_limit: δ̇_max [rad/s].
        standstill_speed: Contact speed below which the last angle is held [m/s].
    """

    positions: FloatArray = field(
        default_factory=lambda: np.array(
            [[1.15, 0.875], [1.15, -0.875], [-1.15, -0.875], [-1.15, 0.875]]
        )
    )
    radius: float = 0.35
    steer_limit: float = 0.5 * math.pi
    steer_rate_limit: float = 1.5
    standstill_speed: float = 1e-3

    def __post_init__(self) -> None:
        pos = np.array(self.positions, dtype=float)
        if pos.shape != (4, 2) or not np.all(np.isfinite(pos)):
            raise ValidationError(
                "WheelGeometry.positions", self.positions, "finite (4, 2) array [m]"
            )
        pos.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        check_real("WheelGeometry.radius", self.radius, POSITIVE_MIN, FINITE_MAX, "> 0 m")
        lim = float(self.steer_limit)
        if not (0.5 * math.pi - 1e-12 <= lim <= math.pi):
            raise ValidationError(
                "WheelGeometry.steer_limit", self.steer_limit, "in [π/2, π] rad",
                "every contact direction must be reachable with a speed sign flip",
            )
        check_real("WheelGeometry.steer_rate_limit", self.steer_rate_limit,
                   POSITIVE_MIN, FINITE_MAX,
                   "> 0 rad/s")
        check_real("WheelGeometry.standstill_speed", self.standstill_speed,
                   POSITIVE_MIN, FINITE_MAX,
                   "> 0 m/s")

    @classmethod
    def from_dimensions(
        cls, l1: float, l2: float, w: float, radius: float, **kwargs: float
    ) -> WheelGeometry:
        """Geometry of a chassis with rear/front axle distances l1, l2 and half-track w [m]."""
        for name, value in (("l1", l1), ("l2", l2), ("w", w)):
            check_real(f"WheelGeometry.{name}", value, POSITIVE_MIN, FINITE_MAX, "> 0 m")
        pos = np.array([[l2, w], [l2, -w], [-l1, -w], [-l1, w]], dtype=float)
        return cls(positions=pos, radius=radius, **kwargs)


@dataclass(frozen=True)
class WheelCommand:
    """Set-points for the four wheels (order FL, FR, RR, RL).

    Attributes:
        steer: Steering angles δ_i to command [rad].
        wheel_speed: Wheel angular speeds ω_i about the drive axle [rad/s]
            (positive rolls the wheel forward along its heading).
        contact_speed: V_i, magnitude of the wanted contact-point velocity [m/s].
        beta: β_i, direction of the wanted contact-point velocity in {B_C} [rad] (eqs. 28-31).
        steer_target: The angle the wheel would take without rate limiting [rad].
    """

    steer: FloatArray
    wheel_speed: FloatArray
    contact_speed: FloatArray
    beta: FloatArray
    steer_target: FloatArray

    @property
    def slip_angle(self) -> FloatArray:
        """α_i = β_i − δ_i wrapped to (−π/2, π/2] (eq. 34; a reversed wheel has α ≈ 0) [rad]."""
        return slip_angles(self.beta, self.steer)


def _twist(twist: ArrayLike) -> FloatArray:
    xi = np.asarray(twist, dtype=float).reshape(-1)
    if xi.shape != (3,) or not np.all(np.isfinite(xi)):
        raise ValidationError("twist", twist, "finite (v_x [m/s], v_y [m/s], ψ̇ [rad/s])")
    return xi


def contact_velocities(geometry: WheelGeometry, twist: ArrayLike) -> FloatArray:
    """Rigid-body velocity of each contact point, v + ω × r, in {B_C} [m/s], shape (4, 2).

    Column 0 is V_i cos β_i = v_x − y_i ψ̇, column 1 is V_i sin β_i = v_y + x_i ψ̇
    (eqs. 16-23).
    """
    vx, vy, psi_dot = _twist(twist)
    x = geometry.positions[:, 0]
    y = geometry.positions[:, 1]
    return np.stack([vx - y * psi_dot, vy + x * psi_dot], axis=1)


def slip_angles(beta: ArrayLike, steer: ArrayLike) -> FloatArray:
    """Tyre slip angles α_i = β_i − δ_i (eq. 34), modulo π, in (−π/2, π/2] [rad].

    Taken modulo π because a wheel driven backwards along its heading has no slip.
    """
    a = np.asarray(beta, dtype=float) - np.asarray(steer, dtype=float)
    return 0.5 * np.pi - np.mod(0.5 * np.pi - a, np.pi)


def wheel_commands(
    geometry: WheelGeometry,
    twist: ArrayLike,
    previous_steer: ArrayLike | None = None,
    dt: float | None = None,
) -> WheelCommand:
    """Steering angles and wheel speeds that realise the chassis twist ξ (eqs. 16-34).

    Args:
        geometry: Wheel positions, radius and steering limits.
        twist: ξ = (v_x [m/s], v_y [m/s], ψ̇ [rad/s]) in {B_C}.
        previous_steer: Last commanded (or measured) steering angles [rad]; default zeros.
            Used to pick between β_i and β_i ± π, to hold the angle at standstill and as the
            start of the rate limit.
        dt: Control period [s]; when given, |δ_i − previous_i| ≤ δ̇_max dt.

    Returns:
        The ``WheelCommand``. Without rate limiting, the commanded contact velocities
        ω_i R_w (cos δ_i, sin δ_i) equal v + ω × r_i exactly.
    """
    prev = ([0.0] * 4 if previous_steer is None
            else np.asarray(previous_steer, float).reshape(-1).tolist())
    if not (isinstance(prev, list) and len(prev) == 4 and all(map(math.isfinite, prev))):
        raise ValidationError("previous_steer", previous_steer, "finite array of 4 angles [rad]")
    if dt is not None and (not math.isfinite(float(dt)) or float(dt) <= 0.0):
        raise ValidationError("dt", dt, "> 0 s")
    xi = np.asarray(twist, dtype=float).reshape(-1).tolist()
    if len(xi) != 3 or not all(map(math.isfinite, xi)):
        raise ValidationError("twist", twist, "finite (v_x [m/s], v_y [m/s], ψ̇ [rad/s])")
    vx, vy, psi_dot = xi
    lim = geometry.steer_limit
    standstill = geometry.standstill_speed
    step = math.inf if dt is None else geometry.steer_rate_limit * float(dt)
    two_pi = 2.0 * math.pi
    out = np.empty((5, 4))  # steer, wheel speed, contact speed, beta, target
    # plain floats: four wheels are too few for numpy to pay (this runs every control step)
    for i, ((x, y), p) in enumerate(zip(geometry.positions.tolist(), prev, strict=True)):
        cx = vx - y * psi_dot                     # V_i cos β_i (eqs. 17, 19, 21, 23)
        cy = vy + x * psi_dot                     # V_i sin β_i (eqs. 16, 18, 20, 22)
        speed = math.hypot(cx, cy)
        beta = math.atan2(cy, cx)                 # eqs. 28-31
        target = p
        if speed >= standstill:
            # candidates β and β + π (each also ± 2π): the one inside the range that is
            # closest to the previous angle
            best = math.inf
            b0 = math.pi - (math.pi - beta) % two_pi
            b1 = math.pi - (-beta) % two_pi       # β + π wrapped to (−π, π]
            for c in (b0, b1, b0 - two_pi, b1 - two_pi, b0 + two_pi, b1 + two_pi):
                if abs(c) <= lim + 1e-12 and abs(c - p) < best:
                    best, target = abs(c - p), c
        target = min(max(target, -lim), lim)
        steer = p + min(max(target - p, -step), step)
        wheel = speed * math.cos(beta - steer) / geometry.radius if speed >= standstill else 0.0
        out[:, i] = (steer, wheel, speed, beta, target)
    return WheelCommand(
        steer=out[0], wheel_speed=out[1], contact_speed=out[2], beta=out[3],
        steer_target=out[4],
    )


def wheel_speeds_for(geometry: WheelGeometry, twist: ArrayLike, steer: ArrayLike) -> FloatArray:
    """Wheel speeds ω_i [rad/s] that realise ξ as well as headings δ_i allow.

    ω_i R_w is the projection of the rigid contact velocity v + ω × r_i (eqs. 16-23) on the
    wheel heading (cos δ_i, sin δ_i); exact when δ_i = β_i (or β_i ± π).
    """
    d = np.asarray(steer, dtype=float).reshape(4)
    vel = contact_velocities(geometry, twist)
    return (vel[:, 0] * np.cos(d) + vel[:, 1] * np.sin(d)) / geometry.radius


def twist_from_wheels(
    geometry: WheelGeometry, steer: ArrayLike, wheel_speed: ArrayLike
) -> FloatArray:
    """Least-squares chassis twist ξ from the wheel headings and speeds (inverse of eqs. 16-23).

    Solves  [1 0 −y_i; 0 1 x_i] ξ = ω_i R_w (cos δ_i, sin δ_i)  for the 8 rows [m/s, rad/s].
    """
    d = np.asarray(steer, dtype=float).reshape(4)
    v = np.asarray(wheel_speed, dtype=float).reshape(4) * geometry.radius
    x = geometry.positions[:, 0]
    y = geometry.positions[:, 1]
    a = np.zeros((8, 3))
    a[0::2, 0] = 1.0
    a[0::2, 2] = -y
    a[1::2, 1] = 1.0
    a[1::2, 2] = x
    b = np.empty(8)
    b[0::2] = v * np.cos(d)
    b[1::2] = v * np.sin(d)
    return np.linalg.lstsq(a, b, rcond=None)[0]


class WheelController:
    """Stateful wrapper of :func:`wheel_commands` that remembers the last steering angles."""

    def __init__(self, geometry: WheelGeometry | None = None) -> None:
        self.geometry = geometry if geometry is not None else WheelGeometry()
        self._steer = np.zeros(4)

    @property
    def steer(self) -> FloatArray:
        """The last commanded steering angles [rad]."""
        return self._steer.copy()

    def reset(self, steer: ArrayLike | None = None) -> None:
        """Forget the history; start from ``steer`` [rad] (default zeros)."""
        self._steer = np.zeros(4) if steer is None else np.asarray(steer, dtype=float).copy()

    def update(self, twist: ArrayLike, dt: float | None = None) -> WheelCommand:
        """Commands for ξ, rate-limited over ``dt`` [s] from the last angles."""
        cmd = wheel_commands(self.geometry, twist, self._steer, dt)
        self._steer = cmd.steer.copy()
        return cmd
