"""Chassis orientation of eq. 8: ^G R_BC = R_y(Θ) R_x(Φ) R_z(Ψ) (the y-x-z sequence).

Φ (``phi``) and Θ (``theta``) are the slope angles, Ψ (``psi``) the heading in the
ground plane [rad]. Gravity in {B_C} is -g (r31, r32, r33), the third row of ^G R_BC;
that row is all the load formula needs (eqs. 59-61).

``gravity_row`` is written over a backend ``ops`` (anything with ``sin`` and ``cos``:
the ``math`` module, ``numpy`` or ``casadi``) so that plain floats, arrays and casadi
symbols share one expression.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError

FloatArray = NDArray[np.float64]


class TrigOps(Protocol):
    """A backend with ``sin`` and ``cos`` (``math``, ``numpy``, ``casadi``)."""

    def sin(self, x: Any) -> Any: ...  # pragma: no cover

    def cos(self, x: Any) -> Any: ...  # pragma: no cover


def gravity_row(phi: Any, theta: Any, psi: Any, ops: Any = np) -> tuple[Any, Any, Any]:
    """Third row (r31, r32, r33) of ^G R_BC (eq. 8).

    r31 = -sin Θ cos Ψ + cos Θ sin Φ sin Ψ,
    r32 =  sin Θ sin Ψ + cos Θ sin Φ cos Ψ,
    r33 =  cos Θ cos Φ.

    Args:
        phi, theta, psi: Slope angles Φ, Θ and heading Ψ [rad]; floats, arrays or
            casadi symbols, matching ``ops``.
        ops: Backend with ``sin``/``cos`` (default ``numpy``).

    Returns:
        (r31, r32, r33) [-]; gravity in {B_C} is -g (r31, r32, r33) [m/s²].
    """
    s_phi, c_phi = ops.sin(phi), ops.cos(phi)
    s_th, c_th = ops.sin(theta), ops.cos(theta)
    s_psi, c_psi = ops.sin(psi), ops.cos(psi)
    r31 = -s_th * c_psi + c_th * s_phi * s_psi
    r32 = s_th * s_psi + c_th * s_phi * c_psi
    r33 = c_th * c_phi
    return r31, r32, r33


def gravity_row_jacobian(
    phi: Any, theta: Any, psi: Any, ops: Any = np
) -> tuple[tuple[Any, Any, Any], tuple[Any, Any, Any], tuple[Any, Any, Any]]:
    """∂(r31, r32, r33)/∂(Φ, Θ, Ψ) of eq. 8, rows r31, r32, r33, columns Φ, Θ, Ψ [1/rad].

    ∂r31 = (cΘ cΦ sΨ, -cΘ cΨ - sΘ sΦ sΨ,  r32),
    ∂r32 = (cΘ cΦ cΨ,  cΘ sΨ - sΘ sΦ cΨ, -r31),
    ∂r33 = (-cΘ sΦ,   -sΘ cΦ,             0).
    """
    s_phi, c_phi = ops.sin(phi), ops.cos(phi)
    s_th, c_th = ops.sin(theta), ops.cos(theta)
    s_psi, c_psi = ops.sin(psi), ops.cos(psi)
    r31 = -s_th * c_psi + c_th * s_phi * s_psi
    r32 = s_th * s_psi + c_th * s_phi * c_psi
    return (
        (c_th * c_phi * s_psi, -c_th * c_psi - s_th * s_phi * s_psi, r32),
        (c_th * c_phi * c_psi, c_th * s_psi - s_th * s_phi * c_psi, -r31),
        (-c_th * s_phi, -s_th * c_phi, 0.0 * phi),
    )


def rotation_ground_from_chassis(phi: ArrayLike, theta: ArrayLike, psi: ArrayLike) -> FloatArray:
    """^G R_BC = R_y(Θ) R_x(Φ) R_z(Ψ) (eq. 8), broadcast over the angles.

    Args:
        phi, theta, psi: Φ, Θ, Ψ [rad], floats or arrays that broadcast together.

    Returns:
        Rotation matrices of shape (..., 3, 3) mapping {B_C} components to {G}.
    """
    if isinstance(phi, float | int) and isinstance(theta, float | int) and isinstance(
            psi, float | int):
        return _rotation_of_floats(float(phi), float(theta), float(psi))
    phi_a, theta_a, psi_a = np.broadcast_arrays(
        np.asarray(phi, dtype=float), np.asarray(theta, dtype=float), np.asarray(psi, dtype=float)
    )
    s_phi, c_phi = np.sin(phi_a), np.cos(phi_a)
    s_th, c_th = np.sin(theta_a), np.cos(theta_a)
    s_psi, c_psi = np.sin(psi_a), np.cos(psi_a)
    out = np.empty((*phi_a.shape, 3, 3))
    out[..., 0, 0] = c_th * c_psi + s_th * s_phi * s_psi
    out[..., 0, 1] = -c_th * s_psi + s_th * s_phi * c_psi
    out[..., 0, 2] = s_th * c_phi
    out[..., 1, 0] = c_phi * s_psi
    out[..., 1, 1] = c_phi * c_psi
    out[..., 1, 2] = -s_phi
    r31, r32, r33 = gravity_row(phi_a, theta_a, psi_a, np)
    out[..., 2, 0] = r31
    out[..., 2, 1] = r32
    out[..., 2, 2] = r33
    return out


def _rotation_of_floats(phi: float, theta: float, psi: float) -> FloatArray:
    """``rotation_ground_from_chassis`` of three floats (the control loop's case), with
    ``math`` instead of array broadcasting: the same closed form, about twice as fast."""
    s_phi, c_phi = math.sin(phi), math.cos(phi)
    s_th, c_th = math.sin(theta), math.cos(theta)
    s_psi, c_psi = math.sin(psi), math.cos(psi)
    r31, r32, r33 = gravity_row(phi, theta, psi, math)
    return np.array((
        (c_th * c_psi + s_th * s_phi * s_psi, -c_th * s_psi + s_th * s_phi * c_psi, s_th * c_phi),
        (c_phi * s_psi, c_phi * c_psi, -s_phi),
        (r31, r32, r33),
    ))


def slope_angles_from_rotation(
    rotation: ArrayLike, atol: float = 1e-6
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse of eq. 8: (Φ, Θ, Ψ) from ^G R_BC.

    With R = R_y(Θ) R_x(Φ) R_z(Ψ): r23 = -sin Φ, (r13, r33) = cos Φ (sin Θ, cos Θ),
    (r21, r22) = cos Φ (sin Ψ, cos Ψ), so Φ = asin(-r23) ∈ [-π/2, π/2],
    Θ = atan2(r13, r33), Ψ = atan2(r21, r22) ∈ (-π, π]. At |Φ| = π/2 (gimbal lock,
    a vertical chassis) Θ and Ψ are not separable; Θ is then returned as 0.

    Args:
        rotation: ^G R_BC, shape (..., 3, 3).
        atol: Tolerance of the orthonormality check [-].

    Returns:
        (phi, theta, psi) [rad], arrays of shape (...) (floats for a single matrix).

    Raises:
        ValidationError: if the input is not a (..., 3, 3) finite rotation matrix.
    """
    r = np.asarray(rotation, dtype=float)
    allowed = "finite proper rotation matrices of shape (..., 3, 3)"
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise ValidationError("rotation", rotation, allowed, f"shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValidationError("rotation", rotation, allowed, "not finite")
    eye = np.eye(3)
    ortho_err = np.max(np.abs(np.swapaxes(r, -1, -2) @ r - eye), initial=0.0)
    if ortho_err > atol or np.any(np.linalg.det(r) <= 0.0):
        raise ValidationError("rotation", rotation, allowed, f"orthonormality error {ortho_err}")
    phi = np.arcsin(np.clip(-r[..., 1, 2], -1.0, 1.0))
    c_phi = np.hypot(r[..., 0, 2], r[..., 2, 2])
    lock = c_phi < 1e-12
    theta = np.where(lock, 0.0, np.arctan2(r[..., 0, 2], r[..., 2, 2]))
    # At gimbal lock, with Θ = 0: R = R_x(±π/2) R_z(Ψ), whose first row is (cos Ψ, -sin Ψ, 0).
    psi_lock = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    psi = np.where(lock, psi_lock, np.arctan2(r[..., 1, 0], r[..., 1, 1]))
    if r.ndim == 2:
        return float(phi), float(theta), float(psi)  # type: ignore[return-value]
    return phi, theta, psi
