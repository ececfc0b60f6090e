"""``tof_mpc``: linear time-varying MPC on the analytic wheel loads (TOF, eq. 112).

One cycle is problem → QP → plan → command:

- ``controller``: ``TofMpc``, the cycle (``Problem`` → ``CycleQp`` → ``Plan``), the
  fallback for an unsolved QP;
- ``config``: ``TofMpcConfig``, the preset keys in sections (horizon, cost, rows,
  solving, real-time policy, fault policy);
- ``horizon``: the prediction grid and the node states of a plan;
- ``linear_model``: the nonlinear loads of a plan and their affine model;
- ``layout``: where each variable block and row family sits;
- ``rows``: the row families, one function each; ``cost``: the objective;
- ``qp``: the fixed structure, the cycle's assembly and the change of variables;
- ``solver``: OSQP (and any ``qpsolvers`` backend) behind one interface;
- ``plan``: ``Plan`` and the command law.

**The QP.** Over N intervals the plan is u_j = (ξ̇_j, q̈_j) (``horizon``), the loads
at nodes 1..N are affine in it about the reference plan (``linear_model``), and

    min  Σ_k Δt_{k-1} [ |ξ_k − ξ_k^nom|²_{W_ξ} + |q̇_k − q̇_k^nom|²_{W_q̇} ]
         + Σ_j Δt_j |u_j − u_j^nom|²_{W_u} + Σ_k ρ_k 1ᵀs_k + ½ μ |s|²
         + ½ w_σ Σ_k Δt_{k-1} |t_k|² + ρ_q Σ s_q
    s.t. TOF_k + s_k + t_k ≥ τ_k = min(TOF_opt, max(TOF_k^nom − δ, TOF_min)),
         0 ≤ t_k ≤ τ_k − b_k,  b_k = TOF_min (or min(TOF_min, TOF_1^ref) with
         ``relax_to_reference``), so s_k = max(0, b_k − TOF_k) at the optimum,
         ξ_k ∈ box_ξ,  q̇_k ∈ box_q̇,  q_min − s_q ≤ q_k ≤ q_max + s_q,
         |ξ̇_j| ≤ a_max,  |q̈_j| ≤ q̈_max,  s, t, s_q ≥ 0,

with (ξ^nom, q̇^nom, u^nom) the nominal rate-limited by a_max and q̈_max (what the drives
can follow): without an active load row the plan is that nominal exactly. Loads in the
QP are in units of the machine's margin, u = TOF_min / 1.5 (1 kN on the reference
machine; ``rows.load_unit``), so its weights act alike on every machine; TOF_min^preset
below is the preset's margin resolved for the machine (``ControllerConfig.for_machine``),
before the supervisor moves a cycle's TOF_min (load feedback, planned lift). ½ Σ t² is σ of
eq. 114 restricted to the loads below TOF_opt and to the shortfall the plan causes beyond
the nominal's own, so a nominal that keeps its loads above TOF_opt is not touched.
Direction selectivity (``selective``): the velocity boxes are the hull of {0, reference,
nominal} per component: a motion that raises the lightest load (retract, lower, slow
down) passes; only what lowers it is limited.

**Dynamic factor** (``dynamic_factor`` κ, eq. M1). The chassis rides on its suspension:
a step in the load transfer (a brake onset, the end of a yaw acceleration) makes its
roll/pitch mode overshoot the rigid model's new load (a lightly damped mode's step
response peaks at 1 + e^{−πζ/√(1−ζ²)}: 1.5–1.7 for ζ = 0.1–0.2). The load change a
change of acceleration causes is counted 1 + κ times, relative to the acceleration the
last plan is executing u_cur::

    TOF_k(u) = c_k + L_k u + κ A_k (u_{k−1} − u_cur),   A_k = [∂TOF_k/∂ξ̇, ∂TOF_k/∂q̈]

(the direct terms only) — the dynamic factor φ of the crane standards (EN 13001-2) in
the same role, affine in u, so the QP keeps its sparsity.

**Stopping reserve** (``stop_time`` T_s > 0, eq. M2). Tracking the loads of the plan is
not enough for a machine that barely stands: driving downhill raises the uphill wheels'
loads while it accelerates, and the brake that must follow unloads them again. Every
node k also carries the loads the machine would have if it began to stop there, every
velocity decaying as u = −v_k / T_s, on the same linearisation::

    TOF_k^stop(u) = TOF_k(u) − A_k u_{k−1} − A_k⁺ v_k(u) / T_s
                  ≥ min(TOF_min − (1 − f_s) TOF_min^preset, TOF_k^stop(u_ref))


soft, with slacks penalised like the TOF_min slacks. *One-sided* (A_k⁺): in wheel i's row
only the components whose stop unloads it count, so the QP cannot raise a reserve by a
motion whose stop would load the wheel. *No worse than now*: where the reference plan is
already below the floor the bound is its own value (braking harder always raises
TOF^stop, so an absolute floor would brake a wheel already short of its reserve); the
reserve only slows the gain of speed it could not shed. *Off while the nominal brakes*
a chassis component: the brake itself is what the TOF_min rows limit.

**Stop priority** (``hold_decel`` a_h > 0, eq. M3). The selective hull lets the plan hold
a motion the nominal slows, and where every brake unloads a wheel already below TOF_min
the exact penalty makes holding the optimum. Where the nominal slows chassis component c
its velocity at node k is boxed to

    |ξ_k,c| ≤ max(min(|ξ^nom_c|⁺, r_1), r_k),   r_k = max(0, |ξ_0,c| − a_h,c t_k),

a hard row: the first interval slows at least at a_h (the part the command executes),
later nodes need not drop below the nominal. The operator's stop is always executed, at
least at a_h (the load rows take the slack), and faster where the loads allow it.

**Start inhibit** (``start_floor_fraction`` f_c > 0, eq. M4). A motion is worth
starting only if its stop will keep the wheels loaded, and no stop the machine makes is
gentler than a_s = max(a_h, a_min): eq. M3's a_h, and a_min = ``stop_decel_min``, at which
the supervisor honours every stop of the operator (``tipguard.control.safety.
honour_slowdown``). The load a stop takes off a wheel does not depend on the speed, so
a wheel that cannot afford the stop at a_s is lifted by every honoured stop once the
machine moves. For a chassis component at rest (|ξ_0,c| < 1 mm/s or mrad/s) the loads of
starting it and stopping it at a_s, one-sided like eq. M2,

    TOF_1^start = TOF_1(u_ref) − H_1 u_ref,0 + Σ_c min(0, −H_1,ic s_c a_s,c)

are compared with the floor max(TOF_min,i − (1 − f_c) TOF_min,i^preset, f_c
TOF_min,i^preset) (it rises with the load feedback's margin, a measured load above the
model's never lowers it), with a hysteresis of ``rows.START_HYSTERESIS_UNITS`` load
units (200 N on the reference machine); a wheel once short is released only after its
check has passed ``rows.START_RELEASE_S`` (0.1 s) of cycles in a row, so one optimistic
cycle of a noisy prediction releases nothing. While a wheel is short every resting
chassis component the nominal would start stays at 0 — all of them: a turn on the
spot, whose rigid-model loads hardly move, scrubs the tyres of a machine resting light
on a wheel — and every moving component whose stop unloads a short wheel is boxed to
the hull {0, ξ_0,c}: it may slow as the load rows allow, never gain speed. The check
stays part of the MPC once the machine moves; it does not brake (a brake the supervisor
forces takes load off the same wheel, and a stop's transfer does not shrink with the
speed it starts from).

**Deep tier** (``deep_floor_fraction`` f_d > 0, eq. M5). The L1 + ½ μ s² penalty is
nearly linear in the shortfall, so a plan may buy a later gain with a deep dip now (start
a slew whose reaction unloads a light wheel at once because the slewed arm loads it a
second later). Each load row's shortfall is split at the deep floor d_i = TOF_min,i −
(1 − f_d) TOF_min,i^preset,

    TOF_k + s_k + s'_k + t_k ≥ τ_k,   0 ≤ s_k ≤ (1 − f_d) TOF_min^preset,   s'_k ≥ 0,

s' penalised ρ'_k 1ᵀs'_k + ½ μ |s'_k|²: a convex, piecewise-linear penalty whose slope
steps from ρ_k + μ s to ρ'_k below d_i. Keep ρ' moderate (≈ 5-10 ρ): the multipliers of
the active rows grow with it and ADMM slows. In the QP s' = (ρ/ρ') z, so z costs ρ_k like
s and OSQP's dual tolerance eps_rel ‖q‖∞ is unchanged (with s' at ρ' itself the looser
tolerance lets a warm-started "hold" pass as optimal).

**Active arm** (``arm_free``, ``w_arm_posture`` w_p; eqs. A1, A2), for machines with no
operator on the arm. A1: with ``selective`` the chassis keeps its hull, but each arm
joint the nominal does not move (|q̇^nom_j| ≤ ``rows.ARM_AT_REST``) is boxed to its full
rate limits,

    −q̇_max,j ≤ q̇_k,j ≤ q̇_max,j,

except against the displacement P_j = Σ Δt_c q̇^nom_j the nominal has asked of it so far:
while the joint is not past the nominal's posture on P_j's side (d_j below), that side
is closed to the hull {0, q̇_0,j} (``rows.free_arm_box``: the free arm does not undo the
task's work). So the plan may swing, lower or retract the boom towards the loaded side
when the load rows ask for it; a joint the nominal moves is slowed or held, never
reversed. The joint-position rows, the acceleration boxes and the supervisor's tool
clearance (C1) hold as for every plan. A2: the arm returns to the
posture the nominal would have reached. With d = q − q^nom the offset the commands sent
so far have added to the nominal's own rates,

    d ← clip(d + Δt_c (q̇_sent − q̇^nom), q − q_max, q − q_min),

the cost gains Σ_k Δt_{k−1} |q_k − q_k^nom|²_{W_p}, q_k − q_k^nom = S_q,k (u − u^nom)_arm +
d (``cost.posture_gradient``): once the load rows are inactive the plan brings d back to
0 (at w_p = 100 /(rad² s) within about a second, at 20 in about five); a joint the
nominal moves keeps only the offset that lags behind it (d_j ← 0 where q̇^nom_j d_j > 0),
so the return never pulls it against the way it is asked to go.
A3 (``free_arm``): each free direction is open only where the posture effect of the
joint, G = ∂TOF/∂F ∂F/∂q, raises the limiting wheel by more than its error over the
declared payload box (``free_arm_mass_error``, ``free_arm_com_error``); the rest,
A2's return included while a wheel is at risk, is closed to the hull {0, q̇_0}; a
free joint stops 5 % of its range short of its limits and does not take the tool down
into the band of 0.1 m above its clearance (C1 would scale the nominal's joints too).
A4: while a wheel's load at node 1 is below its deep floor (M5), a free direction is
also closed where the reaction of starting it, H = ∂TOF/∂F ∂F/∂q̈, unloads that wheel.

**Path preservation** (``path_preserving``, eqs. P1, P2). Limiting the twist per
component changes the route (a turn whose yaw rate is slowed while the speed is kept
drives a wider arc). P1: the twist of node k lies on the line of the nominal twist d,
ξ_k = λ_k d, as two equality rows e_k,iᵀ ξ_k = 0 (e_k,1, e_k,2 ⊥ d in the metric
(v_x, v_y, ℓ ψ̇) of ``tipguard.control.route``) — at every node when ξ_0 is on the
line or at rest (λ_k = λ_0 is then feasible), else at the nodes where the rate-limited
nominal has reached it (the nominal plan is then feasible); off while the start
inhibit holds a component. P2: the command of a plan whose node 1 is on the line is
λ d, λ = min_c ξ_c / d_c over the components d moves (the command law's per-component
result scaled down to its most limited share: no component faster). The route angle of
the command against the nominal is in ``Decision.info["route_angle_rad"]``.

**Faults.** A QP that is not solved (infeasible, solver error, CPU time over
``time_limit_ms``) is a fault; an iteration-limit, deadline or "inaccurate" iterate is
used only if it passes the hard-row check (``accept_inaccurate``, ``constraint_tol``).
The last plan, shifted, stands in for a few cycles (``fallback_cycles``).
"""

from __future__ import annotations

from tipguard.control.mpc.config import TofMpcConfig
from tipguard.control.mpc.controller import TofMpc
from tipguard.control.mpc.plan import Plan
from tipguard.control.mpc.solver import CHUNK_ITERATIONS, QpResult

__all__ = ["CHUNK_ITERATIONS", "Plan", "QpResult", "TofMpc", "TofMpcConfig"]
