"""Measured truth first: a wheel the struts measure light is never "ok".

Where the machine measures its wheel loads (strut forces, ``Observation.strut_force``)
the measurement outranks the model. Each cycle, per wheel i:

Measured load (eq. L1 of ``tipguard.supervision.load_feedback``), lightly filtered against sensor
noise, and its rate over a short window of m = round(T_w/Δt) samples::

    ñ_k = ñ_{k−1} + α_n (N^meas_k − ñ_{k−1}),   α_n = 1 − exp(−Δt/τ_n)
    ṅ_k = (ñ_k − ñ_{k−m}) / (m Δt)                                               (W1)

A wheel is **at risk** when it is measured below the floor N_f, or falling towards it
within the lead time T_L::

    ñ_i < N_f   or   ñ_i + T_L min(ṅ_i, 0) < N_f                                 (W2)

An at-risk wheel makes the level at least "limit", it is the limiting wheel, and its
reported load is min(predicted, ñ_i + T_L min(ṅ_i, 0)) — never a value the model
vouches for against the measurement.

The direction that lowers it is learned from the measured response. The loads are
functions of the posture coordinates x = (s_x, s_y, ψ, q) (distance travelled in
{B_C}, heading, arm joints [m, m, rad, rad/m]), whose rates are the command
u = (v_x, v_y, ψ̇, q̇). The model gives J = ∂TOF/∂x at the measured state; what it does
not contain (a tool pressed into the ground, a snag, a heavier boom, terrain) shows in
the residual ρ_i = ñ_i − TOF_i(x_meas). Its sensitivity θ_i = ∂ρ_i/∂x is estimated
by recursive least squares with exponential forgetting on the window increments::

    φ_k = x_k − x_{k−m},   y_k = ρ_k − ρ_{k−m}
    K = P φ / (λ + φᵀ P φ),  θ ← θ + K (y − φᵀ θ),  P ← (P − K φᵀ P) / λ         (W3)

(λ = exp(−Δt/T_f); updated only while the posture moves, ‖φ‖ > ε, so P does not wind up
at rest; trace P bounded). The learned gradient is ĝ_i = J_i + θ_i. A command component
j lowers wheel i when ĝ_ij u_j < −ε_u (ε_u = ``min_effect``, against a sensitivity
learned from noise); with ``measured_stop`` the supervisor then brings an arm component
that lowers it towards 0 (never past it) at the arm's q̈_max, whatever the controller
asked, and lets the motions that raise the wheel run. The chassis twist is learned (so
that its effect is not put down to the arm) but left to the controller and the honoured
stops (``tipguard.control.safety``): stopping a drive or a turn is itself a load
transient — braking on a kerb unloads the climbing wheel further (measured: fa_scaling
in kerb_strike kept 405 N, 131 N with its travel stopped), and a turn's roll swing read
as a heading effect stopped turns mid-way (tof_mpc in diagonal_reach_turn: 1368 N, 1007
N). A component once found lowering stays held in that direction while any wheel is at
risk, and an at-risk wheel's sensitivity is not re-learned: a wheel in the air measures
0 N whatever the boom does, and that silence must not teach the supervisor that lowering
the boom no longer matters.

Without strut sensors (``strut_force`` empty) the monitor is inactive: the supervisor
has the model alone, its levels come from the predicted margins, and a lift-off the
model does not predict (an unmodelled force, terrain, a heavier arm) is not seen; the
margins (TOF_min, sized margins) are then the only protection. Units: N, s, m, rad.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import check_real
from tipguard.observation import Command, Observation

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MeasuredTruthConfig:
    """Settings of :class:`MeasuredTruth` (eqs. W1-W3).

    Attributes:
        floor: N_f of (W2) [N], 0 to 1e5: a wheel measured below it is at risk.
        lead_time: T_L of (W2) [s], 0 to 2.
        measurement_tau: τ_n of (W1) [s], 0.001 to 1.
        window: T_w of (W1, W3) [s], 0.02 to 1.
        forgetting_time: T_f of (W3) [s], 0.05 to 100.
        prior_variance: P_0 = this × I of (W3) [N²/unit²], > 0: how far θ may move from 0
            on the first increments.
        min_increment: ε of (W3) [m, rad]: smaller posture increments are not learned.
        min_effect: ε_u [N/s], 0 to 1e5: a component lowers a wheel when ĝ_ij u_j < −ε_u.
    """

    floor: float = 750.0
    lead_time: float = 0.3
    measurement_tau: float = 0.03
    window: float = 0.3
    forgetting_time: float = 1.0
    prior_variance: float = 1e10
    min_increment: float = 2e-3
    min_effect: float = 1000.0

    def __post_init__(self) -> None:
        for name, lo, hi, unit in (("floor", 0.0, 1e5, "N"), ("lead_time", 0.0, 2.0, "s"),
                                   ("measurement_tau", 0.001, 1.0, "s"),
                                   ("window", 0.02, 1.0, "s"),
                                   ("forgetting_time", 0.05, 100.0, "s"),
                                   ("prior_variance", 1e-6, 1e16, "N²/unit²"),
                                   ("min_increment", 1e-9, 1.0, "m, rad"),
                                   ("min_effect", 0.0, 1e5, "N/s")):
            object.__setattr__(self, name, check_real(
                f"MeasuredTruthConfig.{name}", getattr(self, name), lo, hi,
                f"{lo:g} to {hi:g} {unit}"))


@dataclass(frozen=True)
class WheelRisk:
    """One update of :class:`MeasuredTruth`.

    Attributes:
        filtered: ñ of (W1) [N] (4,).
        rate: ṅ of (W1) [N/s] (4,).
        projected: ñ + T_L min(ṅ, 0) [N] (4,).
        at_risk: (W2) per wheel (4,).
    """

    filtered: FloatArray
    rate: FloatArray
    projected: FloatArray
    at_risk: NDArray[np.bool_]

    @property
    def any(self) -> bool:
        return bool(self.at_risk.any())

    @property
    def worst(self) -> int:
        """Index of the at-risk wheel with the smallest projected load."""
        masked = np.where(self.at_risk, self.projected, np.inf)
        return int(np.argmin(masked))


class MeasuredTruth:
    """Measured wheel loads, their risk and the learned residual sensitivity (W1-W3).

    Args:
        n_coordinates: size of the posture coordinates x (3 + arm joints).
        config: :class:`MeasuredTruthConfig`.
        control_dt: Δt [s].
    """

    def __init__(self, n_coordinates: int, config: MeasuredTruthConfig | None = None,
                 control_dt: float = 0.01) -> None:
        self.config = config if config is not None else MeasuredTruthConfig()
        self.n = int(n_coordinates)
        self.dt = float(control_dt)
        self.alpha_n = 1.0 - math.exp(-self.dt / self.config.measurement_tau)
        self.m = max(1, round(self.config.window / self.dt))
        self.lam = math.exp(-self.dt / self.config.forgetting_time)
        self.reset()

    def reset(self) -> None:
        """Forget every filter and the learned sensitivity."""
        self._n: FloatArray | None = None
        self._history: deque[tuple[FloatArray, FloatArray, FloatArray]] = deque(
            maxlen=self.m + 1)
        self.theta = np.zeros((4, self.n))
        self.p = np.eye(self.n) * self.config.prior_variance
        self._position = np.zeros(2)
        self._held = np.zeros(self.n)  # sign of each held lowering motion, 0: free
        self.last: WheelRisk | None = None

    def coordinates(self, obs_twist: FloatArray, heading: float,
                    arm_q: FloatArray) -> FloatArray:
        """x = (s_x, s_y, ψ, q): s integrated from the measured (v_x, v_y) [m]."""
        self._position = self._position + self.dt * np.asarray(obs_twist[:2], dtype=float)
        return np.concatenate([self._position, [heading], np.asarray(arm_q, dtype=float)])

    def update(self, measured: FloatArray, model: FloatArray, x: FloatArray) -> WheelRisk:
        """One sample: N^meas (4,) [N], TOF at the measured state (4,) [N], x (n,)."""
        cfg = self.config
        measured = np.asarray(measured, dtype=float)
        self._n = measured.copy() if self._n is None else \
            self._n + self.alpha_n * (measured - self._n)
        residual = self._n - np.asarray(model, dtype=float)
        self._history.append((self._n.copy(), residual, np.asarray(x, dtype=float).copy()))
        old_n, old_r, old_x = self._history[0]
        span = (len(self._history) - 1) * self.dt
        rate = (self._n - old_n) / span if span > 0.0 else np.zeros(4)
        projected = self._n + cfg.lead_time * np.minimum(rate, 0.0)
        at_risk = projected < cfg.floor
        if span > 0.0:
            self._learn(x - old_x, residual - old_r, ~at_risk)
        if not at_risk.any():
            self._held[:] = 0.0
        self.last = WheelRisk(self._n.copy(), rate, projected, at_risk)
        return self.last

    def _learn(self, phi: FloatArray, y: FloatArray, rows: NDArray[np.bool_]) -> None:
        """(W3) for the wheels ``rows`` (they share φ and hence P)."""
        if float(np.max(np.abs(phi))) <= self.config.min_increment:
            return
        p_phi = self.p @ phi
        gain = p_phi / (self.lam + float(phi @ p_phi))
        step = np.outer(y - self.theta @ phi, gain)
        self.theta = self.theta + step * rows[:, None]
        self.p = (self.p - np.outer(gain, p_phi)) / self.lam
        trace = float(np.trace(self.p))
        limit = self.n * self.config.prior_variance
        if trace > limit:
            self.p *= limit / trace

    def lowering(self, jacobian: FloatArray, command: FloatArray,
                 risk: WheelRisk) -> NDArray[np.bool_]:
        """Components j of u (n,) with ĝ_ij u_j < 0 for an at-risk wheel i, ĝ = J + θ
        (``jacobian`` = J = ∂TOF/∂x (4, n) at the measured state), and those held in
        that direction since the wheel became at risk."""
        gain = np.asarray(jacobian, dtype=float) + self.theta
        command = np.asarray(command, dtype=float)
        effect = gain[risk.at_risk] * command[None, :]
        low = (effect < -self.config.min_effect).any(axis=0)
        sign = np.sign(command)
        self._held = np.where(low, sign, self._held)
        return low | ((self._held != 0.0) & (sign == self._held))


def posture_jacobian(arm: Any, loads: Any, obs: Observation,
                     orientation: FloatArray) -> FloatArray:
    """J = ∂TOF/∂x (4, 3 + nq) at the measured state, x = (s_x, s_y, ψ, q): 0 for the
    distance travelled (the model's ground is a plane), the heading through the gravity
    direction and the arm wrench, the arm joints through the wrench (eq. 62) [N/m,
    N/rad]. ``loads``: the supervisor's ``tipguard.control.base.LoadModel``."""
    lin = arm.linearise(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation, obs.twist,
                        obs.twist_dot)
    _, d_or, _, _, d_w = loads.evaluate_tof(orientation, obs.twist, obs.twist_dot,
                                            lin.wrench)
    jac = np.zeros((4, 3 + int(arm.nq)))
    jac[:, 2] = d_or[:, 2] + d_w @ np.asarray(lin.d_orientation)[:, 2]
    jac[:, 3:] = d_w @ np.asarray(lin.d_q)
    return jac


def stop_lowering(monitor: MeasuredTruth, jacobian: FloatArray, command: Command,
                  previous: Command, risk: WheelRisk, qdd_max: FloatArray,
                  control_dt: float) -> Command:
    """The command with every arm joint that lowers an at-risk wheel (ĝ_ij u_j < −ε_u,
    eq. W3) brought towards 0 at q̈_max [rad/s², m/s²] from the ``previous`` command,
    never past 0; the chassis twist is the controller's (module docstring). ``command``
    itself when no joint lowers one."""
    u = np.concatenate([command.twist, command.arm_qd])
    low = monitor.lowering(jacobian, u, risk)
    low[:3] = False  # the chassis: the controller's (a brake is itself a load transient)
    if not low.any():
        return command
    prev = np.concatenate([previous.twist, previous.arm_qd])
    rate = np.concatenate([np.zeros(3), np.asarray(qdd_max, dtype=float)])
    sign = np.sign(u)
    bound = np.where(np.sign(prev) == sign,
                     np.maximum(np.abs(prev) - rate * control_dt, 0.0), 0.0)
    u = np.where(low, sign * np.minimum(np.abs(u), bound), u)
    return Command(u[:3], u[3:])
