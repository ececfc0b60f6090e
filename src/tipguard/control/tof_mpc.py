"""``tof_mpc``: linear time-varying MPC on the analytic wheel loads (TOF, eq. 112).

Decision variables (condensed form), over N intervals of lengths Δt_0 (= ``node_dt``, or
the control period with ``first_interval_control``) and Δt_1..N-1 = ``node_dt``:

    u_j = (ξ̇_j, q̈_j)  j = 0..N-1   chassis accelerations [m/s², m/s², rad/s²] and arm
                                     joint accelerations [rad/s², m/s²];
    s_k ≥ 0 (4 per node)             slack of TOF_k,i ≥ TOF_min,i (penalty ρ s + ½ μ s²);
    0 ≤ t_k ≤ τ_k − b_k (4/node)     shortfall below the σ target τ_k (eq. 114, one-sided);
    s_q ≥ 0 (nq)                     slack of the joint-position limits (exact penalty).

The solver itself works on the node velocities v_k = (ξ_{k+1}, q̇_{k+1}) (u_j is their
first difference over Δt_j): the same QP, with a diagonal tracking Hessian, on which ADMM
converges in tens of iterations instead of hundreds.

Prediction from the reference state (ξ_0, q̇_0 = the command sent last cycle — the
actuators' reference — and q_0, ψ_0 measured):

    ξ_{k+1} = ξ_k + Δt_k ξ̇_k,   q̇_{k+1} = q̇_k + Δt_k q̈_k,
    q_{k+1} = q_k + Δt_k q̇_k + ½ Δt_k² q̈_k,   ψ_{k+1} = ψ_k + Δt_k ψ̇_k + ½ Δt_k² ψ̈_k,

so every node state is affine in u. The loads at node k = 1..N (end of interval k-1,
accelerations u_{k-1}) are linearised about the reference plan (last solution shifted by
one control period, rolled out from the current state):

    TOF_k ≈ TOF̄_k + G_ξ δξ_k + G_q δq_k + G_q̇ δq̇_k + G_ψ δψ_k + H_ξ̇ δξ̇_{k-1} + H_q̈ δq̈_{k-1},
    G_ξ = ∂TOF/∂ξ + ∂TOF/∂F ∂F/∂ξ,   G_q = ∂TOF/∂F ∂F/∂q,   G_q̇ = ∂TOF/∂F ∂F/∂q̇,
    G_ψ = ∂TOF/∂ψ + ∂TOF/∂F ∂F/∂ψ,   H_ξ̇ = ∂TOF/∂ξ̇ + ∂TOF/∂F ∂F/∂ξ̇,   H_q̈ = ∂TOF/∂F ∂F/∂q̈,

with F = ^{B_M}F the arm wrench (eq. 62, pinocchio derivatives) and ∂TOF/∂(·) from the
casadi Function of eqs. 64-111. The QP (OSQP, fixed sparsity, warm-started):

    min  Σ_k Δt_{k-1} [ |ξ_k − ξ_k^nom|²_{W_ξ} + |q̇_k − q̇_k^nom|²_{W_q̇} ]
         + Σ_j Δt_j |u_j − u_j^nom|²_{W_u} + Σ_k ρ_k 1ᵀs_k + ½ w_σ Σ_k Δt_{k-1} |t_k|²
         + ρ_q Σ s_q
    (ρ_k = ρ (2 − (k−1)/(N−1)): near-term violations weigh more, see ``_build_structure``;
    plus ½ μ |s_k|², ``slack_quadratic``)
    s.t. TOF_k + s_k + t_k ≥ τ_k = min(TOF_opt, max(TOF_k^nom − δ, TOF_min)),
         0 ≤ t_k ≤ τ_k − b_k,  b_k = TOF_min (or min(TOF_min, TOF_1^ref) with
         ``relax_to_reference``), so s_k = max(0, b_k − TOF_k) at the optimum,
         ξ_k ∈ box_ξ,  q̇_k ∈ box_q̇,  q_min − s_q ≤ q_k ≤ q_max + s_q,
         |ξ̇_j| ≤ a_max,  |q̈_j| ≤ q̈_max,  s, t, s_q ≥ 0.

with (ξ^nom, q̇^nom, u^nom) the nominal rate-limited by a_max and q̈_max (what the drives
can follow), so that without an active load constraint the plan is that nominal exactly.
Loads in the QP are in kN. ½ Σ t² is σ of eq. 114 restricted to the loads below
TOF_opt and to the shortfall the plan causes beyond the nominal's own (TOF^nom = the
nominal, rate-limited, rolled out on the same linear model), so a nominal that keeps
its loads above TOF_opt is not touched. Direction selectivity (``selective``): the
velocity boxes are the hull of {0, reference, nominal} per component, so the supervisor
only slows or holds motions, never speeds or reverses them: a motion that raises the
lightest load (retract, lower, slow down) passes; only what lowers it is limited.

The command sent one control period Δt_c ahead keeps the share w of the nominal's own
step that the plan keeps of the nominal's first-interval acceleration, per component::

    w = clip(u_0 / u_0^nom, 0, 1)   (w = 1 where |u_0^nom| is negligible)
    v_c = v_0 + w (v^nom(Δt_c) − v_0) + Δt_c (u_0 − w u_0^nom)

(clipped to ±Δt_c a_max around v_0 and to the boxes), with v^nom(Δt_c) the nominal
rate-limited over one control period: exactly the nominal when the plan is the nominal
plan (w = 1), v_0 when the plan holds a motion the nominal changes (u_0 = 0, w = 0), and
v_0 + Δt_c u_0 when it departs the other way. (Session 1 sent v^nom(Δt_c) +
Δt_c (u_0 − u_0^nom): since the plan's first interval is node_dt = 10 Δt_c long, a
nominal that ramps in small steps each cycle — a ramped brake — went through almost
unchanged whatever the plan said.)
Dynamic factor (``dynamic_factor`` κ). The chassis rides on its suspension, and a step in
the load transfer — a brake onset, the end of a yaw acceleration — makes its roll/pitch
mode overshoot the rigid model's new load (the step response of a lightly damped mode
peaks at 1 + e^{−πζ/√(1−ζ²)}: 1.5–1.7 for ζ = 0.1–0.2; measured ≈ 1.6 at a brake onset
after a turn in the campaign's diagonal_reach_turn variants, the rear-left wheel
dropping 2.3 kN where the rigid model said 1.4 kN). The load change a change of
acceleration causes is therefore counted 1 + κ times, relative to the acceleration the
last plan is executing u_cur (the previous solution's first interval)::

    TOF_k(u) = c_k + L_k u + κ A_k (u_k − u_cur),   A_k = [∂TOF_k/∂ξ̇, ∂TOF_k/∂q̈]     (M1)

(the direct terms only; the slower load changes through the integrated velocities and
joint positions are not amplified). It is the dynamic factor φ of the crane standards
(EN 13001-2) in the same role, and affine in u, so the QP keeps its sparsity.

Stopping reserve (``stop_time`` T_s > 0). Tracking the loads of the plan is not enough for
a machine that barely stands: driving downhill raises its uphill wheels' loads while it
accelerates, and every brake that must follow unloads them again (campaign
downhill_brake and diagonal_reach_turn variants on 14° slopes lifted a wheel at the
operator's brake after the plan had let them gain speed). Every node k therefore also
carries the loads the machine would have if it began to stop there, every velocity
decaying as u = −v_k / T_s (the direct acceleration terms of node k swapped; the state
terms kept), on the same linearisation::

    TOF_k^stop(u) = TOF_k(u) − A_k u_{k−1} − A_k⁺ v_k(u) / T_s
                  ≥ min(TOF_min − (1 − f_s) TOF_min^preset, TOF_k^stop(u_ref))
    v_k(u) = v_0 + Σ_{j<k} Δt_j u_j                                                   (M2)

soft, with slacks s_s penalised like the TOF_min slacks (ρ_k, μ).

- *One-sided* (A_k⁺): in wheel i's row only the components c whose stop unloads it count
  (A_k,ic d_c > 0, d_c the sign of the nominal's component, else of v_0's), so the QP
  cannot raise a reserve by a motion whose stop would load the wheel (a lateral creep
  whose stop leans the machine onto the light wheel: campaign kerb_strike variants).
- *No worse than now*: where the reference plan (u_ref, the last plan shifted) is already
  below the floor, the bound is its own value. Braking harder always raises TOF^stop, so
  an absolute floor had the QP brake a wheel already short of its reserve — cruising
  turns and kerb climbs became brake lift-offs. With the bound the reserve only slows the
  gain of speed it could not shed (a load-dependent limit on the acceleration, not a
  hard speed cap: the bound follows the plan cycle by cycle).
- *Off while the nominal brakes* a chassis velocity component (|ξ^nom_c| < |ξ_0,c|): the
  brake itself is what the TOF_min rows limit.

−v/T_s reaches the controlled stop's ``stop_decel`` at |v| = T_s stop_decel.

Stop priority (``hold_decel`` a_h > 0). The selective hull lets the plan hold a motion the
nominal slows, and where every brake unloads a wheel that is already below TOF_min the
exact penalty makes holding the optimum: campaign turn_at_speed and diagonal_reach_turn
variants cruised on at 1.5 m/s to the end of the run after the operator's stop. Where the
nominal slows chassis component c (0 < ξ_0,c with ξ^nom_c < ξ_0,c, or mirrored), its
velocity at node k is boxed to

    |ξ_k,c| ≤ max(min(|ξ^nom_c|⁺, r_1), r_k),   r_k = max(0, |ξ_0,c| − a_h,c t_k)       (M3)

(|ξ^nom_c|⁺ its part on ξ_0's side of 0), a hard row: the first interval always slows at
least at a_h — the part the command executes, so a ramped stop, whose nominal is just
below ξ_0 every cycle, is not followed at the nominal's own rate — and the later nodes
need not drop below the nominal. The operator's stop is thus always executed, at least
at a_h (the load rows take the slack), and faster where the loads allow it.

Start inhibit (``start_floor_fraction`` f_c > 0). With eq. M3 a stop can always be made
at a_h, so a motion is worth starting only if that stop will keep the wheels loaded. For
a chassis component at rest (|ξ_0,c| < 1 mm/s or mrad/s), the loads of starting it and
then stopping it at a_h, one-sided like eq. M2,

    TOF_1^start = TOF_1(u_ref) − H_1 u_ref,0 + Σ_c min(0, −H_1,ic s_c a_h,c)          (M4)

(node 1 of the reference plan, s_c the sign of the nominal's ξ_c), are compared with the
floor max(TOF_min,i − (1 − f_c) TOF_min,i^preset, f_c TOF_min,i^preset) — it rises with
the load feedback's margin, but a measured load above the model's never lowers it — and
a wheel once short is released only START_HYSTERESIS_N = 200 N above it. While a wheel is
short, every resting chassis component the nominal would start stays at 0 (its velocity
box) — all of them, not only those whose stop unloads the wheel: a turn on the spot,
whose rigid-model loads hardly move, scrubs the tyres of a machine resting at 260 N off
its light wheel (campaign turn_at_speed variant 265). A motion already under way is left
to the other rows: an inhibit toggled at speed lets the drive creep in pulses that rock
the chassis (campaign downhill_brake variants 106 and 288 lifted the rear that way). A
machine resting with a wheel below the floor does not set off (variant 43: 100–700 N on
the rear-right wheel at rest, lifted at the operator's stop from 1.5 m/s).

Deep tier (``deep_floor_fraction`` f_d > 0). The L1 + ½ μ s² penalty of the TOF_min rows
is nearly linear in the shortfall, so a plan may buy a later gain with a deep dip now:
campaign diagonal_reach_turn variants 182 and 273, resting with the rear-left wheel at
≈ 900 N (TOF_min 1500 N), started the slew at 0.5 rad/s², whose reaction unloaded that
wheel by ≈ 700 N at once, because the slewed arm would load it ≈ 270 N more a second
later; the wheel lifted within 0.15 s. The shortfall of every load row is therefore split
at the deep floor d_i = TOF_min,i − (1 − f_d) TOF_min,i^preset,

    TOF_k + s_k + s'_k + t_k ≥ τ_k,   0 ≤ s_k ≤ (1 − f_d) TOF_min^preset,   s'_k ≥ 0    (M5)

with s'_k penalised ρ'_k 1ᵀs'_k + ½ μ |s'_k|² (ρ'_k = ρ' (2 − (k−1)/(N−1)), ``rho_deep``):
a convex, piecewise-linear penalty whose slope steps from ρ_k + μ s to ρ'_k where a
plan would take a wheel below d_i. Near lift-off a dip is then never traded for a later
gain. Keep ρ' moderate (≈ 5-10 ρ): the multipliers of the active rows grow with it and
ADMM slows (see ``slack_quadratic``). In the QP s' = (ρ/ρ') z, so z costs ρ_k like s:
OSQP's dual tolerance eps_rel ‖q‖∞ is unchanged (with s' itself at ρ' the looser
tolerance let a warm-started "hold" pass as optimal, and nominal side_slope_slew
completed 15 % instead of 80 %). Measured on the campaign's diagonal variant 182: the
wheel keeps 277 N instead of lifting.

A QP that is not solved (infeasible, solver error, CPU time over ``time_limit_ms``) is a
fault; an iteration-limit, deadline (``deadline_fraction``) or "inaccurate" iterate is used
only if it passes the hard-constraint check (``accept_inaccurate``, ``constraint_tol``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tipguard.control.base import (
    Controller,
    ControllerConfig,
    ControllerContext,
    ControlOutput,
    Cycle,
    LoadEvaluation,
    _as_tuple,
    check_range,
    rotation_from_angles,
)
from tipguard.errors import ValidationError
from tipguard.observation import Command

KN = 1e-3  # loads in the QP in kN
INF = 1e30  # OSQP infinity


#: eq. M4: a wheel short of the start floor is released only this far above it [N]
START_HYSTERESIS_N = 200.0
#: ADMM iterations per OSQP call (a multiple of check_termination = 10 and
#: adaptive_rho_interval = 25: the chunks continue one ADMM run exactly); the CPU
#: deadline is checked between chunks (``OsqpSolver.solve``)
CHUNK_ITERATIONS = 50
#: the statuses of a chunk that stopped at its iteration count, to be continued
_UNFINISHED = ("solved inaccurate", "maximum iterations reached")
#: the fallback's "no worse than now": a stand-in node may be this much below node 1 [N]
FALLBACK_TOL_N = 1.0


def _mv(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a @ x without BLAS: on a loaded 2-core machine a threaded BLAS call on these
    small matrices costs milliseconds of thread synchronisation."""
    return np.einsum("ij,j->i", a, x)


def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b without BLAS (see ``_mv``)."""
    return np.einsum("ij,jk->ik", a, b)


@dataclass(frozen=True)
class TofMpcConfig(ControllerConfig):
    """Preset keys of ``tof_mpc`` (plus the shared ``ControllerConfig`` keys).

    Attributes:
        horizon_nodes: N, number of intervals [-] (horizon = first + (N-1) node_dt).
        node_dt: interval length after the first [s].
        first_interval_control: first interval = the control period (else node_dt).
        w_twist: tracking weights on ξ − ξ_nom [1/((m/s)²·s), 1/((rad/s)²·s)].
        w_arm: tracking weights on q̇ − q̇_nom, per joint.
        w_accel: regularisation of ξ̇ (smoothness).
        w_arm_accel: regularisation of q̈, per joint.
        w_sigma: weight of σ (eq. 114) below TOF_opt [1/(kN²·s)].
        sigma_deadband: δ, the σ target is τ = min(TOF_opt, max(TOF^nom − δ, TOF_min)) [N]:
            the nominal's own loads lie strictly inside (no degenerate active set).
        rho_slack: L1 penalty on TOF_min violations [1/kN]; with ``slack_quadratic`` the
            marginal cost of a violation s is ρ_k + μ s (ρ_k = ρ (2 − (k−1)/(N−1)): 35-65
            /kN at 50 N by default), above the multipliers of the tracking terms seen in
            the scenarios (≈ 35 /kN).
        relax_to_reference: where a wheel is already below TOF_min (its load at the first
            node of the reference plan), the exactly-penalised bound at every node is that
            load (no worse than now) and the recovery up to TOF_min is quadratic (σ);
            keeps the QP away from a saturated L1 penalty, where ADMM converges slowly.
        rho_joint: exact penalty on joint-limit violations [1/(rad or m)].
        slack_quadratic: μ of ½ μ s² added to the L1 slack penalty [1/kN²]. ADMM
            (OSQP) converges slowly on a saturated pure L1 penalty; the quadratic part
            keeps the QP smooth where a wheel is already below TOF_min. Keep μ moderate:
            the load-row multipliers are ρ_k + μ s, so with a wheel s ≈ 0.7 kN below
            TOF_min (campaign variants) μ = 1000 made them ≈ 700 and the velocity-box
            multipliers 5-8·10³, and ADMM ran to max_iter (≈ 10 ms) solve after solve;
            μ = 100 with ρ = 30 keeps the marginal cost of a 50 N violation (35-65 /kN)
            and bounds the multipliers ≈ 10× lower.
        selective: velocities confined to hull{0, reference, nominal} (module docstring).
        solver: "osqp" (direct, fixed sparsity, warm start) or "qpsolvers:<name>".
        time_limit_ms: solver time-out (CPU time of update + solve) [ms]; a time-out is a
            fault. Default 10 ms = one control period at 100 Hz.
        cold_time_limit_ms: time-out of a cold solve (first cycle, no warm start) and of
            every solve until one has converged (start-up: the warm start is an
            unconverged iterate) [ms].
        deadline_fraction: the solve's CPU deadline, as this fraction of the time-out
            left after the update [-], 0..1; 0 = none. Checked between chunks of
            ``CHUNK_ITERATIONS`` ADMM iterations (``OsqpSolver.solve``): a solve whose
            next chunk would pass it stops with its iterate (status "run time limit
            reached"), which is used like a "maximum iterations reached" one: only with
            ``accept_inaccurate`` and if it passes the constraint check. A solve whose
            CPU time still exceeds the time-out is one (a fault, ``QpResult.status``
            "time-out: ...").
        max_iter: solver iteration limit; reaching it is a fault.
        eps_abs, eps_rel: OSQP tolerances.
        accept_inaccurate: accept OSQP's "solved inaccurate" and "maximum iterations
            reached" iterates when they pass the constraint check (``constraint_tol``:
            the plan then satisfies every constraint of the QP; only its optimality is
            approximate; ``max_iter`` is sized to end inside the time limit). Infeasible,
            non-convex, error and time-out statuses are faults.
        polish: OSQP solution polishing (an active-set refinement: exact multipliers
            for the L1 penalty, so ρ cannot swamp the tracking terms' accuracy).
        arm_linearisation_nodes: number of horizon nodes where the arm wrench is
            re-linearised (others use the first-order model of the nearest earlier one).
        sqp_iterations: QP solves per cycle (1 = real-time iteration).
        constraint_tol: allowed violation of the hard constraints (velocity and
            acceleration boxes) by an accepted solution, beyond OSQP's relative tolerance
            eps_rel ‖Ax‖∞ [m/s, rad/s, m/s², rad/s²]; the load and joint rows are soft
            (slacks). The command is clipped to the boxes in any case.
        fallback_cycles: consecutive cycles the last plan may stand in for an unsolved
            QP (time-out, solver failure, a solution failing the constraint check) before
            the fault stop latches [-], 0..100 (0: latch on the first failure). The
            stand-in is the last solution shifted by one control period, re-evaluated on
            the current state (nonlinear loads); it is used only while every predicted
            load of it stays ≥ min(``fallback_load_fraction`` × TOF_min,i, its node-1
            load of that wheel) (no worse than now), else the stop latches at once.
            Reported as level "limit" with ``info["fallback"]``.
        fallback_load_fraction: see ``fallback_cycles`` [-], 0..1.
        dynamic_factor: κ [-], 0..2: the load change a *change* of acceleration causes
            (the direct ∂TOF/∂ξ̇ and ∂TOF/∂q̈ terms at each node, relative to the
            acceleration the last plan is executing) counts (1 + κ) times (eq. M1 of
            the module docstring): the chassis on its suspension overshoots a step in
            the load transfer. 0: the rigid model as it is.
        stop_time: T_s [s], 0 or 0.2..20: the stopping reserve (eq. M2 of the module
            docstring). Every node k also carries the loads the machine would have if it
            began to stop there, decelerating every velocity as u = −v_k / T_s, and those
            must stay above the floor (below, no worse than the reference plan), soft,
            with the TOF_min rows' penalty. Speed whose stop would unload a wheel below
            the floor is gained only slowly (the reserve is a load-dependent limit on
            the gain, not a hard speed cap). 0: off (no extra rows).
        stop_floor_fraction: f_s [-], 0..1: the stopping reserve's floor is TOF_min,i −
            (1 − f_s) TOF_min,i^preset (so it moves with the load-feedback correction and
            the sized margins like TOF_min does).
        hold_decel: a_h per chassis component (v_x, v_y, ψ̇) [m/s², m/s², rad/s²],
            each 0..a_max: where the nominal slows a chassis motion (|ξ^nom| below |ξ_0|
            or of the other sign), the plan's velocity at node k is confined to
            |ξ_k| ≤ max(min(|ξ^nom|⁺, r_1), r_k), r_k = |ξ_0| − a_h t_k (eq. M3 of the
            module docstring): a motion the operator stops is slowed at least at a_h, so the
            machine always comes to rest, even when every braking unloads a wheel that
            is already below TOF_min (the load rows then take the slack). 0: the plan
            may hold the motion (session-4 behaviour).
        start_floor_fraction: f_c [-], 0..1 (eq. M4 of the module docstring): a chassis
            component at rest is not set moving while starting it and stopping it at
            ``hold_decel`` would take a wheel below max(TOF_min,i − (1 − f_c)
            TOF_min,i^preset, f_c TOF_min,i^preset). Needs ``hold_decel`` > 0 in the
            components it inhibits. 0: off.
        deep_floor_fraction: f_d [-], 0..1 (eq. M5 of the module docstring): below the
            deep floor TOF_min,i − (1 − f_d) TOF_min,i^preset a load row's shortfall is
            penalised at ``rho_deep`` instead of ``rho_slack``. 0: off (no extra
            variables).
        rho_deep: ρ', the L1 penalty below the deep floor [1/kN], ≥ ``rho_slack``.
    """

    horizon_nodes: int = 10
    node_dt: float = 0.1
    first_interval_control: bool = False
    w_twist: tuple[float, ...] = (40.0, 40.0, 40.0)
    w_arm: tuple[float, ...] = (40.0, 40.0, 40.0, 40.0)
    w_accel: tuple[float, ...] = (0.5, 0.5, 0.5)
    w_arm_accel: tuple[float, ...] = (0.5, 0.5, 0.5, 0.5)
    w_sigma: float = 20.0
    sigma_deadband: float = 100.0
    relax_to_reference: bool = False
    rho_slack: float = 30.0
    rho_joint: float = 100.0
    slack_quadratic: float = 100.0
    selective: bool = True
    solver: str = "osqp"
    time_limit_ms: float = 10.0
    cold_time_limit_ms: float = 50.0
    deadline_fraction: float = 0.0
    max_iter: int = 1000
    eps_abs: float = 1e-3
    eps_rel: float = 1e-2
    polish: bool = True
    accept_inaccurate: bool = True
    arm_linearisation_nodes: int = 3
    sqp_iterations: int = 1
    constraint_tol: float = 0.05
    fallback_cycles: int = 3
    fallback_load_fraction: float = 0.5
    dynamic_factor: float = 0.0
    stop_time: float = 0.0
    stop_floor_fraction: float = 0.5
    hold_decel: tuple[float, ...] = (0.0, 0.0, 0.0)
    start_floor_fraction: float = 0.0
    deep_floor_fraction: float = 0.0
    rho_deep: float = 300.0

    name: ClassVar[str] = "tof_mpc"

    def __post_init__(self) -> None:
        super().__post_init__()

        for key, n in (("w_twist", 3), ("w_arm", 4), ("w_accel", 3), ("w_arm_accel", 4)):
            object.__setattr__(self, key, _as_tuple(key, getattr(self, key), n))
            check_range(key, getattr(self, key), 0.0, 1e8)
        for key, lo, hi in (("horizon_nodes", 1, 60), ("max_iter", 10, 100000),
                            ("fallback_cycles", 0, 100),
                            ("arm_linearisation_nodes", 1, 60), ("sqp_iterations", 1, 10)):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool):
                raise ValidationError(key, v, f"an integer {lo}..{hi}")
            check_range(key, v, lo, hi)
        check_range("node_dt", self.node_dt, 0.005, 1.0, unit="s")
        if self.first_interval_control:
            horizon = self.node_dt * (self.horizon_nodes - 1)
        else:
            horizon = self.node_dt * self.horizon_nodes
        if horizon < 0.95:
            raise ValidationError("horizon_nodes", self.horizon_nodes,
                                  f">= {int(np.ceil(0.95 / self.node_dt)) + 1} for a horizon "
                                  f">= 1 s with node_dt = {self.node_dt} s")
        check_range("w_sigma", self.w_sigma, 0.0, 1e8)
        check_range("sigma_deadband", self.sigma_deadband, 0.0, 1e5, unit="N")
        check_range("rho_slack", self.rho_slack, 0.0, 1e12, lo_open=True)
        check_range("rho_joint", self.rho_joint, 0.0, 1e12, lo_open=True)
        check_range("slack_quadratic", self.slack_quadratic, 0.0, 1e6)
        check_range("time_limit_ms", self.time_limit_ms, 0.0, 1e4, lo_open=True, unit="ms")
        check_range("cold_time_limit_ms", self.cold_time_limit_ms, 0.0, 1e5, lo_open=True,
                    unit="ms")
        check_range("deadline_fraction", self.deadline_fraction, 0.0, 1.0)
        check_range("eps_abs", self.eps_abs, 0.0, 1.0, lo_open=True)
        check_range("eps_rel", self.eps_rel, 0.0, 1.0)
        check_range("constraint_tol", self.constraint_tol, 0.0, 100.0, lo_open=True)
        check_range("fallback_load_fraction", self.fallback_load_fraction, 0.0, 1.0)
        check_range("dynamic_factor", self.dynamic_factor, 0.0, 2.0)
        st = self.stop_time
        if isinstance(st, bool) or not isinstance(st, (int, float)) or not (
                st == 0.0 or 0.2 <= st <= 20.0):
            raise ValidationError("stop_time", st, "0 (off) or 0.2..20 s")
        check_range("stop_floor_fraction", self.stop_floor_fraction, 0.0, 1.0)
        object.__setattr__(self, "hold_decel", _as_tuple("hold_decel", self.hold_decel, 3))
        for c, (a_h, a_m) in enumerate(zip(self.hold_decel, self.a_max, strict=True)):
            check_range(f"hold_decel[{c}]", a_h, 0.0, a_m,
                        unit="rad/s² (a_max)" if c == 2 else "m/s² (a_max)")
        check_range("start_floor_fraction", self.start_floor_fraction, 0.0, 1.0)
        if self.start_floor_fraction > 0.0 and not any(self.hold_decel):
            raise ValidationError("start_floor_fraction", self.start_floor_fraction,
                                  "0 unless hold_decel > 0 (the stop it assumes)")
        check_range("deep_floor_fraction", self.deep_floor_fraction, 0.0, 1.0)
        check_range("rho_deep", self.rho_deep, self.rho_slack, None,
                    unit="1/kN (rho_slack)")
        for key in ("selective", "first_interval_control", "polish", "accept_inaccurate",
                    "relax_to_reference"):
            if not isinstance(getattr(self, key), bool):
                raise ValidationError(key, getattr(self, key), "true or false")
        if not isinstance(self.solver, str) or not (
            self.solver == "osqp" or (self.solver.startswith("qpsolvers:")
                                      and len(self.solver) > len("qpsolvers:"))
        ):
            raise ValidationError("solver", self.solver, "'osqp' or 'qpsolvers:<name>'")


@dataclass
class QpResult:
    """A QP solution (found or not)."""

    ok: bool
    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    iterations: int = 0
    solve_time_ms: float = 0.0


def _time_out(cpu_ms: float, limit_ms: float) -> str:
    """The status of a solve whose CPU time exceeds its time-out (not ok)."""
    return f"time-out: CPU time {cpu_ms:.3g} ms > {limit_ms:.3g} ms"


class OsqpSolver:
    """OSQP with a fixed sparsity pattern: P, A structure set once; values updated."""

    def __init__(self, p_upper: Any, a_pattern: Any, n_rows: int, config: TofMpcConfig
                 ) -> None:
        import osqp
        import scipy.sparse as sp

        self._osqp = osqp
        self.config = config
        self.prob = osqp.OSQP()
        a0 = sp.csc_matrix(a_pattern.astype(float))
        self.prob.setup(sp.csc_matrix(p_upper), np.zeros(p_upper.shape[0]), a0,
                        -np.ones(n_rows) * INF, np.ones(n_rows) * INF,
                        warm_starting=True, polishing=self.config.polish, verbose=False,
                        eps_abs=config.eps_abs, eps_rel=config.eps_rel,
                        max_iter=config.max_iter, time_limit=1e3,
                        adaptive_rho=True, adaptive_rho_interval=25,
                        check_termination=10, check_dualgap=False, scaling=10)

    def solve(self, a_values: np.ndarray, q: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, x0: np.ndarray | None, y0: np.ndarray | None,
              startup: bool = False) -> QpResult:
        """Update the values and solve.

        The time-out is the CPU time of this thread for update + solve
        (``time_limit_ms``; ``cold_time_limit_ms`` without a warm start, or while
        ``startup``: no solve has converged yet, so the warm start is an unconverged
        iterate — the nominal overreach_pickup's second cycle, a planned lift from rest,
        takes 170 ADMM iterations, 350 with ``planned_lift_mass_error`` = 0.3 (5.7–10.8
        ms), after a first one that ends at max_iter): on a real-time core it equals the
        wall time, and on a shared machine a descheduled process is not mistaken for a
        solver that failed to converge in time. A solution past it has the status
        "time-out: CPU time … ms > … ms" (not ok).

        **Deterministic iterations.** ADMM runs in chunks of ``CHUNK_ITERATIONS`` (a
        multiple of OSQP's termination-check and ρ-update intervals, so the chunks continue
        one ADMM run exactly: the same iterates as one uninterrupted solve, checked in
        ``test_tof_mpc``), at most ``max_iter`` in all. The deadline (``deadline_fraction``
        × the time-out left after the update, CPU time) is checked between chunks: a solve
        whose next chunk would pass it (at the solve's mean CPU time per iteration so far)
        stops there with its iterate, status "run time limit reached", used like a "maximum
        iterations reached" one (``accept_inaccurate``; the caller's constraint check
        decides). OSQP's own wall-clock ``time_limit`` is not used: it cut solves at points
        that depended on the machine's load (session 10: campaign variant 255 with
        tof_mpc_robust was latched at rest by a constraint-check failure of such an iterate
        in 2 of 16 repeats, two at a time on 2 cores; 1 of 35 with the chunks). A run now
        changes with the load only where the CPU deadline itself binds. The solve ends
        before the time-out unless the update, a refactorisation (ρ update) or a chunk
        overruns it. Without a deadline (0) ``max_iter`` bounds a runaway solve. The wall
        time is reported in ``solve_time_ms``.

        Settings (``__init__``): termination on the primal and dual residuals only
        (``check_dualgap = False``): OSQP ≥ 1.0 also requires the duality gap within
        eps_abs + eps_rel·|objective terms|, and this QP's objective omits its constant
        (the tracking cost of the nominal), so |objective| ≈ 0 whenever the plan ≈ the
        nominal and that test ran ADMM to max_iter on solutions already accurate to
        eps (polishing then restores the active set exactly). ``adaptive_rho_interval``
        = 25 iterations instead of OSQP's default, a fraction of the measured setup
        time: iteration counts no longer depend on the machine's load.
        """
        t0 = time.perf_counter()
        c0 = time.thread_time()
        cold = y0 is None
        limit = (self.config.cold_time_limit_ms if cold or startup
                 else self.config.time_limit_ms)
        self.prob.update(q=q, l=lower, u=upper, Ax=a_values)
        if cold and x0 is not None:
            # a warm solve keeps OSQP's own last iterate (x, y consistent); a cold one
            # starts from the nominal plan
            self.prob.warm_start(x=x0)
        fraction = self.config.deadline_fraction if self.config.accept_inaccurate else 0.0
        spent = (time.thread_time() - c0) * 1e3
        deadline = spent + fraction * (limit - spent)  # CPU time since c0 [ms]
        iterations, start = 0, spent
        while True:
            size = min(CHUNK_ITERATIONS, self.config.max_iter - iterations)
            # after the first chunk: stop if the next one, at this solve's mean CPU time
            # per iteration so far, would pass the deadline
            if (fraction > 0.0 and iterations
                    and spent + (spent - start) / iterations * size > deadline):
                status = "run time limit reached"
                break
            self.prob.update_settings(max_iter=size)
            res = self.prob.solve(raise_error=False)
            iterations += int(res.info.iter)
            spent = (time.thread_time() - c0) * 1e3
            status = str(res.info.status)
            if status not in _UNFINISHED or iterations >= self.config.max_iter:
                break
        elapsed = (time.perf_counter() - t0) * 1e3
        accepted = (("solved", "solved inaccurate", "maximum iterations reached",
                     "run time limit reached") if self.config.accept_inaccurate
                    else ("solved",))
        if status in accepted and spent > limit:
            status = _time_out(spent, limit)
        ok = status in accepted
        return QpResult(ok, status, np.array(res.x) if ok else None,
                        np.array(res.y) if ok else None, iterations, elapsed)


class QpsolversSolver:
    """Any solver of ``qpsolvers`` (dense inequality form, no warm dual)."""

    def __init__(self, p_upper: Any, name: str, config: TofMpcConfig) -> None:
        p = np.asarray(p_upper)
        import scipy.sparse as sp

        self.p = p + np.triu(p, 1).T
        self.p_sparse = sp.csc_matrix(self.p)
        self.name = name
        self.config = config

    def solve(self, a_dense: np.ndarray, q: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, x0: np.ndarray | None, y0: np.ndarray | None) -> QpResult:
        import qpsolvers
        import scipy.sparse as sp

        hi = upper < INF / 10
        lo = lower > -INF / 10
        g = sp.csc_matrix(np.vstack([a_dense[hi], -a_dense[lo]]))
        h = np.concatenate([upper[hi], -lower[lo]])
        t0 = time.perf_counter()
        c0 = time.thread_time()
        try:
            x = qpsolvers.solve_qp(self.p_sparse, q, g, h, solver=self.name, initvals=x0)
        except Exception as exc:  # solver errors are reported, not raised, in the loop
            return QpResult(False, f"{self.name} error: {exc}", None, None)
        dt = (time.perf_counter() - t0) * 1e3
        cpu = (time.thread_time() - c0) * 1e3
        if x is None:
            return QpResult(False, f"{self.name}: no solution", None, None, 0, dt)
        if cpu > self.config.cold_time_limit_ms:
            return QpResult(False, _time_out(cpu, self.config.cold_time_limit_ms), None,
                            None, 0, dt)
        return QpResult(True, "solved", np.asarray(x), None, 0, dt)


class TofMpc(Controller):
    """Linear time-varying MPC keeping TOF_i ≥ TOF_min,i over the horizon (module doc)."""

    name: ClassVar[str] = "tof_mpc"
    config_class: ClassVar[type[ControllerConfig]] = TofMpcConfig

    def __init__(self, config: TofMpcConfig, context: ControllerContext) -> None:
        super().__init__(config, context)
        self.cfg = config
        nq = context.nq
        self.nq = nq
        self.nu = 3 + nq
        n = config.horizon_nodes
        self.n = n
        dt0 = context.control_dt if config.first_interval_control else config.node_dt
        self.dts = np.full(n, config.node_dt)
        self.dts[0] = dt0
        #: Δt_c: one control period, at most the first interval [s]
        self.dt_cmd = min(context.control_dt, float(self.dts[0]))
        times = np.concatenate([[0.0], np.cumsum(self.dts)])
        self.times = times
        # prediction matrices (nodes 1..N as rows 0..N-1, intervals j as columns)
        sv = np.zeros((n, n))
        sq = np.zeros((n, n))
        for k in range(1, n + 1):
            for j in range(k):
                sv[k - 1, j] = self.dts[j]
                sq[k - 1, j] = self.dts[j] * (times[k] - times[j + 1]) + 0.5 * self.dts[j] ** 2
        self.sv, self.sq = sv, sq
        self.q_min = np.asarray(context.arm.q_min, dtype=float)
        self.q_max = np.asarray(context.arm.q_max, dtype=float)
        self.qd_max = np.asarray(context.arm.qd_max, dtype=float)
        self.qdd_max = np.asarray(context.arm.qdd_max, dtype=float)
        self._hold_decel = np.asarray(config.hold_decel, dtype=float)
        lin_nodes = min(config.arm_linearisation_nodes, n)
        self.lin_nodes = np.unique(np.round(np.linspace(0, n - 1, lin_nodes)).astype(int))
        self.lin_of_node = np.searchsorted(self.lin_nodes, np.arange(n), side="right") - 1
        self._build_structure()
        if config.solver == "osqp":
            self.solver: Any = OsqpSolver(self.p_upper, self.a_mask, self.n_rows, config)
        else:
            self.solver = QpsolversSolver(self.p_upper, config.solver.split(":", 1)[1], config)
        self.reset()

    # ----------------------------------------------------------------- QP structure
    def _build_structure(self) -> None:
        n, nu, nq = self.n, self.nu, self.nq
        cfg = self.cfg
        self.i_u = 0
        self.i_s = n * nu
        self.i_t = self.i_s + 4 * n
        self.i_sq = self.i_t + 4 * n
        #: stopping reserve (eq. M2): 4 rows and 4 slacks per node, none when off
        ns = 4 * n if cfg.stop_time > 0.0 else 0
        self.n_stop = ns
        self.i_ss = self.i_sq + nq
        #: deep tier (eq. M5): 4 slacks per node below the deep floor, none when off
        nd = 4 * n if cfg.deep_floor_fraction > 0.0 else 0
        self.n_deep = nd
        self.i_sd = self.i_ss + ns
        self.n_var = self.i_sd + nd
        # s' = c z with c = ρ / ρ': z costs ρ_k like s does, so ‖q‖∞ (and with it OSQP's
        # relative tolerance eps_rel ‖q‖∞ on the dual residual) is unchanged; a plain s'
        # at ρ' loosened it so far that the warm-started "hold" passed as optimal
        self.deep_scale = cfg.rho_slack / cfg.rho_deep
        #: eq. M5: s ≤ (1 − f_d) TOF_min^preset, per load row [kN] (the rest is s')
        self._deep_width = np.tile((1.0 - cfg.deep_floor_fraction)
                                   * np.asarray(cfg.tof_min, dtype=float), n) * KN
        # rows: loads (4n): TOF + s + t >= target, xi box (3n), qd box (nq n),
        # q lower (nq n), q upper (nq n), u box (nu n), s >= 0 and
        # 0 <= t <= target - TOF_min (8n), s_q >= 0 (nq); stopping reserve
        # TOF^stop + s_s >= floor (4n) and s_s >= 0 (4n); deep tier s' >= 0 (4n)
        rows = {}
        r = 0
        for key, size in (("load", 4 * n), ("xi", 3 * n), ("qd", nq * n),
                          ("qlo", nq * n), ("qhi", nq * n), ("u", nu * n), ("st", 8 * n),
                          ("sq", nq), ("stop", ns), ("ss", ns), ("sd", nd)):
            rows[key] = slice(r, r + size)
            r += size
        self.rows = rows
        self.n_rows = r
        self._hard_rows = np.concatenate([np.arange(r_.start, r_.stop) for r_ in
                                          (rows["xi"], rows["qd"], rows["u"])])
        # cost: tracking of xi_k and qd_k (k = 1..N), accel regularisation, sigma
        w_node = self.dts  # weight of node k = length of the interval ending there
        p = np.zeros((self.n_var, self.n_var))
        w_xi = np.asarray(cfg.w_twist)
        w_qd = np.asarray(cfg.w_arm)
        m_track = self.sv.T @ np.diag(w_node) @ self.sv  # (n, n) over intervals
        for c in range(3):
            idx = np.arange(n) * nu + c
            p[np.ix_(idx, idx)] += 2.0 * w_xi[c] * m_track
        for c in range(nq):
            idx = np.arange(n) * nu + 3 + c
            p[np.ix_(idx, idx)] += 2.0 * w_qd[c] * m_track
        w_u = np.concatenate([cfg.w_accel, cfg.w_arm_accel])
        for j in range(n):
            for c in range(nu):
                p[j * nu + c, j * nu + c] += 2.0 * w_u[c] * self.dts[j]
        for k in range(n):
            for i in range(4):
                p[self.i_t + 4 * k + i, self.i_t + 4 * k + i] += cfg.w_sigma * w_node[k]
                p[self.i_s + 4 * k + i, self.i_s + 4 * k + i] += cfg.slack_quadratic
        for c in range(nq):
            p[self.i_sq + c, self.i_sq + c] += cfg.slack_quadratic
        for c in range(ns):
            p[self.i_ss + c, self.i_ss + c] += cfg.slack_quadratic
        for c in range(nd):
            p[self.i_sd + c, self.i_sd + c] += cfg.slack_quadratic * self.deep_scale ** 2
        self.m_track = m_track
        self.w_node = w_node
        # constant parts of A
        a = np.zeros((self.n_rows, self.n_var))
        lower_tri = np.tril(np.ones((n, n)))  # node k (row) depends on intervals j <= k
        mask = np.zeros_like(a, dtype=bool)
        for k in range(n):
            for i in range(4):
                cols = np.arange((k + 1) * nu)
                mask[rows["load"].start + 4 * k + i, cols] = True
                a[rows["load"].start + 4 * k + i, self.i_s + 4 * k + i] = 1.0
                a[rows["load"].start + 4 * k + i, self.i_t + 4 * k + i] = 1.0
                if nd:
                    a[rows["load"].start + 4 * k + i, self.i_sd + 4 * k + i] = self.deep_scale
                if ns:
                    mask[rows["stop"].start + 4 * k + i, cols] = True
                    a[rows["stop"].start + 4 * k + i, self.i_ss + 4 * k + i] = 1.0
        for k in range(n):
            for c in range(3):
                a[rows["xi"].start + 3 * k + c, np.arange(n) * nu + c] = self.sv[k]
            for c in range(nq):
                a[rows["qd"].start + nq * k + c, np.arange(n) * nu + 3 + c] = self.sv[k]
                a[rows["qlo"].start + nq * k + c, np.arange(n) * nu + 3 + c] = self.sq[k]
                a[rows["qhi"].start + nq * k + c, np.arange(n) * nu + 3 + c] = self.sq[k]
                a[rows["qlo"].start + nq * k + c, self.i_sq + c] = 1.0
                a[rows["qhi"].start + nq * k + c, self.i_sq + c] = -1.0
        a[rows["u"], : n * nu] = np.eye(n * nu)
        a[rows["st"], self.i_s: self.i_s + 8 * n] = np.eye(8 * n)
        a[rows["sq"], self.i_sq: self.i_sq + nq] = np.eye(nq)
        a[rows["ss"], self.i_ss: self.i_sd] = np.eye(ns)
        a[rows["sd"], self.i_sd:] = np.eye(nd)
        mask |= a != 0.0
        del lower_tri
        self.a_const = a
        # change of variables u = T_u v + u_off: the solver works on the node velocities
        # v_k = (ξ_{k+1}, q̇_{k+1}), u_j = (v_j − v_{j−1})/Δt_j with v_{−1} = (ξ_0, q̇_0).
        # The tracking Hessian becomes diagonal (ADMM converges far faster than on the
        # accelerations, whose prefix sums make it dense and ill-conditioned).
        d_n = np.diag(1.0 / self.dts) - np.diag(1.0 / self.dts[1:], -1)
        self.t_u = np.kron(d_n, np.eye(nu))
        t_full = np.eye(self.n_var)
        t_full[: n * nu, : n * nu] = self.t_u
        self.t_full = t_full
        p_v = t_full.T @ p @ t_full
        self.p_full_u = p
        self.p_full = p_v
        self.p_upper = np.triu(p_v)
        mask_v = (mask.astype(float) @ np.abs(t_full)) != 0.0
        self.a_mask = mask_v
        self.a_index = np.flatnonzero(mask_v.T)  # CSC order of the fixed pattern
        q_lin = np.zeros(self.n_var)
        # exact penalty, heavier on the near nodes: ρ_k = ρ (2 − k/(N−1)). With equal
        # weights Σ_k s_k is path-independent when every node is violated (the loads are
        # affine in ξ̇ and Σ Δt ξ̇ = ξ_N − ξ_0), so "violate now, recover later" plans
        # would tie with holding; re-planning would then never recover.
        decay = 2.0 - np.arange(n) / max(n - 1, 1)
        q_lin[self.i_s: self.i_s + 4 * n] = cfg.rho_slack * np.repeat(decay, 4)
        q_lin[self.i_sq: self.i_sq + nq] = cfg.rho_joint
        q_lin[self.i_ss: self.i_sd] = cfg.rho_slack * np.repeat(decay, 4) if ns else 0.0
        # ρ'_k s' = ρ' c z = ρ_k z
        q_lin[self.i_sd:] = cfg.rho_slack * np.repeat(decay, 4) if nd else 0.0
        self.q_const = q_lin

    def reset(self) -> None:
        self._u_prev: np.ndarray | None = None
        self._start_short = np.zeros(4, dtype=bool)  # eq. M4 state
        self._x_prev: np.ndarray | None = None
        self._y_prev: np.ndarray | None = None
        self._converged = False  # a solve has converged since reset (start-up over)
        self._failures = 0

    # ----------------------------------------------------------------- prediction
    def rollout(self, xi0: np.ndarray, q0: np.ndarray, qd0: np.ndarray, psi0: float,
                u: np.ndarray) -> dict[str, np.ndarray]:
        """Node states k = 1..N (rows) for accelerations u (N, 3+nq)."""
        a_xi, a_q = u[:, :3], u[:, 3:]
        xi = xi0[None, :] + _mm(self.sv, a_xi)
        qd = qd0[None, :] + _mm(self.sv, a_q)
        q = q0[None, :] + self.times[1:, None] * qd0[None, :] + _mm(self.sq, a_q)
        psi = psi0 + self.times[1:] * xi0[2] + _mv(self.sq, a_xi[:, 2])
        return {"xi": xi, "qd": qd, "q": q, "psi": psi}

    def _arm_wrenches(self, orientation: np.ndarray, roll: dict[str, np.ndarray],
                      u: np.ndarray) -> tuple[np.ndarray, list[Any]]:
        """Wrench per node (first-order from the nearest earlier linearisation node)."""
        arm = self.context.arm
        lins = []
        for m in self.lin_nodes:
            rot = rotation_from_angles(orientation[0], orientation[1], roll["psi"][m])
            lins.append(arm.linearise(roll["q"][m], roll["qd"][m], u[m, 3:], rot,
                                      roll["xi"][m], u[m, :3]))
        wrench = np.zeros((self.n, 6))
        per_node = []
        for k in range(self.n):
            li = self.lin_of_node[k]
            m = self.lin_nodes[li]
            lin = lins[li]
            if k == m:
                wrench[k] = lin.wrench
            else:
                wrench[k] = (lin.wrench + lin.d_q @ (roll["q"][k] - roll["q"][m])
                             + lin.d_qd @ (roll["qd"][k] - roll["qd"][m])
                             + lin.d_qdd @ (u[k, 3:] - u[m, 3:])
                             + lin.d_xi @ (roll["xi"][k] - roll["xi"][m])
                             + lin.d_xi_dot @ (u[k, :3] - u[m, :3])
                             + lin.d_orientation[:, 2] * (roll["psi"][k] - roll["psi"][m]))
            per_node.append(lin)
        return wrench, per_node

    def predict_loads(self, cycle: Cycle, u: np.ndarray, xi0: Any = None, qd0: Any = None
                      ) -> tuple[LoadEvaluation, dict[str, np.ndarray], list[Any]]:
        """Nonlinear loads at nodes 1..N for the plan u (N, 3+nq) from the cycle's state."""
        obs = cycle.obs
        xi0 = cycle.previous.twist if xi0 is None else np.asarray(xi0, dtype=float)
        qd0 = cycle.previous.arm_qd if qd0 is None else np.asarray(qd0, dtype=float)
        roll = self.rollout(xi0, np.asarray(obs.arm_q, dtype=float), qd0,
                            float(cycle.orientation[2]), u)
        wrench, lins = self._arm_wrenches(cycle.orientation, roll, u)
        o = np.repeat(cycle.orientation[None, :], self.n, axis=0)
        o[:, 2] = roll["psi"]
        ev = self.context.loads.evaluate_many(o, roll["xi"], u[:, :3], wrench)
        return ev, roll, lins

    def _nominal_plan(self, xi0: np.ndarray, qd0: np.ndarray, nominal: Command) -> np.ndarray:
        """The nominal, rate-limited by a_max and q̈_max, as an acceleration plan."""
        u = np.zeros((self.n, self.nu))
        xi, qd = xi0.copy(), qd0.copy()
        a_lim = np.concatenate([self.a_max, self.qdd_max])
        target = np.concatenate([nominal.twist, nominal.arm_qd])
        state = np.concatenate([xi, qd])
        for j in range(self.n):
            a = np.clip((target - state) / self.dts[j], -a_lim, a_lim)
            u[j] = a
            state = state + self.dts[j] * a
        return u

    # ----------------------------------------------------------------- the cycle
    def compute(self, cycle: Cycle) -> ControlOutput:
        cfg = self.cfg
        n, nu = self.n, self.nu
        obs = cycle.obs
        xi0 = np.clip(cycle.previous.twist, -self.v_max, self.v_max)
        qd0 = np.clip(cycle.previous.arm_qd, -self.qd_max, self.qd_max)
        q0 = np.asarray(obs.arm_q, dtype=float)
        nominal = cycle.nominal
        xi_nom = np.clip(nominal.twist, -self.v_max, self.v_max)
        qd_nom = np.clip(nominal.arm_qd, -self.qd_max, self.qd_max)
        nominal = Command(xi_nom, qd_nom)
        u_nom = self._nominal_plan(xi0, qd0, nominal)
        if self._u_prev is None:
            u_ref = u_nom.copy()
        else:
            head = self._u_prev[1:2] if self.cfg.first_interval_control else self._u_prev[1:]
            tail = self._u_prev[1:] if self.cfg.first_interval_control else self._u_prev[-1:]
            u_ref = np.vstack([head, tail])[:n] if n > 1 else self._u_prev.copy()
        info: dict[str, Any] = {}
        result: QpResult | None = None
        for _ in range(cfg.sqp_iterations):
            ev, _roll, lins = self.predict_loads(cycle, u_ref, xi0, qd0)
            u_cur = u_nom[0] if self._u_prev is None else self._u_prev[0]
            l_mat, c_vec = self._load_model(ev, lins, u_ref, cycle, u_cur)
            v0 = np.concatenate([xi0, qd0])
            # the direction asked for: the sign of the nominal, else of the motion (the
            # one-sided terms of eqs. M2 and M4)
            target = np.concatenate([nominal.twist, nominal.arm_qd])
            direction = np.sign(np.where(np.abs(target) > 1e-6, target, v0))
            stop = None
            # eq. M2 while the operator is not braking (a brake is the regular rows' job:
            # the reserve would ask it to be harder)
            braking = bool(np.any(np.abs(nominal.twist) < np.abs(xi0) - 1e-3))
            if self.n_stop and not braking:
                l_s, c_s = self._stop_model(v0, direction)
                stop = (l_s, c_s, c_s + _mv(l_s, u_ref.reshape(-1)))
            freeze = (self._start_inhibit(ev.tof[0], u_ref[0], xi0, direction[:3])
                      if cfg.start_floor_fraction > 0.0 else None)
            a_u, q_u, lower_u, upper_u = self._assemble(l_mat, c_vec, xi0, qd0, q0,
                                                        nominal, u_nom, ev.tof, stop,
                                                        freeze)
            z_off = np.zeros(self.n_var)
            z_off[: nu] = -v0 / self.dts[0]
            a_dense = a_u.copy()
            a_dense[:, : n * nu] = self._times_t(a_u[:, : n * nu])
            shift = _mv(a_u[:, :nu], z_off[:nu])
            lower, upper = lower_u - shift, upper_u - shift
            g = q_u + _mv(self.p_full_u[:, :nu], z_off[:nu])
            q_vec = g.copy()
            q_vec[: n * nu] = self._times_t(g[None, : n * nu])[0]
            x0, y0 = self._warm(u_ref, v0)
            if isinstance(self.solver, OsqpSolver):
                result = self.solver.solve(a_dense.T.ravel()[self.a_index], q_vec, lower,
                                           upper, x0, y0, startup=not self._converged)
            else:
                result = self.solver.solve(a_dense, q_vec, lower, upper, x0, y0)
            info.update(status=result.status, iterations=result.iterations,
                        qp_time_ms=result.solve_time_ms)
            if not result.ok or result.x is None:
                return self._fallback(f"QP not solved: {result.status}", ev, u_ref, xi0,
                                      qd0, info)
            # hard constraints only (velocity and acceleration boxes: what the command is
            # made of); load and joint-limit rows are soft by construction (slacks)
            # (OSQP's own criterion: ‖Ax − z‖∞ ≤ eps_abs + eps_rel ‖Ax‖∞ over all rows;
            # the command is clipped to the boxes anyway, this catches garbage)
            hard = self._hard_rows
            ax_all = _mv(a_dense, result.x)
            ax = ax_all[hard]
            scale = cfg.eps_rel * float(np.max(np.abs(ax_all)))
            resid = np.concatenate([np.maximum(lower[hard] - ax - scale, 0.0),
                                    np.maximum(ax - upper[hard] - scale, 0.0)])
            if not np.all(np.isfinite(result.x)) or float(resid.max()) > cfg.constraint_tol:
                return self._fallback(f"QP solution violates constraints by "
                                      f"{float(resid.max()):.3g}", ev, u_ref, xi0, qd0, info)
            x_v = result.x
            x = x_v.copy()
            v_blocks = x_v[: n * nu].reshape(n, nu)
            u_blocks = np.diff(np.vstack([v0[None, :], v_blocks]), axis=0) / self.dts[:, None]
            x[: n * nu] = u_blocks.reshape(-1)
            u_ref = x[: n * nu].reshape(n, nu)
        assert result is not None and result.x is not None
        u = x[: n * nu].reshape(n, nu)
        self._u_prev = u
        self._x_prev = x_v
        self._y_prev = result.y
        self._converged = self._converged or result.status == "solved"
        self._failures = 0
        # command: the plan's share of the nominal's step one control period ahead
        # (``_command_velocity``: exactly the nominal when the plan is the nominal plan),
        # within the drive limits and the velocity boxes
        dt_cmd = self.dt_cmd
        first_twist, first_arm = self._nominal_first(xi0, nominal, qd0)
        step = dt_cmd * np.concatenate([self.a_max, self.qdd_max])
        v0 = np.concatenate([xi0, qd0])
        v_first = np.concatenate([first_twist, first_arm])
        v_cmd = self._command_velocity(v0, v_first, u[0], u_nom[0], dt_cmd)
        # a plan held down by eq. M3 slows at its own rate: its node-1 velocity is past
        # the nominal only because of the ramp r_1, and the nominal's step (a ramped
        # stop's next value, a fraction of the rate the nominal keeps up) is not followed
        # — "at the cap" includes a node-1 velocity past it (ADMM's tolerance: a plan
        # 4 mm/s over the cap fell back to the share formula, which followed the ramp
        # at up to a_max, and diagonal variants 105 and 280 lifted their rear wheel);
        # the command then slows at the plan's rate, and at least at a_h
        at_cap = np.isfinite(self._hold_cap1) & (
            np.abs(v_blocks[0, :3]) > self._hold_cap1 - 1e-3)
        own = v0[:3] + dt_cmd * u[0, :3]
        slower = np.sign(v0[:3]) * np.maximum(np.abs(v0[:3]) - dt_cmd * self._hold_decel, 0.0)
        own = np.where(v0[:3] > 0.0, np.minimum(own, slower), np.maximum(own, slower))
        v_cmd[:3] = np.where(at_cap, own, v_cmd[:3])
        v_cmd = np.clip(v_cmd, v0 - step, v0 + step)
        v_cmd = np.clip(v_cmd, self._box_lo, self._box_hi)
        command = self.clip_command(v_cmd[:3], v_cmd[3:])
        loads_plan = (c_vec + _mv(l_mat, u.reshape(-1))).reshape(n, 4)  # [N]
        slack = x[self.i_s: self.i_s + 4 * n]
        if self.n_deep:
            slack = slack + self.deep_scale * x[self.i_sd: self.i_sd + 4 * n]  # s + s'
        shortfall = x[self.i_t: self.i_t + 4 * n]
        nominal_loads = (c_vec + _mv(l_mat, u_nom.reshape(-1))).reshape(n, 4)
        dev = np.abs(np.concatenate([command.twist - self._nominal_first(xi0, nominal)[0],
                                     command.arm_qd - self._nominal_first(xi0, nominal,
                                                                          qd0)[1]]))
        limited = bool(dev.max() > 1e-4) and (
            bool(np.any(nominal_loads < self.tof_opt[None, :] - 1.0))
            or bool(np.any(slack > 1e-4)) or bool(np.any(shortfall > 1e-4)))
        info.update(slack_kN=float(slack.max()), sigma_shortfall_kN=float(shortfall.max()),
                    plan_loads=loads_plan, nominal_plan_loads=nominal_loads)
        return ControlOutput(command, limited=limited, plan_min_loads=loads_plan.min(axis=1),
                             info=info)

    @staticmethod
    def _command_velocity(v0: np.ndarray, v_first: np.ndarray, u0: np.ndarray,
                          u0_nom: np.ndarray, dt_cmd: float) -> np.ndarray:
        """v_c of the module docstring: the plan's share w of the nominal's step."""
        big = np.abs(u0_nom) > 1e-9
        w = np.ones_like(u0)
        w[big] = np.clip(u0[big] / u0_nom[big], 0.0, 1.0)
        return v0 + w * (v_first - v0) + dt_cmd * (u0 - w * u0_nom)

    def _fallback(self, reason: str, ev: LoadEvaluation, u_ref: np.ndarray, xi0: np.ndarray,
                  qd0: np.ndarray, info: dict[str, Any]) -> ControlOutput:
        """An unsolved QP: the last plan shifted by one period (``u_ref``, whose loads
        ``ev`` were just evaluated on the current state) stands in for up to
        ``fallback_cycles`` cycles while its loads stay ≥ min(``fallback_load_fraction``
        × TOF_min, its own first-node load) per wheel — a wheel already below that floor
        is no worse at any later node (a machine resting low, or planning with an
        announced log, keeps its task through a single time-out); otherwise the fault
        (the supervisor latches the controlled stop)."""
        cfg = self.cfg
        self._failures += 1
        tof = np.asarray(ev.tof, dtype=float)
        floor = cfg.fallback_load_fraction * np.asarray(self.tof_min, dtype=float)
        bound = np.minimum(floor, tof[0] - FALLBACK_TOL_N)  # no worse than now
        usable = (self._u_prev is not None and self._failures <= cfg.fallback_cycles
                  and bool(np.all(np.isfinite(tof))) and bool(np.all(tof >= bound[None, :])))
        if not usable:
            self.reset()
            return ControlOutput(Command.stop(self.nq), fault=reason, info=info)
        v_cmd = np.concatenate([xi0, qd0]) + self.dt_cmd * u_ref[0]
        v_cmd = np.clip(v_cmd, self._box_lo, self._box_hi)
        self._u_prev = u_ref  # the next cycle shifts it again (the solver stays warm)
        info.update(fallback=reason, fallback_cycle=self._failures)
        return ControlOutput(self.clip_command(v_cmd[:3], v_cmd[3:]), limited=True,
                             plan_min_loads=tof.min(axis=1), info=info)

    def _nominal_first(self, xi0: np.ndarray, nominal: Command,
                       qd0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The nominal command after rate limiting over one control period."""
        dt = self.dt_cmd
        twist = xi0 + np.clip((nominal.twist - xi0) / dt, -self.a_max, self.a_max) * dt
        if qd0 is None:
            return twist, nominal.arm_qd
        arm = qd0 + np.clip((nominal.arm_qd - qd0) / dt, -self.qdd_max, self.qdd_max) * dt
        return twist, arm

    def _load_model(self, ev: LoadEvaluation, lins: list[Any], u_ref: np.ndarray,
                    cycle: Cycle, u_cur: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Affine loads TOF (4N) = c + L u (u flattened (N·nu)) about the reference [N],
        with the dynamic factor κ of eq. M1 on the direct acceleration terms about
        ``u_cur`` (the acceleration being executed, (nu,))."""
        n, nu, nq = self.n, self.nu, self.nq
        d_w = ev.d_wrench  # (n, 4, 6)
        w_q = np.stack([lin.d_q for lin in lins])
        w_qd = np.stack([lin.d_qd for lin in lins])
        w_qdd = np.stack([lin.d_qdd for lin in lins])
        w_xi = np.stack([lin.d_xi for lin in lins])
        w_xid = np.stack([lin.d_xi_dot for lin in lins])
        w_psi = np.stack([lin.d_orientation[:, 2] for lin in lins])
        g_xi = ev.d_xi + np.einsum("kiw,kwc->kic", d_w, w_xi)
        g_q = np.einsum("kiw,kwc->kic", d_w, w_q)
        g_qd = np.einsum("kiw,kwc->kic", d_w, w_qd)
        g_psi = ev.d_orientation[:, :, 2] + np.einsum("kiw,kw->ki", d_w, w_psi)
        h_xid = ev.d_xi_dot + np.einsum("kiw,kwc->kic", d_w, w_xid)
        h_qdd = np.einsum("kiw,kwc->kic", d_w, w_qdd)
        lmat = np.zeros((n, 4, n, nu))
        lmat[:, :, :, :3] += g_xi[:, :, None, :] * self.sv[:, None, :, None]
        lmat[:, :, :, 2] += g_psi[:, :, None] * self.sq[:, None, :]
        lmat[:, :, :, 3:] += (g_q[:, :, None, :] * self.sq[:, None, :, None]
                              + g_qd[:, :, None, :] * self.sv[:, None, :, None])
        idx = np.arange(n)
        lmat[idx, :, idx, :3] += h_xid
        lmat[idx, :, idx, 3:] += h_qdd
        flat = lmat.reshape(4 * n, n * nu)  # a view of lmat
        c = ev.tof.reshape(-1) - _mv(flat, u_ref.reshape(-1))
        kappa = self.cfg.dynamic_factor
        if self.n_stop or self.cfg.start_floor_fraction > 0.0:
            # the rigid model and its direct terms, for eqs. M2 and M4 (before κ,
            # which amends lmat in place: a copy only then)
            self._rigid = (flat.copy() if kappa > 0.0 else flat, c,
                           np.concatenate([h_xid, h_qdd], axis=2))
        if kappa > 0.0 and u_cur is not None:
            # eq. M1: + κ A_k (u_k − u_cur) at every node k (A_k = [h_xid, h_qdd])
            lmat[idx, :, idx, :3] += kappa * h_xid
            lmat[idx, :, idx, 3:] += kappa * h_qdd
            c = c - kappa * (np.einsum("kic,c->ki", h_xid, u_cur[:3])
                             + np.einsum("kic,c->ki", h_qdd, u_cur[3:])).reshape(-1)
        del nq
        return flat, c

    def _stop_model(self, v0: np.ndarray, direction: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Affine stopping-reserve loads TOF^stop (4N) = c_s + L_s u of eq. M2 [N]: the
        loads at node k's state with the accelerations −v_k / T_s instead of u_{k−1},
        from the rigid model (no κ) of the last ``_load_model`` call; v0 = (ξ_0, q̇_0).
        With ``direction`` (the sign of each velocity component, (nu,)), only the
        components whose stop unloads wheel i count in its row (H_k,ic d_c > 0), so no
        motion can raise a reserve by the stop it would need."""
        n, nu = self.n, self.nu
        l_mat, c_vec, h = self._rigid  # h (n, 4, nu): ∂TOF_k/∂u_{k−1}
        inv_t = 1.0 / self.cfg.stop_time
        l_stop = l_mat.reshape(n, 4, n, nu).copy()
        idx = np.arange(n)
        l_stop[idx, :, idx, :] -= h  # the plan's own accelerations do not count
        h_stop = h if direction is None else h * (h * direction[None, None, :] > 0.0)
        # v_k = v0 + Σ_j Δt_j u_j (j < k): −(1/T_s) H_k Δt_j at every earlier block
        l_stop -= inv_t * h_stop[:, :, None, :] * self.sv[:, None, :, None]
        c_stop = c_vec - inv_t * np.einsum("kic,c->ki", h_stop, v0).reshape(-1)
        return l_stop.reshape(4 * n, n * nu), c_stop

    def _floor(self, fraction: float) -> np.ndarray:
        """TOF_min,i − (1 − fraction) TOF_min,i^preset [N] (4,): a floor that moves with
        the load feedback's correction and the sized margins like TOF_min does."""
        return (np.asarray(self.tof_min, dtype=float)
                - (1.0 - fraction) * np.asarray(self.cfg.tof_min, dtype=float))

    def _start_inhibit(self, loads_1: np.ndarray, u_ref_0: np.ndarray, xi0: np.ndarray,
                       sign: np.ndarray) -> np.ndarray:
        """Chassis components held at rest by eq. M4, (3,) bool.

        The loads of a start and a stop at a_h: the reference plan's node-1 loads
        ``loads_1`` [N] with its first accelerations u_ref,0 replaced by −s_c a_h,c
        (``sign`` s_c: the sign of the nominal's ξ_c, else of ξ_0,c), one-sided (only the terms that
        unload a wheel count), from the rigid model of the last ``_load_model``. While a
        wheel is short of the floor, every resting component the nominal would start is
        held. During a planned lift the loads are those with the payload on the tool
        (``start_load_offset``, set by the supervisor), not the announced one the plan
        carries: the stop a start must allow comes before the grip."""
        cfg = self.cfg
        h = self._rigid[2][0, :, :3]  # (4, 3): ∂TOF_1/∂ξ̇
        stop_terms = -h * (sign * self._hold_decel)[None, :]
        loads = (np.asarray(loads_1, dtype=float) - h @ np.asarray(u_ref_0[:3], dtype=float)
                 + np.minimum(stop_terms, 0.0).sum(axis=1)
                 + np.asarray(self.start_load_offset, dtype=float))
        # the floor rises with the margin (load feedback, sized margins) but never falls
        # below f_c TOF_min^preset: a measured load above the model's (the chassis
        # rebounding) does not release the inhibit
        f_c = cfg.start_floor_fraction
        floor = np.maximum(self._floor(f_c), f_c * np.asarray(cfg.tof_min, dtype=float))
        # hysteresis: a wheel once short stays short until it clears the floor by
        # START_HYSTERESIS_N (the floor moves with the load feedback's margin)
        short = loads < floor + START_HYSTERESIS_N * self._start_short
        self._start_short = short
        resting = np.abs(xi0) < 1e-3
        return np.full(3, bool(short.any())) & (sign != 0.0) & resting

    def _assemble(self, l_mat: np.ndarray, c_vec: np.ndarray, xi0: np.ndarray,
                  qd0: np.ndarray, q0: np.ndarray, nominal: Command, u_nom: np.ndarray,
                  ref_loads: np.ndarray | None = None,
                  stop: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                  freeze: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        cfg = self.cfg
        n, nu = self.n, self.nu
        rows = self.rows
        a = self.a_const.copy()
        lk = l_mat * KN
        a[rows["load"], : n * nu] = lk
        lower = np.full(self.n_rows, -INF)
        upper = np.full(self.n_rows, INF)
        if stop is not None:  # eq. M2: TOF^stop + s_s >= TOF_min − (1 − f_s) TOF_min^preset
            a[rows["stop"], : n * nu] = stop[0] * KN
            # no worse than the reference plan where it is already below the floor
            bound = np.minimum(np.tile(self._floor(cfg.stop_floor_fraction), n), stop[2])
            lower[rows["stop"]] = (bound - stop[1]) * KN
            lower[rows["ss"]] = 0.0
        ck = c_vec * KN
        tof_min = np.tile(self.tof_min, n) * KN
        if cfg.relax_to_reference and ref_loads is not None:
            # where the loads are already below TOF_min (first node of the reference
            # plan), require "no worse than now" (hard part, slack s) at every node and
            # recover towards TOF_min through t (σ)
            now = np.asarray(ref_loads).reshape(n, 4)[0] * KN
            bound = np.minimum(tof_min, np.tile(now, n))
        else:
            bound = tof_min
        nominal_loads = ck + _mv(lk, u_nom.reshape(-1))
        tof_opt = np.minimum(np.tile(self.tof_opt, n) * KN,
                             np.maximum(nominal_loads - cfg.sigma_deadband * KN, tof_min))
        lower[rows["load"]] = tof_opt - ck
        # velocity boxes
        if cfg.selective:
            xi_lo = np.minimum(0.0, np.minimum(xi0, nominal.twist))
            xi_hi = np.maximum(0.0, np.maximum(xi0, nominal.twist))
            qd_lo = np.minimum(0.0, np.minimum(qd0, nominal.arm_qd))
            qd_hi = np.maximum(0.0, np.maximum(qd0, nominal.arm_qd))
        else:
            xi_lo, xi_hi = -self.v_max, self.v_max
            qd_lo, qd_hi = -self.qd_max, self.qd_max
        if freeze is not None and freeze.any():
            # eq. M4: the held components stay at rest (|ξ_0| < 1e-3)
            xi_hi = np.where(freeze, np.minimum(xi_hi, np.maximum(xi0, 0.0)), xi_hi)
            xi_lo = np.where(freeze, np.maximum(xi_lo, np.minimum(xi0, 0.0)), xi_lo)
        xi_lo = np.maximum(xi_lo, -self.v_max)
        xi_hi = np.minimum(xi_hi, self.v_max)
        qd_lo = np.maximum(qd_lo, -self.qd_max)
        qd_hi = np.minimum(qd_hi, self.qd_max)
        xi_lo_k = np.tile(xi_lo, (n, 1))
        xi_hi_k = np.tile(xi_hi, (n, 1))
        self._hold_cap1 = np.full(3, np.nan)  # |ξ_1| bound of eq. M3 where it applies
        if cfg.selective and self._hold_decel.any():
            # eq. M3: a chassis motion the nominal slows decays at least at a_h
            # (in the magnitude on ξ_0's side: the first node always at least a_h t_1
            # slower, later nodes not below the nominal unless the ramp is)
            side = np.sign(xi0)
            mag0 = np.abs(xi0)
            nom = side * np.asarray(nominal.twist, dtype=float)  # ξ^nom on ξ_0's side
            slows = (mag0 > 0.0) & (nom < mag0 - 1e-3)
            ramp = np.maximum(mag0[None, :] - self.times[1:, None] * self._hold_decel, 0.0)
            floor = np.minimum(np.maximum(nom, 0.0), ramp[0])
            cap = np.maximum(floor[None, :], ramp)  # |ξ_k| ≤ cap_k (eq. M3)
            for c in np.flatnonzero(slows & (self._hold_decel > 0.0)):
                if side[c] > 0.0:
                    xi_hi_k[:, c] = np.minimum(xi_hi_k[:, c], cap[:, c])
                else:
                    xi_lo_k[:, c] = np.maximum(xi_lo_k[:, c], -cap[:, c])
                self._hold_cap1[c] = cap[0, c]
        # the command (one control period ahead) is clipped to the hull; the plan's
        # first interval carries the decay of eq. M3
        self._box_lo = np.concatenate([xi_lo, qd_lo])
        self._box_hi = np.concatenate([xi_hi, qd_hi])
        lower[rows["xi"]] = (xi_lo_k - xi0[None, :]).reshape(-1)
        upper[rows["xi"]] = (xi_hi_k - xi0[None, :]).reshape(-1)
        lower[rows["qd"]] = np.tile(qd_lo - qd0, n)
        upper[rows["qd"]] = np.tile(qd_hi - qd0, n)
        q_free = q0[None, :] + self.times[1:, None] * qd0[None, :]  # (n, nq)
        qmin = np.where(np.isfinite(self.q_min), self.q_min, -INF)
        qmax = np.where(np.isfinite(self.q_max), self.q_max, INF)
        lower[rows["qlo"]] = (qmin[None, :] - q_free).reshape(-1)
        upper[rows["qhi"]] = (qmax[None, :] - q_free).reshape(-1)
        a_lim = np.tile(np.concatenate([self.a_max, self.qdd_max]), n)
        lower[rows["u"]] = -a_lim
        upper[rows["u"]] = a_lim
        lower[rows["st"]] = 0.0
        if self.n_deep:  # eq. M5
            upper[rows["st"].start: rows["st"].start + 4 * n] = self._deep_width
            lower[rows["sd"]] = 0.0
        upper[rows["st"].start + 4 * n: rows["st"].stop] = tof_opt - bound
        lower[rows["sq"]] = 0.0
        # linear cost: tracking of the rate-limited nominal v_k^nom (nodes 1..N) and
        # regularisation of u − u^nom, so that u = u^nom when no load constraint acts
        q_vec = self.q_const.copy()
        w_v = np.concatenate([cfg.w_twist, cfg.w_arm])
        w_u = np.concatenate([cfg.w_accel, cfg.w_arm_accel])
        v0 = np.concatenate([xi0, qd0])
        v_nom = v0[None, :] + _mm(self.sv, u_nom)  # (n, nu)
        err = v0[None, :] - v_nom  # offsets at u = 0
        lin_track = 2.0 * w_v[None, :] * _mm(self.sv.T, self.w_node[:, None] * err)
        lin_reg = -2.0 * w_u[None, :] * self.dts[:, None] * u_nom
        q_vec[: n * nu] += (lin_track + lin_reg).reshape(-1)
        return a, q_vec, lower, upper

    def _times_t(self, a: np.ndarray) -> np.ndarray:
        """a @ T_u for the block-bidiagonal T_u = kron(D, I) (no BLAS, O(rows·N·nu)):
        column block j is a_j/Δt_j − a_{j+1}/Δt_{j+1}."""
        n, nu = self.n, self.nu
        blocks = a.reshape(a.shape[0], n, nu) / self.dts[None, :, None]
        out = blocks.copy()
        out[:, :-1, :] -= blocks[:, 1:, :]
        return out.reshape(a.shape[0], n * nu)

    def _warm(self, u_ref: np.ndarray, v0: np.ndarray
              ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Solver start (velocity variables) from the reference acceleration plan."""
        v = v0[None, :] + np.cumsum(self.dts[:, None] * u_ref, axis=0)
        x = np.zeros(self.n_var) if self._x_prev is None else self._x_prev.copy()
        x[: self.n * self.nu] = v.reshape(-1)
        return x, (None if self._x_prev is None else self._y_prev)
