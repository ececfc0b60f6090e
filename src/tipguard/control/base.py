"""The controller interface: ``Controller`` ABC, ``ControllerContext`` and shared config.

A controller turns one control cycle — the observation, the nominal command and the
command sent the cycle before — into a supervised command. Every controller sees the
machine through the same two models:

- the analytic wheel loads TOF_i = ^{T_i}f_z (Petrović & Mattila 2022, eqs. 64-111, 112),
  through the casadi Function of ``tipguard.physics.symbolic.build_load_function`` (values and
  Jacobians w.r.t. orientation (φ, θ, ψ), ξ, ξ̇ and the arm wrench ^{B_M}F, eq. 62);
- the arm (``ArmLike``): the wrench the arm exerts on the chassis at B_M, axes of {B_C},
  and its linearisation in (q, q̇, q̈, ξ, ξ̇, orientation).

Frames and units (docs/CONVENTIONS.md): ξ = (v_x [m/s], v_y [m/s], ψ̇ [rad/s]) in {B_C},
ξ̇ its time derivative [m/s², m/s², rad/s²]; loads in [N]; wheel order FL, FR, RR, RL.

The load model itself is ``tipguard.control.load_model`` (re-exported here).
Nothing on this path imports MuJoCo.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Protocol, get_type_hints, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tipguard.control.load_model import N_WHEELS, FloatArray, LoadModel
from tipguard.control.load_model import LoadEvaluation as LoadEvaluation  # re-exported
from tipguard.errors import ValidationError, check_range, check_tuple
from tipguard.observation import Command, Observation

BoolArray = NDArray[np.bool_]


# --------------------------------------------------------------------------- arm protocol
@runtime_checkable
class ArmLike(Protocol):
    """What a controller needs from an arm model (``tipguard.physics.arm.ArmModel`` satisfies it).

    ``linearise`` returns an object with ``wrench`` (6,) and ``d_q, d_qd, d_qdd`` (6, nq),
    ``d_xi, d_xi_dot, d_orientation`` (6, 3): ∂^{B_M}F/∂(·) of the wrench the arm exerts
    on the chassis at B_M, axes of {B_C} [N, N·m]; orientation = (φ, θ, ψ) of eq. 8.
    """

    nq: int
    joint_names: Sequence[str]
    q_min: FloatArray
    q_max: FloatArray
    qd_max: FloatArray
    qdd_max: FloatArray

    def set_payload(self, mass: float) -> None: ...

    def wrench_on_chassis(self, q: Any, qd: Any, qdd: Any, rotation: Any,
                          angular_velocity: Any, linear_velocity: Any, accel_body: Any,
                          angular_acceleration: Any) -> FloatArray: ...

    def linearise(self, q: Any, qd: Any, qdd: Any, rotation: Any, xi: Any,
                  xi_dot: Any) -> Any: ...


# --------------------------------------------------------------------------- orientation
def angles_from_rotation(rotation: Any) -> FloatArray:
    """(φ, θ, ψ) [rad] of ^G R_BC = R_y(θ) R_x(φ) R_z(ψ) (eq. 8).

    The closed-form inversion of eq. 8 (as ``tipguard.physics.orientation.
    slope_angles_from_rotation``, without its orthonormality check, so a slightly
    non-orthonormal IMU attitude never raises inside the control loop):
    r_23 = −sin φ, (r_21, r_22) = cos φ (sin ψ, cos ψ), (r_13, r_33) = cos φ (sin θ, cos θ).
    """
    r = np.asarray(rotation, dtype=float)
    phi = math.asin(max(-1.0, min(1.0, -float(r[1, 2]))))
    psi = math.atan2(float(r[1, 0]), float(r[1, 1]))
    theta = math.atan2(float(r[0, 2]), float(r[2, 2]))
    return np.array([phi, theta, psi])


# --------------------------------------------------------------------------- validation
def per_joint(name: str, values: Any, nq: int) -> FloatArray:
    """A per-arm-joint preset value for an arm of ``nq`` joints: ``nq`` values as they
    are, or a list of equal values (one value, or the same value repeated, as the shipped
    presets write them) for every joint.

    Raises:
        ValidationError: a list of another length whose values differ.
    """
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size == nq:
        return arr
    if arr.size >= 1 and np.all(arr == arr[0]):
        return np.full(nq, float(arr[0]))
    raise ValidationError(name, tuple(arr.tolist()),
                          f"{nq} values (one per arm joint) or equal values for every joint")


@dataclass(frozen=True)
class ControllerConfig:
    """Settings every controller shares (keys of every preset).

    Attributes:
        tof_min: TOF_min,i per wheel FL, FR, RR, RL [N]: the load each wheel must keep.
        tof_opt: TOF_opt,i of eq. 113 [N] (>= tof_min): σ pulls loads below it back up.
        warn_margin: level "warn" when the smallest predicted margin TOF_i − TOF_min,i is
            below this [N].
        v_max: |ξ| limits (v_x [m/s], v_y [m/s], ψ̇ [rad/s]).
        a_max: |ξ̇| limits (v̇_x, v̇_y [m/s²], ψ̈ [rad/s²]) — the drive's hydraulic limits.
        stop_decel: the controlled stop's deceleration when the loads cannot be evaluated
            (NaN/stale data) [m/s², m/s², rad/s²]; with a valid observation it decelerates
            at λ a_max, the largest λ ∈ [0.1, 1] that keeps the predicted loads ≥ TOF_min
            (``tipguard.control.safety``).
        stop_decel_min: the smallest deceleration with which every supervised command
            honours an operator's slow-down or stop, and the controlled stop's floor
            [m/s², m/s², rad/s²], each in (0, a_max]: whenever the nominal ξ_j is slower
            than the command sent last cycle (|ξ_nom,j| < |ξ_prev,j|, or of the other
            sign), |ξ_j| falls by at least this × Δt per cycle towards it, whatever the
            controller asks (``tipguard.control.safety.honour_slowdown``); a controller
            may brake faster where the loads allow. From v_max = 1.5 m/s at 0.5 m/s² a
            machine is at rest within 2.25 m (plus the actuation lag).
        stale_periods: an observation older than this many control periods behind the
            supervisor clock is stale [-].
        payload_estimator: the supervisor built from this preset runs a
            ``tipguard.supervision.estimation.PayloadEstimator`` (joint-effort regressor, RLS) and
            feeds the controller its converged payload estimate instead of the declared
            mass (``Supervisor(..., estimator=)``); a tool pull that loads the arm joints
            shows up as payload. Needs a pinocchio ``ArmModel`` arm.
        load_feedback: the supervisor built from this preset corrects the predicted
            loads by the measured ones (``tipguard.supervision.load_feedback``, eqs. L1-L5: the
            filtered residual of the strut-force loads against the model at the measured
            state); inactive when the observation carries no strut forces.
        load_feedback_tau: τ of the residual filter (eq. L2) [s], 0.01 to 10.
        load_feedback_gain: γ of eq. L3, the share of an under-prediction (a wheel
            carrying more than the model says) that is credited [-], 0 to 1.
        tracking_monitor: the supervisor checks that the machine does what it is told
            (``tipguard.supervision.tracking``: stuck observations, steady-state command tracking);
            a failed check latches the controlled stop. Off for ``passthrough`` (the
            unsupervised reference).
        load_feedback_lead: T_L of eq. L4 [s], 0 to 2: a falling residual is
            extrapolated this far ahead (compensates the filter lag and anticipates a
            load loss the model cannot explain, e.g. a wheel climbing a kerb).
        planned_lift: the supervisor acts on a planned lift (``Observation.
            payload_planned``): until the announced payload is on the tool, the
            controller plans with it there (at the supervisor's ``planned_lift_margin``)
            and the arm's approach is slowed along the operator's path. Off: announced
            payloads are ignored (the baselines; tof_gradient, whose σ gradient then
            holds a downhill drive it would have to brake, lifts and tips in
            overreach_pickup with it).
        measured_floor_ratio: N_f / TOF_min [-], 0 to 10 (N_f = this × the mean
            TOF_min,i: 750 N on the shipped machine): where the observation carries strut
            forces, a wheel measured below N_f, or falling towards it within
            ``measured_lead``, is at risk (``tipguard.supervision.measured_truth``, eq. W2): the
            level is at least "limit" and that wheel is the limiting wheel, whatever the
            model predicts.
        measured_lead: T_L of eq. W2 [s], 0 to 2.
        measured_effect_ratio: ε_u / TOF_min of eq. W3 [1/s], 0 to 100 (ε_u = this × the
            mean TOF_min,i: 1000 N/s at the shipped machine's 1.5 kN): a command
            component lowers a wheel when its learned effect is faster than this share of
            the margin per second.
        release_floor_ratio: r_r of eq. L6 [-], 0 to 1: with the load feedback, the
            loads the model predicts without a measured surplus c_i > 0 (what a wheel
            keeps if an external support or pull vanishes at once) are kept
            ≥ r_r TOF_min,i + c_i (the swing of the release on top).
        release_swing: κ_r of eq. L6 [-], 0 to 2: the suspension's swing below the new
            static load when a force on the tool vanishes at once, as a share of the
            load it carried on that wheel (measured 0.6-1.0 on the shipped machine).
        release_support: with the load feedback, an upward force on the tool (a
            support) is also fitted as a vertical force alone, and taken as possibly
            larger than the struts show by ``release_mass_error`` × the payload's weight
            (eq. L7 of ``tipguard.supervision.external_force``); the release floor (L6)
            keeps the larger share. Off: the fit of eq. X2 alone.
        release_mass_error: e_s of eq. L7 [-], 0 to 1: a support under a payload heavier
            than declared measures as a smaller support under the declared one; the
            share the release floor keeps is that of a support larger by e_s × the
            declared payload's weight (the payload's relative mass uncertainty).
        measured_stop: an at-risk wheel also stops the command components that lower it,
            the direction learned from the measured response (eq. W3). Off for
            ``passthrough`` (it reports, never acts).
        tool_clearance: h_c [m], 0 to 2: the height above the ground plane the tool's
            working point keeps; an arm command that lowers it is scaled (one factor for
            every joint) to approach it (``tipguard.supervision.tool_clearance``, eq. C1). 0: off
            (``passthrough``).
        planned_lift_mass_error: e_p [-], 0 to 1: during a planned lift the controller
            plans with (1 + e_p) × the announced payload, the upper bound of a mass that
            is itself an estimate (a log's mass judged from its size; the campaign
            draws ±30 %). 0: the announced mass as it is.
        margin_share: s [-], 0 to 0.9: margins relative to the machine (eq. S1 of
            :meth:`for_machine`): TOF_min,i = max(F_floor, s W̄), W̄ the static wheel
            load; ``tof_min``, ``tof_opt`` and ``warn_margin`` are then derived. 0: the
            margins are ``tof_min``, ``tof_opt``, ``warn_margin`` in newtons as written.
        margin_floor_n: F_floor of eq. S1 [N], 0 to 1e6: the smallest TOF_min,i a
            relative margin gives (a light machine still keeps this much).
        tof_opt_ratio: TOF_opt,i / TOF_min,i of a relative margin [-], 1 to 100.
        warn_ratio: warn_margin / TOF_min of a relative margin [-], 0 to 100.
        load_feedback_deadband_ratio: δ_n of eq. L5 as a share of TOF_min [-], 0 to 10:
            load dips up to this are sensor noise.
    """

    tof_min: tuple[float, ...] = (1500.0, 1500.0, 1500.0, 1500.0)
    tof_opt: tuple[float, ...] = (3000.0, 3000.0, 3000.0, 3000.0)
    warn_margin: float = 1500.0
    v_max: tuple[float, ...] = (1.5, 0.5, 0.6)
    a_max: tuple[float, ...] = (1.0, 0.5, 0.8)
    stop_decel: tuple[float, ...] = (0.5, 0.3, 0.4)
    stop_decel_min: tuple[float, ...] = (0.5, 0.3, 0.3)
    stale_periods: int = 5
    payload_estimator: bool = False
    load_feedback: bool = False
    load_feedback_tau: float = 0.15
    load_feedback_gain: float = 1.0
    load_feedback_lead: float = 0.0
    load_feedback_hold: float = 0.0
    tracking_monitor: bool = True
    planned_lift: bool = False
    planned_lift_mass_error: float = 0.0
    measured_floor_ratio: float = 0.5
    measured_lead: float = 0.3
    measured_effect_ratio: float = 2.0 / 3.0
    release_floor_ratio: float = 0.5
    release_swing: float = 1.0
    release_support: bool = False
    release_mass_error: float = 0.0
    measured_stop: bool = True
    tool_clearance: float = 0.15
    margin_share: float = 0.0
    margin_floor_n: float = 0.0
    tof_opt_ratio: float = 2.0
    warn_ratio: float = 1.0
    load_feedback_deadband_ratio: float = 0.1

    name: ClassVar[str] = "base"

    @classmethod
    def preset_keys(cls) -> dict[str, Any]:
        """Preset key -> its type: the fields (a config grouped in sections overrides
        this with the sections' keys)."""
        hints = get_type_hints(cls)
        return {f.name: hints[f.name] for f in fields(cls)}

    def preset_values(self) -> dict[str, Any]:
        """Preset key -> value of this config."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __post_init__(self) -> None:
        for key, n in (("tof_min", 4), ("tof_opt", 4), ("v_max", 3), ("a_max", 3),
                       ("stop_decel", 3), ("stop_decel_min", 3)):
            object.__setattr__(self, key, check_tuple(key, getattr(self, key), n))
        check_range("tof_min", self.tof_min, 0.0, 1e6, unit="N")
        check_range("tof_opt", self.tof_opt, 0.0, 1e6, unit="N")
        if any(o < m for o, m in zip(self.tof_opt, self.tof_min, strict=True)):
            raise ValidationError("tof_opt", self.tof_opt, f">= tof_min = {self.tof_min} N")
        check_range("warn_margin", self.warn_margin, 0.0, 1e6, unit="N")
        check_range("v_max", self.v_max, 0.0, 10.0, lo_open=True, unit="m/s, rad/s")
        check_range("a_max", self.a_max, 0.0, 20.0, lo_open=True, unit="m/s², rad/s²")
        check_range("stop_decel", self.stop_decel, 0.0, 20.0, lo_open=True,
                    unit="m/s², rad/s²")
        check_range("stop_decel_min", self.stop_decel_min, 0.0, 20.0, lo_open=True,
                    unit="m/s², rad/s²")
        if any(m > a for m, a in zip(self.stop_decel_min, self.a_max, strict=True)):
            raise ValidationError("stop_decel_min", self.stop_decel_min,
                                  f"each <= a_max = {self.a_max} m/s², rad/s²")
        if not isinstance(self.stale_periods, int) or isinstance(self.stale_periods, bool):
            raise ValidationError("stale_periods", self.stale_periods, "an integer 1..1000")
        check_range("stale_periods", self.stale_periods, 1, 1000)
        for key in ("payload_estimator", "load_feedback", "tracking_monitor", "planned_lift",
                    "measured_stop", "release_support"):
            if not isinstance(getattr(self, key), bool):
                raise ValidationError(key, getattr(self, key), "true or false")
        check_range("load_feedback_tau", self.load_feedback_tau, 0.01, 10.0, unit="s")
        check_range("planned_lift_mass_error", self.planned_lift_mass_error, 0.0, 1.0)
        check_range("load_feedback_gain", self.load_feedback_gain, 0.0, 1.0)
        check_range("load_feedback_lead", self.load_feedback_lead, 0.0, 2.0, unit="s")
        check_range("load_feedback_hold", self.load_feedback_hold, 0.0, 5.0, unit="s")
        check_range("measured_floor_ratio", self.measured_floor_ratio, 0.0, 10.0)
        check_range("measured_lead", self.measured_lead, 0.0, 2.0, unit="s")
        check_range("measured_effect_ratio", self.measured_effect_ratio, 0.0, 100.0,
                    unit="1/s")
        check_range("release_floor_ratio", self.release_floor_ratio, 0.0, 1.0)
        check_range("release_swing", self.release_swing, 0.0, 2.0)
        check_range("release_mass_error", self.release_mass_error, 0.0, 1.0)
        check_range("tool_clearance", self.tool_clearance, 0.0, 2.0, unit="m")
        check_range("margin_share", self.margin_share, 0.0, 0.9)
        check_range("margin_floor_n", self.margin_floor_n, 0.0, 1e6, unit="N")
        check_range("tof_opt_ratio", self.tof_opt_ratio, 1.0, 100.0)
        check_range("warn_ratio", self.warn_ratio, 0.0, 100.0)
        check_range("load_feedback_deadband_ratio", self.load_feedback_deadband_ratio,
                    0.0, 10.0)

    @property
    def relative_margins(self) -> bool:
        """True when the margins are a share of the machine's wheel load (``margin_share``
        > 0) and still to be derived by :meth:`for_machine`."""
        return self.margin_share > 0.0

    def for_machine(self, static_wheel_load: float) -> ControllerConfig:
        """This config with its margins in newtons for a machine of static wheel load W̄.

        With ``margin_share`` s > 0 (eq. S1)::

            TOF_min,i = max(F_floor, s W̄)        (every wheel)
            TOF_opt,i = r_opt TOF_min,i,        warn_margin = r_warn TOF_min

        W̄ = g (m_BC + 4 m_w + m_arm) / 4 [N] is the mean static wheel load on level
        ground without payload (``Machine.static_wheel_load``): one preset then serves a
        0.5 t robot and a 6 t forwarder alike. The result has ``margin_share`` = 0 (its
        margins are final); a config with s = 0 is returned as it is.

        Raises:
            ValidationError: W̄ not finite and > 0.
        """
        if not self.relative_margins:
            return self
        check_range("static_wheel_load", static_wheel_load, 0.0, 1e7, lo_open=True, unit="N")
        tof_min = max(self.margin_floor_n, self.margin_share * float(static_wheel_load))
        return replace(self, tof_min=(tof_min,) * N_WHEELS,
                       tof_opt=(self.tof_opt_ratio * tof_min,) * N_WHEELS,
                       warn_margin=self.warn_ratio * tof_min, margin_share=0.0)


# --------------------------------------------------------------------------- context
def arm_mass_without_payload(arm: Any) -> float:
    """The arm's own mass [kg]: ``total_mass − payload_mass`` of an arm model that has
    them (``tipguard.physics.arm.ArmModel``), 0 for an arm that does not say."""
    total = getattr(arm, "total_mass", None)
    if total is None:
        return 0.0
    return float(total) - float(getattr(arm, "payload_mass", 0.0))


def static_wheel_load(context: ControllerContext) -> float:
    """W̄ of a controller's machine and arm [N] (``Machine.static_wheel_load``)."""
    return float(context.machine.static_wheel_load(arm_mass_without_payload(context.arm)))


def machine_config(config: Any, context: ControllerContext) -> Any:
    """``config`` with relative margins derived for the context's machine
    (``ControllerConfig.for_machine``); a config in newtons as it is."""
    if not config.relative_margins:
        return config
    return config.for_machine(static_wheel_load(context))


@dataclass
class ControllerContext:
    """What a controller is built with: the machine, its arm and the shared load model.

    Attributes:
        machine: ``tipguard.physics.machine.Machine`` (chassis parameters).
        arm: an ``ArmLike`` arm model (payload set by the supervisor each cycle).
        control_dt: control period [s].
        loads: ``LoadModel`` of the machine.
    """

    machine: Any
    arm: ArmLike
    control_dt: float = 0.01
    loads: LoadModel = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        check_range("control_dt", self.control_dt, 0.0, 1.0, lo_open=True, unit="s")
        if self.loads is None:
            self.loads = LoadModel(self.machine)

    @property
    def nq(self) -> int:
        return int(self.arm.nq)


@dataclass(frozen=True)
class CycleMargins:
    """The load margins a controller keeps in one cycle.

    Attributes:
        tof_min: TOF_min,i per wheel [N], (4,): the preset's, or as the supervisor moved
            it (sized margins, measured-load correction, the relief of a planned lift).
        tof_opt: TOF_opt,i per wheel [N], (4,), moved with ``tof_min``.
        start_load_offset: TOF_i(payload on the tool) − TOF_i(payload planned with) at
            the current state [N], (4,): non-zero during a planned lift only. A
            controller that judges whether to start a motion from rest (tof_mpc's start
            inhibit) judges it with the payload that is on the tool: the stop it
            prepares comes before the grip; the plan itself keeps the announced payload.
    """

    tof_min: FloatArray
    tof_opt: FloatArray
    start_load_offset: FloatArray


@dataclass(frozen=True)
class ExternalForce:
    """A force on the tool that the strut loads reveal, as a controller carries it.

    Attributes:
        force: f̂ on the tool point, {B_C} axes [N] (3,) (eq. X2 of
            ``tipguard.supervision.external_force``). A controller that predicts over a
            horizon holds it constant in {B_C} axes and adds its wrench at the mount,
            W(f̂, p(q_k)) (eq. X1), at every node k at that node's tool point.
        held: the wheels whose margin this cycle is the release floor (the loads the
            force would leave if it vanished at once, eq. L6) (4,) bool: over the horizon
            the force's share on them is held at its value at the current posture, so a
            motion that raises that share is not credited against the loads left
            without it (``tipguard.control.mpc.linear_model``). Empty: none.
    """

    force: FloatArray
    held: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))


@dataclass(frozen=True)
class Cycle:
    """One control cycle as a controller sees it.

    Attributes:
        obs: the (validated, finite, fresh) observation.
        nominal: the nominal command (finite).
        previous: the command sent the cycle before — the actuators' reference; the
            first cycle after a reset uses the measured velocities.
        orientation: (φ, θ, ψ) of eq. 8 from ``obs.rotation`` [rad].
        margins: the margins of this cycle; None: the controller's own
            (``Controller.margins``).
        external: the estimated force on the tool, for a controller that carries it
            (``Controller.carries_external_force``); None: no force estimated (or a
            controller that does not carry it: its margins then hold the force's share
            of the measured-load correction).
    """

    obs: Observation
    nominal: Command
    previous: Command
    orientation: FloatArray
    margins: CycleMargins | None = None
    external: ExternalForce | None = None


@dataclass(frozen=True)
class ControlOutput:
    """A controller's answer for one cycle (never raises in the loop for solver trouble).

    Attributes:
        command: the command to send (ignored when ``fault`` is set).
        limited: True when the command was changed to protect the loads.
        fault: reason when the controller could not produce a trustworthy command.
        plan_min_loads: predicted smallest wheel load per horizon node [N], if any.
        info: diagnostics for the supervisor's ``Decision`` (solver status,
            iterations, ...).
        plan: the controller's typed result, if it has one (tof_mpc: its ``Plan``).
    """

    command: Command
    limited: bool = False
    fault: str | None = None
    plan_min_loads: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)
    plan: Any = None


class Controller(ABC):
    """A supervising controller: (observation, nominal) → command, one cycle at a time.

    Subclasses set ``name`` and ``config_class`` (a frozen dataclass deriving from
    ``ControllerConfig``: its fields are the preset keys) and implement ``compute``.
    """

    name: ClassVar[str] = "controller"
    config_class: ClassVar[type[ControllerConfig]] = ControllerConfig
    #: the controller predicts its loads with ``Cycle.external``'s force on the tool
    #: (its margins are then shifted by the part of the measured-load correction that
    #: force does not explain, ``tipguard.supervision.external_force``)
    carries_external_force: ClassVar[bool] = False

    def __init__(self, config: ControllerConfig, context: ControllerContext) -> None:
        if not isinstance(config, self.config_class):
            raise ValidationError("config", type(config).__name__,
                                  self.config_class.__name__)
        config = machine_config(config, context)
        self.config = config
        self.context = context
        self.tof_min = np.asarray(config.tof_min, dtype=float)
        self.tof_opt = np.asarray(config.tof_opt, dtype=float)
        self.v_max = np.asarray(config.v_max, dtype=float)
        self.a_max = np.asarray(config.a_max, dtype=float)

    def margins(self, cycle: Cycle) -> CycleMargins:
        """The margins of ``cycle``: those it carries, else the controller's own
        ``tof_min`` / ``tof_opt`` (no start-load offset)."""
        if cycle.margins is not None:
            return cycle.margins
        return CycleMargins(self.tof_min, self.tof_opt, np.zeros(N_WHEELS))

    def reset(self) -> None:  # noqa: B027 - optional hook, default: stateless
        """Forget internal state (warm starts, filters)."""

    @abstractmethod
    def compute(self, cycle: Cycle) -> ControlOutput:
        """The supervised command for this cycle."""

    # helpers shared by the controllers ------------------------------------------------
    def clip_command(self, twist: Any, arm_qd: Any) -> Command:
        """Clip to |ξ| <= v_max and |q̇| <= qd_max."""
        qd_max = np.asarray(self.context.arm.qd_max, dtype=float)
        # np.minimum(np.maximum(·)) is np.clip's definition, without its dispatch cost
        return Command(np.minimum(np.maximum(np.asarray(twist, dtype=float), -self.v_max),
                                  self.v_max),
                       np.minimum(np.maximum(np.asarray(arm_qd, dtype=float), -qd_max),
                                  qd_max))

    def wrench_linearisation(self, obs: Observation, qd: Any, qdd: Any, xi: Any,
                             xi_dot: Any) -> Any:
        """The arm's wrench on the chassis and its derivatives at the measured posture."""
        return self.context.arm.linearise(np.asarray(obs.arm_q, dtype=float),
                                          np.asarray(qd, dtype=float),
                                          np.asarray(qdd, dtype=float),
                                          np.asarray(obs.rotation, dtype=float),
                                          np.asarray(xi, dtype=float),
                                          np.asarray(xi_dot, dtype=float))
