"""The Force-Angle tip-over stability measure (Papadopoulos & Rey, eqs. 2-21).

A baseline beside the wheel loads (TOF): computed from the same inputs, for honest
comparison tables.

Geometry (eqs. 2-6). The ground contact points ``p_i`` (``i = 1..n``, here 0-based) are
the vertices of a convex support polygon, numbered clockwise when seen from above, i.e.
by the right-hand rule with the thumb along gravity (for the machine: FL, FR, RR, RL).
The polygon need not be planar (uneven terrain). The tip-over axes are

    a_i = p_{i+1} - p_i  (eq. 4),   a_n = p_1 - p_n  (eq. 5),   â_i = a_i / ||a_i||,

whose directions are those of a *stabilising* moment, and the axis normals from the
system COM ``p_c`` (eq. 3) to each axis are

    l_i = (1 - â_i â_iᵀ) (p_{i+1} - p_c)                                      (eq. 6)

Loads (eqs. 7-15). ``f_r`` is the net force on the system COM that takes part in a
tip-over (every force but the support reactions, minus the inertial forces, eq. 8) and
``n_r`` the net moment about the COM (eq. 10). Per axis only the parts about the axis
count:

    f_i = (1 - â_i â_iᵀ) f_r    (eq. 12),        n_i = (â_i â_iᵀ) n_r    (eq. 13)

and the moment is replaced by the minimum-magnitude force couple with one member
through the COM and the other through the axis line (Fig. 5):

    f_ni = (l̂_i × n_i) / ||l_i||   (eq. 14),      f*_i = f_i + f_ni         (eq. 15)

Measure (eqs. 16-21).

    d_i = -l_i + (l_iᵀ f̂*_i) f̂*_i                                          (eq. 16)
    θ_i = σ_i cos⁻¹(f̂*_i · l̂_i),  0 ≤ θ_i/σ_i ≤ π                         (eq. 17)
    σ_i = +1 if (f̂*_i × l̂_i) · â_i > 0 else -1                             (eq. 18)
    β   = min_i θ_i ||d_i|| ||f*_i||                                        (eq. 19)
    β_i = θ_i ||d_i|| ||f*_i||                                              (eq. 20)
    β̂_i = β_i / β_nom                                                       (eq. 21)

Numbering note: the paper's own text after eq. 19 says "Eq. (18) reveals that computing
β requires computing distances d_i using Eq. (12)"; the distances are eq. 16 and the
measure eq. 19 (and Section 6 cites the angle as "Eq. (16)" where eq. 17 is meant). The
numbers above are those of the displayed equations.

Implementation notes.

- ``cos⁻¹`` is evaluated as ``atan2(|f̂*×l̂|, f̂*·l̂)``, which is the same angle for unit
  vectors but keeps full precision near θ = 0, i.e. near tip-over.
- Because f*_i and l_i both lie in the plane normal to â_i, ``||d_i|| ||f*_i||`` is the
  magnitude of the moment of (f_r, n_r) about axis i and σ_i its sign (positive =
  stabilising): the sign of β_i is that of the moment-based measures
  (:mod:`tipguard.physics.moments`), and θ_i adds the COM-height (top-heaviness) sensitivity.
- Degenerate configurations are critical, not errors: where the COM lies on an axis line
  (``||l_i|| = 0``) or the effective force vanishes (``||f*_i|| = 0``), θ_i = 0 and β_i = 0.
- Orientation: the points must be numbered clockwise seen from the side of the support
  polygon on which the COM lies (for a COM above the ground, the paper's "clockwise
  seen from above"); counter-clockwise input is rejected rather than silently reversed,
  so that axis ``i`` always joins points ``i`` and ``i+1``.

Units: SI throughout; β in [N·m] (rad × m × N), angles in [rad].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import gravity_row
from tipguard.physics.state import ChassisState

FloatArray = NDArray[np.float64]

__all__ = ["ForceAngle", "force_angle", "force_angle_for_machine"]

#: relative tolerance of the polygon checks (edge length, area, turn)
_GEOM_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class ForceAngle:
    """The Force-Angle measure of one or many states (eqs. 2-21).

    Leading dimensions ``...`` are the broadcast batch shape of the inputs; ``n`` is the
    number of support points (= number of tip-over axes; axis ``i`` joins point ``i`` to
    point ``i+1``, the last one closes the polygon).

    Attributes:
        axes: Unit tip-over axes â_i (stabilising direction, eqs. 4-5) [-], (..., n, 3).
        axis_normals: l_i, from the COM to each axis, normal to it (eq. 6) [m], (..., n, 3).
        net_force: f_r, the net force at the system COM (eq. 8) [N], (..., 3).
        net_moment: n_r, the net moment about the system COM (eq. 10) [N·m], (..., 3).
        couple_forces: f_ni, the COM member of the equivalent force couple (eq. 14) [N],
            (..., n, 3).
        effective_forces: f*_i = f_i + f_ni (eqs. 12, 15) [N], (..., n, 3).
        distances: d_i, shortest vector from axis i to the line of f*_i (eq. 16) [m],
            (..., n, 3).
        theta: Signed angles θ_i between f*_i and l_i (eqs. 17-18) [rad], (..., n);
            positive while f*_i points inside the support pattern.
        sigma: The signs σ_i (eq. 18) [-], (..., n), values ±1.
        beta_axes: β_i = θ_i ||d_i|| ||f*_i|| (eq. 20) [N·m], (..., n).
        beta: β = min_i β_i (eq. 19) [N·m], (...); > 0 stable, 0 critical, < 0 tipping.
        critical_axis: argmin_i β_i, the currently probable tip-over axis [-], (...).
        beta_nom: The nominal β used for the normalisation (eq. 21) [N·m], or None.
        beta_hat_axes: β̂_i = β_i / β_nom (eq. 21) [-], (..., n), or None.
        beta_hat: β̂ = β / β_nom [-], (...), or None.
    """

    axes: FloatArray
    axis_normals: FloatArray
    net_force: FloatArray
    net_moment: FloatArray
    couple_forces: FloatArray
    effective_forces: FloatArray
    distances: FloatArray
    theta: FloatArray
    sigma: FloatArray
    beta_axes: FloatArray
    beta: FloatArray
    critical_axis: NDArray[np.intp]
    beta_nom: float | None = None
    beta_hat_axes: FloatArray | None = None
    beta_hat: FloatArray | None = None

    @property
    def n_axes(self) -> int:
        """Number of tip-over axes n."""
        return int(self.theta.shape[-1])

    @property
    def distance_norms(self) -> FloatArray:
        """||d_i|| [m], (..., n)."""
        return np.linalg.norm(self.distances, axis=-1)

    @property
    def force_norms(self) -> FloatArray:
        """||f*_i|| [N], (..., n)."""
        return np.linalg.norm(self.effective_forces, axis=-1)

    @property
    def theta_critical(self) -> FloatArray:
        """The signed angle θ of the critical axis [rad], (...)."""
        return np.take_along_axis(self.theta, self.critical_axis[..., None], axis=-1)[..., 0]

    @property
    def stable(self) -> NDArray[np.bool_]:
        """β > 0 [-], (...)."""
        return np.asarray(self.beta > 0.0)


# --------------------------------------------------------------------------- helpers


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis (cheaper than ``np.cross`` on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot product over the last axis (einsum: faster than a short-axis reduction)."""
    return np.einsum("...i,...i->...", a, b)


def _norm(a: FloatArray) -> FloatArray:
    return np.sqrt(_dot(a, a))


def _as_vectors(name: str, value: ArrayLike) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, value, "a real array of shape (..., 3)") from exc
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValidationError(name, getattr(arr, "shape", value), "shape (..., 3)")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(name, value, "finite values")
    return arr


def _validate_beta_nom(beta_nom: Any) -> float | None:
    if beta_nom is None:
        return None
    try:
        value = float(beta_nom)
    except (TypeError, ValueError) as exc:
        raise ValidationError("beta_nom", beta_nom, "a finite float > 0 N·m, or None") from exc
    if not (np.isfinite(value) and value > 0.0):
        raise ValidationError("beta_nom", beta_nom, "a finite float > 0 N·m, or None")
    return value


def _polygon_frame(points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Check the support polygon and return its unit normal (Newell), centroid and size.

    Checks: finite, ≥ 3 points, distinct consecutive points, non-zero area, strictly
    convex (the turn at every vertex has one sign), winding once. Shapes: normal and
    centroid (..., 3), size (...) [m].
    """
    field = "support_points"
    if points.ndim < 2 or points.shape[-1] != 3:
        raise ValidationError(field, points.shape, "shape (..., n, 3)")
    n = points.shape[-2]
    if n < 3:
        raise ValidationError(field, points.shape, "n ≥ 3 points, shape (..., n, 3)")
    if not np.all(np.isfinite(points)):
        raise ValidationError(field, points, "finite values")
    edges = np.roll(points, -1, axis=-2) - points
    edge_len = np.linalg.norm(edges, axis=-1)
    scale = np.max(edge_len, axis=-1, keepdims=True)
    if np.any(scale <= 0.0) or np.any(edge_len <= _GEOM_RTOL * scale):
        raise ValidationError(field, points, "distinct consecutive points",
                              "a tip-over axis has zero length")
    # Newell normal: 2 × (vector area) of the (possibly non-planar) polygon
    newell = np.sum(_cross(points, np.roll(points, -1, axis=-2)), axis=-2)
    area2 = np.linalg.norm(newell, axis=-1)
    if np.any(area2 <= _GEOM_RTOL * scale[..., 0] ** 2):
        raise ValidationError(field, points, "a polygon of non-zero area",
                              "the points are collinear")
    normal = newell / area2[..., None]
    # turn at each vertex, projected on the polygon normal: one sign for a convex polygon
    prev_edges = np.roll(edges, 1, axis=-2)
    turn = _dot(_cross(prev_edges, edges), normal[..., None, :])
    turn_tol = _GEOM_RTOL * scale**2
    if not (np.all(turn > turn_tol) or np.all(turn < -turn_tol)):
        raise ValidationError(field, points, "a strictly convex polygon, points in order",
                              "the turn changes sign or vanishes at a vertex")
    winding = np.sum(np.arctan2(turn, _dot(prev_edges, edges)), axis=-1)
    if np.any(np.abs(winding) > 3.0 * np.pi):
        raise ValidationError(field, points, "a simple convex polygon (winding once)",
                              "the outline winds more than once")
    return normal, np.mean(points, axis=-2), scale[..., 0]


#: validated single polygons: points.tobytes() -> (normal, centroid, size)
_FRAME_CACHE: dict[bytes, tuple[FloatArray, FloatArray, FloatArray]] = {}


def _validate_polygon(points: FloatArray, com: FloatArray) -> None:
    """All polygon checks of :func:`_polygon_frame`, then the orientation w.r.t. the COM:
    clockwise seen from the COM side, i.e. the Newell normal points away from the COM."""
    if points.ndim == 2 and points.shape[-1] == 3:
        key = points.tobytes()
        frame = _FRAME_CACHE.get(key)
        if frame is None:
            frame = _polygon_frame(points)
            if len(_FRAME_CACHE) > 256:
                _FRAME_CACHE.clear()
            _FRAME_CACHE[key] = frame
    else:
        frame = _polygon_frame(points)
    normal, centroid, size = frame
    side = _dot(normal, com - centroid)
    if np.any(np.abs(side) <= _GEOM_RTOL * size):
        raise ValidationError("com", com, "off the plane of the support polygon")
    if np.any(side > 0.0):
        raise ValidationError("support_points", points,
                              "points numbered clockwise seen from the COM side "
                              "(right-hand rule, thumb along gravity)",
                              "the order is counter-clockwise")


def _force_angle_scalar(points: list[list[float]], com: list[float], force: list[float],
                        moment: list[float] | None) -> tuple[list[Any], ...]:
    """Eqs. 4-20 for one state in plain floats (the cheap single-state path); no checks.

    Same equations and degenerate-case rules as :func:`_force_angle_arrays`.
    """
    cx, cy, cz = com
    fx, fy, fz = force
    mx, my, mz = (0.0, 0.0, 0.0) if moment is None else moment
    n = len(points)
    out: tuple[list[Any], ...] = ([], [], [], [], [], [], [], [])
    for i in range(n):
        px, py, pz = points[i]
        qx, qy, qz = points[(i + 1) % n]
        ax, ay, az = qx - px, qy - py, qz - pz                            # eqs. 4-5
        na = math.sqrt(ax * ax + ay * ay + az * az)
        ax, ay, az = ax / na, ay / na, az / na
        rx, ry, rz = qx - cx, qy - cy, qz - cz
        k = rx * ax + ry * ay + rz * az
        lx, ly, lz = rx - k * ax, ry - k * ay, rz - k * az                # eq. 6
        k = fx * ax + fy * ay + fz * az
        gx, gy, gz = fx - k * ax, fy - k * ay, fz - k * az                # eq. 12
        nl = math.sqrt(lx * lx + ly * ly + lz * lz)
        if nl > 0.0:
            ux, uy, uz = lx / nl, ly / nl, lz / nl
            k = mx * ax + my * ay + mz * az                               # eq. 13: n_i = k â
            # eq. 14: f_n = l̂ × (k â) / ||l||
            hx = k * (uy * az - uz * ay) / nl
            hy = k * (uz * ax - ux * az) / nl
            hz = k * (ux * ay - uy * ax) / nl
        else:
            ux = uy = uz = 0.0
            hx = hy = hz = 0.0
        sx, sy, sz = gx + hx, gy + hy, gz + hz                            # eq. 15
        nf = math.sqrt(sx * sx + sy * sy + sz * sz)
        if nf > 0.0:
            ex, ey, ez = sx / nf, sy / nf, sz / nf
        else:
            ex = ey = ez = 0.0
        k = lx * ex + ly * ey + lz * ez
        dx, dy, dz = -lx + k * ex, -ly + k * ey, -lz + k * ez             # eq. 16
        sn = (ey * uz - ez * uy) * ax + (ez * ux - ex * uz) * ay + (ex * uy - ey * ux) * az
        cs = ex * ux + ey * uy + ez * uz
        sigma = 1.0 if sn > 0.0 else -1.0                                 # eq. 18
        if nl > 0.0 and nf > 0.0:
            theta = sigma * math.atan2(abs(sn), cs)                       # eq. 17
        else:
            theta = 0.0
            if nl == 0.0:
                dx = dy = dz = 0.0
        beta = theta * math.sqrt(dx * dx + dy * dy + dz * dz) * nf        # eq. 20
        for lst, value in zip(out, ((ax, ay, az), (lx, ly, lz), (hx, hy, hz), (sx, sy, sz),
                                    (dx, dy, dz), theta, sigma, beta), strict=True):
            lst.append(value)
    return out


def _force_angle_arrays(points: FloatArray, com: FloatArray, force: FloatArray,
                        moment: FloatArray | None) -> tuple[FloatArray, ...]:
    """Eqs. 4-20 on validated, broadcast-compatible arrays; no checks."""
    nxt = np.roll(points, -1, axis=-2)
    a = nxt - points                                                     # eqs. 4-5
    a_hat = a / _norm(a)[..., None]
    rel = nxt - com[..., None, :]
    l_vec = rel - _dot(rel, a_hat)[..., None] * a_hat                     # eq. 6
    f_r = force[..., None, :]
    f_i = f_r - _dot(f_r, a_hat)[..., None] * a_hat                       # eq. 12
    l_norm = _norm(l_vec)
    l_ok = l_norm > 0.0
    l_safe = np.where(l_ok, l_norm, 1.0)
    l_hat = l_vec / l_safe[..., None]
    if moment is None:
        f_n = np.zeros(np.broadcast_shapes(f_i.shape, l_vec.shape))
    else:
        n_i = _dot(moment[..., None, :], a_hat)[..., None] * a_hat        # eq. 13
        f_n = _cross(l_hat, n_i) / l_safe[..., None]                      # eq. 14
    f_star = f_i + f_n                                                   # eq. 15
    f_norm = _norm(f_star)
    f_ok = f_norm > 0.0
    f_hat = f_star / np.where(f_ok, f_norm, 1.0)[..., None]
    d_vec = -l_vec + _dot(l_vec, f_hat)[..., None] * f_hat                # eq. 16
    s = _dot(_cross(f_hat, l_hat), a_hat)                                 # eq. 18 test
    c = _dot(f_hat, l_hat)
    theta_abs = np.arctan2(np.abs(s), c)                                  # cos⁻¹ of eq. 17
    sigma = np.where(s > 0.0, 1.0, -1.0)                                  # eq. 18
    ok = l_ok & f_ok
    theta = np.where(ok, sigma * theta_abs, 0.0)                          # eq. 17
    d_vec = np.where(l_ok[..., None], d_vec, 0.0)
    beta_axes = theta * _norm(d_vec) * f_norm                             # eq. 20
    return a_hat, l_vec, f_n, f_star, d_vec, theta, sigma, beta_axes


def _assemble_scalar(lists: tuple[list[Any], ...], force: list[float], moment: list[float],
                     beta_nom: float | None) -> ForceAngle:
    """:func:`_assemble` for one state from the lists of :func:`_force_angle_scalar`."""
    a_hat, l_vec, f_n, f_star, d_vec, theta, sigma, beta_axes = lists
    critical = min(range(len(beta_axes)), key=beta_axes.__getitem__)      # eq. 19
    beta = beta_axes[critical]
    beta_axes_arr = np.array(beta_axes)
    return ForceAngle(
        axes=np.array(a_hat),
        axis_normals=np.array(l_vec),
        net_force=np.array(force, dtype=float),
        net_moment=np.array(moment, dtype=float),
        couple_forces=np.array(f_n),
        effective_forces=np.array(f_star),
        distances=np.array(d_vec),
        theta=np.array(theta),
        sigma=np.array(sigma),
        beta_axes=beta_axes_arr,
        beta=np.array(beta),
        critical_axis=np.array(critical, dtype=np.intp),
        beta_nom=beta_nom,
        beta_hat_axes=None if beta_nom is None else beta_axes_arr / beta_nom,   # eq. 21
        beta_hat=None if beta_nom is None else np.array(beta / beta_nom),
    )


def _assemble(arrays: tuple[FloatArray, ...], force: FloatArray, moment: FloatArray,
              beta_nom: float | None) -> ForceAngle:
    a_hat, l_vec, f_n, f_star, d_vec, theta, sigma, beta_axes = arrays
    critical = np.argmin(beta_axes, axis=-1)                              # eq. 19
    beta = np.take_along_axis(beta_axes, critical[..., None], axis=-1)[..., 0]
    if beta_nom is None:
        beta_hat_axes = beta_hat = None
    else:
        beta_hat_axes = beta_axes / beta_nom                              # eq. 21
        beta_hat = beta / beta_nom
    batch = beta.shape
    return ForceAngle(
        axes=np.broadcast_to(a_hat, (*batch, *a_hat.shape[-2:])),
        axis_normals=np.broadcast_to(l_vec, f_star.shape),
        net_force=np.broadcast_to(force, (*batch, 3)),
        net_moment=np.broadcast_to(moment, (*batch, 3)),
        couple_forces=np.broadcast_to(f_n, f_star.shape),
        effective_forces=f_star,
        distances=np.broadcast_to(d_vec, f_star.shape),
        theta=theta,
        sigma=np.broadcast_to(sigma, theta.shape),
        beta_axes=beta_axes,
        beta=beta,
        critical_axis=critical,
        beta_nom=beta_nom,
        beta_hat_axes=beta_hat_axes,
        beta_hat=beta_hat,
    )


# --------------------------------------------------------------------------- public API


def force_angle(
    support_points: ArrayLike,
    com: ArrayLike,
    net_force: ArrayLike,
    net_moment: ArrayLike | None = None,
    *,
    beta_nom: float | None = None,
) -> ForceAngle:
    """The Force-Angle stability measure for any convex support polygon in 3D.

    Implements eqs. 4-21 of Papadopoulos & Rey (module docstring). All vectors are in one
    common frame (any frame: the measure is invariant under rigid motions of the whole
    problem).

    Args:
        support_points: Ground contact points p_i [m], shape (n, 3) or (..., n, 3), n ≥ 3,
            the vertices of a strictly convex polygon numbered clockwise as seen from the
            COM side (thumb along gravity). Need not be planar.
        com: System COM p_c (eq. 3) [m], shape (..., 3).
        net_force: f_r, net non-support force at the COM, inertial forces subtracted
            (eq. 8) [N], shape (..., 3).
        net_moment: n_r, net non-support moment about the COM (eq. 10) [N·m], shape
            (..., 3); None = no angular load.
        beta_nom: Nominal β for the normalisation β̂ = β/β_nom (eq. 21) [N·m], > 0; None
            leaves ``beta_hat`` unset.

    Returns:
        ForceAngle over the broadcast leading shape of the inputs.

    Raises:
        ValidationError: non-finite or mis-shaped input, fewer than 3 points, a degenerate
            (zero edge, zero area), non-convex, self-winding or counter-clockwise polygon,
            a COM in the plane of the polygon, or a beta_nom that is not > 0.
    """
    try:
        points = np.asarray(support_points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError("support_points", support_points,
                              "a real array of shape (..., n, 3)") from exc
    com_arr = _as_vectors("com", com)
    force = _as_vectors("net_force", net_force)
    moment = None if net_moment is None else _as_vectors("net_moment", net_moment)
    nominal = _validate_beta_nom(beta_nom)
    if points.ndim < 2 or points.shape[-1] != 3:
        raise ValidationError("support_points", points.shape, "shape (..., n, 3)")
    shapes = [points.shape[:-2], com_arr.shape[:-1], force.shape[:-1]]
    if moment is not None:
        shapes.append(moment.shape[:-1])
    try:
        np.broadcast_shapes(*shapes)
    except ValueError as exc:
        raise ValidationError("com/net_force/net_moment/support_points",
                              [tuple(s) for s in shapes],
                              "leading shapes that broadcast together") from exc
    _validate_polygon(points, com_arr)
    if points.ndim == 2 and com_arr.ndim == 1 and force.ndim == 1 and (
            moment is None or moment.ndim == 1):
        lists = _force_angle_scalar(points.tolist(), com_arr.tolist(), force.tolist(),
                                    None if moment is None else moment.tolist())
        return _assemble_scalar(lists, force.tolist(),
                                [0.0, 0.0, 0.0] if moment is None else moment.tolist(), nominal)
    arrays = _force_angle_arrays(points, com_arr, force, moment)
    return _assemble(arrays, force, np.zeros(3) if moment is None else moment, nominal)


# --------------------------------------------------------------------------- machine


def _machine_mass_system(machine: Machine) -> tuple[float, FloatArray, FloatArray]:
    """Total mass [kg], system COM [m] in {B_C} and wheel centres [m] (4, 3), FL FR RR RL.

    The mass system is the chassis (m_bc at the origin of {B_C}) and the four wheels
    (m_w each, lumped at the wheel centres, R_w above the contact points).
    """
    contacts = np.asarray(machine.p_wheels_in_chassis, dtype=float).reshape(4, 3)
    centres = contacts + np.array([0.0, 0.0, float(machine.r_w)])
    m_total = float(machine.m_bc) + 4.0 * float(machine.m_w)
    com = float(machine.m_w) * centres.sum(axis=0) / m_total
    return m_total, com, centres


@functools.lru_cache(maxsize=64)
def _nominal_beta(m_bc: float, m_w: float, l1: float, l2: float, w: float, z_c: float,
                  r_w: float, g: float, w_f: float) -> float:
    """β of the machine at rest on level ground, arm wrench zero [N·m] (rear half-track
    w, front w_f)."""
    contacts = np.array([[l2, w_f, -z_c], [l2, -w_f, -z_c], [-l1, -w, -z_c], [-l1, w, -z_c]])
    m_total = m_bc + 4.0 * m_w
    com = m_w * (contacts + np.array([0.0, 0.0, r_w])).sum(axis=0) / m_total
    force = np.array([0.0, 0.0, -m_total * g])
    beta_axes = _force_angle_arrays(contacts, com, force, None)[-1]
    return float(np.min(beta_axes))


def nominal_beta_for_machine(machine: Machine) -> float:
    """β_nom of eq. 21 for the machine: at rest, level, arm wrench zero [N·m]."""
    return _nominal_beta(float(machine.m_bc), float(machine.m_w), float(machine.l1),
                         float(machine.l2), float(machine.w), float(machine.z_c),
                         float(machine.r_w), float(machine.g), float(machine.w_front))


def machine_net_wrench(machine: Machine, state: ChassisState,
                       wrench: ArrayLike | None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """System COM [m], f_r [N] and n_r [N·m] of the chassis + wheels, in {B_C}.

    The arm is replaced by its wrench on the chassis at the mount B_M (eqs. 8, 10):

        f_r = -M g (r31, r32, r33) - m_bc a + f_arm,
        a   = (v̇x - vy ψ̇, v̇y + vx ψ̇, 0)                 (Petrović & Mattila eqs. 54-55)
        n_r = m_arm + (r_M - p_c) × f_arm - (I ω̇ + ω × I ω) + p_c × (m_bc a),  ω = (0, 0, ψ̇)

    with M = m_bc + 4 m_w. Uniform gravity has no moment about the system COM (the
    displaced wheel weights sum to zero there); the chassis inertial force acts at the
    chassis COM (origin of {B_C}), hence the last term. Wheel inertia is neglected as in
    the load formula (Assumption 7).

    Returns:
        (p_c (3,), f_r (..., 3), n_r (..., 3)).
    """
    wrench_arr = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float)
    if wrench_arr.ndim < 1 or wrench_arr.shape[-1] != 6:
        raise ValidationError("wrench", getattr(wrench_arr, "shape", wrench),
                              "shape (..., 6): (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m]")
    if not np.all(np.isfinite(wrench_arr)):
        raise ValidationError("wrench", wrench, "finite values")
    try:
        np.broadcast_shapes(np.shape(state.phi), *(np.shape(getattr(state, n)) for n in (
            "theta", "psi", "vx", "vy", "psi_dot", "vx_dot", "vy_dot", "psi_ddot")),
            wrench_arr.shape[:-1])
    except ValueError as exc:
        raise ValidationError("wrench", wrench_arr.shape,
                              "shape (..., 6) broadcasting with the state fields") from exc
    m_total, com, _ = _machine_mass_system(machine)
    m_bc = float(machine.m_bc)
    g = float(machine.g)
    r31, r32, r33 = gravity_row(state.phi, state.theta, state.psi, np)
    r3 = np.stack(np.broadcast_arrays(np.asarray(r31), np.asarray(r32), np.asarray(r33)), axis=-1)
    vx = np.asarray(state.vx, dtype=float)
    vy = np.asarray(state.vy, dtype=float)
    psi_dot = np.asarray(state.psi_dot, dtype=float)
    psi_ddot = np.asarray(state.psi_ddot, dtype=float)
    ax = np.asarray(state.vx_dot, dtype=float) - vy * psi_dot
    ay = np.asarray(state.vy_dot, dtype=float) + vx * psi_dot
    acc = np.stack(np.broadcast_arrays(ax, ay, np.zeros_like(ax)), axis=-1)
    f_arm = wrench_arr[..., :3]
    m_arm = wrench_arr[..., 3:]
    force = -m_total * g * r3 - m_bc * acc + f_arm
    inertia = np.asarray(machine.inertia, dtype=float).reshape(3, 3)
    # ω = (0, 0, ψ̇): I ω̇ = ψ̈ I[:, 2];  ω × I ω = ψ̇² (-I[1, 2], I[0, 2], 0)
    euler = (psi_ddot[..., None] * inertia[:, 2]
             + (psi_dot**2)[..., None] * np.array([-inertia[1, 2], inertia[0, 2], 0.0]))
    r_mount = np.array([float(machine.x_ca), float(machine.y_ca), float(machine.z_ca)])
    moment = m_arm + _cross(r_mount - com, f_arm) - euler + _cross(com, m_bc * acc)
    return com, force, moment


def force_angle_for_machine(
    machine: Machine,
    state: ChassisState,
    wrench: ArrayLike | None,
    *,
    beta_nom: float | None = None,
) -> ForceAngle:
    """Force-Angle measure of the machine (chassis + wheels, arm as its base wrench).

    Modelling choices:

    - support polygon: the four contact points FL, FR, RR, RL at z = -z_c in {B_C}
      (``machine.p_wheels_in_chassis``) — the paper's clockwise order; axis 0 = front
      (FL-FR), 1 = right (FR-RR), 2 = rear (RR-RL), 3 = left (RL-FL), as
      :data:`tipguard.physics.moments.EDGE_NAMES`;
    - the mass system is the chassis + wheels; the arm and payload enter only through
      their wrench on the chassis at the mount (the supervisor's input), so the COM used
      is that of chassis + wheels, not of the whole machine. This keeps the measure a
      function of exactly the inputs of :func:`tipguard.physics.loads.wheel_loads`;
    - f_r and n_r as in :func:`machine_net_wrench` (eqs. 8, 10, with the chassis inertial
      force and Euler terms of Petrović & Mattila eqs. 52-55);
    - β_nom (eq. 21): β of the same machine at rest on level ground with a zero arm
      wrench, unless a reference value is given.

    Everything is in {B_C}; the measure is frame-invariant. Vectorised over the leading
    dimensions of ``state`` fields and ``wrench``.

    Args:
        machine: Chassis parameters.
        state: Orientation, twist and its time derivative (broadcastable fields).
        wrench: Arm wrench on the chassis at B_M, (..., 6) [N, N·m].
        beta_nom: Reference β [N·m] > 0, or None for the level-at-rest nominal.

    Returns:
        ForceAngle with ``beta_hat`` set.
    """
    if not isinstance(machine, Machine):
        raise ValidationError("machine", machine, "a tipguard.Machine")
    if not isinstance(state, ChassisState):
        raise ValidationError("state", state, "a tipguard.ChassisState")
    nominal = _validate_beta_nom(beta_nom)
    if nominal is None:
        nominal = nominal_beta_for_machine(machine)
    if state.is_scalar:
        single = _single_wrench(wrench)
        if single is not None:
            com_s, force_s, moment_s = _machine_net_wrench_scalar(machine, state, single)
            contacts_s = _contacts_list(machine)
            lists = _force_angle_scalar(contacts_s, com_s, force_s, moment_s)
            return _assemble_scalar(lists, force_s, moment_s, nominal)
    com, force, moment = machine_net_wrench(machine, state, wrench)
    contacts = np.asarray(machine.p_wheels_in_chassis, dtype=float).reshape(4, 3)
    arrays = _force_angle_arrays(contacts, com, force, moment)
    return _assemble(arrays, force, moment, nominal)


def _single_wrench(wrench: Any) -> list[float] | None:
    """A single finite wrench as 6 floats, or None for anything batched."""
    if wrench is None:
        return [0.0] * 6
    arr = np.asarray(wrench, dtype=float)
    if arr.shape != (6,):
        return None
    if not np.all(np.isfinite(arr)):
        raise ValidationError("wrench", wrench, "finite values")
    return arr.tolist()


def _contacts_list(machine: Machine) -> list[list[float]]:
    l1, l2, w, zc = float(machine.l1), float(machine.l2), float(machine.w), -float(machine.z_c)
    w_f = float(machine.w_front)
    return [[l2, w_f, zc], [l2, -w_f, zc], [-l1, -w, zc], [-l1, w, zc]]


def _machine_net_wrench_scalar(machine: Machine, state: ChassisState,
                               wrench: list[float]) -> tuple[list[float], ...]:
    """:func:`machine_net_wrench` for one state in plain floats."""
    m_bc, m_w, g = float(machine.m_bc), float(machine.m_w), float(machine.g)
    m_total = m_bc + 4.0 * m_w
    l1, l2, z_c, r_w = float(machine.l1), float(machine.l2), float(machine.z_c), float(machine.r_w)
    # COM of chassis + wheels: wheel centres at (±, ±, -z_c + R_w)
    com = [m_w * 2.0 * (l2 - l1) / m_total, 0.0, m_w * 4.0 * (r_w - z_c) / m_total]
    r31, r32, r33 = gravity_row(float(state.phi), float(state.theta), float(state.psi), math)
    vx, vy = float(state.vx), float(state.vy)
    psi_dot, psi_ddot = float(state.psi_dot), float(state.psi_ddot)
    ax = float(state.vx_dot) - vy * psi_dot
    ay = float(state.vy_dot) + vx * psi_dot
    fx, fy, fz, mx, my, mz = wrench
    force = [-m_total * g * r31 - m_bc * ax + fx,
             -m_total * g * r32 - m_bc * ay + fy,
             -m_total * g * r33 + fz]
    inertia = np.asarray(machine.inertia, dtype=float)
    i_xz, i_yz, i_zz = float(inertia[0, 2]), float(inertia[1, 2]), float(inertia[2, 2])
    ex = psi_ddot * i_xz - psi_dot * psi_dot * i_yz
    ey = psi_ddot * i_yz + psi_dot * psi_dot * i_xz
    ez = psi_ddot * i_zz
    rx = float(machine.x_ca) - com[0]
    ry = float(machine.y_ca) - com[1]
    rz = float(machine.z_ca) - com[2]
    bx, by = m_bc * ax, m_bc * ay  # chassis inertial force (z component 0)
    cx, cy, cz = com
    moment = [mx + ry * fz - rz * fy - ex + (cy * 0.0 - cz * by),
              my + rz * fx - rx * fz - ey + (cz * bx - cx * 0.0),
              mz + rx * fy - ry * fx - ez + (cx * by - cy * bx)]
    return com, force, moment
