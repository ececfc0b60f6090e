"""Plausibility limits: ranges outside which a finite observation value is a sensor
fault (a failed IMU, encoder or load pin), not a state for the controller to act on."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tipguard.observation import Observation


@dataclass(frozen=True)
class PlausibilityLimits:
    """Ranges outside which a finite observation value is a sensor fault, not a state.

    Attributes:
        rotation_tol: max |RᵀR − I| entry of ^G R_BC (and det R > 0) [-].
        max_tilt_deg: largest chassis tilt from the vertical [deg].
        angular_velocity: max |ω| component [rad/s].
        linear_velocity: max |v| component [m/s].
        accel_body: max |v̇| component [m/s²].
        angular_acceleration: max |ω̇| component [rad/s²].
        arm_q_slack: allowed excursion beyond the arm's joint limits [rad, m].
        arm_qd_factor: max |q̇| as a multiple of the arm's qd_max [-].
        arm_qdd: max |q̈| component [rad/s², m/s²].
        payload_mass: max declared payload [kg] (and >= 0).
        strut_force: max |strut force| [N].
    """

    rotation_tol: float = 1e-3
    max_tilt_deg: float = 60.0
    angular_velocity: float = 5.0
    linear_velocity: float = 20.0
    accel_body: float = 50.0
    angular_acceleration: float = 50.0
    arm_q_slack: float = 0.3
    arm_qd_factor: float = 5.0
    arm_qdd: float = 100.0
    payload_mass: float = 20000.0
    strut_force: float = 1e6

    def check(self, obs: Observation, arm: Any) -> str | None:
        """None when plausible, else the reason."""
        r = np.asarray(obs.rotation, dtype=float)
        if (np.max(np.abs(r.T @ r - np.eye(3))) > self.rotation_tol
                or np.linalg.det(r) <= 0.0):
            return "implausible observation: rotation not orthonormal"
        if r[2, 2] < math.cos(math.radians(self.max_tilt_deg)):
            return f"implausible observation: chassis tilt > {self.max_tilt_deg:g}°"
        for name, limit in (("angular_velocity", self.angular_velocity),
                            ("linear_velocity", self.linear_velocity),
                            ("accel_body", self.accel_body),
                            ("angular_acceleration", self.angular_acceleration),
                            ("arm_qdd", self.arm_qdd)):
            value = float(np.max(np.abs(np.asarray(getattr(obs, name), dtype=float))))
            if value > limit:
                return f"implausible observation: |{name}| = {value:.3g} > {limit:g}"
        q = np.asarray(obs.arm_q, dtype=float)
        lo = np.asarray(arm.q_min, dtype=float) - self.arm_q_slack
        hi = np.asarray(arm.q_max, dtype=float) + self.arm_q_slack
        if np.any(q < lo) or np.any(q > hi):
            return "implausible observation: arm_q outside the joint ranges"
        qd_lim = self.arm_qd_factor * np.asarray(arm.qd_max, dtype=float)
        if np.any(np.abs(np.asarray(obs.arm_qd, dtype=float)) > qd_lim):
            return "implausible observation: arm_qd beyond the joint speed limits"
        m = float(obs.payload_mass)
        if not 0.0 <= m <= self.payload_mass:
            return f"implausible observation: payload_mass = {m:g} kg"
        planned = float(obs.payload_planned)
        if not 0.0 <= planned <= self.payload_mass:
            return f"implausible observation: payload_planned = {planned:g} kg"
        strut = np.asarray(obs.strut_force, dtype=float)
        if strut.size and float(np.max(np.abs(strut))) > self.strut_force:
            return (f"implausible observation: |strut_force| = "
                    f"{float(np.max(np.abs(strut))):.3g} N > {self.strut_force:g} N")
        return None


def plausible_fast(obs: Any, lim: PlausibilityLimits, bounds: tuple[Any, ...] | None, nq: int,
                   last_time: float | None, clock: float | None, stale_s: float) -> bool:
    """True when ``obs`` is well-formed, finite, plausible and fresh, decided on plain
    floats (float64 ndarrays of the expected shapes only). False means "not sure":
    ``observation_fault`` then runs the full checks, which give the reason, so the
    outcome is exactly theirs. Cheap (~10 µs) where the full path costs ~80 µs."""
    if type(obs) is not Observation or bounds is None or bounds[0] is not lim:
        return False
    arrays = (obs.rotation, obs.angular_velocity, obs.linear_velocity, obs.accel_body,
              obs.angular_acceleration, obs.arm_q, obs.arm_qd, obs.arm_qdd)
    shapes = ((3, 3), (3,), (3,), (3,), (3,), (nq,), (nq,), (nq,))
    for a, shape in zip(arrays, shapes, strict=True):
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != shape:
            return False
    effort, m, t = obs.arm_effort, obs.payload_mass, obs.time
    strut, planned = obs.strut_force, obs.payload_planned
    if (type(effort) is not np.ndarray or effort.dtype != np.float64
            or type(strut) is not np.ndarray or strut.dtype != np.float64
            or strut.shape not in ((0,), (4,))
            or type(m) not in (float, int, np.float64)
            or type(planned) not in (float, int, np.float64)
            or type(t) not in (float, int, np.float64)):
        return False
    flat = arrays[0].ravel().tolist()
    for a in arrays[1:]:
        flat += a.tolist()
    strut_l = strut.tolist()
    if not math.isfinite(sum(flat) + float(effort.sum()) + sum(strut_l) + m + planned
                         + t):
        return False  # non-finite (or a sum that overflows): the full path decides
    (r11, r12, r13, r21, r22, r23, r31, r32, r33) = flat[:9]
    ortho = max(abs(r11 * r11 + r21 * r21 + r31 * r31 - 1.0),
                abs(r12 * r12 + r22 * r22 + r32 * r32 - 1.0),
                abs(r13 * r13 + r23 * r23 + r33 * r33 - 1.0),
                abs(r11 * r12 + r21 * r22 + r31 * r32),
                abs(r11 * r13 + r21 * r23 + r31 * r33),
                abs(r12 * r13 + r22 * r23 + r32 * r33))
    det = (r11 * (r22 * r33 - r23 * r32) - r12 * (r21 * r33 - r23 * r31)
           + r13 * (r21 * r32 - r22 * r31))
    _, cos_tilt, vec_limits, q_lo, q_hi, qd_lim = bounds
    # margins keep the fast decision away from rounding differences at the borders
    if ortho > 0.5 * lim.rotation_tol or det <= 0.5 or r33 < cos_tilt:
        return False
    k = 9
    for limit in vec_limits[:4]:
        if max(abs(flat[k]), abs(flat[k + 1]), abs(flat[k + 2])) > limit:
            return False
        k += 3
    q, qd, qdd = flat[k:k + nq], flat[k + nq:k + 2 * nq], flat[k + 2 * nq:]
    for j in range(nq):
        if (not q_lo[j] <= q[j] <= q_hi[j] or abs(qd[j]) > qd_lim[j]
                or abs(qdd[j]) > vec_limits[4]):
            return False
    if not (0.0 <= m <= lim.payload_mass and 0.0 <= planned <= lim.payload_mass):
        return False
    if strut_l and max(abs(x) for x in strut_l) > lim.strut_force:
        return False
    t = float(t)
    if last_time is not None:
        if t <= last_time:
            return False
        assert clock is not None
        if clock - t > stale_s + 1e-9:
            return False
    return True


def fast_path_bounds(lim: Any, arm: Any, nq: int) -> tuple[Any, ...] | None:
    """Per-machine constants of :func:`plausible_fast` (None: custom limits class), with
    the limits object they were built from (a replaced limits object disables the
    fast path rather than using stale bounds)."""
    if type(lim) is not PlausibilityLimits:
        return None
    try:
        q_min = np.asarray(arm.q_min, dtype=float).reshape(-1).tolist()
        q_max = np.asarray(arm.q_max, dtype=float).reshape(-1).tolist()
        qd_max = np.asarray(arm.qd_max, dtype=float).reshape(-1).tolist()
    except (AttributeError, TypeError, ValueError):
        return None
    if not len(q_min) == len(q_max) == len(qd_max) == nq:
        return None
    return (lim, math.cos(math.radians(lim.max_tilt_deg)),
            (lim.angular_velocity, lim.linear_velocity, lim.accel_body,
             lim.angular_acceleration, lim.arm_qdd),
            [x - lim.arm_q_slack for x in q_min], [x + lim.arm_q_slack for x in q_max],
            [lim.arm_qd_factor * x for x in qd_max])


def observation_fault(obs: Any, lim: PlausibilityLimits, arm: Any,
                      bounds: tuple[Any, ...] | None, nq: int, last_time: float | None,
                      clock: float | None, stale_s: float) -> str | None:
    """None when ``obs`` is well-formed, finite, within ``lim`` and fresh (its time
    advances past ``last_time`` and lags the supervisor's ``clock`` by at most
    ``stale_s`` [s]), else the reason. :func:`plausible_fast` decides first on plain
    floats; when it is not sure, these full checks give the reason."""
    if plausible_fast(obs, lim, bounds, nq, last_time, clock, stale_s):
        return None
    if not isinstance(obs, Observation):
        return f"observation is a {type(obs).__name__}, not an Observation"
    try:
        shapes_ok = (np.shape(obs.rotation) == (3, 3)
                     and all(np.size(v) == 3 for v in (obs.angular_velocity,
                                                       obs.linear_velocity,
                                                       obs.accel_body,
                                                       obs.angular_acceleration))
                     and all(np.size(v) == nq for v in (obs.arm_q, obs.arm_qd,
                                                        obs.arm_qdd))
                     and np.size(obs.strut_force) in (0, 4)
                     and np.size(obs.payload_mass) == 1
                     and np.size(obs.payload_planned) == 1)
        finite = obs.is_finite()
    except (TypeError, ValueError):
        return "observation malformed"
    if not shapes_ok:
        return "observation has wrong shapes"
    if not finite:
        return "observation not finite (NaN/inf)"
    implausible = lim.check(obs, arm)
    if implausible is not None:
        return implausible
    t = float(obs.time)
    if last_time is not None:
        if t <= last_time:
            return f"stale observation: time {t:.6f} s does not advance " \
                   f"(last {last_time:.6f} s)"
        assert clock is not None
        lag = clock - t
        if lag > stale_s + 1e-9:
            return f"stale observation: {lag * 1e3:.1f} ms behind the supervisor clock"
    return None


def all_finite(a: np.ndarray) -> bool:
    """True when every entry of the float array is finite (one reduction, no temporaries:
    a sum of finite floats can only be non-finite by overflow, then the exact test)."""
    if math.isfinite(float(a.sum())):
        return True
    return bool(np.all(np.isfinite(a)))
