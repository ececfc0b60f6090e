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
