"""Online payload estimation from the measured arm joint torques.

The arm's inverse dynamics (RNEA on the floating mount of :mod:`tipguard.physics.arm`) is LINEAR
in the inertial parameters of every body (Atkeson, An & Hollerbach 1986; pinocchio's
``computeJointTorqueRegressor``). With the payload's parameters in the payload body
frame π_p = (m, m c_x, m c_y, m c_z, I_o) — mass [kg], first moment h = m c [kg·m] and the
6 entries of the rotational inertia about the payload frame origin [kg·m²] —::

    τ_meas − D q̇ − τ_arm(q, q̇, q̈, chassis motion)  =  Y_p(q, q̇, q̈, chassis motion) π_p    (E1)

τ_meas = ``Observation.arm_effort`` [N·m, N] (joint torques / cylinder forces mapped to
the joints), D = diag(joint viscous damping) (MuJoCo puts −D q̇ into ``qfrc_passive``, so
the actuators also fight it), τ_arm = RNEA of the arm WITHOUT payload, and
Y_p = Y_j T: Y_j (nq × 10) are the regressor columns of the joint that carries the payload
(``extend``), T (10 × 10) maps payload-frame parameters to that joint's frame (parallel
axis theorem, exactly linear; :func:`payload_parameter_map`). The chassis motion enters
through the mount velocity / acceleration v_M = v_C + ω × r_M, a_M = v̇_C + ω̇ × r_M
(:mod:`tipguard.physics.arm` docstring) and gravity through the mount orientation ^G R_BC (eq. 8).

Unknowns: π = (m, h) ∈ R⁴. The rotational part I_o is NOT estimated (it is barely
excited by a slow crane) but it is not ignored either: with the plant's convention (a
solid cube of density ρ = 1000 kg/m³, :func:`tipguard.models.mjcf.payload_principal_inertia`)
I_o(π) = I_cube(m) + S(h)ᵀS(h)/m is a known function of π, so (E1) reads
z = Y π + Y_I ι(π), ι = vec I_o. ``payload_inertia="none"`` sets ι ≡ 0 (no rotational
inertia at all; (E2) is then plain linear least squares).

Estimator: exponentially weighted, regularised least squares in information form
(a recursive least squares with forgetting factor λ that cannot wind up)::

    Ω_k = λ Ω_{k−1} + (1 − λ) Ω_0 + Yᵀ W Y              (4 × 4; 6 × 6 with (E3))
    b_k = λ b_{k−1} + (1 − λ) Ω_0 π_0 + Yᵀ W z          (4)
    C_k = λ C_{k−1} + Yᵀ W Y_I                           (4 × 6)
    π_k = Ω_k⁻¹ (b_k − C_k ι(π_k))                       (fixed point, 3 iterations)  (E2)

W = diag(σ_j⁻²) (``effort_noise`` σ_j per joint; rows of joints within
``joint_limit_margin`` of a limit are dropped, a limit reaction is not in the model),
Ω_0 = diag(σ_m0⁻², σ_h0⁻² I₃) the prior information about π_0 = (declared mass, 0, 0, 0).
(E2) is the exact minimiser of Σ_k λ^{n−k} |z_k − Y_k π − Y_{I,k} ι(π)|²_W plus the
prior (without the bias columns of (E3), which use the running estimate); Ω ≥ Ω_0
always (no covariance wind-up in unexcited directions), and P = Ω⁻¹ is
the posterior covariance of π when σ_j are the true noise levels. The reported estimate
is projected on the bounds m ∈ [0, m_max], |c_k| ≤ c_max (the internal unconstrained
solution is kept, so a bound never biases later samples).

IMU attitude bias (``estimate_attitude_bias``, default on): the gravity torque of the
whole arm (≈ 1 t of links) depends on the measured attitude, so a roll/pitch bias
δ = (δ_x, δ_y) of the IMU — true attitude R_meas exp([δ]×) — biases π (2° → ≈ 8 % of the
mass, benchmark). To first order g ≈ g_meas + [g_meas]× δ in mount axes, and since
gravity acts as the base acceleration −g (τ is affine in it)::

    z ≈ Y π + Y_I ι(π) − (∂τ/∂a_M)(π̂) [g_meas]× (δ_x, δ_y, 0)                      (E3)

with ∂τ/∂a_M = Δτ_arm + ΔY π̂ from three exact regressor differences (affine in a_M),
evaluated at the running estimate π̂. The regressors are taken at the attitude corrected
by the running bias estimate, R_meas exp([δ̂]×), with z + G δ̂ on the left (an iterated
linearisation, so the error is O(|δ − δ̂|²), not O(|δ|²)). θ = (π, δ) ∈ R⁶ then goes
through (E2) unchanged (prior std ``prior_attitude_bias_std`` on δ).

Sample selection: non-finite samples or ones without efforts are skipped (``n_nan``);
fast or jerky motion (|q̈|, |v̇_C|, |ω̇| or their change per sample above the limits) is
gated (``n_gated``): an effort sampled at an instant and an acceleration averaged over a
period disagree by ≈ M·jerk·Δt/2. A re-declared mass or ``change_samples`` consecutive
innovations eᵀS⁻¹e > ``change_threshold`` (S = Y P Yᵀ + W⁻¹) restart the estimator
(payload picked up / dropped; ``n_restarts``).

Observability (what the tests measure): with the chassis still, τ is the gravity
torque only. Lift, tilt (horizontal axes) and extend see m and the first moment in the
arm's vertical plane (h_x, h_z of the payload frame, which rotate with lift + tilt);
slew (vertical axis) sees no gravity on level ground, so h_y (lateral, out of the arm
plane) is NOT observable from static data on level ground — only from slew / chassis
accelerations or on a slope. One static pose gives 3 independent equations for
m, h_x, h_z but they are nearly collinear (h_x and m both act through the horizontal
lever arm); two or more jib angles separate them.

Observation-side contract: the estimate reaches the supervisor as the payload mass of a
corrected ``Observation`` (:func:`corrected_observation`); the COM offset estimate has no
field there: only the uncertainty-sized margins use it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError, check_real, check_vector
from tipguard.observation import Observation
from tipguard.physics.arm import ArmModel
from tipguard.supervision.payload_regressor import PayloadRegressor, cube_inertia_params

FloatArray = NDArray[np.float64]

#: below this estimated mass the COM offset is reported as 0 [kg]
_MIN_MASS_FOR_COM = 1.0


def _real(name: str, value: Any, lo: float, hi: float, allowed: str) -> float:
    return check_real(f"PayloadEstimatorConfig.{name}", value, lo, hi, allowed)


def _vec(name: str, value: Any, n: int, lo: float, hi: float, allowed: str) -> tuple[float, ...]:
    return check_vector(f"PayloadEstimatorConfig.{name}", value, n, lo, hi, allowed)


@dataclass(frozen=True)
class PayloadEstimatorConfig:
    """Configuration of :class:`PayloadEstimator` (maps 1:1 to a TOML table).

    Attributes:
        forgetting: λ of (E2) in (0, 1]; effective window 1/(1 − λ) samples (0.998 at
            100 Hz ≈ 5 s). 1 = no forgetting (growing window).
        effort_noise: σ_j of the measured joint efforts (slew, lift, tilt, extend)
            [N·m, N·m, N·m, N] (the weights W of (E2)).
        mass_max: Upper bound of the payload mass m_max [kg].
        com_max: Bound on each COM offset component |c_k| [m] (payload body frame).
        prior_mass_std: σ_m0, prior std of the mass around the declared mass [kg].
        prior_com_std: Prior std of each COM offset component around 0 [m]
            (σ_h0 = (declared + σ_m0) · prior_com_std [kg·m]).
        min_samples: Informative samples needed before ``converged`` can be True.
        converged_mass_std: ``converged`` when the mass std is at most this [kg].
        max_joint_acceleration: Samples with any |q̈_j| above this are skipped (fast
            motion: q̈ from differentiated encoders is unreliable) [rad/s², m/s²].
        max_chassis_acceleration: Samples with |v̇_C| or |ω̇| above this are skipped
            (kerb strikes, wheel hops) [m/s², rad/s²].
        max_jerk: Samples whose accelerations (q̈, v̇_C, ω̇) changed faster than this since
            the previous sample are skipped [/s³]: an effort sampled at an instant and an
            acceleration averaged over the period (or differentiated encoders) disagree by
            about M·jerk·Δt/2, so transients (a payload gripped, a servo ringing) are left
            out; ``inf`` = off.
        joint_limit_margin: Rows of joints within this of a joint limit are dropped
            [rad, m].
        joint_damping: Viscous joint damping D [N·m·s/rad, N·s/m] (slew, lift, tilt,
            extend); ``None`` = the arm's own (``ArmModel.joint_damping``, read from its MJCF).
        payload_inertia: "cube" (the plant's solid cube of ``density``, included
            through ι(π) in (E2)) or "none" (payload rotational inertia taken as 0).
        density: Bulk density of the "cube" model [kg/m³].
        redeclare_tolerance: A change of the declared mass by more than this restarts
            the estimator (prior re-centred on the new declaration: a pick-up or a drop)
            [kg]; ``inf`` = never.
        change_threshold: Normalised innovation squared eᵀS⁻¹e (S = Y P Yᵀ + W⁻¹, χ² with
            ≤ 4 dof) above which a sample is inconsistent with the current estimate [-].
        change_samples: That many consecutive inconsistent samples restart the estimator
            (an undeclared pick-up / drop: the old data no longer describe the payload);
            0 = never.
        estimate_attitude_bias: Also estimate the roll/pitch bias δ of the IMU (E3): the
            gravity torque of the whole arm (≈ 1 t of links) sees it, and a 2° bias left
            out biases the payload mass by ≈ 8 % (benchmark).
        prior_attitude_bias_std: Prior std of each bias component around 0 [rad].
    """

    forgetting: float = 0.998
    effort_noise: tuple[float, float, float, float] = (100.0, 100.0, 100.0, 100.0)
    mass_max: float = 1000.0
    com_max: float = 0.5
    prior_mass_std: float = 300.0
    prior_com_std: float = 0.2
    min_samples: int = 20
    converged_mass_std: float = 10.0
    max_joint_acceleration: float = 2.0
    max_chassis_acceleration: float = 5.0
    max_jerk: float = 5.0
    joint_limit_margin: float = 0.01
    joint_damping: tuple[float, float, float, float] | None = None
    payload_inertia: Literal["cube", "none"] = "cube"
    density: float = 1000.0
    redeclare_tolerance: float = 1.0
    change_threshold: float = 50.0
    change_samples: int = 5
    estimate_attitude_bias: bool = True
    prior_attitude_bias_std: float = 0.05

    def __post_init__(self) -> None:
        lam = _real("forgetting", self.forgetting, 0.0, 1.0, "λ in (0, 1]")
        if lam <= 0.0:
            raise ValidationError("PayloadEstimatorConfig.forgetting", self.forgetting,
                                  "λ in (0, 1]")
        object.__setattr__(self, "effort_noise", _vec("effort_noise", self.effort_noise, 4,
                                                      1e-9, 1e9, "4 values in (0, 1e9] N·m/N"))
        _real("mass_max", self.mass_max, 1e-6, 1e6, "(0, 1e6] kg")
        _real("com_max", self.com_max, 0.0, 10.0, "[0, 10] m")
        _real("prior_mass_std", self.prior_mass_std, 1e-6, 1e9, "(0, 1e9] kg")
        _real("prior_com_std", self.prior_com_std, 1e-9, 1e3, "(0, 1e3] m")
        if (isinstance(self.min_samples, bool) or not isinstance(self.min_samples, int)
                or self.min_samples < 0):
            raise ValidationError("PayloadEstimatorConfig.min_samples", self.min_samples,
                                  "an integer >= 0")
        _real("converged_mass_std", self.converged_mass_std, 0.0, 1e9, "[0, 1e9] kg")
        _real("max_joint_acceleration", self.max_joint_acceleration, 0.0, math.inf,
              ">= 0 rad/s², m/s²")
        _real("max_chassis_acceleration", self.max_chassis_acceleration, 0.0, math.inf,
              ">= 0 m/s², rad/s²")
        _real("max_jerk", self.max_jerk, 0.0, math.inf, ">= 0 /s³")
        _real("joint_limit_margin", self.joint_limit_margin, 0.0, 1.0, "[0, 1] rad, m")
        if self.joint_damping is not None:
            object.__setattr__(self, "joint_damping", _vec(
                "joint_damping", self.joint_damping, 4, 0.0, 1e9, "4 values in [0, 1e9]"))
        if self.payload_inertia not in ("cube", "none"):
            raise ValidationError("PayloadEstimatorConfig.payload_inertia",
                                  self.payload_inertia, "'cube' or 'none'")
        _real("density", self.density, 1e-3, 1e6, "(0, 1e6] kg/m³")
        _real("redeclare_tolerance", self.redeclare_tolerance, 0.0, math.inf, ">= 0 kg")
        _real("change_threshold", self.change_threshold, 0.0, math.inf, ">= 0")
        if not isinstance(self.estimate_attitude_bias, bool):
            raise ValidationError("PayloadEstimatorConfig.estimate_attitude_bias",
                                  self.estimate_attitude_bias, "true or false")
        _real("prior_attitude_bias_std", self.prior_attitude_bias_std, 1e-9, 1.0,
              "(0, 1] rad")
        if (isinstance(self.change_samples, bool) or not isinstance(self.change_samples, int)
                or self.change_samples < 0):
            raise ValidationError("PayloadEstimatorConfig.change_samples", self.change_samples,
                                  "an integer >= 0")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PayloadEstimatorConfig:
        """From a TOML table; unknown keys raise ``ValidationError``."""
        names = {f.name for f in dataclasses.fields(cls)}
        for key in values:
            if key not in names:
                raise ValidationError(f"PayloadEstimatorConfig.{key}", values[key],
                                      f"one of {sorted(names)}")
        return cls(**values)


@dataclass(frozen=True)
class PayloadEstimate:
    """The payload estimate after one update.

    Attributes:
        time: Time of the last sample used or seen [s].
        mass: Payload mass m [kg] (projected on [0, m_max]).
        com_offset: Payload COM c in the payload body frame [m] (3,) (projected on the
            box |c_k| ≤ c_max; the convention of ``Plant.set_payload``; the payload
            frame has the tool's axes, origin 0.45 m below the tool origin).
        mass_std: Posterior standard deviation of m [kg].
        com_std: Posterior standard deviation of c (delta method on c = h/m) [m] (3,).
        covariance: Posterior covariance of π = (m, h_x, h_y, h_z) [kg², kg²·m, kg²·m²]
            (4, 4).
        params: Unconstrained least-squares π [kg, kg·m] (4,).
        converged: Enough informative samples and ``mass_std`` small enough.
        residual_rms: RMS of the residual of (E1) at the current π over all rows used,
            exponentially weighted by λ [N·m, N] (the model misfit; a payload hanging on
            the ground or a hidden external force shows here).
        n_used: Samples used since the last (re)start. n_nan: samples skipped as
            non-finite / without efforts.
        n_gated: Samples skipped by the fast-motion gate.
        declared_mass: The operator's declared mass (last observation) [kg].
        n_restarts: Restarts so far (re-declaration or detected payload change).
        attitude_bias: Estimated IMU bias δ = (δ_x, δ_y) [rad]: the true attitude is
            R_meas exp([δ]×) (zeros when not estimated).
        attitude_bias_std: Its posterior standard deviation [rad] (2,).
    """

    time: float
    mass: float
    com_offset: FloatArray
    mass_std: float
    com_std: FloatArray
    covariance: FloatArray
    params: FloatArray
    converged: bool
    residual_rms: float
    n_used: int
    n_nan: int
    n_gated: int
    declared_mass: float
    n_restarts: int = 0
    attitude_bias: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(2))
    attitude_bias_std: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(2))


class PayloadEstimator:
    """Recursive payload estimator (module docstring, (E1)-(E2)).

    Example::

        est = PayloadEstimator(arm)       # arm = tipguard.models.load_arm()
        for obs in stream:
            estimate = est.update(obs)
            obs_for_supervisor = corrected_observation(obs, estimate)
        # or in one call: obs_for_supervisor = est.correct(obs)

    Args:
        arm: The :class:`~tipguard.physics.arm.ArmModel` (kinematics; may be shared).
        config: :class:`PayloadEstimatorConfig` (default values if None).
    """

    def __init__(self, arm: ArmModel, config: PayloadEstimatorConfig | None = None) -> None:
        self.config = config if config is not None else PayloadEstimatorConfig()
        cfg = self.config
        self.regressor = PayloadRegressor(arm)
        self.nq = self.regressor.nq
        if self.nq != 4:
            raise ValidationError("arm nq", self.nq, "4 joints (slew, lift, tilt, extend)")
        damping = cfg.joint_damping if cfg.joint_damping is not None else arm.joint_damping
        if damping is None:
            raise ValidationError("joint_damping", None,
                                  "given in the config or known to the arm (read from its MJCF)")
        self._damping = np.asarray(damping, dtype=float)
        self._weights = 1.0 / np.asarray(cfg.effort_noise, dtype=float) ** 2
        self._q_lo = np.asarray(arm.q_min, dtype=float) + cfg.joint_limit_margin
        self._q_hi = np.asarray(arm.q_max, dtype=float) - cfg.joint_limit_margin
        self._n_theta = 6 if cfg.estimate_attitude_bias else 4
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, declared_mass: float | None = None) -> None:
        """Forget all data; the prior is re-centred on the next observation's declared
        mass (or on ``declared_mass`` [kg] if given)."""
        n = self._n_theta
        self._omega: FloatArray | None = None
        self._cov = np.full((n, n), np.nan)
        self._b = np.zeros(n)
        self._c = np.zeros((n, 6))
        self._prior_info = np.zeros((n, n))
        self._prior_mean = np.zeros(n)
        self._params = np.zeros(n)
        self._n_used = 0
        self._n_nan = 0
        self._n_gated = 0
        #: unweighted Gram matrix Σ λ^(n−k) [Y Y_I −z]ᵀ[Y Y_I −z] (n+7 square): the
        #: residual of ALL past samples at the current θ is xᵀ G x with x = (θ, ι(π), 1)
        self._gram = np.zeros((n + 7, n + 7))
        self._res_w = 0.0
        self._declared = math.nan
        self._time = math.nan
        self._inconsistent = 0
        self._n_restarts = 0
        self._last_accel: FloatArray | None = None
        self._last_accel_time = math.nan
        self._estimate: PayloadEstimate | None = None
        if declared_mass is not None:
            self._init_prior(float(declared_mass))

    def _init_prior(self, declared: float) -> None:
        cfg = self.config
        m0 = min(max(declared, 0.0), cfg.mass_max)
        s_m = cfg.prior_mass_std
        s_h = (m0 + s_m) * cfg.prior_com_std
        info = [1.0 / s_m**2, 1.0 / s_h**2, 1.0 / s_h**2, 1.0 / s_h**2]
        if self._n_theta == 6:
            info += [1.0 / cfg.prior_attitude_bias_std**2] * 2
        self._prior_info = np.diag(info)
        self._prior_mean = np.zeros(self._n_theta)
        self._prior_mean[0] = m0
        self._omega = self._prior_info.copy()
        self._cov = np.linalg.inv(self._omega)
        self._b = self._prior_info @ self._prior_mean
        self._c = np.zeros((self._n_theta, 6))
        self._params = self._prior_mean.copy()

    @property
    def estimate(self) -> PayloadEstimate | None:
        """The last estimate (None before the first observation)."""
        return self._estimate

    def _project(self, params: FloatArray) -> tuple[float, FloatArray]:
        """(m, c) of π projected on the bounds m ∈ [0, m_max], |c_k| ≤ c_max."""
        cfg = self.config
        m_raw = float(params[0])
        mass = min(max(m_raw, 0.0), cfg.mass_max)
        if m_raw < _MIN_MASS_FOR_COM:  # no payload: c = h/m is meaningless, report 0
            return mass, np.zeros(3)
        com = np.clip(params[1:4] / m_raw, -cfg.com_max, cfg.com_max)
        return mass, com

    def _iota(self, params: FloatArray) -> FloatArray:
        """ι of (E2) at the PROJECTED π = θ[:4] (keeps the fixed point bounded at m ≈ 0)."""
        if self.config.payload_inertia == "none":
            return np.zeros(6)
        mass, com = self._project(params[:4])
        return cube_inertia_params(np.concatenate([[mass], mass * com]), self.config.density)

    # ------------------------------------------------------------------ update
    def _note_declared(self, obs: Observation) -> float:
        """Take the declared payload (a re-declaration restarts, a first one sets the
        prior) and the sample time of ``obs``; returns the time [s] (NaN if unreadable)."""
        try:
            declared = float(obs.payload_mass)
            t = float(obs.time)
        except (TypeError, ValueError):
            declared, t = math.nan, math.nan
        if math.isfinite(declared):
            if (self._omega is not None
                    and abs(declared - self._declared) > self.config.redeclare_tolerance):
                self._restart(declared)
            self._declared = declared
            if self._omega is None:
                self._init_prior(declared)
        if math.isfinite(t):
            self._time = t
        return t

    def _usable_rows(self, obs: Observation, t: float) -> NDArray[np.bool_] | None:
        """The joints whose effort rows this sample contributes, or None when the sample
        is skipped: no prior yet, no or non-finite effort (counted as NaN), a jerk or an
        acceleration beyond the gates, or every joint near a limit (counted as gated)."""
        cfg = self.config
        effort = np.asarray(obs.arm_effort, dtype=float).reshape(-1)
        if not (self._omega is not None and effort.shape == (self.nq,) and _is_finite(obs)):
            self._n_nan += 1
            return None
        qdd = np.asarray(obs.arm_qdd, dtype=float)
        accel = np.concatenate([qdd, np.asarray(obs.accel_body, dtype=float).reshape(3),
                                np.asarray(obs.angular_acceleration, dtype=float).reshape(3)])
        last, last_t = self._last_accel, self._last_accel_time
        self._last_accel, self._last_accel_time = accel, t
        if last is not None and math.isfinite(cfg.max_jerk) and t > last_t:
            if np.max(np.abs(accel - last)) > cfg.max_jerk * (t - last_t):
                self._n_gated += 1
                return None
        if (np.max(np.abs(qdd)) > cfg.max_joint_acceleration
                or np.max(np.abs(obs.accel_body)) > cfg.max_chassis_acceleration
                or np.max(np.abs(obs.angular_acceleration)) > cfg.max_chassis_acceleration):
            self._n_gated += 1
            return None
        q = np.asarray(obs.arm_q, dtype=float)
        rows = (q >= self._q_lo) & (q <= self._q_hi)
        if not np.any(rows):
            self._n_gated += 1
            return None
        return rows

    def update(self, obs: Observation) -> PayloadEstimate:
        """Use one observation; returns the current estimate (never raises on bad data:
        a non-finite sample or one without ``arm_effort`` is skipped and counted)."""
        cfg = self.config
        t = self._note_declared(obs)
        rows = self._usable_rows(obs, t)
        if rows is None:
            return self._publish()
        rotation = np.asarray(obs.rotation, dtype=float)
        if self._n_theta == 6:  # linearise (E3) about the current bias estimate δ̂
            delta_hat = np.array([self._params[4], self._params[5], 0.0])
            rotation = rotation @ _exp_so3(delta_hat)
        tau0, y_p = self.regressor.evaluate(obs.arm_q, obs.arm_qd, obs.arm_qdd, rotation,
                                            obs.angular_velocity, obs.linear_velocity,
                                            obs.accel_body, obs.angular_acceleration)
        effort = np.asarray(obs.arm_effort, dtype=float).reshape(-1)
        z = effort - self._damping * np.asarray(obs.arm_qd, dtype=float) - tau0[6:]
        y_arm = y_p[6:]
        y4, y_i = y_arm[rows, :4], y_arm[rows, 4:]
        if self._n_theta == 6:
            g_cols = self._bias_columns(obs, rotation, tau0, y_p)
            z = z + g_cols @ delta_hat[:2]  # z ≈ Y π + G δ with G taken at R_meas exp([δ̂]×)
            y4 = np.concatenate([y4, g_cols[rows]], axis=1)
        zr = z[rows]
        w = self._weights[rows]
        if cfg.change_samples > 0 and self._n_used >= cfg.min_samples:
            innovation = zr - y4 @ self._params - y_i @ self._iota(self._params)
            s_mat = y4 @ self._cov @ y4.T + np.diag(1.0 / w)
            nis = float(innovation @ np.linalg.solve(s_mat, innovation))
            self._inconsistent = self._inconsistent + 1 if nis > cfg.change_threshold else 0
            if self._inconsistent >= cfg.change_samples:
                self._restart(self._declared)
        y4w = y4.T * w
        lam = cfg.forgetting
        assert self._omega is not None
        self._omega = lam * self._omega + (1.0 - lam) * self._prior_info + y4w @ y4
        self._b = lam * self._b + (1.0 - lam) * (self._prior_info @ self._prior_mean) + y4w @ zr
        self._c = lam * self._c + y4w @ y_i
        self._cov = np.linalg.inv(self._omega)
        params = self._params
        for _ in range(3):
            params = self._cov @ (self._b - self._c @ self._iota(params))
        self._params = params
        g_row = np.concatenate([y4, y_i, -zr[:, None]], axis=1)
        self._gram = lam * self._gram + g_row.T @ g_row
        self._res_w = lam * self._res_w + float(zr.size)
        self._n_used += 1
        return self._publish()

    def _bias_columns(self, obs: Observation, rotation: FloatArray, tau0: FloatArray,
                      y_p: FloatArray) -> FloatArray:
        """Regressor columns of the attitude bias δ = (δ_x, δ_y) (E3), arm rows (nq × 2).

        With the true attitude R = R_meas exp([δ]×), gravity in mount axes is
        g ≈ g_meas + [g_meas]× δ; τ is affine in the gravity, which acts as a base
        acceleration −g: ∂τ/∂g = −∂τ/∂a_M, with ∂τ/∂a_M = Δτ_0 + ΔY_4 π̂ from three exact
        differences of the regressor (affine in a_M) at the current estimate π̂, all at the
        linearisation attitude ``rotation`` = R_meas exp([δ̂]×).
        """
        reg = self.regressor
        d_tau = np.empty((self.nq, 3))
        pi_hat = self._params[:4]
        acc = np.asarray(obs.accel_body, dtype=float).reshape(3)
        for k in range(3):
            shifted = acc.copy()
            shifted[k] += 1.0
            tau_k, y_k = reg.evaluate(obs.arm_q, obs.arm_qd, obs.arm_qdd, rotation,
                                      obs.angular_velocity, obs.linear_velocity, shifted,
                                      obs.angular_acceleration)
            d_tau[:, k] = (tau_k[6:] - tau0[6:]) + (y_k[6:, :4] - y_p[6:, :4]) @ pi_hat
        g_meas = -self.regressor.arm.g * rotation[2, :]
        g_skew = np.array([[0.0, -g_meas[2], g_meas[1]], [g_meas[2], 0.0, -g_meas[0]],
                           [-g_meas[1], g_meas[0], 0.0]])
        return -d_tau @ g_skew[:, :2]

    def _restart(self, declared: float) -> None:
        """Forget the data (payload changed); counters are kept."""
        self._init_prior(declared)
        self._gram = np.zeros((self._n_theta + 7, self._n_theta + 7))
        self._res_w = 0.0
        self._n_used = 0
        self._inconsistent = 0
        self._n_restarts += 1

    def _publish(self) -> PayloadEstimate:
        cfg = self.config
        if self._omega is None:
            nan3 = np.full(3, np.nan)
            est = PayloadEstimate(self._time, math.nan, np.zeros(3), math.inf, nan3,
                                  np.full((4, 4), np.nan), np.full(4, np.nan), False,
                                  math.nan, self._n_used, self._n_nan, self._n_gated,
                                  self._declared)
            self._estimate = est
            return est
        theta = self._params
        pi = theta[:4]
        cov_full = 0.5 * (self._cov + self._cov.T)
        cov = cov_full[:4, :4]
        mass, com = self._project(pi)
        m_div = max(abs(float(pi[0])), 1e-6)
        jac = np.zeros((3, 4))
        jac[:, 0] = -pi[1:4] / m_div**2
        jac[:, 1:] = np.eye(3) / m_div
        com_std = np.sqrt(np.maximum(np.diag(jac @ cov @ jac.T), 0.0))
        mass_std = math.sqrt(max(float(cov[0, 0]), 0.0))
        converged = self._n_used >= cfg.min_samples and mass_std <= cfg.converged_mass_std
        if self._n_theta == 6:
            bias = theta[4:6].copy()
            bias_std = np.sqrt(np.maximum(np.diag(cov_full)[4:6], 0.0))
        else:
            bias, bias_std = np.zeros(2), np.zeros(2)
        if self._res_w > 0:
            x = np.concatenate([theta, self._iota(pi), [1.0]])
            rms = math.sqrt(max(float(x @ self._gram @ x), 0.0) / self._res_w)
        else:
            rms = math.nan
        est = PayloadEstimate(self._time, mass, com, mass_std, com_std, cov, pi.copy(),
                              bool(converged), rms, self._n_used, self._n_nan, self._n_gated,
                              self._declared, self._n_restarts, bias, bias_std)
        self._estimate = est
        return est

    def correct(self, obs: Observation, *, attitude: bool = False) -> Observation:
        """``update(obs)`` then :func:`corrected_observation` — the runner-loop wrapper."""
        return corrected_observation(obs, self.update(obs), attitude=attitude)

    __call__ = correct


def _is_finite(obs: Observation) -> bool:
    """All numeric fields finite (one vectorised check, cf. ``Observation.is_finite``)."""
    try:
        parts = np.concatenate([
            np.ravel(obs.rotation), obs.angular_velocity, obs.linear_velocity, obs.accel_body,
            obs.angular_acceleration, obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.arm_effort,
            [obs.payload_mass, obs.time]]).astype(float)
    except (TypeError, ValueError, AttributeError):
        return False
    return bool(np.isfinite(parts).all())


def corrected_observation(obs: Observation, estimate: PayloadEstimate | None, *,
                          attitude: bool = False) -> Observation:
    """``obs`` with ``payload_mass`` replaced by the estimated mass [kg] when the estimate
    has converged; otherwise ``obs`` unchanged (the declared mass is kept).

    With ``attitude=True`` the rotation is also corrected by the estimated IMU bias (E3):
    R = R_meas exp([δ]×), δ = (δ_x, δ_y, 0). Off by default: δ also absorbs errors of the
    arm model (link masses/COMs), which would then leak into the supervisor's attitude.

    Everything else (time, rates, efforts) is untouched, so the supervisor consumes it
    unchanged.
    """
    if estimate is None or not estimate.converged or not math.isfinite(estimate.mass):
        return obs
    changes: dict[str, Any] = {"payload_mass": float(estimate.mass)}
    if attitude:
        delta = np.array([estimate.attitude_bias[0], estimate.attitude_bias[1], 0.0])
        changes["rotation"] = np.asarray(obs.rotation, dtype=float) @ _exp_so3(delta)
    return dataclasses.replace(obs, **changes)


def _exp_so3(v: FloatArray) -> FloatArray:
    """Rodrigues: exp([v]×) [3×3]."""
    angle = float(np.linalg.norm(v))
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if angle < 1e-12:
        return np.eye(3) + k
    return (np.eye(3) + math.sin(angle) / angle * k
            + (1.0 - math.cos(angle)) / angle**2 * (k @ k))


def preset_estimator(arm: Any) -> PayloadEstimator:
    """The ``payload_estimator = true`` preset option: a default-configured
    ``PayloadEstimator`` on the supervisor's arm (pinocchio
    only)."""
    if not isinstance(arm, ArmModel):
        raise ValidationError("payload_estimator", True,
                              "an arm of type tipguard.physics.arm.ArmModel (the joint-effort "
                              f"regressor needs pinocchio), not {type(arm).__name__}")
    return PayloadEstimator(arm)
