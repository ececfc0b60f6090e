"""A closed-form test arm: a point mass on a massless slewing, luffing telescopic boom.

``PointMassArm`` satisfies ``ArmLike`` without pinocchio or MuJoCo, so controllers can be
unit-tested (and embedded in examples) against wrenches that are known in closed form.

Kinematics, in {B_C} axes: joints q = (slew s, lift, tilt, extend); the boom angle is
a = lift + tilt, its length ρ = length0 + extend, and the mass sits at

    p = r_M + d,   d = ρ e(s, a),   e = (cos a cos s, cos a sin s, sin a).

Newton on the point mass m in the chassis frame {B_C} rotating with ω (body components,
v̇ the body-frame derivative of the COM velocity components, the ξ̇ of the paper):

    a_in = v̇ + ω × v + ω̇ × p + ω × (ω × p) + 2 ω × ṗ + p̈,
    f = m (g_B − a_in),  g_B = −g (r31, r32, r33)   (force of the arm ON the chassis),
    m_M = d × f                                      (moment about B_M).

A static arm gives f_z = −m g r33 (docs/CONVENTIONS.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tipguard.control.base import angles_from_rotation
from tipguard.observation import Observation
from tipguard.physics.orientation import rotation_ground_from_chassis


@dataclass(frozen=True)
class PointMassLinearisation:
    """Same fields as ``tipguard.physics.arm.WrenchLinearisation``."""

    wrench: np.ndarray
    d_q: np.ndarray
    d_qd: np.ndarray
    d_qdd: np.ndarray
    d_xi: np.ndarray
    d_xi_dot: np.ndarray
    d_orientation: np.ndarray


class PointMassArm:
    """Point mass m_arm + payload at the tip of a telescopic boom (module docstring).

    Args:
        mount: B_M in {B_C} [m].
        mass: boom-tip mass without payload [kg].
        length0: boom length at extend = 0 [m].
        g: gravity [m/s²].
    """

    joint_names = ("slew", "lift", "tilt", "extend")
    nq = 4

    def __init__(self, mount: Any = (0.5, 0.0, 0.25), mass: float = 600.0,
                 length0: float = 2.0, g: float = 9.8066) -> None:
        self.mount_in_chassis = np.asarray(mount, dtype=float).reshape(3)
        self.mass = float(mass)
        self.length0 = float(length0)
        self.g = float(g)
        self.payload = 0.0
        self.q_min = np.array([-math.pi, -0.3, -1.2, 0.0])
        self.q_max = np.array([math.pi, 1.2, 0.5, 1.5])
        self.qd_max = np.array([0.6, 0.4, 0.6, 0.4])
        self.qdd_max = np.array([1.0, 1.0, 1.5, 1.0])

    def set_payload(self, mass: float) -> None:
        self.payload = float(mass)

    @property
    def total_mass(self) -> float:
        return self.mass + self.payload

    @property
    def payload_mass(self) -> float:
        """Current payload [kg]."""
        return self.payload

    def _boom(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, a, rho = q[0], q[1] + q[2], self.length0 + q[3]
        sd, ad, rd = qd[0], qd[1] + qd[2], qd[3]
        sdd, add, rdd = qdd[0], qdd[1] + qdd[2], qdd[3]
        ca, sa, cs, ss = math.cos(a), math.sin(a), math.cos(s), math.sin(s)
        e = np.array([ca * cs, ca * ss, sa])
        e_a = np.array([-sa * cs, -sa * ss, ca])
        e_s = np.array([-ca * ss, ca * cs, 0.0])
        e_as = np.array([sa * ss, -sa * cs, 0.0])
        e_ss = np.array([-ca * cs, -ca * ss, 0.0])
        d = rho * e
        d_dot = rd * e + rho * (ad * e_a + sd * e_s)
        d_ddot = (rdd * e + 2.0 * rd * (ad * e_a + sd * e_s) + rho * (add * e_a + sdd * e_s)
                  + rho * (ad * ad * (-e) + 2.0 * ad * sd * e_as + sd * sd * e_ss))
        return d, d_dot, d_ddot

    def wrench_on_chassis(self, q: Any, qd: Any, qdd: Any, rotation: Any,
                          angular_velocity: Any, linear_velocity: Any, accel_body: Any,
                          angular_acceleration: Any) -> np.ndarray:
        """(f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m] of the arm on the chassis at B_M."""
        q, qd, qdd = (np.asarray(x, dtype=float).reshape(4) for x in (q, qd, qdd))
        r = np.asarray(rotation, dtype=float)
        w = np.asarray(angular_velocity, dtype=float).reshape(3)
        v = np.asarray(linear_velocity, dtype=float).reshape(3)
        vd = np.asarray(accel_body, dtype=float).reshape(3)
        wd = np.asarray(angular_acceleration, dtype=float).reshape(3)
        d, d_dot, d_ddot = self._boom(q, qd, qdd)
        p = self.mount_in_chassis + d
        a_in = (vd + np.cross(w, v) + np.cross(wd, p) + np.cross(w, np.cross(w, p))
                + 2.0 * np.cross(w, d_dot) + d_ddot)
        g_body = -self.g * r[2, :]
        f = self.total_mass * (g_body - a_in)
        return np.concatenate([f, np.cross(d, f)])

    def _planar(self, q: Any, qd: Any, qdd: Any, rotation: Any, xi: Any,
                xi_dot: Any) -> np.ndarray:
        xi = np.asarray(xi, dtype=float)
        xi_dot = np.asarray(xi_dot, dtype=float)
        return self.wrench_on_chassis(q, qd, qdd, rotation, [0.0, 0.0, xi[2]],
                                      [xi[0], xi[1], 0.0], [xi_dot[0], xi_dot[1], 0.0],
                                      [0.0, 0.0, xi_dot[2]])

    def linearise(self, q: Any, qd: Any, qdd: Any, rotation: Any, xi: Any,
                  xi_dot: Any, h: float = 1e-6) -> PointMassLinearisation:
        """Wrench and its derivatives (central differences; planar chassis motion)."""
        args = [np.asarray(x, dtype=float).copy() for x in (q, qd, qdd)]
        r = np.asarray(rotation, dtype=float)
        xi = np.asarray(xi, dtype=float).copy()
        xi_dot = np.asarray(xi_dot, dtype=float).copy()
        w0 = self._planar(*args, r, xi, xi_dot)

        def jac(k: int, n: int) -> np.ndarray:
            out = np.zeros((6, n))
            for j in range(n):
                vals = [args[0], args[1], args[2], xi, xi_dot]
                plus = [v.copy() for v in vals]
                minus = [v.copy() for v in vals]
                plus[k][j] += h
                minus[k][j] -= h
                out[:, j] = (self._planar(*plus[:3], r, plus[3], plus[4])
                             - self._planar(*minus[:3], r, minus[3], minus[4])) / (2 * h)
            return out

        ang = angles_from_rotation(r)
        d_or = np.zeros((6, 3))
        for j in range(3):
            ap, am = ang.copy(), ang.copy()
            ap[j] += h
            am[j] -= h
            w_p = self._planar(*args, rotation_ground_from_chassis(*ap), xi, xi_dot)
            w_m = self._planar(*args, rotation_ground_from_chassis(*am), xi, xi_dot)
            d_or[:, j] = (w_p - w_m) / (2 * h)
        return PointMassLinearisation(w0, jac(0, 4), jac(1, 4), jac(2, 4), jac(3, 3),
                                      jac(4, 3), d_or)


def make_observation(time: float = 0.0, *, rotation: Any = None, twist: Any = (0.0, 0.0, 0.0),
                     twist_dot: Any = (0.0, 0.0, 0.0), arm_q: Any = (0.0, 0.0, 0.0, 0.0),
                     arm_qd: Any = (0.0, 0.0, 0.0, 0.0), arm_qdd: Any = (0.0, 0.0, 0.0, 0.0),
                     payload_mass: float = 0.0, payload_planned: float = 0.0) -> Any:
    """An ``Observation`` of planar chassis motion: ω = (0, 0, ψ̇), v = (v_x, v_y, 0)."""
    xi = np.asarray(twist, dtype=float)
    xid = np.asarray(twist_dot, dtype=float)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    return Observation(float(time), rot, np.array([0.0, 0.0, xi[2]]),
                       np.array([xi[0], xi[1], 0.0]), np.array([xid[0], xid[1], 0.0]),
                       np.array([0.0, 0.0, xid[2]]), np.asarray(arm_q, dtype=float),
                       np.asarray(arm_qd, dtype=float), np.asarray(arm_qdd, dtype=float),
                       float(payload_mass), payload_planned=float(payload_planned))
