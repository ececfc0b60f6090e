"""``fa_scaling``: Force-Angle slow-down (Papadopoulos & Rey, last section).

The Force-Angle measure β (eqs. 2-21, ``tipguard.physics.force_angle.force_angle_for_machine``)
normalised by its nominal value, β̂ = β/β_nom (eq. 21), is evaluated now and after a
preview T_p of the nominal motion (arm posture q + T_p q̇_nom, heading ψ + T_p ψ̇_nom,
the accelerations the nominal change causes over τ). Papadopoulos & Rey suggest the
time to the zero intercept of β and an automated slow-down; here the nominal is scaled,

    u = s u_nom,   s = min(s_margin, s_time),
    s_margin = smoothstep((β̂_p − β̂_stop)/(β̂_warn − β̂_stop)),
    s_time   = smoothstep((t_0 − t_stop)/(t_warn − t_stop)),  t_0 = β̂/(−dβ̂/dt),

applied only when the nominal lowers β̂ (dβ̂/dt < 0: direction-selective); a motion
that raises β̂ passes. The measure sees the chassis + wheels with the arm as its wrench
on the mount, like the loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tipguard.control.base import Controller, ControllerConfig, ControlOutput, Cycle
from tipguard.control.tof_gradient import smoothstep
from tipguard.errors import ValidationError, check_range
from tipguard.observation import Command
from tipguard.physics.force_angle import force_angle_for_machine
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState


@dataclass(frozen=True)
class FaScalingConfig(ControllerConfig):
    """``fa_scaling`` preset keys.

    Attributes:
        beta_hat_warn: β̂ below which the slow-down starts [-].
        beta_hat_stop: β̂ at which the nominal is scaled to zero [-].
        ttz_warn: time to zero intercept below which the slow-down starts [s].
        ttz_stop: time to zero intercept at which the nominal is scaled to zero [s].
        preview_time: T_p [s].
        response_time: τ, command change → acceleration [s].
    """

    beta_hat_warn: float = 0.45
    beta_hat_stop: float = 0.15
    ttz_warn: float = 2.0
    ttz_stop: float = 0.5
    preview_time: float = 0.5
    response_time: float = 0.2

    name: ClassVar[str] = "fa_scaling"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("beta_hat_stop", self.beta_hat_stop, 0.0, 1.0)
        check_range("beta_hat_warn", self.beta_hat_warn, 0.0, 2.0)
        if self.beta_hat_warn <= self.beta_hat_stop:
            raise ValidationError("beta_hat_warn", self.beta_hat_warn,
                                  f"> beta_hat_stop = {self.beta_hat_stop}")
        check_range("ttz_stop", self.ttz_stop, 0.0, 100.0, unit="s")
        check_range("ttz_warn", self.ttz_warn, 0.0, 100.0, unit="s")
        if self.ttz_warn <= self.ttz_stop:
            raise ValidationError("ttz_warn", self.ttz_warn, f"> ttz_stop = {self.ttz_stop} s")
        check_range("preview_time", self.preview_time, 0.0, 10.0, lo_open=True, unit="s")
        check_range("response_time", self.response_time, 0.005, 5.0, unit="s")


class FaScaling(Controller):
    """Scale the nominal by the normalised Force-Angle margin or its time to zero."""

    name: ClassVar[str] = "fa_scaling"
    config_class: ClassVar[type[ControllerConfig]] = FaScalingConfig

    def _beta_hat(self, orientations: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray,
                  wrenches: np.ndarray) -> np.ndarray:

        state = ChassisState.from_vectors(orientations, xi, xi_dot)
        fa = force_angle_for_machine(self.context.machine, state, wrenches)
        beta_hat = fa.beta_hat if fa.beta_hat is not None else fa.beta
        return np.asarray(beta_hat, dtype=float).reshape(-1)

    def compute(self, cycle: Cycle) -> ControlOutput:
        cfg: FaScalingConfig = self.config  # type: ignore[assignment]
        arm = self.context.arm
        obs = cycle.obs
        qd_max = np.asarray(arm.qd_max, dtype=float)
        qdd_max = np.asarray(arm.qdd_max, dtype=float)
        xi_prev, qd_prev = cycle.previous.twist, cycle.previous.arm_qd
        xi_nom = np.clip(cycle.nominal.twist, -self.v_max, self.v_max)
        qd_nom = np.clip(cycle.nominal.arm_qd, -qd_max, qd_max)
        tp, tau = cfg.preview_time, cfg.response_time
        xi_dot = np.clip((xi_nom - xi_prev) / tau, -self.a_max, self.a_max)
        qdd = np.clip((qd_nom - qd_prev) / tau, -qdd_max, qdd_max)
        q_now = np.asarray(obs.arm_q, dtype=float)
        q_p = np.clip(q_now + tp * qd_nom, np.asarray(arm.q_min), np.asarray(arm.q_max))
        o_now = cycle.orientation
        o_p = o_now.copy()
        o_p[2] += tp * xi_nom[2]
        w_now = arm.wrench_on_chassis(q_now, qd_prev, np.zeros_like(qd_prev), obs.rotation,
                                      [0.0, 0.0, xi_prev[2]], [xi_prev[0], xi_prev[1], 0.0],
                                      np.zeros(3), np.zeros(3))
        w_p = arm.wrench_on_chassis(q_p, qd_nom, qdd, rotation_ground_from_chassis(*o_p),
                                    [0.0, 0.0, xi_nom[2]], [xi_nom[0], xi_nom[1], 0.0],
                                    [xi_dot[0], xi_dot[1], 0.0], [0.0, 0.0, xi_dot[2]])
        beta = self._beta_hat(np.stack([o_now, o_p]), np.stack([xi_prev, xi_nom]),
                              np.stack([np.zeros(3), xi_dot]), np.stack([w_now, w_p]))
        b_now, b_p = float(beta[0]), float(beta[1])
        rate = (b_p - b_now) / tp
        info: dict[str, Any] = {"beta_hat": b_now, "beta_hat_preview": b_p}
        if rate >= 0.0:
            return ControlOutput(Command(xi_nom, qd_nom), info=info)
        s_margin = float(smoothstep((b_p - cfg.beta_hat_stop)
                                    / (cfg.beta_hat_warn - cfg.beta_hat_stop)))
        ttz = max(b_now, 0.0) / -rate
        s_time = float(smoothstep((ttz - cfg.ttz_stop) / (cfg.ttz_warn - cfg.ttz_stop)))
        s = min(s_margin, s_time)
        info.update(scale=s, time_to_zero=ttz)
        if s >= 1.0:
            return ControlOutput(Command(xi_nom, qd_nom), info=info)
        return ControlOutput(Command(s * xi_nom, s * qd_nom), limited=True, info=info)
