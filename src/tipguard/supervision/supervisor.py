"""The embeddable supervisor: ``Supervisor.step(observation, nominal) -> Decision``.

Each control cycle (default 100 Hz) the supervisor

1. checks the observation: a NaN anywhere, a time that does not advance, or a time more
   than ``stale_periods`` control periods behind the supervisor's clock is a fault;
2. asks its controller (``tipguard.control``) for a command that keeps every wheel's
   predicted normal load TOF_i = ^{T_i}f_z (Petrović & Mattila 2022, eq. 112) above
   TOF_min,i, changing the nominal as little as it can;
3. on a fault — bad data, a failed or timed-out QP, a controller error, a non-finite
   command — switches to the controlled stop of ``tipguard.control.safety`` (arm held,
   chassis decelerated as fast as the loads allow), latched until ``reset()``;
4. reports the predicted loads and margins, the limiting wheel and the ζ terms
   (eqs. 68-111) that pull it down most, a level and what was changed.

Frames/units: twist ξ = (v_x [m/s], v_y [m/s], ψ̇ [rad/s]) in {B_C}; arm velocities in
the arm joint order [rad/s, m/s]; loads [N]. This module never imports MuJoCo.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.control.base import (
    Controller,
    ControllerConfig,
    ControllerContext,
    ControlOutput,
    Cycle,
    CycleMargins,
    ExternalForce,
    angles_from_rotation,
    static_wheel_load,
)
from tipguard.control.load_model import LoadEvaluation, LoadModel
from tipguard.control.presets import build_controller
from tipguard.control.safety import FaultLatch, honour_slowdown, stop_step
from tipguard.errors import ValidationError, check_range
from tipguard.observation import Command, Observation
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES
from tipguard.supervision.decision import (
    TWIST_NAMES,
    Decision,
    Level,
    command_changes,
    dominant_terms,
)
from tipguard.supervision.estimation import corrected_observation, preset_estimator
from tipguard.supervision.external_force import (
    force_response,
    release_floor,
    support_share,
    tool_force_estimate,
)
from tipguard.supervision.load_feedback import LoadFeedback, LoadFeedbackConfig
from tipguard.supervision.measured_truth import (
    MeasuredTruth,
    MeasuredTruthConfig,
    WheelRisk,
    posture_jacobian,
    stop_lowering,
)
from tipguard.supervision.planned_lift import along_the_path
from tipguard.supervision.plausibility import (
    PlausibilityLimits,
    all_finite,
    fast_path_bounds,
    observation_fault,
)
from tipguard.supervision.slide_stop import SlideStop
from tipguard.supervision.tool_clearance import ToolClearanceConfig, clearance_scale
from tipguard.supervision.tracking import TrackingLimits, TrackingMonitor
from tipguard.supervision.uncertainty import sized_margins

FloatArray = NDArray[np.float64]



class Supervisor:
    """Tip-over supervisor for one machine, one arm model and one controller.

    Args:
        machine: ``tipguard.physics.machine.Machine``.
        arm: an arm model (``tipguard.physics.arm.ArmModel`` or any ``ArmLike``).
        controller_or_preset: a ``Controller`` instance, a controller config dataclass,
            a controller name ("tof_mpc", ...) or a preset path.
        control_dt: control period [s] (default 0.01 = 100 Hz).
        estimator: optional ``tipguard.supervision.estimation.PayloadEstimator``: each cycle the
            observation's payload (and with ``correct_attitude`` its attitude) is replaced
            by the converged estimate before the controller sees it.
        uncertainty: optional ``tipguard.supervision.uncertainty.UncertaintyBounds``: each cycle
            TOF_min,i is sized by ``sized_margins`` (bounds tightened by a converged
            estimate) and TOF_opt,i shifted by the same amount; the controlled stop keeps
            the preset TOF_min. A planned lift is planned with the bounds' heavier
            payload (``planned_lift_mass``).
        correct_attitude: see ``estimator``.
        load_feedback: measured-load feedback (``tipguard.supervision.load_feedback``): ``True`` (or
            ``None`` with the preset key ``load_feedback = true``) for the default
            ``LoadFeedbackConfig``, a ``LoadFeedbackConfig``, a ``LoadFeedback``, or
            ``False``. Each cycle the controller's TOF_min,i and TOF_opt,i are shifted by
            −c_i (eq. L3), i.e. it keeps TOF_i + c_i ≥ TOF_min,i, and the decision's
            predicted loads include c_i.
        plausibility: ``PlausibilityLimits`` (default ranges); a finite observation value
            outside them is a fault (a sensor failure), not a state to act on.
        tracking: ``tipguard.supervision.tracking.TrackingLimits`` for the stuck-observation and
            command-tracking checks, ``False`` to disable them, or ``None`` (default:
            the preset key ``tracking_monitor`` decides, default limits).
        planned_lift_margin: during a planned lift (``Observation.payload_planned``
            above the payload on the tool, with the preset key ``planned_lift``) the
            controller plans with the announced payload on the tool and keeps TOF_i ≥
            TOF_min,i − (1 − this) TOF_min,i^preset (TOF_opt moved alike) [-], 0..1: the
            grip it prepares is a future state, not the motion of now. Default 0.75
            (measured: the nominal overreach_pickup completes 81 %; with the full
            margin its approach was held to 50 %, and a reach held at its start
            posture grips the log there).
        drive_limit: the drives' |v_x|, |v_y|, |ψ̇| limits [m/s, m/s, rad/s] (a stop following
            a slide beyond them draws the load in, ``tipguard.supervision.slide_stop``).
    """

    def __init__(self, machine: Any, arm: Any, controller_or_preset: Any = "tof_mpc", *,
                 control_dt: float = 0.01, estimator: Any = None, uncertainty: Any = None,
                 correct_attitude: bool = False, load_feedback: Any = None,
                 plausibility: PlausibilityLimits | None = None,
                 tracking: Any = None, planned_lift_margin: float = 0.75,
                 drive_limit: Any = None) -> None:
        if isinstance(controller_or_preset, Controller):
            self.controller = controller_or_preset
            self.context = controller_or_preset.context
            if abs(self.context.control_dt - control_dt) > 1e-12:
                raise ValidationError("control_dt", control_dt,
                                      f"the controller's {self.context.control_dt} s")
        else:
            self.context = ControllerContext(machine, arm, control_dt, LoadModel(machine))
            self.controller = build_controller(controller_or_preset, self.context)
        self.machine = self.context.machine
        self.arm = self.context.arm
        self.control_dt = float(control_dt)
        self.config: ControllerConfig = self.controller.config
        self.tof_min = np.asarray(self.config.tof_min, dtype=float)
        self.tof_min0 = self.tof_min.copy()
        self.tof_opt0 = np.asarray(self.config.tof_opt, dtype=float)
        check_range("planned_lift_margin", planned_lift_margin, 0.0, 1.0)
        self.planned_lift_margin = float(planned_lift_margin)
        self._own_estimator = estimator is None and bool(self.config.payload_estimator)
        self.estimator = preset_estimator(self.arm) if self._own_estimator else estimator
        self.uncertainty = uncertainty
        #: the bounds a planned lift's mass is planned with (``planned_lift_mass``)
        self.lift_uncertainty = uncertainty
        self.load_feedback = self._build_load_feedback(load_feedback)
        margin = float(np.mean(self.config.tof_min))
        self.measured_truth = MeasuredTruth(3 + self.context.nq, MeasuredTruthConfig(
            floor=self.config.measured_floor_ratio * margin, lead_time=self.config.measured_lead,
            min_effect=self.config.measured_effect_ratio * margin),
            self.control_dt)
        self._d_wrench: FloatArray | None = None  # ∂TOF/∂^{B_M}F, constant (eqs. 59-61)
        #: a tool force within the noise deadband of every wheel, or above the machine's
        #: weight, is not carried (``tool_force_estimate``) [N]
        self._force_limits = (self.config.load_feedback_deadband_ratio * float(np.mean(
            self.tof_min0)), 4.0 * static_wheel_load(self.context))
        self._clearance = ToolClearanceConfig(clearance=self.config.tool_clearance)
        self._load_sensor = LoadFeedback(self.machine, self.arm, self.context.loads,
                                         control_dt=self.control_dt)
        self.correct_attitude = bool(correct_attitude)
        self.plausibility = plausibility if plausibility is not None else PlausibilityLimits()
        self.tracking = self._build_tracking(tracking)
        self.slide_stop = SlideStop(self.arm, self.machine, self._clearance, control_dt,
                                    drive_limit)
        self.latch = FaultLatch()
        self._term_names = TERM_NAMES
        self._joint_names = tuple(getattr(self.arm, "joint_names", ()))
        self._change_names = TWIST_NAMES + (self._joint_names or tuple(
            f"arm_{j}" for j in range(self.context.nq)))
        self._a_max = tuple(float(x) for x in self.config.a_max)
        self._decel_min = np.asarray(self.config.stop_decel_min, dtype=float)
        self._plaus_bounds = fast_path_bounds(self.plausibility, self.arm, self.context.nq)
        self._reset_state()

    # ---------------------------------------------------------------- construction
    def _build_tracking(self, spec: Any) -> Any:
        spec = bool(self.config.tracking_monitor) if spec is None else spec
        if spec is False:
            return None
        spec = TrackingLimits() if spec is True else spec
        if not isinstance(spec, TrackingLimits):
            raise ValidationError("tracking", spec, "None, a bool or a TrackingLimits")
        return TrackingMonitor(spec, self.control_dt, getattr(self.arm, "q_min", None),
                               getattr(self.arm, "q_max", None))

    def _build_load_feedback(self, spec: Any) -> Any:
        spec = bool(self.config.load_feedback) if spec is None else spec
        if spec is False:
            return None
        if spec is True:
            cfg = self.config
            spec = LoadFeedbackConfig(
                time_constant=float(cfg.load_feedback_tau),
                positive_gain=float(cfg.load_feedback_gain),
                lead_time=float(cfg.load_feedback_lead),
                oscillation_hold=float(cfg.load_feedback_hold),
                oscillation_deadband=cfg.load_feedback_deadband_ratio
                * float(np.mean(cfg.tof_min)))
        if isinstance(spec, LoadFeedbackConfig):
            return LoadFeedback(self.machine, self.arm, self.context.loads, spec,
                                self.control_dt)
        if isinstance(spec, LoadFeedback):
            return spec
        raise ValidationError("load_feedback", spec,
                              "None, a bool, a LoadFeedbackConfig or a LoadFeedback")

    @classmethod
    def from_preset(cls, name_or_path: str | Path, machine: Any, arm: Any, *,
                    control_dt: float = 0.01, drive_limit: Any = None) -> Supervisor:
        """Build from a preset (a name of ``controllers/`` or a path) for a machine and arm.

        The machine and the arm are data; ``tipguard.models.load_machine()`` reads both
        from a robot MJCF (the shipped one by default)::

            supervisor = Supervisor.from_preset("tof_mpc", *tipguard.models.load_machine())
        """
        return cls(machine, arm, str(name_or_path) if isinstance(name_or_path, Path)
                   else name_or_path, control_dt=control_dt, drive_limit=drive_limit)

    def _reset_state(self) -> None:
        self._previous: Command | None = None
        self._last_time: float | None = None
        self._clock: float | None = None
        self._payload: float | None = None
        self._offset: FloatArray | None = None
        self._residual: Any = None  # this cycle's LoadResidual of the load feedback
        self._fed = 0.0  # how long the load feedback has run without a gap [s]
        self._risk: WheelRisk | None = None  # this cycle's measured wheel risk
        self._external: ExternalForce | None = None  # a tool force the controller carries
        #: the last estimate of the force on the tool f̂ (eq. X2) [N], {B_C} axes
        self._tool_force = np.zeros(3)
        self._carried_share = np.zeros(4)  # ê of a carried force, else 0 [N]
        self._margins = self._cycle_margins()  # this cycle's, before a planned lift's relief
        self.last_margins: CycleMargins = self._margins  #: as handed to the controller last

    def reset(self) -> None:
        """Clear the fault latch and restart from the measured state next cycle."""
        self.latch.reset()
        self.controller.reset()
        if self._own_estimator:
            self.estimator.reset()
        if self.load_feedback is not None:
            self.load_feedback.reset()
        if self.tracking is not None:
            self.tracking.reset()
        self.measured_truth.reset()
        self.slide_stop.reset()
        self._reset_state()

    @property
    def faulted(self) -> bool:
        """True while the fault latch holds."""
        return self.latch.latched

    # ---------------------------------------------------------------- the cycle
    def _check_observation(self, obs: Any) -> str | None:
        """None when ``obs`` is well-formed, finite, plausible and fresh, else the reason
        (:func:`tipguard.supervision.plausibility.observation_fault`)."""
        return observation_fault(obs, self.plausibility, self.arm, self._plaus_bounds,
                                 self.context.nq, self._last_time, self._clock,
                                 self.config.stale_periods * self.control_dt)

    def step(self, obs: Observation, nominal: Command, *,
             tof_min: FloatArray | None = None) -> Decision:
        """One control cycle: the supervised command for ``nominal`` given ``obs``.

        ``tof_min``: this cycle's TOF_min,i [N] (4,) as sized by the caller (a
        ``RobustSupervisor``); None: the preset's, or the supervisor's own sizing. The
        controller is handed the cycle's margins as data (``Cycle.margins``), never
        written into."""
        fresh, nominal_ok = self._admit(obs, nominal)
        if tof_min is not None:
            self.tof_min = np.asarray(tof_min, dtype=float)
        if self.latch.latched:
            return self._stop(obs if fresh else None, nominal if nominal_ok else None)
        assert self._clock is not None
        try:
            if self.estimator is not None or self.uncertainty is not None:
                obs = self._estimate_and_size(obs)
            if self._payload is None or obs.payload_mass != self._payload:
                self.arm.set_payload(float(obs.payload_mass))
                self._payload = float(obs.payload_mass)
        except Exception as exc:  # never raise in the loop: a bad value is a fault
            self.latch.trip(f"observation rejected: {type(exc).__name__}: {exc}")
            return self._stop(None, nominal)
        if self._previous is None:
            self._previous = self.controller.clip_command(obs.twist, obs.arm_qd)
        orientation = angles_from_rotation(obs.rotation)
        orientation_list = orientation.tolist()  # taken before the controller runs
        self._residual = self._risk = self._external = None
        self._carried_share, self._margins = np.zeros(4), self._cycle_margins()
        try:
            if self.load_feedback is not None:
                self._apply_load_feedback(obs, orientation_list)
            self._risk = self._measure_truth(obs, orientation_list)
        except Exception as exc:  # never raise in the loop
            self.latch.trip(f"load feedback failed: {type(exc).__name__}: {exc}")
            return self._stop(None, nominal)
        planned = float(obs.payload_planned) if self.config.planned_lift else 0.0
        lifting = planned > self._payload
        if lifting:
            try:
                margins = self._lift_margins(obs, planned, orientation_list)
            except Exception as exc:  # never raise in the loop
                self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
                return self._stop(None, nominal)
        else:
            margins = self._margins
        self.last_margins = margins
        cycle = Cycle(obs, nominal, self._previous, orientation, margins, self._external)
        t0 = time.perf_counter()
        out = self._compute(cycle, lifting)
        solve_ms = (time.perf_counter() - t0) * 1e3
        cmd = out.command
        if out.fault is None and not (all_finite(cmd.twist) and all_finite(cmd.arm_qd)
                                      and cmd.arm_qd.shape == (self.context.nq,)):
            out = ControlOutput(cmd, fault="controller returned a non-finite command")
        if out.fault is not None:
            self.latch.trip(out.fault)
            return self._stop(obs, nominal, solve_ms, out.info)
        try:
            cmd, predicted, limited = self._after_the_controller(
                obs, nominal, out, lifting, orientation, orientation_list)
        except _PredictionFailed as failed:  # never raise in the loop
            exc = failed.error
            self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
            return self._stop(obs, nominal, solve_ms, out.info)
        self._previous = cmd
        return self._decision(cmd, predicted, "limit" if limited else None, nominal,
                              solve_ms, None, out.plan_min_loads, dict(out.info))

    def _admit(self, obs: Any, nominal: Any) -> tuple[bool, bool]:
        """Check the observation (advancing the supervisor's clock), the nominal command
        and the tracking monitor; a failure latches the stop. Returns (the observation is
        usable, the nominal is well formed)."""
        fresh = False
        reason = self._check_observation(obs)
        if reason is None:
            fresh = True
            t = float(obs.time)
            self._clock = t if self._clock is None else max(self._clock + self.control_dt, t)
            self._last_time = t
        elif self._clock is not None:
            self._clock += self.control_dt
        nominal_ok = (isinstance(nominal, Command)
                      and nominal.twist.shape == (3,)
                      and nominal.arm_qd.shape == (self.context.nq,)
                      and all_finite(nominal.twist) and all_finite(nominal.arm_qd))
        if reason is None and not nominal_ok:
            reason = "nominal command malformed or not finite"
        if reason is None and self.tracking is not None and not self.latch.latched:
            reason = self.tracking.update(obs, self._previous)
        if reason is not None:
            self.latch.trip(reason)
        return fresh, nominal_ok

    def _lift_margins(self, obs: Observation, planned: float, orientation: list[float]
                      ) -> CycleMargins:
        """The margins of a cycle during a planned lift; leaves the arm carrying the
        planned payload's upper bound (``_compute`` puts the payload back).

        The controller plans with the announced payload on the tool
        (``Observation.payload_planned``); the load feedback and the Decision's predicted
        loads keep the payload that is on it. The lift lasts while the announced mass
        exceeds that payload; it is planned with the announced mass's upper bound
        (``planned_lift_mass``; a log announced and on the tool is no longer lifted).
        Whether to start a chassis motion from rest is judged with the payload on the
        tool (``CycleMargins.start_load_offset``): the stop a start must allow comes
        before the grip. Raises (payload restored) when the loads cannot be predicted.
        """
        try:
            now = self._predict_tof_terms(obs, self._previous, self._previous,
                                          orientation)[0]
            self.arm.set_payload(self.planned_lift_mass(planned))
            then = self._predict_tof_terms(obs, self._previous, self._previous,
                                           orientation)[0]
        except Exception:
            self.arm.set_payload(self._payload)
            raise
        relief = (1.0 - self.planned_lift_margin) * self.tof_min0
        return CycleMargins(self._margins.tof_min - relief, self._margins.tof_opt - relief,
                            np.asarray(now, dtype=float) - then)

    def _compute(self, cycle: Cycle, lifting: bool) -> ControlOutput:
        """The controller's output for this cycle (a crash becomes a fault); after a
        planned lift's cycle the arm carries the payload on the tool again."""
        try:
            return self.controller.compute(cycle)
        except Exception as exc:  # a controller crash must end in the controlled stop
            return ControlOutput(Command.stop(self.context.nq),
                                 fault=f"controller error: {type(exc).__name__}: {exc}")
        finally:
            if lifting:
                self.arm.set_payload(self._payload)

    def _after_the_controller(self, obs: Observation, nominal: Command, out: ControlOutput,
                              lifting: bool, orientation: Any, orientation_list: list[float]
                              ) -> tuple[Command, Any, bool]:
        """The command sent, its predicted (TOF, terms) and whether it is limited: during
        a planned lift along the path and stopped before the lift where needed; every
        slow-down or stop of the operator honoured at >= ``stop_decel_min``; the arm
        slowed to keep the tool clear of the ground; lowering stopped where the measured
        loads are at risk. A failed load prediction raises ``_PredictionFailed``."""
        cmd, limited = out.command, out.limited
        stop_loads = None  # the candidate's loads of _stop_before_the_lift, if it is sent
        if lifting:
            assert self._previous is not None  # set before the controller runs
            cmd = along_the_path(cmd, nominal, self._previous,
                                 np.asarray(self.arm.qdd_max, dtype=float), self.control_dt)
            cmd, stop_loads = _predicting(self._stop_before_the_lift, cmd, nominal, obs,
                                          orientation_list)
        honoured = honour_slowdown(cmd, nominal, self._previous, self._decel_min,
                                   self.control_dt)
        if honoured is not cmd:
            cmd, stop_loads = honoured, None
        if self.config.tool_clearance > 0.0:
            lam = clearance_scale(self.arm, obs.arm_q, cmd.arm_qd, self.machine.z_c,
                                  self._clearance)
            if lam < 1.0:
                cmd, stop_loads, limited = Command(cmd.twist, lam * cmd.arm_qd), None, True
        if self._risk is not None and self._risk.any and self.config.measured_stop:
            held = _predicting(self._stop_lowering, cmd, obs, orientation)
            if held is not cmd:
                cmd, stop_loads, limited = held, None, True
        if stop_loads is not None:
            return cmd, stop_loads, limited
        return cmd, _predicting(self._predict_tof_terms, obs, cmd, self._previous,
                                orientation_list), limited

    # ---------------------------------------------------------------- helpers
    def planned_lift_mass(self, announced: float) -> float:
        """The mass a planned lift of ``announced`` kg is planned with [kg]: the upper
        bound of its mass uncertainty,

            m_plan = (1 + max(e_p, e_m)) m_announced + e_m,abs,

        e_p the preset key ``planned_lift_mass_error`` and (e_m, e_m,abs) the payload
        mass bounds of the uncertainty the margins are sized for (``lift_uncertainty``:
        ``uncertainty``, or a ``RobustSupervisor``'s; 0 without): a supervisor told
        that payloads are known to ±30 % plans the lift it prepares for the heavier log
        too."""
        e_m, e_abs = 0.0, 0.0
        bounds = self.lift_uncertainty
        if bounds is not None:
            e_m, e_abs = float(bounds.payload_mass_rel), float(bounds.payload_mass_abs)
        return (1.0 + max(self.config.planned_lift_mass_error, e_m)) * announced + e_abs

    def _stop_before_the_lift(self, cmd: Command, nominal: Command, obs: Observation,
                              orientation: list[float]
                              ) -> tuple[Command, tuple[FloatArray, FloatArray] | None]:
        """During a planned lift, a chassis motion the operator slows is slowed at the
        nominal's rate (one control period of it, within a_max) wherever the loads with
        the payload that is on the tool NOW stay ≥ TOF_min,i for that command.

        The controller plans with the announced payload already on the tool, so it
        limits every brake that would unload a wheel with the log held (a forwarder nose
        downhill: braking unloads the rear); but the log is gripped after the stop, and a
        machine still rolling when it is gripped takes both at once (an overreach_pickup
        draw of the campaign lifted its rear wheel gripping at 0.5 m/s). The
        candidate is taken per component only where it is slower than the controller's
        command, never across 0, and only as a whole if its predicted loads (one step,
        ``predict_loads``, the actual payload) keep every TOF_min,i; else the
        controller's command stands. Returns the command and, when it is the candidate,
        its (TOF, ζ) for the Decision (else None)."""
        assert self._previous is not None  # set before the controller runs
        prev = np.asarray(self._previous.twist, dtype=float)
        nom = np.asarray(nominal.twist, dtype=float)
        own = np.asarray(cmd.twist, dtype=float)
        step = np.asarray(self.controller.a_max, dtype=float) * self.control_dt
        braked = prev + np.clip(nom - prev, -step, step)
        braked = np.where(prev > 0.0, np.clip(braked, 0.0, prev), np.clip(braked, prev, 0.0))
        slows = (np.abs(nom) < np.abs(prev) - 1e-3) & (np.abs(braked) < np.abs(own) - 1e-9)
        if not slows.any():
            return cmd, None
        candidate = Command(np.where(slows, braked, own), cmd.arm_qd)
        loads = self._predict_tof_terms(obs, candidate, self._previous, orientation)
        if np.all(np.asarray(loads[0]) + self._carried_share >= self._margins.tof_min):
            return candidate, loads
        return cmd, None

    def _estimate_and_size(self, obs: Observation) -> Observation:
        """Payload estimate and uncertainty-sized margins for this cycle (docs/PHYSICS.md)."""
        estimate = None
        if self.estimator is not None:
            estimate = self.estimator.update(obs)
            obs = corrected_observation(obs, estimate, attitude=self.correct_attitude)
        if self.uncertainty is not None:
            bounds, com = self.uncertainty, np.zeros(3)
            if estimate is not None and getattr(estimate, "converged", False):
                bounds, com = bounds.with_estimate(estimate), estimate.com_offset
            tof_min = np.asarray(sized_margins(self.tof_min0, self.machine, self.arm, bounds,
                                               obs, payload_com=com,
                                               control_dt=self.control_dt), dtype=float)
            self.tof_min = tof_min
        return obs

    def _cycle_margins(self, shift: FloatArray | float = 0.0) -> CycleMargins:
        """The controller's margins of this cycle: TOF_min,i = the supervisor's (preset or
        sized) + ``shift``, and TOF_opt,i moved by the same amount from the preset's, so
        TOF_opt ≥ TOF_min stays true [N]; no start-load offset."""
        return CycleMargins(self.tof_min + shift,
                            self.tof_opt0 + (self.tof_min - self.tof_min0) + shift,
                            np.zeros(4))

    def _apply_load_feedback(self, obs: Observation, orientation: list[float]) -> None:
        """Shift the controller's margins by the measured-load correction c (eq. L3),
        TOF_min,i − c_i and TOF_opt,i − c_i (on top of any sized margins), never below
        the release floor of ``tipguard.supervision.external_force`` (eq. L6: the loads
        without the force on the tool, should it vanish at once). ``_offset`` (the
        decision's reported loads) keeps c itself. A controller that carries the force
        on the tool (``Controller.carries_external_force``: tof_mpc) is handed f̂ as
        ``Cycle.external`` and predicts its share G(p_k) f̂ at every node itself; its
        margins are shifted by ê less (by the part c − ê no tool force explains); it holds
        the share at the current posture where the floor binds (``ExternalForce.held``)."""
        res = self.load_feedback.update(obs, orientation)
        self._residual = res
        if res is None:  # no strut forces in this observation: the model alone
            self._offset, self._fed = None, 0.0
            return
        self._fed += self.control_dt  # a force is carried once the filter (L2) has settled
        c = res.correction
        share, support = np.zeros(4), None
        carried = False
        if hasattr(self.arm, "tool_position"):  # an arm model with a tool point
            if self._d_wrench is None:
                self._d_wrench = np.asarray(self.context.loads.evaluate_tof(
                    np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(6))[4], dtype=float)
            response = force_response(self._d_wrench, self.arm.tool_position(obs.arm_q),
                                      self.arm.mount_in_chassis)
            self._tool_force, share, carried = tool_force_estimate(
                res, response, self.controller.carries_external_force
                and self._fed >= self.load_feedback.config.time_constant, *self._force_limits)
            if self.config.release_support:  # eq. L7; the up vertical in {B_C}: row 3 of R
                support = support_share(res.filtered, response, np.asarray(obs.rotation)[2],
                                        float(obs.payload_mass), self.config.release_mass_error,
                                        self._force_limits[0], self.machine.g)
        shift, binds = release_floor(c, share, self.tof_min, self.config.release_floor_ratio,
                                     self.config.release_swing, support)
        if carried:  # the controller predicts ê itself (at every node, at its posture)
            self._external = ExternalForce(self._tool_force.copy(), binds)
            self._carried_share = share
            shift = shift + share
        self._margins = self._cycle_margins(shift)
        self._offset = c

    def _measure_truth(self, obs: Observation, orientation: list[float]
                       ) -> WheelRisk | None:
        """This cycle's wheel risk from the strut-measured loads (``tipguard.
        measured_truth``, eqs. W1-W3), or None without strut sensors."""
        if self._residual is not None:
            measured, model = self._residual.measured, self._residual.model
        else:
            measured = self._load_sensor.measured_loads(obs)
            if measured is None:
                return None
            model = self._load_sensor.model_loads(obs, orientation)
        x = self.measured_truth.coordinates(obs.twist, orientation[2], obs.arm_q)
        return self.measured_truth.update(measured, model, x)

    def _stop_lowering(self, cmd: Command, obs: Observation,
                       orientation: FloatArray) -> Command:
        """``stop_lowering`` (eq. W3) of the controller's command."""
        assert self._risk is not None and self._previous is not None
        jac = posture_jacobian(self.arm, self.context.loads, obs, orientation)
        return stop_lowering(self.measured_truth, jac, cmd, self._previous, self._risk,
                             np.asarray(self.arm.qdd_max, dtype=float), self.control_dt)

    def _motion(self, obs: Observation, command: Command,
                previous: Command) -> tuple[list[float], list[float], list[float]]:
        """(ξ, ξ̇, ^BM F) for ``command`` (see ``predict_loads``), as lists of floats."""
        dt = self.control_dt
        xi = command.twist.tolist()
        xi_prev = previous.twist.tolist()
        xi_dot = [min(max((x - p) / dt, -a), a) for x, p, a in zip(xi, xi_prev, self._a_max,
                                                                  strict=True)]
        qdd_max = np.asarray(self.arm.qdd_max, dtype=float)
        # np.minimum(np.maximum(·)) is np.clip's definition, without its dispatch cost
        qdd = np.minimum(np.maximum((command.arm_qd - previous.arm_qd) / dt, -qdd_max),
                         qdd_max)
        w = np.array(obs.angular_velocity, dtype=float)
        v = np.array(obs.linear_velocity, dtype=float)
        a = np.array(obs.accel_body, dtype=float)
        al = np.array(obs.angular_acceleration, dtype=float)
        v[0], v[1], w[2], a[0], a[1], al[2] = xi[0], xi[1], xi[2], xi_dot[0], xi_dot[1], \
            xi_dot[2]
        wrench = self.arm.wrench_on_chassis(obs.arm_q, command.arm_qd, qdd, obs.rotation,
                                            w, v, a, al)
        return xi, xi_dot, np.asarray(wrench, dtype=float).tolist()

    def _predict_tof_terms(self, obs: Observation, command: Command, previous: Command,
                           orientation: list[float]) -> tuple[FloatArray, FloatArray]:
        """(TOF (4,), ζ (4, 11)) of ``predict_loads`` without its Jacobians [N];
        ``orientation`` = ``angles_from_rotation(obs.rotation)`` as floats."""
        xi, xi_dot, wrench = self._motion(obs, command, previous)
        return self.context.loads.loads_and_terms(orientation, xi, xi_dot, wrench)

    def predict_loads(self, obs: Observation, command: Command,
                      previous: Command) -> LoadEvaluation:
        """TOF and ζ for ``command`` at the measured posture and orientation.

        The accelerations a command change causes are (command − previous)/Δt, clipped to
        a_max (chassis) and qdd_max (arm) — what the drives can deliver.
        """
        xi, xi_dot, wrench = self._motion(obs, command, previous)
        return self.context.loads.evaluate(angles_from_rotation(obs.rotation),
                                           np.array(xi), np.array(xi_dot), np.array(wrench))

    def _stop(self, obs: Observation | None, nominal: Command | None, solve_ms: float = 0.0,
              info: dict[str, Any] | None = None) -> Decision:
        nq = self.context.nq
        previous = self._previous if self._previous is not None else Command.stop(nq)
        if obs is not None and not (isinstance(obs, Observation) and obs.is_finite()):
            obs = None
        if self._previous is None and obs is not None:
            previous = self.controller.clip_command(obs.twist, np.zeros(nq))
        sliding = False
        slide = (self._previous is not None and obs is not None and self.tracking is not None
                 and self.tracking.lost_tracking)
        if slide:
            previous, sliding = self.slide_stop.start(previous, obs.twist)
        step = stop_step(self.context, self.config, obs, previous, self.control_dt, sliding)
        self._previous = self.slide_stop.command(step.command, obs) if slide else step.command
        loads = step.predicted_loads
        if loads is None:
            predicted = None
        else:
            predicted = LoadEvaluation(np.asarray(loads), np.full((4, 11), np.nan),
                                       *(np.zeros((4, 3)),) * 3, np.zeros((4, 6)))
        info = dict(info or {})
        info["stop_decel"] = step.decel
        return self._decision(self._previous, predicted, "fault", nominal, solve_ms,
                              self.latch.reason, None, info)

    def _decision(self, cmd: Command, predicted: LoadEvaluation | None, level: Level | None,
                  nominal: Command | None, solve_ms: float, fault: str | None,
                  plan: FloatArray | None, info: dict[str, Any]) -> Decision:
        """The Decision; ``level`` None: from the (corrected) margins, "warn" below
        ``warn_margin``, else "ok"."""
        if predicted is None:
            tof = np.full(4, np.nan)
            terms = np.full((4, 11), np.nan)
        elif isinstance(predicted, LoadEvaluation):
            tof = np.asarray(predicted.tof, dtype=float).reshape(4)
            terms = np.asarray(predicted.terms, dtype=float).reshape(4, -1)
        else:
            tof = np.asarray(predicted[0], dtype=float).reshape(4)
            terms = np.asarray(predicted[1], dtype=float).reshape(4, -1)
        if self._offset is not None:
            tof = tof + self._offset
            info["load_correction"] = self._offset.tolist()
        risk = self._risk
        at_risk = risk is not None and risk.any
        if at_risk:  # measured truth first: never a load the measurement contradicts
            tof = np.where(risk.at_risk, np.fmin(tof, risk.projected), tof)
            info["measured_at_risk"] = [WHEEL_NAMES[i] for i in np.flatnonzero(risk.at_risk)]
        margins = tof - self.tof_min
        if level is None:
            level = "warn" if float(margins.min()) < self.config.warn_margin else "ok"
        if at_risk and level in ("ok", "warn"):
            level = "limit"
        m_list = margins.tolist()
        if at_risk:
            k = risk.worst
        elif all_finite(margins):
            k = m_list.index(min(m_list))  # first minimum, as np.argmin
        else:
            k = int(np.nanargmin(margins)) if np.any(np.isfinite(margins)) else 0
        return Decision(cmd, tof, margins, WHEEL_NAMES[k],
                        dominant_terms(terms[k], self._term_names), level,
                        command_changes(cmd, nominal, self._change_names), solve_ms,
                        fault, plan, info)


class _PredictionFailed(Exception):
    """A load prediction after the controller failed (the cycle ends in the stop)."""

    def __init__(self, error: Exception) -> None:
        super().__init__(str(error))
        self.error = error


def _predicting(fn: Any, *args: Any) -> Any:
    """``fn(*args)``, a failure raised as ``_PredictionFailed``."""
    try:
        return fn(*args)
    except Exception as exc:
        raise _PredictionFailed(exc) from exc


