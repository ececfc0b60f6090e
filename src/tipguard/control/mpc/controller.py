"""``TofMpc``: one cycle as problem → QP → plan → command (package docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from tipguard.control.base import (
    Controller,
    ControllerConfig,
    ControllerContext,
    ControlOutput,
    Cycle,
    CycleMargins,
    per_joint,
)
from tipguard.control.mpc import rows as fam
from tipguard.control.mpc.config import TofMpcConfig
from tipguard.control.mpc.cost import (
    constant_gradient,
    hessian,
    posture_gradient,
    tracking_gradient,
)
from tipguard.control.mpc.free_arm import (
    TOOL_BAND_M,
    TOOL_DECEL_SHARE,
    PayloadBox,
    clear_of_ground,
    clear_of_limits,
    gated_box,
    gradient_bound,
    open_directions,
    posture_effect,
    reaction_backed,
    risk_timers,
    slowed_box,
    tool_height_rates,
    wheels_to_raise,
)
from tipguard.control.mpc.horizon import Horizon
from tipguard.control.mpc.layout import RowLayout, VariableLayout
from tipguard.control.mpc.linear_model import (
    AffineLoads,
    Prediction,
    affine_loads,
    predict,
    stop_loads,
)
from tipguard.control.mpc.plan import Plan, clip_float, command_velocity, held_down
from tipguard.control.mpc.qp import Qp, QpStructure
from tipguard.control.mpc.solver import OsqpSolver, QpResult, QpSolver, QpsolversSolver
from tipguard.control.route import route_angle
from tipguard.observation import Command

#: the stand-in plan's "no worse than now": a node may be this much below node 1 [N]
FALLBACK_TOL_N = 1.0
#: a nominal component smaller than this takes the direction of the motion [m/s, rad/s]
NO_DIRECTION = 1e-6


@dataclass(frozen=True)
class Problem:
    """One cycle's problem data, before any model is evaluated.

    Attributes:
        xi0, qd0: the reference velocities (the command sent last cycle, within the
            limits); v0 = (ξ_0, q̇_0); q0: the measured joint positions.
        nominal: the operator's command within the velocity limits.
        u_nom: the nominal, rate-limited by a_max and q̈_max, as a plan (N, nu).
        u_ref: the reference plan (the last plan shifted; the nominal plan at start).
        u_cur: the acceleration being executed (the last plan's first interval).
        margins: the cycle's TOF_min, TOF_opt and start-load offset.
        direction: the sign of each component the operator asks for (else of the
            motion), (nu,); braking: the nominal slows a chassis component.
        orientation: (φ, θ, ψ) of eq. 8, measured [rad] (3,).
    """

    xi0: np.ndarray
    qd0: np.ndarray
    v0: np.ndarray
    q0: np.ndarray
    nominal: Command
    u_nom: np.ndarray
    u_ref: np.ndarray
    u_cur: np.ndarray
    margins: CycleMargins
    direction: np.ndarray
    braking: bool
    orientation: np.ndarray


@dataclass(frozen=True)
class CycleQp:
    """A cycle's QP with what the command needs from its rows: the velocity hull the
    command is clipped to (lo, hi) (nu,), the stop priority's node-1 caps (3,) and whether
    the path rows (eq. P1) hold node 1 on the nominal's line."""

    qp: Qp
    box_lo: np.ndarray
    box_hi: np.ndarray
    cap1: np.ndarray
    on_path: bool = False


class TofMpc(Controller):
    """Linear time-varying MPC keeping TOF_i ≥ TOF_min,i over the horizon (package doc)."""

    name: ClassVar[str] = "tof_mpc"
    config_class: ClassVar[type[ControllerConfig]] = TofMpcConfig
    carries_external_force: ClassVar[bool] = True

    def __init__(self, config: TofMpcConfig, context: ControllerContext) -> None:
        super().__init__(config, context)
        #: TOF_min^preset of the load unit and of the floors (eqs. M2, M4, M5) [N]: the
        #: preset's margins resolved for the machine (``ControllerConfig.for_machine``),
        #: before the supervisor moves a cycle's margins
        self.preset_tof_min = self.tof_min.copy()
        config = self.config  # with margins relative to the machine derived
        assert isinstance(config, TofMpcConfig)
        self.cfg = config
        nq = context.nq
        self.nq = nq
        self.horizon = Horizon.build(config.horizon, context.control_dt, nq)
        n, nu = self.horizon.n, self.horizon.nu
        stop, deep = config.rows.stop_time > 0.0, config.rows.deep_floor_fraction > 0.0
        self.variables = VariableLayout.build(n, nu, nq, stop, deep)
        self.row_layout = RowLayout.build(n, nu, nq, stop, deep, config.rows.path_preserving)
        arm = context.arm
        self.q_min = np.asarray(arm.q_min, dtype=float)
        self.q_max = np.asarray(arm.q_max, dtype=float)
        self.qd_max = np.asarray(arm.qd_max, dtype=float)
        self.qdd_max = np.asarray(arm.qdd_max, dtype=float)
        self.hold_decel = np.asarray(config.rows.hold_decel, dtype=float)
        #: eq. M4's stop: the slowest stop the machine makes, a_s = max(a_h, a_min), the
        #: stop priority's a_h and the honoured floor a_min = ``stop_decel_min``
        #: [m/s², m/s², rad/s²]; with a_h = 0 (M3 off) no stop is assumed
        self.start_decel = np.where(self.hold_decel > 0.0, np.maximum(
            self.hold_decel, np.asarray(config.stop_decel_min, dtype=float)), 0.0)
        #: eq. M4: a short wheel is released after this many consecutive passing cycles
        self.release_cycles = max(1, math.ceil(fam.START_RELEASE_S / context.control_dt
                                               - 1e-9))
        self._a_limits_list = self.a_limits.tolist()
        #: Δt_c (a_max, q̈_max): the command's largest step from v_0 [m/s, rad/s]
        self._command_step = (self.horizon.dt_cmd * self.a_limits).tolist()
        self._acceleration_rows = fam.acceleration_boxes(self.a_max, self.qdd_max,
                                                         self.horizon.n)
        #: the QP's load unit u = TOF_min / 1.5 [N] (``rows.load_unit``) and the σ
        #: deadband δ = ``sigma_deadband_ratio`` × TOF_min [N]: relative to the machine
        self.load_unit = fam.load_unit(self.preset_tof_min)
        self.sigma_deadband = config.cost.sigma_deadband_ratio * float(
            np.mean(self.preset_tof_min))
        cost = config.cost
        self.w_v = np.concatenate([cost.w_twist, per_joint("w_arm", cost.w_arm, nq)])
        self.w_u = np.concatenate([cost.w_accel, per_joint("w_arm_accel", cost.w_arm_accel, nq)])
        deep_scale = cost.rho_slack / cost.rho_deep
        w_p = per_joint("w_arm_posture", cost.w_arm_posture, nq)
        #: the posture-return weights (eq. A2) [1/(rad² s)], None unless the arm is free
        self.w_p = w_p if config.rows.arm_free and bool(np.any(w_p > 0.0)) else None
        self.deep_width = fam.deep_tier_width(self.preset_tof_min,
                                              config.rows.deep_floor_fraction, n,
                                              self.load_unit)
        p_u = hessian(self.horizon, self.variables, cost, self.w_v, self.w_u, deep_scale,
                      self.w_p)
        self.structure = QpStructure.build(self.horizon, self.variables, self.row_layout, p_u,
                                           constant_gradient(self.horizon, self.variables,
                                                             cost), deep_scale)
        self.hard_rows = self.row_layout.hard
        self.solver: QpSolver = self._make_solver()
        self.reset()

    def _make_solver(self) -> QpSolver:
        cfg = self.cfg
        if cfg.solving.solver == "osqp":
            return OsqpSolver(self.structure, cfg.solving, cfg.realtime,
                              cfg.faults.accept_inaccurate)
        return QpsolversSolver(self.structure, cfg.solving.solver.split(":", 1)[1],
                               cfg.realtime)

    def reset(self) -> None:
        """Forget the plan, the start inhibit and the failure count. A solver that has
        solved since its setup is set up again: OSQP keeps its last iterate and its
        adapted step size ρ across solves, so a reset controller then starts exactly as a
        new one (the same commands on the same stream)."""
        if getattr(getattr(self, "solver", None), "used", False):
            self.solver = self._make_solver()
        #: the last cycle's plan (None after a reset): reference and warm start
        self.last: Plan | None = None
        #: start inhibit (eq. M4): the wheels short of the start floor last cycle
        self.start_short = np.zeros(4, dtype=bool)
        #: ... and the consecutive cycles each short wheel's check has passed
        self.start_clear = np.zeros(4, dtype=int)
        self._path_first = False  # the path rows (eq. P1) hold node 1 on the line
        self.converged = False  # a solve has converged since reset (start-up over)
        self.failures = 0  # consecutive cycles without a solved QP
        #: eq. A2: d = q − q^nom, the arm's offset from the posture the nominal would
        #: have reached [rad, m], and the nominal arm rate of the last cycle
        self.posture_offset = np.zeros(self.nq)
        #: eq. A1: P, the displacement the nominal has asked of each joint [rad, m]
        self.nominal_progress = np.zeros(self.nq)
        self._nominal_qd: np.ndarray | None = None
        #: eq. A3: the time since each wheel was last at risk [s]
        self.risk_age = np.full(4, np.inf)

    def track_posture(self, cycle: Cycle) -> None:
        """Eq. A2: d ← clip(d + Δt (q̇_sent − q̇^nom), q − q_max, q − q_min), the offset
        the commands sent last cycle added to the nominal's posture (kept within the
        joint limits: the nominal's posture is never past them), and eq. A1's P ← P +
        Δt q̇^nom. A joint the nominal moves keeps only the offset that lags behind it,
        d_j ← 0 where s_j d_j > 0 (s_j = sign q̇^nom_j): the return never pulls it back
        against the way it is asked to go (eq. A1: slowed or held, never reversed), as
        it would after the nominal reverses a joint it held."""
        if not self.cfg.rows.arm_free:
            return
        if self._nominal_qd is not None:
            sent = np.clip(cycle.previous.arm_qd, -self.qd_max, self.qd_max)
            dt = self.context.control_dt
            self.posture_offset = self.posture_offset + dt * (sent - self._nominal_qd)
            self.nominal_progress = self.nominal_progress + dt * self._nominal_qd
        q = np.asarray(cycle.obs.arm_q, dtype=float)
        self.posture_offset = np.clip(self.posture_offset, np.minimum(q - self.q_max, 0.0),
                                      np.maximum(q - self.q_min, 0.0))
        self._nominal_qd = np.clip(cycle.nominal.arm_qd, -self.qd_max, self.qd_max)
        side = np.where(np.abs(self._nominal_qd) > fam.ARM_AT_REST,
                        np.sign(self._nominal_qd), 0.0)
        self.posture_offset = np.where(side * self.posture_offset > 0.0, 0.0,
                                       self.posture_offset)

    @property
    def n(self) -> int:
        """N, the horizon's intervals."""
        return self.horizon.n

    @property
    def nu(self) -> int:
        """Inputs per interval, 3 + nq."""
        return self.horizon.nu

    def predict_loads(self, cycle: Cycle, u: np.ndarray, xi0: np.ndarray | None = None,
                      qd0: np.ndarray | None = None) -> Prediction:
        """The nonlinear loads at nodes 1..N of the plan u (N, nu) from the cycle's state
        (reference velocities: the command sent last cycle, or ``xi0``, ``qd0``)."""
        xi0 = cycle.previous.twist if xi0 is None else np.asarray(xi0, dtype=float)
        qd0 = cycle.previous.arm_qd if qd0 is None else np.asarray(qd0, dtype=float)
        return predict(self.context, self.horizon, cycle, u, xi0, qd0)

    @property
    def a_limits(self) -> np.ndarray:
        """(a_max, q̈_max) per input (nu,)."""
        return np.concatenate([self.a_max, self.qdd_max])

    # ----------------------------------------------------------------- problem
    def problem(self, cycle: Cycle) -> Problem:
        """The cycle's problem data (``Problem``)."""
        # np.minimum(np.maximum(·)) is np.clip's definition, without its dispatch cost
        v_max, qd_max = self.v_max, self.qd_max
        xi0 = np.minimum(np.maximum(cycle.previous.twist, -v_max), v_max)
        qd0 = np.minimum(np.maximum(cycle.previous.arm_qd, -qd_max), qd_max)
        nominal = Command(np.minimum(np.maximum(cycle.nominal.twist, -v_max), v_max),
                          np.minimum(np.maximum(cycle.nominal.arm_qd, -qd_max), qd_max))
        v0 = np.concatenate([xi0, qd0])
        target = np.concatenate([nominal.twist, nominal.arm_qd])
        u_nom = self.horizon.rate_limited(np.concatenate([xi0.copy(), qd0.copy()]), target,
                                          self.a_limits)
        last = self.last
        u_ref = (u_nom.copy() if last is None
                 else self.horizon.shifted(last.u, self.cfg.horizon.first_interval_control))
        return Problem(
            xi0, qd0, v0, np.asarray(cycle.obs.arm_q, dtype=float), nominal, u_nom, u_ref,
            u_nom[0] if last is None else last.u[0], self.margins(cycle),
            np.sign(np.where(np.abs(target) > NO_DIRECTION, target, v0)),
            bool(np.any(np.abs(nominal.twist) < np.abs(xi0) - fam.AT_REST)),
            np.asarray(cycle.orientation, dtype=float))

    # ----------------------------------------------------------------- QP
    def cycle_qp(self, problem: Problem, prediction: Prediction, model: AffineLoads,
                 u_ref: np.ndarray) -> CycleQp:
        """The row families of this cycle, assembled into its QP."""
        families, q_plan, box_lo, box_hi, cap1 = self.row_families(problem, prediction,
                                                                   model, u_ref)
        return CycleQp(self.structure.assemble(families, q_plan, problem.v0), box_lo,
                       box_hi, cap1, self._path_first)

    def row_families(self, problem: Problem, prediction: Prediction, model: AffineLoads,
                     u_ref: np.ndarray) -> tuple[dict[str, fam.Rows], np.ndarray,
                                                 np.ndarray, np.ndarray, np.ndarray]:
        """This cycle's row families (keyed by ``RowLayout`` field), the plan block's
        linear cost (in u), the velocity hull (lo, hi) (nu,) and the stop priority's
        node-1 caps (3,)."""
        cfg, horizon, n = self.cfg, self.horizon, self.horizon.n
        margins = problem.margins
        held = None
        if cfg.rows.start_floor_fraction > 0.0:
            f_c = cfg.rows.start_floor_fraction
            start_floor = np.maximum(fam.floor(margins, self.preset_tof_min, f_c),
                                     f_c * self.preset_tof_min)
            check = fam.start_inhibit(
                model, prediction.loads.tof[0], u_ref[0], problem.xi0, problem.direction[:3],
                self.start_decel, start_floor, margins, self.start_short, self.load_unit,
                self.start_clear, self.release_cycles)
            self.start_short, self.start_clear = check.short, check.clear
            # held at rest, or (moving) capped at its speed: the hull's {0, ξ_0} side
            held = check.held | check.capped
        target = fam.sigma_target(model, problem.u_nom, margins, self.sigma_deadband,
                                  prediction.loads.tof[0] if cfg.rows.relax_to_reference
                                  else None, self.load_unit)
        xi_lo, xi_hi, qd_lo, qd_hi = fam.velocity_hull(
            problem.xi0, problem.qd0, problem.nominal, self.v_max, self.qd_max,
            cfg.rows.selective, held,
            self.free_arm(problem, prediction) if cfg.rows.arm_free else None)
        hold = self.hold_decel if cfg.rows.selective else np.zeros(3)
        lo_k, hi_k, cap1 = fam.stop_priority(horizon, problem.xi0, problem.nominal.twist,
                                             hold, xi_lo, xi_hi)
        families = {"load": target.load}
        families["xi"], families["qd"] = fam.velocity_boxes(lo_k, hi_k, qd_lo, qd_hi,
                                                            problem.xi0, problem.qd0, n)
        families["qlo"], families["qhi"] = fam.joint_limits(horizon, problem.q0, problem.qd0,
                                                            self.q_min, self.q_max)
        families["u"] = self._acceleration_rows  # constant
        deep = self.variables.sd.stop > self.variables.sd.start
        families["s_bounds"] = fam.Rows(0.0, self.deep_width if deep else fam.INF)
        families["t_bounds"] = fam.Rows(0.0, target.shortfall)
        families["sq"] = fam.Rows(0.0, fam.INF)
        if deep:
            families["sd"] = fam.Rows(0.0, fam.INF)
        if cfg.rows.stop_time > 0.0 and not problem.braking:
            # eq. M2 while the operator is not braking (a brake is the load rows' job:
            # the reserve would ask it to be harder)
            l_s, c_s = stop_loads(horizon, model, problem.v0, cfg.rows.stop_time,
                                  problem.direction)
            families["stop"] = fam.stopping_reserve(
                l_s, c_s, u_ref, fam.floor(margins, self.preset_tof_min,
                                           cfg.rows.stop_floor_fraction), self.load_unit)
            families["ss"] = fam.Rows(0.0, fam.INF)
        self._path_first = False
        if cfg.rows.path_preserving:
            xi_nom = problem.xi0[None, :] + horizon.sv @ problem.u_nom[:, :3]
            families["path"], self._path_first = fam.path_rows(
                horizon, problem.xi0, xi_nom, problem.nominal.twist,
                held is None or not held.any())
        q_plan = tracking_gradient(horizon, self.w_v, self.w_u, problem.v0, problem.u_nom)
        if self.w_p is not None:
            q_plan = q_plan + posture_gradient(horizon, self.w_p, self.posture_offset,
                                               problem.u_nom)
        return (families, q_plan, np.concatenate([xi_lo, qd_lo]),
                np.concatenate([xi_hi, qd_hi]), cap1)

    def free_arm(self, problem: Problem, prediction: Prediction
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The box (lo, hi) (nq,) of the joints the nominal leaves still: eq. A1's, each
        direction open only where the posture raises the wheel that needs it for every
        declared payload (eq. A3, ``tipguard.control.mpc.free_arm``), none that takes
        the tool down towards its clearance (eq. C1) and, near lift-off, where its
        reaction does not unload a wheel below the deep floor (eq. A4)."""
        lo, hi = fam.free_arm_box(problem.qd0, self.qd_max, self.nominal_progress,
                                  self.posture_offset)
        rows = self.cfg.rows
        arm = self.context.arm
        d_wrench = prediction.loads.d_wrench[0]
        gradient = posture_effect(d_wrench, prediction.lins[0].d_q)
        box = PayloadBox(float(arm.payload_mass), rows.free_arm_mass_error,
                         rows.free_arm_com_error)
        bound = gradient_bound(d_wrench, arm, problem.q0, problem.orientation, box)
        tof_opt = np.asarray(problem.margins.tof_opt, dtype=float)
        self.risk_age = risk_timers(self.risk_age,
                                    np.any(prediction.loads.tof < tof_opt[None, :], axis=0),
                                    self.context.control_dt)
        wheels = wheels_to_raise(self.risk_age, prediction.loads.tof,
                                 np.asarray(problem.margins.tof_min, dtype=float))
        up, down = open_directions(gradient, bound, wheels, self.posture_offset)
        up_clear, down_clear = clear_of_limits(problem.q0, problem.qd0, self.q_min,
                                               self.q_max, self.qdd_max)
        if rows.deep_floor_fraction > 0.0:
            up_safe, down_safe = reaction_backed(
                posture_effect(d_wrench, prediction.lins[0].d_qdd), prediction.loads.tof[0],
                fam.floor(problem.margins, self.preset_tof_min, rows.deep_floor_fraction))
            up_clear, down_clear = up_clear & up_safe, down_clear & down_safe
        lo, hi = gated_box(lo, hi, problem.qd0, up & up_clear, down & down_clear)
        if self.cfg.tool_clearance <= 0.0:
            return lo, hi
        decel = TOOL_DECEL_SHARE * self.qdd_max
        height, rates = tool_height_rates(arm, problem.q0, self.context.machine.z_c)
        up_ground, down_ground = clear_of_ground(height, rates, problem.qd0, decel,
                                                 self.cfg.tool_clearance + TOOL_BAND_M)
        return slowed_box(lo, hi, problem.qd0, up_ground, down_ground,
                          decel * self.horizon.dt_cmd)

    def violation(self, qp: Qp, x: np.ndarray) -> float:
        """The largest violation of the hard rows (velocity and acceleration boxes) by
        x beyond OSQP's own relative criterion eps_rel ‖A x‖∞; the load and joint rows
        are soft by construction (slacks), and the command is clipped to the boxes."""
        hard = self.hard_rows
        ax_all = qp.times(x)
        ax = ax_all[hard]
        scale = self.cfg.solving.eps_rel * float(np.abs(ax_all).max())
        resid = np.concatenate([np.maximum(qp.lower[hard] - ax - scale, 0.0),
                                np.maximum(ax - qp.upper[hard] - scale, 0.0)])
        return float(resid.max())

    # ----------------------------------------------------------------- the cycle
    def compute(self, cycle: Cycle) -> ControlOutput:
        self.track_posture(cycle)
        problem = self.problem(cycle)
        u_ref = problem.u_ref
        result: QpResult | None = None
        for _ in range(self.cfg.horizon.sqp_iterations):
            prediction = self.predict_loads(cycle, u_ref, problem.xi0, problem.qd0)
            model = affine_loads(self.horizon, prediction, u_ref,
                                 self.cfg.rows.dynamic_factor, problem.u_cur)
            cqp = self.cycle_qp(problem, prediction, model, u_ref)
            last = self.last
            x0 = self.structure.warm_start(u_ref, problem.v0, None if last is None else last.x)
            result = self.solver.solve(cqp.qp, x0, None if last is None else last.y,
                                       startup=not self.converged)
            if not result.ok or result.x is None:
                return self._fallback(f"QP not solved: {result.status}", problem, prediction,
                                      u_ref, cqp, result)
            worst = self.violation(cqp.qp, result.x)
            if not np.all(np.isfinite(result.x)) or worst > self.cfg.faults.constraint_tol:
                return self._fallback(f"QP solution violates constraints by {worst:.3g}",
                                      problem, prediction, u_ref, cqp, result)
            u_ref = self.structure.plan_of(result.x, problem.v0)
        assert result is not None and result.x is not None
        return self._accept(problem, model, cqp, result, u_ref)

    def _accept(self, problem: Problem, model: AffineLoads, cqp: CycleQp, result: QpResult,
                u: np.ndarray) -> ControlOutput:
        """The solved plan (``Plan``) and its command."""
        var = self.variables
        x = result.x
        assert x is not None
        slack = x[var.s]
        if var.sd.stop > var.sd.start:
            slack = slack + self.structure.deep_scale * x[var.sd]  # s + s'
        plan = Plan(u, x, result.y, result.status, result.iterations, result.solve_time_ms,
                    model.at(u), model.at(problem.u_nom), slack * self.load_unit,
                    x[var.t] * self.load_unit)
        self.last = plan
        self.converged = self.converged or result.status == "solved"
        self.failures = 0
        first = self.nominal_first(problem)
        v1 = x[: self.horizon.nu]  # the plan's node-1 velocities
        command = self.plan_command(problem, plan, cqp, first, v1)
        dev = np.abs(np.concatenate([command.twist - first[:3], command.arm_qd - first[3:]]))
        tof_opt = np.asarray(problem.margins.tof_opt, dtype=float)
        limited = bool(dev.max() > 1e-4) and (
            bool(np.any(plan.nominal_loads < tof_opt[None, :] - 1.0))
            or bool(np.any(slack > 1e-4)) or bool(np.any(plan.shortfall > 1e-4)))
        info = plan.diagnostics()
        info["route_angle_rad"] = route_angle(command.twist, problem.nominal.twist)
        return ControlOutput(command, limited=limited, plan_min_loads=plan.loads.min(axis=1),
                             info=info, plan=plan)

    def nominal_first(self, problem: Problem) -> np.ndarray:
        """v^nom(Δt_c): the nominal rate-limited over one control period (nu,)."""
        dt = self.horizon.dt_cmd
        nominal = problem.nominal
        # elementwise in Python floats: v_0 + clip((v^nom − v_0)/Δt_c, ±a) Δt_c
        return np.array([v + clip_float((n - v) / dt, -a, a) * dt for n, v, a in zip(
            nominal.twist.tolist() + nominal.arm_qd.tolist(), problem.v0.tolist(),
            self._a_limits_list, strict=True)])

    def plan_command(self, problem: Problem, plan: Plan, cqp: CycleQp, first: np.ndarray,
                     v1: np.ndarray) -> Command:
        """The command of a plan (``tipguard.control.mpc.plan``), within the drive limits
        (±Δt_c a_max around v_0) and the velocity boxes."""
        dt_cmd = self.horizon.dt_cmd
        v0 = problem.v0
        v_cmd = command_velocity(v0, first, plan.u[0], problem.u_nom[0], dt_cmd)
        v_cmd = held_down(v_cmd, v0, plan.u[0], v1, cqp.cap1, self.hold_decel, dt_cmd)
        if cqp.on_path:
            v_cmd[:3] = fam.along_path(v_cmd[:3], problem.nominal.twist)
        # within ±Δt_c a of v_0, then the boxes (np.clip's operations, in floats)
        sent = [clip_float(clip_float(c, v - s, v + s), lo, hi) for c, v, s, lo, hi in zip(
            v_cmd.tolist(), v0.tolist(), self._command_step, cqp.box_lo.tolist(),
            cqp.box_hi.tolist(), strict=True)]
        return self.clip_command(sent[:3], sent[3:])

    def _fallback(self, reason: str, problem: Problem, prediction: Prediction,
                  u_ref: np.ndarray, cqp: CycleQp, result: QpResult) -> ControlOutput:
        """An unsolved QP: the last plan shifted by one period (``u_ref``, whose loads
        were just evaluated on the current state) stands in for up to
        ``fallback_cycles`` cycles while its loads stay ≥ min(``fallback_load_fraction``
        × TOF_min, its own first-node load) per wheel — a wheel already below that floor
        is no worse at any later node (a machine resting low keeps its task through a
        single time-out); otherwise the fault (the supervisor latches the controlled
        stop)."""
        policy = self.cfg.faults
        self.failures += 1
        tof = np.asarray(prediction.loads.tof, dtype=float)
        floor = policy.fallback_load_fraction * np.asarray(problem.margins.tof_min, dtype=float)
        bound = np.minimum(floor, tof[0] - FALLBACK_TOL_N)  # no worse than now
        last = self.last
        plan = Plan(u_ref, None if last is None else last.x, None if last is None else last.y,
                    result.status, result.iterations, result.solve_time_ms, tof,
                    fallback=reason, fallback_cycle=self.failures)
        usable = (last is not None and self.failures <= policy.fallback_cycles
                  and bool(np.all(np.isfinite(tof))) and bool(np.all(tof >= bound[None, :])))
        if not usable:
            info = {k: v for k, v in plan.diagnostics().items()
                    if k not in ("fallback", "fallback_cycle")}
            self.reset()
            return ControlOutput(Command.stop(self.nq), fault=reason, info=info, plan=plan)
        v_cmd = problem.v0 + self.horizon.dt_cmd * u_ref[0]
        v_cmd = np.clip(v_cmd, cqp.box_lo, cqp.box_hi)
        self.last = plan  # the next cycle shifts it again (the solver stays warm)
        return ControlOutput(self.clip_command(v_cmd[:3], v_cmd[3:]), limited=True,
                             plan_min_loads=tof.min(axis=1), info=plan.diagnostics(),
                             plan=plan)
