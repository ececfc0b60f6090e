"""``tof_gradient``: the paper's σ-gradient scheme (eq. 114) made to work.

Petrović & Mattila (end of Section VIII) propose moving ξ along −∂σ/∂ξ with
σ = ½ Σ_i (TOF_i − TOF_i,opt)² (eqs. 113-114). At ψ̇ = 0 the loads do not depend on
v_x, v_y (docs/PHYSICS.md), so the gradient on ξ alone has no authority. This scheme
predicts the loads of a command u = (ξ, q̇) including what a command change *causes*:

    ξ̇ = (ξ − ξ_prev)/Δt,  q̈ = (q̇ − q̇_prev)/Δt     (Δt = control period; the nominal is first
                                                 rate-limited to |ξ̇| ≤ a_max, |q̈| ≤ q̈_max)
    q_p = q + T_p q̇,  ψ_p = ψ + T_p ψ̇                                         (T_p = preview_time)
    P(u) = TOF(φ, θ, ψ_p, ξ, ξ̇, ^{B_M}F(q_p, q̇, q̈, ξ, ξ̇))                   (eqs. 64-111)

so ∂P/∂ξ = ∂TOF/∂ξ + ∂TOF/∂F ∂F/∂ξ + (∂TOF/∂ξ̇ + ∂TOF/∂F ∂F/∂ξ̇)/τ (+ T_p ∂TOF/∂ψ for ψ̇)
(terms 7, 8, 11 and 2-6 through the arm reaction), and
∂P/∂q̇ = ∂TOF/∂F (∂F/∂q̇ + ∂F/∂q̈/τ + T_p ∂F/∂q) (the arm's posture and inertia, terms 2-6).

The one-sided σ_below = ½ Σ_i max(0, τ_i − P_i)², τ_i = max(TOF_min,i, min(TOF_opt,i,
P_i^hold)) (TOF_opt, or — for a wheel already below it — what holding would keep), has
gradient
∇σ = −Σ_i s_i ∇P_i (s_i the shortfalls). The command moves along −K∇σ (K = diag gains,
a metric over the mixed units) by the Gauss-Newton step γ* = Σ s_i d_i / Σ d_i² over the
wheels below TOF_opt, d = ∇P K h, h = Σ s_i ∇P_i, which removes the linearised
shortfall. In the direction (not in P itself) the arm's own start/stop transient
∂F/∂q̈ / τ is left out: a one-step scheme would otherwise refuse to brake an extension,
since braking it briefly unloads the wheel; the step is switched
on smoothly by α = smoothstep((TOF_opt − P_min)/(TOF_opt − TOF_min)) of the lightest
wheel (α = 0 at or above TOF_opt, 1 at or below TOF_min).

Direction-selective: when the nominal does not lower the lightest wheel's predicted
load compared with holding (ξ_prev, arm still; for the arm its posture and velocity
effects, not the start-up transient), it passes unchanged; the corrected
command is confined to the hull of {0, previous, nominal} per component (slow or hold a
motion, never speed it up or reverse it), and the gradient is projected on the
directions that hull allows.

``GradientScheme`` is shared with ``itom_gradient`` (the same scheme on −ITOM).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from tipguard.control.base import (
    Controller,
    ControllerConfig,
    ControlOutput,
    Cycle,
    per_joint,
)
from tipguard.errors import ValidationError, check_range, check_tuple
from tipguard.observation import Command
from tipguard.physics.orientation import rotation_ground_from_chassis


def smoothstep(x: Any) -> Any:
    """3x² − 2x³ on [0, 1], clipped: a C¹ switch from 0 to 1."""
    if isinstance(x, float):  # scalar fast path (np.clip on a scalar costs ~5 µs)
        x = min(max(float(x), 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _clip(x: np.ndarray, lo: Any, hi: Any) -> np.ndarray:
    """np.clip's definition (minimum(maximum(x, lo), hi)) without its dispatch cost."""
    return np.minimum(np.maximum(x, lo), hi)


class CommandInputs(NamedTuple):
    """The predicted state of a command u = (ξ, q̇) (module docstring).

    Attributes:
        xi, qd: the command's twist (3,) and arm velocities (nq,).
        xi_dot, qdd: the accelerations the change from the previous command causes over
            one control period, within a_max and q̈_max.
        free: 1 per component (3 + nq,) whose rate limit does not bind (its
            acceleration follows the command), else 0 [-].
        q: the arm posture previewed T_p ahead, within the joint limits [rad, m].
        orientation: (φ, θ, ψ_p), the heading previewed T_p ahead [rad].
    """

    xi: np.ndarray
    qd: np.ndarray
    xi_dot: np.ndarray
    qdd: np.ndarray
    free: np.ndarray
    q: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class CommandLimits:
    """The limits of a command as float arrays (3 + nq,) or (nq,), built once.

    Attributes:
        accel, neg_accel: (a_max, q̈_max) and its negative [m/s², rad/s², …].
        accel_tol: ``accel`` × (1 + 1e-9): a rate within it does not bind.
        q_min, q_max: joint limits [rad, m].
    """

    accel: np.ndarray
    neg_accel: np.ndarray
    accel_tol: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray

    @classmethod
    def of(cls, a_max: np.ndarray, arm: Any) -> CommandLimits:
        """The limits of a chassis with accelerations ``a_max`` and the arm model's."""
        qdd_max = np.asarray(arm.qdd_max, dtype=float)
        accel = np.concatenate([a_max, qdd_max])
        return cls(accel, -accel, np.concatenate([a_max * (1.0 + 1e-9),
                                                  qdd_max * (1.0 + 1e-9)]),
                   np.asarray(arm.q_min, dtype=float).copy(),
                   np.asarray(arm.q_max, dtype=float).copy())


@dataclass(frozen=True)
class MeasureEvaluation:
    """A stability measure (larger = safer) and its Jacobians; m components.

    Attributes:
        value: (m,) in the measure's unit ([N] for TOF, [N·m] for −ITOM).
        d_orientation, d_xi, d_xi_dot: (m, 3).  d_wrench: (m, 6).
    """

    value: np.ndarray
    d_orientation: np.ndarray
    d_xi: np.ndarray
    d_xi_dot: np.ndarray
    d_wrench: np.ndarray


@dataclass(frozen=True)
class GradientConfig(ControllerConfig):
    """Keys shared by the gradient schemes.

    Attributes:
        preview_time: T_p, posture/heading preview of the arm and yaw velocities [s].
        gain_twist: K on (v_x, v_y, ψ̇) [(m/s)²/N-ish metric]. Only the ratios of the
            gains act: with the Gauss-Newton step γ* the correction K h γ* is unchanged
            when K is scaled, and when every load and margin is (a heavier or lighter
            machine: h ∝ k², γ* ∝ 1/k²), so no gain is sized for one machine.
        gain_arm: K on the arm joint velocities: one per joint, or equal values for an
            arm of any number of joints (``base.per_joint``).
        selective: direction-selective pass and hull confinement (module docstring).
    """

    preview_time: float = 0.5
    gain_twist: tuple[float, ...] = (1.0, 1.0, 1.0)
    gain_arm: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    selective: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "gain_twist", check_tuple("gain_twist", self.gain_twist, 3))
        n_arm = max(len(np.atleast_1d(np.asarray(self.gain_arm, dtype=float))), 1)
        object.__setattr__(self, "gain_arm", check_tuple("gain_arm", self.gain_arm, n_arm))
        check_range("preview_time", self.preview_time, 0.0, 10.0, unit="s")
        check_range("gain_twist", self.gain_twist, 0.0, 1e6)
        check_range("gain_arm", self.gain_arm, 0.0, 1e6)
        if not isinstance(self.selective, bool):
            raise ValidationError("selective", self.selective, "true or false")


class GradientScheme(Controller):
    """σ-gradient on (ξ, q̇) for any measure (subclasses implement ``measure``)."""

    config_class: ClassVar[type[ControllerConfig]] = GradientConfig

    def __init__(self, config: ControllerConfig, context: Any) -> None:
        super().__init__(config, context)
        self._gains()  # a gain_arm that does not fit the arm fails here, before the run

    def targets(self, cycle: Cycle) -> tuple[np.ndarray, np.ndarray]:
        """(minimum, optimum) of the measure per component in ``cycle``."""
        margins = self.margins(cycle)
        return margins.tof_min, margins.tof_opt

    def measure(self, orientation: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray,
                wrench: np.ndarray) -> MeasureEvaluation:
        """The measure and its Jacobians at one point."""
        raise NotImplementedError

    def _inputs(self, cycle: Cycle, u: np.ndarray) -> CommandInputs:
        """The predicted state of a command u = (ξ, q̇) (module docstring)."""
        cfg: GradientConfig = self.config  # type: ignore[assignment]
        tau, tp = self.context.control_dt, cfg.preview_time
        lim = self._limits()
        previous = cycle.previous
        raw = (u - np.concatenate([previous.twist, previous.arm_qd])) / tau
        accel = _clip(raw, lim.neg_accel, lim.accel)
        orient = cycle.orientation.copy()
        orient[2] += tp * u[2]
        return CommandInputs(
            u[:3], u[3:], accel[:3], accel[3:], (np.abs(raw) <= lim.accel_tol).astype(float),
            _clip(np.asarray(cycle.obs.arm_q, dtype=float) + tp * u[3:], lim.q_min, lim.q_max),
            orient)

    def _gains(self) -> np.ndarray:
        """K = diag(gain_twist, gain_arm) as a (3 + nq,) array (the config is frozen)."""
        gains = getattr(self, "_gains_cache", None)
        if gains is None:
            cfg: GradientConfig = self.config  # type: ignore[assignment]
            gains = np.concatenate([cfg.gain_twist,
                                    per_joint("gain_arm", cfg.gain_arm, self.context.nq)])
            gains.setflags(write=False)
            self._gains_cache = gains
        return gains

    def _limits(self) -> CommandLimits:
        """The arm's and the chassis' limits as float arrays (``CommandLimits``), built
        once per arm model (its limits are constants of the model)."""
        arm = self.context.arm
        cached = getattr(self, "_limits_cache", None)
        if cached is None or cached[0] is not arm:
            cached = (arm, CommandLimits.of(self.a_max, arm))
            self._limits_cache = cached
        return cached[1]

    def predict(self, cycle: Cycle, u: Any) -> np.ndarray:
        """P(u): the measure predicted for command u (nonlinear, module docstring)."""
        x = self._inputs(cycle, np.asarray(u, dtype=float))
        w = self.context.arm.linearise(x.q, x.qd, x.qdd,
                                       rotation_ground_from_chassis(*x.orientation.tolist()),
                                       x.xi, x.xi_dot).wrench
        return self.measure(x.orientation, x.xi, x.xi_dot, np.asarray(w, dtype=float)).value

    def linearise(self, cycle: Cycle, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """(P(u), ∂P/∂u) at command u; ∂P/∂u is (m, 3 + nq) (module docstring)."""
        value, grad, _ = self._linearise(cycle, u)
        return value, grad

    def _linearise(self, cycle: Cycle, u: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cfg: GradientConfig = self.config  # type: ignore[assignment]
        tau, tp = self.context.control_dt, cfg.preview_time
        x = self._inputs(cycle, np.asarray(u, dtype=float))
        lin = self.context.arm.linearise(x.q, x.qd, x.qdd,
                                         rotation_ground_from_chassis(*x.orientation.tolist()),
                                         x.xi, x.xi_dot)
        ev = self.measure(x.orientation, x.xi, x.xi_dot, np.asarray(lin.wrench, dtype=float))
        d_w = ev.d_wrench
        rate = x.free / tau  # 1/τ where the rate limit does not bind, else 0
        grad = np.empty((ev.value.size, 3 + self.context.nq))
        grad[:, :3] = (ev.d_xi + d_w @ lin.d_xi
                       + (ev.d_xi_dot + d_w @ lin.d_xi_dot) * rate[:3])
        grad[:, 2] += tp * (ev.d_orientation[:, 2] + d_w @ lin.d_orientation[:, 2])
        lim = self._limits()
        free_q = ((x.q > lim.q_min) & (x.q < lim.q_max)).astype(float)
        arm_accel = d_w @ (lin.d_qdd * rate[3:])
        grad[:, 3:] = d_w @ (lin.d_qd + tp * lin.d_q * free_q) + arm_accel
        return ev.value, grad, arm_accel

    def compute(self, cycle: Cycle) -> ControlOutput:
        cfg: GradientConfig = self.config  # type: ignore[assignment]
        arm = self.context.arm
        nq = self.context.nq
        qd_max = np.asarray(arm.qd_max, dtype=float)
        xi_prev, qd_prev = cycle.previous.twist, cycle.previous.arm_qd
        dt = self.context.control_dt
        qdd_max = self._limits().accel[3:]
        # the nominal as the drives can follow it: rate-limited over one control period
        # (elementwise in Python floats: the same IEEE operations as the array form
        # clip(clip(nominal, ±v_max) − prev, ±a_max Δt) + prev, at a tenth of the cost)
        nominal = cycle.nominal.twist.tolist() + cycle.nominal.arm_qd.tolist()
        u_nom_l = [p + min(max(min(max(n, -vm), vm) - p, -am * dt), am * dt)
                   for n, p, vm, am in zip(nominal, xi_prev.tolist() + qd_prev.tolist(),
                                           self.v_max.tolist() + qd_max.tolist(),
                                           self.a_max.tolist() + qdd_max.tolist(), strict=True)]
        u_nom = np.array(u_nom_l)
        xi_nom, qd_nom = u_nom[:3], u_nom[3:]  # views: u_nom is not written to
        value, grad, arm_accel = self._linearise(cycle, u_nom)
        p_min, p_opt = self.targets(cycle)
        info: dict[str, Any] = {"measure": value}
        # the correction direction: for the chassis the acceleration a command change
        # causes (its only authority at ψ̇ = 0), for the arm its posture and velocity
        # effects; the arm's own start/stop transient (∂F/∂q̈ / τ) enters the predicted
        # value, not the direction (a one-step scheme would otherwise refuse to brake an
        # extension because braking it briefly unloads the wheel)
        g_dir = grad.copy()
        g_dir[:, 3:] -= arm_accel
        # likewise the value the scheme corrects: without the arm's start/stop transient
        value = value - arm_accel @ (qd_nom - qd_prev)
        worst = int((value - p_min).argmin())
        u_hold = np.concatenate([xi_prev, np.zeros(nq)])
        if cfg.selective:
            # does the nominal raise the lightest wheel compared with holding (chassis at
            # ξ_prev, arm still)?
            if float(g_dir[worst] @ (u_nom - u_hold)) >= -1e-9:
                return ControlOutput(Command(xi_nom, qd_nom), info=info)
        # σ target: TOF_opt, but where a wheel is already below it, what holding would
        # keep (never below TOF_min): the scheme removes the drop the nominal causes, not
        # a shortfall that is already there (that is the switch's job, α)
        value_hold = value + g_dir @ (u_hold - u_nom)
        target = np.maximum(p_min, np.minimum(p_opt, value_hold))
        short = np.maximum(target - value, 0.0)
        if not (short > 0.0).any():
            return ControlOutput(Command(xi_nom, qd_nom), info=info)
        gains = self._gains()
        h = g_dir.T @ short  # = −∇σ (direction part)
        step_dir = gains * h
        u_prev = np.concatenate([xi_prev, qd_prev])
        if cfg.selective:  # projected gradient: only the directions the hull allows
            lo = np.minimum(0.0, np.minimum(u_prev, u_nom))
            hi = np.maximum(0.0, np.maximum(u_prev, u_nom))
            free = ((step_dir > 0.0) & (u_nom < hi - 1e-12)) | \
                   ((step_dir < 0.0) & (u_nom > lo + 1e-12))
            step_dir = step_dir * free
        d = (g_dir @ step_dir) * (short > 0.0)  # only the wheels below TOF_opt enter σ
        denom = float(d @ d)
        if denom <= 1e-18:
            return ControlOutput(Command(xi_nom, qd_nom), info=info)
        gamma = float(short @ d) / denom
        span = max(float(p_opt[worst] - p_min[worst]), 1e-9)
        alpha = float(smoothstep((p_opt[worst] - value[worst]) / span))
        u = u_nom + alpha * max(gamma, 0.0) * step_dir
        if cfg.selective:
            u = _clip(u, lo, hi)
        command = self.clip_command(u[:3], u[3:])
        changed = max(abs(c - n) for c, n in zip(command.twist.tolist()
                                                  + command.arm_qd.tolist(), u_nom_l,
                                                  strict=True)) > 1e-9
        info.update(alpha=alpha, gamma=gamma)
        return ControlOutput(command, limited=changed, info=info)


@dataclass(frozen=True)
class TofGradientConfig(GradientConfig):
    """``tof_gradient`` preset keys (see ``GradientConfig`` and ``ControllerConfig``)."""

    name: ClassVar[str] = "tof_gradient"


class TofGradient(GradientScheme):
    """The σ-gradient scheme on the analytic wheel loads TOF (eq. 112)."""

    name: ClassVar[str] = "tof_gradient"
    config_class: ClassVar[type[ControllerConfig]] = TofGradientConfig

    def measure(self, orientation: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray,
                wrench: np.ndarray) -> MeasureEvaluation:
        # the ζ breakdown is not needed here: ``evaluate_tof`` skips it (same values)
        return MeasureEvaluation(*self.context.loads.evaluate_tof(orientation, xi, xi_dot,
                                                                  wrench))
