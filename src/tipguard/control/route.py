"""Route deviation: how far a commanded chassis twist turns away from the nominal's path.

A planar twist ξ = (v_x, v_y, ψ̇) [m/s, m/s, rad/s] held for a while traces an arc whose
shape (crab angle atan2(v_y, v_x), curvature ψ̇ / |v|) depends on its direction only:
λ ξ, λ > 0, drives the same route slower. The deviation of ξ from the nominal ξ^nom is
the angle between them in the metric that counts ψ̇ as the speed of a point
``ROUTE_LENGTH_M`` from the chassis reference point,

    θ = arccos( m(ξ)·m(ξ^nom) / (|m(ξ)| |m(ξ^nom)|) ),   m(ξ) = (v_x, v_y, ℓ ψ̇),

0 [rad] for a twist scaled along the nominal, π/2 for one at right angles (a turn where
the nominal drives straight), and 0 when either twist is at rest (|m| < ``AT_REST``: a
stop follows every route).
"""

from __future__ import annotations

import math

import numpy as np

#: ℓ of the metric: ψ̇ counts as the speed of a point this far from the reference [m]
ROUTE_LENGTH_M = 1.0
#: a twist whose metric norm is below this is at rest [m/s]
AT_REST = 1e-3


def route_metric(twist: np.ndarray) -> np.ndarray:
    """m(ξ) = (v_x, v_y, ℓ ψ̇) [m/s] (..., 3)."""
    return np.asarray(twist, dtype=float) * np.array([1.0, 1.0, ROUTE_LENGTH_M])


def route_angle(twist: np.ndarray, nominal: np.ndarray) -> np.ndarray | float:
    """θ between ``twist`` and ``nominal`` (module docstring) [rad], per row of (..., 3)
    arrays (a float for single twists)."""
    if np.ndim(twist) == 1 and np.ndim(nominal) == 1:
        return _route_angle_single(twist, nominal)
    a, b = route_metric(twist), route_metric(nominal)
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    moving = (na >= AT_REST) & (nb >= AT_REST)
    cos = np.sum(a * b, axis=-1) / np.where(moving, na * nb, 1.0)
    theta = np.where(moving, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)
    return float(theta) if theta.ndim == 0 else theta


def _route_angle_single(twist: np.ndarray, nominal: np.ndarray) -> float:
    """``route_angle`` of two single twists (3,) on Python floats: the IEEE operations
    of the array form (the norms' and the dot product's sums in index order, np.clip's
    bounds, np.arccos) without its array calls."""
    a0, a1, a2 = np.asarray(twist, dtype=float).tolist()
    b0, b1, b2 = np.asarray(nominal, dtype=float).tolist()
    a2, b2 = a2 * ROUTE_LENGTH_M, b2 * ROUTE_LENGTH_M
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if not (na >= AT_REST and nb >= AT_REST):
        return 0.0
    cos = (a0 * b0 + a1 * b1 + a2 * b2) / (na * nb)
    return float(np.arccos(min(max(cos, -1.0), 1.0)))
