"""Chassis state entering the wheel loads: orientation (eq. 8), ξ and ξ̇ (eqs. 14-15).

ξ = (v_x, v_y, ψ̇) is the chassis twist in {B_C} under Assumption 6 (eq. 14: the only
angular velocity is the yaw rate ψ̇; eq. 15: no velocity along the ground normal);
ξ̇ = (v̇_x, v̇_y, ψ̈) are the time derivatives of those body-frame components (not the
inertial acceleration, which adds the ω × v terms, eqs. 54-55).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError
from tipguard.physics.orientation import slope_angles_from_rotation

FloatArray = NDArray[np.float64]

STATE_FIELDS: tuple[str, ...] = (
    "phi",
    "theta",
    "psi",
    "vx",
    "vy",
    "psi_dot",
    "vx_dot",
    "vy_dot",
    "psi_ddot",
)

_UNITS: dict[str, str] = {
    "phi": "rad",
    "theta": "rad",
    "psi": "rad",
    "vx": "m/s",
    "vy": "m/s",
    "psi_dot": "rad/s",
    "vx_dot": "m/s²",
    "vy_dot": "m/s²",
    "psi_ddot": "rad/s²",
}


def _as_field(name: str, value: Any) -> float | FloatArray:
    """A Python float for scalars, a read-only float ndarray otherwise; finite."""
    allowed = f"finite real [{_UNITS[name]}]"
    if type(value) is float:
        if math.isfinite(value):
            return value
        raise ValidationError(f"ChassisState.{name}", value, allowed, "not finite")
    if isinstance(value, bool):
        raise ValidationError(f"ChassisState.{name}", value, allowed, "a bool")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"ChassisState.{name}", value, allowed, "not numeric") from exc
    if not np.all(np.isfinite(arr)):
        raise ValidationError(f"ChassisState.{name}", value, allowed, "not finite")
    if arr.ndim == 0:
        return float(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ChassisState:
    """Orientation, twist and twist rate of the chassis.

    Every field is a float or an array; the fields broadcast together (``shape``).

    Attributes:
        phi: Slope angle Φ [rad] (eq. 8).
        theta: Slope angle Θ [rad] (eq. 8).
        psi: Heading Ψ in the ground plane [rad] (eq. 8).
        vx: ^BC v_x, chassis COM velocity along x_BC [m/s] (eq. 15).
        vy: ^BC v_y, chassis COM velocity along y_BC [m/s] (eq. 15).
        psi_dot: Yaw rate ψ̇ [rad/s] (eq. 14).
        vx_dot: d/dt ^BC v_x [m/s²].
        vy_dot: d/dt ^BC v_y [m/s²].
        psi_ddot: Yaw acceleration ψ̈ [rad/s²].
    """

    phi: Any = 0.0
    theta: Any = 0.0
    psi: Any = 0.0
    vx: Any = 0.0
    vy: Any = 0.0
    psi_dot: Any = 0.0
    vx_dot: Any = 0.0
    vy_dot: Any = 0.0
    psi_ddot: Any = 0.0

    def __post_init__(self) -> None:
        scalar = True
        for name in STATE_FIELDS:
            value = _as_field(name, getattr(self, name))
            object.__setattr__(self, name, value)
            scalar = scalar and type(value) is float
        if scalar:
            shape: tuple[int, ...] = ()
        else:
            shapes = [np.shape(getattr(self, n)) for n in STATE_FIELDS]
            try:
                shape = np.broadcast_shapes(*shapes)
            except ValueError as exc:
                raise ValidationError(
                    "ChassisState.shape", dict(zip(STATE_FIELDS, shapes, strict=True)),
                    "field shapes that broadcast together",
                ) from exc  # fmt: skip
        object.__setattr__(self, "_shape", shape)
        object.__setattr__(self, "_scalar", scalar)

    @property
    def shape(self) -> tuple[int, ...]:
        """Broadcast shape of the fields (``()`` for a single state)."""
        return self._shape  # type: ignore[attr-defined,no-any-return]

    @property
    def is_scalar(self) -> bool:
        """True when every field is a plain float."""
        return self._scalar  # type: ignore[attr-defined,no-any-return]

    @property
    def orientation(self) -> FloatArray:
        """(Φ, Θ, Ψ) [rad], shape (..., 3)."""
        return self._stack(("phi", "theta", "psi"))

    @property
    def xi(self) -> FloatArray:
        """ξ = (v_x, v_y, ψ̇) [m/s, m/s, rad/s], shape (..., 3)."""
        return self._stack(("vx", "vy", "psi_dot"))

    @property
    def xi_dot(self) -> FloatArray:
        """ξ̇ = (v̇_x, v̇_y, ψ̈) [m/s², m/s², rad/s²], shape (..., 3)."""
        return self._stack(("vx_dot", "vy_dot", "psi_ddot"))

    def _stack(self, names: tuple[str, ...]) -> FloatArray:
        parts = np.broadcast_arrays(*(np.asarray(getattr(self, n)) for n in names))
        parts = [np.broadcast_to(p, self.shape) for p in parts]
        return np.stack(parts, axis=-1)

    def replace(self, **changes: Any) -> ChassisState:
        """A copy with some fields changed (validated)."""
        for name in changes:
            if name not in STATE_FIELDS:
                raise ValidationError(f"ChassisState.{name}", changes[name], "a state field")
        values = {n: getattr(self, n) for n in STATE_FIELDS}
        values.update(changes)
        return ChassisState(**values)

    @classmethod
    def from_vectors(
        cls,
        orientation: ArrayLike = (0.0, 0.0, 0.0),
        xi: ArrayLike = (0.0, 0.0, 0.0),
        xi_dot: ArrayLike = (0.0, 0.0, 0.0),
    ) -> ChassisState:
        """Build from (..., 3) arrays (Φ, Θ, Ψ), ξ and ξ̇ (last axis = components)."""
        parts: dict[str, Any] = {}
        for label, vec, names in (
            ("orientation", orientation, ("phi", "theta", "psi")),
            ("xi", xi, ("vx", "vy", "psi_dot")),
            ("xi_dot", xi_dot, ("vx_dot", "vy_dot", "psi_ddot")),
        ):
            arr = np.asarray(vec, dtype=float)
            if arr.ndim == 0 or arr.shape[-1] != 3:
                raise ValidationError(f"ChassisState.{label}", vec, "array of shape (..., 3)")
            for k, name in enumerate(names):
                parts[name] = float(arr[k]) if arr.ndim == 1 else arr[..., k]
        return cls(**parts)

    @classmethod
    def from_rotation(
        cls,
        rotation: ArrayLike,
        xi: ArrayLike = (0.0, 0.0, 0.0),
        xi_dot: ArrayLike = (0.0, 0.0, 0.0),
    ) -> ChassisState:
        """Build from ^G R_BC (..., 3, 3) (inverse of eq. 8), ξ and ξ̇ (..., 3)."""
        phi, theta, psi = slope_angles_from_rotation(rotation)
        return cls.from_vectors(np.stack([phi, theta, psi], axis=-1), xi, xi_dot)

    def __getitem__(self, index: Any) -> ChassisState:
        """Index a batched state (the fields are broadcast to ``shape`` first)."""
        if self.is_scalar:
            raise TypeError("a scalar ChassisState cannot be indexed")
        values = {n: np.broadcast_to(getattr(self, n), self.shape)[index] for n in STATE_FIELDS}
        return ChassisState(**values)
