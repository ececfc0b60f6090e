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

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tipguard.control import CONTROLLERS, controller_classes
from tipguard.control.base import (
    Controller,
    ControllerConfig,
    ControllerContext,
    ControlOutput,
    Cycle,
    CycleMargins,
    LoadEvaluation,
    LoadModel,
    angles_from_rotation,
    machine_config,
)
from tipguard.control.presets import load_preset
from tipguard.control.safety import (
    FaultLatch,
    follow_the_slide,
    honour_slowdown,
    stop_step,
)
from tipguard.errors import ValidationError, check_range
from tipguard.observation import Command, Observation
from tipguard.physics.arm import ArmModel
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES
from tipguard.supervision.estimation import PayloadEstimator, corrected_observation
from tipguard.supervision.external_force import (
    force_response,
    release_shift,
    tool_force_share,
)
from tipguard.supervision.load_feedback import LoadFeedback, LoadFeedbackConfig
from tipguard.supervision.measured_truth import (
    MeasuredTruth,
    MeasuredTruthConfig,
    WheelRisk,
    posture_jacobian,
    stop_lowering,
)
from tipguard.supervision.plausibility import PlausibilityLimits
from tipguard.supervision.tool_clearance import ToolClearanceConfig, clearance_scale
from tipguard.supervision.tracking import TrackingLimits, TrackingMonitor
from tipguard.supervision.uncertainty import sized_margins

FloatArray = NDArray[np.float64]
Level = Literal["ok", "warn", "limit", "fault"]

TWIST_NAMES: tuple[str, ...] = ("v_x", "v_y", "psi_dot")
#: a command component differing from the nominal by more than this is "changed"
CHANGE_TOL = 1e-6


@dataclass(frozen=True)
class Decision:
    """What the supervisor decided in one control cycle.

    Attributes:
        command: the command to send.
        predicted_loads: TOF_i predicted for this command (eq. 112) [N], FL, FR, RR, RL.
        margins: TOF_i − TOF_min,i [N].
        limiting_wheel: the wheel with the smallest margin ("FL", "FR", "RR", "RL").
        dominant_terms: the three ζ terms (eqs. 68-111) of the limiting wheel that lower
            its load most (ascending value), as (term name, value [N]).
        level: "ok" | "warn" (margin < warn_margin) | "limit" (command changed to keep
            the loads) | "fault" (controlled stop, latched).
        changed: command − nominal per changed component (ξ names and arm joint names).
        solve_time_ms: controller time this cycle [ms].
        fault: the fault reason, or None.
        plan: predicted smallest wheel load per horizon node [N] (MPC), or None.
        info: controller diagnostics.
    """

    command: Command
    predicted_loads: FloatArray
    margins: FloatArray
    limiting_wheel: str
    dominant_terms: tuple[tuple[str, float], ...]
    level: Level
    changed: dict[str, float]
    solve_time_ms: float
    fault: str | None = None
    plan: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)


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
    """

    def __init__(self, machine: Any, arm: Any, controller_or_preset: Any = "tof_mpc", *,
                 control_dt: float = 0.01, estimator: Any = None, uncertainty: Any = None,
                 correct_attitude: bool = False, load_feedback: Any = None,
                 plausibility: PlausibilityLimits | None = None,
                 tracking: Any = None, planned_lift_margin: float = 0.75) -> None:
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
        self.estimator = _preset_estimator(self.arm) if self._own_estimator else estimator
        self.uncertainty = uncertainty
        #: the bounds a planned lift's mass is planned with (``planned_lift_mass``)
        self.lift_uncertainty = uncertainty
        self.load_feedback = self._build_load_feedback(load_feedback)
        self.measured_truth = MeasuredTruth(3 + self.context.nq, MeasuredTruthConfig(
            floor=self.config.measured_floor_ratio * float(np.mean(self.config.tof_min)),
            lead_time=self.config.measured_lead),
            self.control_dt)
        self._d_wrench: FloatArray | None = None  # ∂TOF/∂^{B_M}F, constant (eqs. 59-61)
        #: the last estimate of the force on the tool f̂ (eq. X2) [N], {B_C} axes
        self._tool_force = np.zeros(3)
        self._clearance = ToolClearanceConfig(clearance=self.config.tool_clearance)
        self._load_sensor = LoadFeedback(self.machine, self.arm, self.context.loads,
                                         control_dt=self.control_dt)
        self.correct_attitude = bool(correct_attitude)
        self.plausibility = plausibility if plausibility is not None else PlausibilityLimits()
        self.tracking = self._build_tracking(tracking)
        self.latch = FaultLatch()
        self._term_names = TERM_NAMES
        self._joint_names = tuple(getattr(self.arm, "joint_names", ()))
        self._change_names = TWIST_NAMES + (self._joint_names or tuple(
            f"arm_{j}" for j in range(self.context.nq)))
        self._a_max = tuple(float(x) for x in self.config.a_max)
        self._decel_min = np.asarray(self.config.stop_decel_min, dtype=float)
        self._plaus_bounds = self._plausibility_bounds()
        self._reset_state()

    # ---------------------------------------------------------------- construction
    def _build_tracking(self, spec: Any) -> Any:
        if spec is None:
            spec = bool(self.config.tracking_monitor)
        if spec is False:
            return None
        if spec is True:
            spec = TrackingLimits()
        if not isinstance(spec, TrackingLimits):
            raise ValidationError("tracking", spec, "None, a bool or a TrackingLimits")
        return TrackingMonitor(spec, self.control_dt, getattr(self.arm, "q_min", None),
                               getattr(self.arm, "q_max", None))

    def _build_load_feedback(self, spec: Any) -> Any:
        if spec is None:
            spec = bool(self.config.load_feedback)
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
                    control_dt: float = 0.01) -> Supervisor:
        """Build from a preset (a name of ``controllers/`` or a path) for a machine and arm.

        The machine and the arm are data; ``tipguard.models.load_machine()`` reads both
        from a robot MJCF (the shipped one by default)::

            supervisor = Supervisor.from_preset("tof_mpc", *tipguard.models.load_machine())
        """
        return cls(machine, arm, str(name_or_path) if isinstance(name_or_path, Path)
                   else name_or_path, control_dt=control_dt)

    def _reset_state(self) -> None:
        self._previous: Command | None = None
        self._last_time: float | None = None
        self._clock: float | None = None
        self._payload: float | None = None
        self._offset: FloatArray | None = None
        self._residual: Any = None  # this cycle's LoadResidual of the load feedback
        self._risk: WheelRisk | None = None  # this cycle's measured wheel risk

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
        self._reset_state()

    @property
    def faulted(self) -> bool:
        """True while the fault latch holds."""
        return self.latch.latched

    # ---------------------------------------------------------------- the cycle
    def _fast_plausible(self, obs: Any) -> bool:
        """True when ``obs`` is well-formed, finite, plausible and fresh, decided on plain
        floats (float64 ndarrays of the expected shapes only). False means "not sure":
        ``_check_observation`` then runs the full checks, which give the reason, so the
        outcome is exactly theirs. Cheap (~10 µs) where the full path costs ~80 µs."""
        bounds = self._plaus_bounds
        if type(obs) is not Observation or bounds is None or bounds[0] is not self.plausibility:
            return False
        nq = self.context.nq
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
        lim = self.plausibility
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
        if self._last_time is not None:
            if t <= self._last_time:
                return False
            assert self._clock is not None
            if self._clock - t > self.config.stale_periods * self.control_dt + 1e-9:
                return False
        return True

    def _plausibility_bounds(self) -> tuple[Any, ...] | None:
        """Per-machine constants of ``_fast_plausible`` (None: custom limits class), with
        the limits object they were built from (a replaced ``plausibility`` disables the
        fast path rather than using stale bounds)."""
        lim = self.plausibility
        if type(lim) is not PlausibilityLimits:
            return None
        try:
            q_min = np.asarray(self.arm.q_min, dtype=float).reshape(-1).tolist()
            q_max = np.asarray(self.arm.q_max, dtype=float).reshape(-1).tolist()
            qd_max = np.asarray(self.arm.qd_max, dtype=float).reshape(-1).tolist()
        except (AttributeError, TypeError, ValueError):
            return None
        nq = self.context.nq
        if not len(q_min) == len(q_max) == len(qd_max) == nq:
            return None
        return (lim, math.cos(math.radians(lim.max_tilt_deg)),
                (lim.angular_velocity, lim.linear_velocity, lim.accel_body,
                 lim.angular_acceleration, lim.arm_qdd),
                [x - lim.arm_q_slack for x in q_min], [x + lim.arm_q_slack for x in q_max],
                [lim.arm_qd_factor * x for x in qd_max])

    def _check_observation(self, obs: Any) -> str | None:
        if self._fast_plausible(obs):
            return None
        if not isinstance(obs, Observation):
            return f"observation is a {type(obs).__name__}, not an Observation"
        nq = self.context.nq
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
        implausible = self.plausibility.check(obs, self.arm)
        if implausible is not None:
            return implausible
        t = float(obs.time)
        if self._last_time is not None:
            if t <= self._last_time:
                return f"stale observation: time {t:.6f} s does not advance " \
                       f"(last {self._last_time:.6f} s)"
            assert self._clock is not None
            lag = self._clock - t
            if lag > self.config.stale_periods * self.control_dt + 1e-9:
                return f"stale observation: {lag * 1e3:.1f} ms behind the supervisor clock"
        return None

    def step(self, obs: Observation, nominal: Command) -> Decision:
        """One control cycle: the supervised command for ``nominal`` given ``obs``."""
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
                      and _all_finite(nominal.twist) and _all_finite(nominal.arm_qd))
        if reason is None and not nominal_ok:
            reason = "nominal command malformed or not finite"
        if reason is None and self.tracking is not None and not self.latch.latched:
            reason = self.tracking.update(obs, self._previous)
        if reason is not None:
            self.latch.trip(reason)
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
        self._residual = self._risk = None
        try:
            if self.load_feedback is not None:
                self._apply_load_feedback(obs, orientation_list)
            self._risk = self._measure_truth(obs, orientation_list)
        except Exception as exc:  # never raise in the loop
            self.latch.trip(f"load feedback failed: {type(exc).__name__}: {exc}")
            return self._stop(None, nominal)
        # a planned lift: the controller plans with the announced payload on the tool
        # (Observation.payload_planned); the load feedback above and the Decision's
        # predicted loads below keep the payload that is on it. The lift lasts while the
        # announced mass exceeds that payload; it is planned with the announced mass's
        # upper bound (planned_lift_mass; a log announced and on the tool is no longer
        # lifted).
        # Whether to start a chassis motion from rest is judged with the payload on the
        # tool (CycleMargins.start_load_offset): the stop a start must allow comes before
        # the grip
        planned = float(obs.payload_planned) if self.config.planned_lift else 0.0
        lifting = planned > self._payload
        if lifting:
            try:
                now = self._predict_tof_terms(obs, self._previous, self._previous,
                                              orientation_list)[0]
                self.arm.set_payload(self.planned_lift_mass(planned))
                then = self._predict_tof_terms(obs, self._previous, self._previous,
                                               orientation_list)[0]
            except Exception as exc:  # never raise in the loop
                self.arm.set_payload(self._payload)
                self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
                return self._stop(None, nominal)
            relief = (1.0 - self.planned_lift_margin) * self.tof_min0
            margins = CycleMargins(self.controller.tof_min - relief,
                                   self.controller.tof_opt - relief,
                                   np.asarray(now, dtype=float) - then)
            cycle = Cycle(obs, nominal, self._previous, orientation, margins)
        else:
            cycle = Cycle(obs, nominal, self._previous, orientation)
        t0 = time.perf_counter()
        try:
            out = self.controller.compute(cycle)
        except Exception as exc:  # a controller crash must end in the controlled stop
            out = ControlOutput(Command.stop(self.context.nq),
                                fault=f"controller error: {type(exc).__name__}: {exc}")
        finally:
            if lifting:
                self.arm.set_payload(self._payload)
        solve_ms = (time.perf_counter() - t0) * 1e3
        cmd = out.command
        if out.fault is None and not (_all_finite(cmd.twist) and _all_finite(cmd.arm_qd)
                                      and cmd.arm_qd.shape == (self.context.nq,)):
            out = ControlOutput(cmd, fault="controller returned a non-finite command")
        if out.fault is not None:
            self.latch.trip(out.fault)
            return self._stop(obs, nominal, solve_ms, out.info)
        stop_loads = None  # the candidate's loads of _stop_before_the_lift, if it is sent
        limited = out.limited
        if lifting:
            cmd = self._along_the_path(cmd, nominal)
            try:
                cmd, stop_loads = self._stop_before_the_lift(cmd, nominal, obs,
                                                             orientation_list)
            except Exception as exc:  # never raise in the loop
                self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
                return self._stop(obs, nominal, solve_ms, out.info)
        # every slow-down or stop of the operator honoured at >= stop_decel_min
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
            try:
                held = self._stop_lowering(cmd, obs, orientation)
            except Exception as exc:  # never raise in the loop
                self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
                return self._stop(obs, nominal, solve_ms, out.info)
            if held is not cmd:
                cmd, stop_loads, limited = held, None, True
        try:
            predicted = out.info.get("predicted")
            if isinstance(predicted, LoadEvaluation) and cmd is out.command:
                predicted = (predicted.tof, predicted.terms)
            elif stop_loads is not None:
                predicted = stop_loads
            else:
                predicted = self._predict_tof_terms(obs, cmd, self._previous,
                                                    orientation_list)
        except Exception as exc:
            self.latch.trip(f"load prediction failed: {type(exc).__name__}: {exc}")
            return self._stop(obs, nominal, solve_ms, out.info)
        self._previous = cmd
        info = ({k: v for k, v in out.info.items() if k != "predicted"}
                if "predicted" in out.info else dict(out.info))
        return self._decision(cmd, predicted, "limit" if limited else None, nominal,
                              solve_ms, None, out.plan_min_loads, info)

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

    def _along_the_path(self, cmd: Command, nominal: Command) -> Command:
        """During a planned lift, the arm moves along the operator's path: every joint the
        nominal moves gets the same share λ of its nominal rate, the share of the
        controller's arm command along the nominal's direction (its least-squares fit),

            λ = clip(⟨q̇_cmd, q̇_nom⟩ / ⟨q̇_nom, q̇_nom⟩, 0, 1)   (joints with q̇_nom,j ≠ 0),
            q̇_j = clip(λ q̇_nom,j, q̇_prev,j − q̈_max,j Δt, q̇_prev,j + q̈_max,j Δt),

        so the approach to the lift is slowed or held as a whole, not reshaped joint by
        joint: a reach whose tilt is held while the boom still lowers ends with the tool
        in the ground (campaign overreach_pickup variants), and one held at its start
        posture by the most limited joint (λ = the smallest share) grips the log there,
        worse than at the end of the nominal approach. Joints the nominal does not move
        stop, at their q̈_max. A command that is the nominal's is left as it is
        (passthrough).
        """
        nom = np.asarray(nominal.arm_qd, dtype=float)
        qd = np.asarray(cmd.arm_qd, dtype=float)
        if np.array_equal(qd, nom):
            return cmd
        moving = np.abs(nom) > 1e-9
        lam = 0.0
        if np.any(moving):
            n_m = nom[moving]
            lam = float(np.clip(np.dot(qd[moving], n_m) / np.dot(n_m, n_m), 0.0, 1.0))
        assert self._previous is not None  # set before the controller runs
        prev = self._previous.arm_qd
        step = np.asarray(self.arm.qdd_max, dtype=float) * self.control_dt
        return Command(cmd.twist, np.clip(lam * nom, prev - step, prev + step))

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
        if np.all(np.asarray(loads[0]) >= np.asarray(self.controller.tof_min, dtype=float)):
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
            self._set_controller_margins()
        return obs

    def _set_controller_margins(self, shift: FloatArray | float = 0.0) -> None:
        """The controller's TOF_min,i = the supervisor's (preset or sized) + ``shift``,
        and TOF_opt,i moved by the same amount from the preset's, so TOF_opt ≥ TOF_min
        stays true [N]."""
        self.controller.tof_min = self.tof_min + shift
        self.controller.tof_opt = self.tof_opt0 + (self.tof_min - self.tof_min0) + shift

    def _apply_load_feedback(self, obs: Observation, orientation: list[float]) -> None:
        """Shift the controller's margins by the measured-load correction c (eq. L3),
        TOF_min,i − c_i and TOF_opt,i − c_i (on top of any sized margins), never below
        the release floor of ``tipguard.supervision.external_force`` (eq. L6: the loads
        without the force on the tool, should it vanish at once). ``_offset`` (the
        decision's reported loads) keeps c itself."""
        res = self.load_feedback.update(obs, orientation)
        self._residual = res
        if res is None:  # no strut forces in this observation: the model alone
            if self._offset is not None:
                self._set_controller_margins()
                self._offset = None
            return
        c = res.correction
        share = np.zeros(4)
        if hasattr(self.arm, "tool_position"):  # an arm model with a tool point
            if self._d_wrench is None:
                self._d_wrench = np.asarray(self.context.loads.evaluate_tof(
                    np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(6))[4], dtype=float)
            response = force_response(self._d_wrench, self.arm.tool_position(obs.arm_q),
                                      self.arm.mount_in_chassis)
            self._tool_force, share = tool_force_share(c, response)
        self._set_controller_margins(release_shift(c, share, self.tof_min,
                                                   self.config.release_floor_ratio))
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
        elif obs is not None and self.tracking is not None and self.tracking.lost_tracking:
            previous = follow_the_slide(previous, obs.twist, self.controller.v_max)
        step = stop_step(self.context, self.config, obs, previous, self.control_dt)
        self._previous = step.command
        loads = step.predicted_loads
        if loads is None:
            predicted = None
        else:
            predicted = LoadEvaluation(np.asarray(loads), np.full((4, 11), np.nan),
                                       *(np.zeros((4, 3)),) * 3, np.zeros((4, 6)))
        info = dict(info or {})
        info.pop("predicted", None)
        info["stop_decel"] = step.decel
        return self._decision(step.command, predicted, "fault", nominal, solve_ms,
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
        elif _all_finite(margins):
            k = m_list.index(min(m_list))  # first minimum, as np.argmin
        else:
            k = int(np.nanargmin(margins)) if np.any(np.isfinite(margins)) else 0
        row = terms[k]
        if _all_finite(row):
            order = row.argsort()[:3].tolist()
            r_list = row.tolist()
            dominant = tuple((self._term_names[j], r_list[j]) for j in order)
        else:
            dominant = ()
        changed: dict[str, float] = {}
        if nominal is not None:
            delta = (cmd.twist - nominal.twist).tolist() + (cmd.arm_qd - nominal.arm_qd).tolist()
            for name, d in zip(self._change_names, delta, strict=True):
                if abs(d) > CHANGE_TOL and math.isfinite(d):
                    changed[name] = d
        return Decision(cmd, tof, margins, WHEEL_NAMES[k], dominant, level, changed, solve_ms,
                        fault, plan, info)


def _all_finite(a: FloatArray) -> bool:
    """True when every entry of the float array is finite (one reduction, no temporaries:
    a sum of finite floats can only be non-finite by overflow, then the exact test)."""
    if math.isfinite(float(a.sum())):
        return True
    return bool(np.all(np.isfinite(a)))


def _preset_estimator(arm: Any) -> Any:
    """The ``payload_estimator = true`` preset option: a default-configured
    ``tipguard.supervision.estimation.PayloadEstimator`` on the supervisor's arm (pinocchio
    only)."""
    if not isinstance(arm, ArmModel):
        raise ValidationError("payload_estimator", True,
                              "an arm of type tipguard.physics.arm.ArmModel (the joint-effort "
                              f"regressor needs pinocchio), not {type(arm).__name__}")
    return PayloadEstimator(arm)


def build_controller(spec: Any, context: ControllerContext) -> Controller:
    """A controller from a config dataclass, a registered name or a preset path."""
    if isinstance(spec, ControllerConfig):
        cls, _ = controller_classes(type(spec).name)
        return cls(machine_config(spec, context), context)
    if isinstance(spec, (str, Path)):
        name, config = load_preset(spec)
        cls, _ = controller_classes(name)
        return cls(machine_config(config, context), context)
    raise ValidationError("controller_or_preset", spec,
                          f"a Controller, a config dataclass, one of {sorted(CONTROLLERS)} "
                          "or a preset path")
