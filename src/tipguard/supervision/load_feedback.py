"""Measured-load feedback: the analytic loads corrected by what the struts measure.

The analytic model (eqs. 57-112) predicts each wheel's load from the chassis state and the
arm wrench. Whatever it does not contain — a tool caught on a stump pulling on the arm, a
kerb warping the chassis on its springs, a payload heavier than declared, an IMU bias, a
COM that is not where the model puts it — shows up as a difference between the load the
model predicts at the *measured* state and the load the wheel actually carries. A machine
with suspension-cylinder pressure sensors or load pins measures the latter.

Measured load of wheel i (strut force F_i along the chassis z axis, compression positive,
the unsprung mass m_w below the strut, static balance of that mass along the chassis z)::

    N_i^meas = F_i + m_w g r_33,   r_33 = (^G R_BC)_33                            (L1)

(the unsprung mass's own vertical acceleration is neglected; its natural frequency on
the tyre is well above the control bandwidth). The model at the measured state —
orientation, ξ and ξ̇ of the observation, the arm wrench of eq. 62 at the measured q, q̇,
q̈ — gives TOF_i(x_meas); their residual is low-pass filtered (first order, time
constant τ, exact discretisation for the control period Δt)::

    r_k = N^meas_k − TOF(x_meas,k),   d_k = d_{k−1} + α (r_k − d_{k−1}),
    α = 1 − exp(−Δt / τ)                                                            (L2)

and held constant over the prediction horizon (the constant-disturbance model of
offset-free MPC): a controller keeps TOF_i + c_i ≥ TOF_min,i, i.e. it works on the
shifted margins TOF_min,i − c_i (and TOF_opt,i − c_i), with the correction::

    c_i = min(e_i, 0) + γ max(e_i, 0)                                           (L3)

    e_i = d_i + T_L min(ḋ_i, 0),   ḋ_k = ḋ_{k−1} + α ((d_k − d_{k−1})/Δt − ḋ_{k−1})    (L4)

γ = ``positive_gain`` ∈ [0, 1]: how much of an *under*-prediction (the wheel carries
more than the model says) is credited. γ = 1 (default) is the plain offset-free
correction; it matters when the model's error moves load between wheels (a kerb warps
the chassis: one diagonal pair gains what the other loses): a one-sided correction
(γ = 0) then leaves the gaining wheels at their too-low model values, and the QP trades
a phantom violation there against the real one. γ = 0 only ever tightens the margins.
The correction is not bounded: the measurement is the truth the model is corrected to,
and a bounded correction would hide exactly the large errors it exists for (a tool
pressed into the ground, the model vouching for 10 kN on a wheel in the air).
T_L = ``lead_time`` (L4): a *falling* residual is extrapolated T_L ahead (ḋ filtered
with the same α), which makes up for the filter lag and anticipates a load loss the
model cannot explain (a wheel climbing a kerb, a tool being pulled); a rising one is not
(no credit in advance).

Oscillation allowance (L5). The chassis rides on its suspension: an abrupt turn exit or
a brake excites its roll and pitch modes, and the measured loads then swing ±1-1.5 kN
about their mean at ≈ 3 Hz (measured: diagonal_reach_turn variants of the campaign, the
rear-right wheel between 3 kN and 0 N within 0.3 s). The rigid model has no such mode,
and the model at the measured state largely follows the swing through the measured
accelerations, so the residual (L2) does not show it — but the plan, which assumes the
accelerations it commands, predicts the mean. A mode that is swinging will dip again
within half a period whatever the command, so its amplitude is a margin the plan must
keep. The measured loads, lightly filtered (τ_n, against sensor noise), are compared with
their slow mean (τ of L2); the dip below the mean is peak-held with an exponential decay
(T_H) and what exceeds a noise deadband δ_n tightens the correction::

    ñ_k = ñ_{k−1} + α_n (N^meas_k − ñ_{k−1}),   m_k = m_{k−1} + α (ñ_k − m_{k−1})
    E_k = max(m_k − ñ_k, e^{−Δt/T_H} E_{k−1}),   c_i ← c_i − max(E_i − δ_n, 0)    (L5)

(α_n = 1 − e^{−Δt/τ_n}). The filters act on the measured load less the load the arm's
posture and rates cause at the measured attitude, which the plan predicts itself::

    N_k = N^meas_k − TOF(φ, θ, ψ; ξ = 0, ξ̇ = 0; ^{B_M}F(q, q̇, q̈ = 0, chassis at rest))

A first-order filter's lag is τ times the rate (τ ṁ = ñ − m), so without that trend a
load that falls because the arm swings across — predicted by the plan, no oscillation at
all — opens m − ñ by τ × its rate: on a light machine with a fast arm (a six-axis arm
swinging at 2 rad/s on a 0.2 t base: 500 N/s, so 75 N against a 100 N margin) a second
margin for the same fall. What is left — a suspension mode, a brake's or a turn's load
transfer, anything the posture does not explain — is held as before; a falling residue
still adds to the lead of (L4), never credits. T_H = ``oscillation_hold`` = 0 turns (L5)
off.

Without strut sensors (``Observation.strut_force`` empty) the feedback is inactive
(c = 0). Frames: loads along the ground normal of each contact (the chassis z axis on
even ground); units N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError, check_real

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LoadFeedbackConfig:
    """Settings of :class:`LoadFeedback` (eqs. L2-L3).

    Attributes:
        time_constant: τ of the residual filter (L2) [s], 0.01 to 10.
        positive_gain: γ of (L3), the share of an under-prediction that is credited [-],
            0 to 1 (0: the feedback only tightens margins).
        lead_time: T_L of (L4) [s], 0 to 2: a falling residual is extrapolated this far.
        oscillation_hold: T_H of (L5) [s], 0 to 5: how long a load dip below its mean is
            held as a margin (0: no oscillation allowance).
        oscillation_deadband: δ_n of (L5) [N], 0 to 1e4: dips up to this are sensor
            noise and ignored.
        measurement_tau: τ_n of (L5) [s], 0.001 to 1: the light filter on the measured
            loads.
    """

    time_constant: float = 0.15
    positive_gain: float = 1.0
    lead_time: float = 0.0
    oscillation_hold: float = 0.0
    oscillation_deadband: float = 150.0
    measurement_tau: float = 0.03

    def __post_init__(self) -> None:
        for name, lo, hi, unit in (("time_constant", 0.01, 10.0, "s"),
                                   ("positive_gain", 0.0, 1.0, ""),
                                   ("lead_time", 0.0, 2.0, "s"),
                                   ("oscillation_hold", 0.0, 5.0, "s"),
                                   ("oscillation_deadband", 0.0, 1e4, "N"),
                                   ("measurement_tau", 0.001, 1.0, "s")):
            object.__setattr__(self, name, check_real(
                f"LoadFeedbackConfig.{name}", getattr(self, name), lo, hi,
                f"{lo:g} to {hi:g} {unit}".strip()))


@dataclass(frozen=True)
class LoadResidual:
    """One update of :class:`LoadFeedback`.

    Attributes:
        measured: N^meas of (L1) [N] (4,).
        model: TOF at the measured state [N] (4,).
        filtered: d of (L2) [N] (4,).
        correction: c of (L3) [N] (4,), added to every predicted load (with the
            oscillation allowance of (L5) taken off).
        allowance: max(E − δ_n, 0) of (L5) [N] (4,), zeros with (L5) off.
    """

    measured: FloatArray
    model: FloatArray
    filtered: FloatArray
    correction: FloatArray
    allowance: FloatArray


class LoadFeedback:
    """Residual of the measured wheel loads against the model (module docstring).

    Args:
        machine: ``tipguard.physics.machine.Machine`` (m_w, g).
        arm: the supervisor's arm model (``ArmLike``; payload set by the supervisor).
        loads: the supervisor's ``tipguard.control.base.LoadModel``.
        config: :class:`LoadFeedbackConfig`.
        control_dt: control period Δt [s].
    """

    def __init__(self, machine: Any, arm: Any, loads: Any,
                 config: LoadFeedbackConfig | None = None, control_dt: float = 0.01) -> None:
        self.machine = machine
        self.arm = arm
        self.loads = loads
        self.config = config if config is not None else LoadFeedbackConfig()
        if not (isinstance(control_dt, (int, float)) and 0.0 < control_dt <= 1.0):
            raise ValidationError("control_dt", control_dt, "0 to 1 s")
        self.dt = float(control_dt)
        self.alpha = 1.0 - math.exp(-self.dt / self.config.time_constant)
        self.alpha_n = 1.0 - math.exp(-self.dt / self.config.measurement_tau)
        hold = self.config.oscillation_hold
        self.hold_decay = math.exp(-self.dt / hold) if hold > 0.0 else 0.0
        self._unsprung_weight = float(machine.m_w) * float(machine.g)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state (the next sample initialises it)."""
        self._d: FloatArray | None = None
        self._rate = np.zeros(4)
        self._fast: FloatArray | None = None
        self._mean = np.zeros(4)
        self._envelope = np.zeros(4)
        self.last: LoadResidual | None = None

    @property
    def correction(self) -> FloatArray:
        """The current correction c (L3) [N] (zeros before the first sample)."""
        return np.zeros(4) if self.last is None else self.last.correction.copy()

    def measured_loads(self, obs: Any) -> FloatArray | None:
        """N^meas of (L1) [N] (4,), or None without strut sensors."""
        strut = np.asarray(getattr(obs, "strut_force", ()), dtype=float).reshape(-1)
        if strut.size != 4:
            return None
        r33 = float(np.asarray(obs.rotation, dtype=float)[2, 2])
        return strut + self._unsprung_weight * r33

    def model_loads(self, obs: Any, orientation: list[float]) -> FloatArray:
        """TOF at the measured state (orientation, ξ, ξ̇, eq. 62 wrench at q, q̇, q̈) [N]."""
        wrench = self.arm.wrench_on_chassis(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation,
                                            obs.angular_velocity, obs.linear_velocity,
                                            obs.accel_body, obs.angular_acceleration)
        return np.asarray(self.loads.tof(orientation, obs.twist.tolist(),
                                         obs.twist_dot.tolist(),
                                         np.asarray(wrench, dtype=float).tolist()), dtype=float)

    def posture_loads(self, obs: Any, orientation: list[float]) -> FloatArray:
        """The trend of (L5): TOF at the measured attitude with the chassis at rest and the
        arm wrench of its measured posture and joint rates (q̈ = 0) [N] (4,)."""
        zero = np.zeros(3)
        qd = np.asarray(obs.arm_qd, dtype=float)
        wrench = self.arm.wrench_on_chassis(obs.arm_q, qd, np.zeros_like(qd), obs.rotation,
                                            zero, zero, zero, zero)
        return np.asarray(self.loads.tof(orientation, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                         np.asarray(wrench, dtype=float).tolist()), dtype=float)

    def update(self, obs: Any, orientation: list[float]) -> LoadResidual | None:
        """One sample: (L1)-(L5). None (and no change) without strut sensors."""
        measured = self.measured_loads(obs)
        if measured is None:
            return None
        model = self.model_loads(obs, orientation)
        r = measured - model
        if not np.all(np.isfinite(r)):
            raise ValidationError("Observation.strut_force", obs.strut_force,
                                  "finite strut forces whose residual is finite")
        cfg = self.config
        if self._d is None:
            d = r.copy()
        else:
            d = self._d + self.alpha * (r - self._d)
            if cfg.lead_time > 0.0:
                self._rate = self._rate + self.alpha * ((d - self._d) / self.dt - self._rate)
        self._d = d
        lead = d + cfg.lead_time * np.minimum(self._rate, 0.0)
        c = np.minimum(lead, 0.0) + cfg.positive_gain * np.maximum(lead, 0.0)
        allowance = self._allowance(measured - self.posture_loads(obs, orientation)
                                    if cfg.oscillation_hold > 0.0 else measured)
        c = c - allowance
        self.last = LoadResidual(measured, model, d.copy(), c, allowance)
        return self.last

    def _allowance(self, measured: FloatArray) -> FloatArray:
        """max(E − δ_n, 0) of (L5) [N] (4,) after this sample of N_k (``measured``: the
        measured loads less their posture trend)."""
        cfg = self.config
        if cfg.oscillation_hold <= 0.0:
            return np.zeros(4)
        if self._fast is None:
            self._fast = measured.copy()
            self._mean = measured.copy()
        else:
            self._fast = self._fast + self.alpha_n * (measured - self._fast)
            self._mean = self._mean + self.alpha * (self._fast - self._mean)
        self._envelope = np.maximum(self._mean - self._fast,
                                    self.hold_decay * self._envelope)
        return np.maximum(self._envelope - cfg.oscillation_deadband, 0.0)
