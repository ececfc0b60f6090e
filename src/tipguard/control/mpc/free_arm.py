"""The posture-backed free arm (eqs. A3, A4): which way each free arm joint may move.

A joint the nominal leaves still may move in ``tof_mpc_active`` (eq. A1) to keep the
wheels loaded. The load rows alone would let it move wherever the QP's model says a
wheel gains — including gains that come from the *reaction of accelerating* the arm,
not from where its mass goes. Accelerating the boom's payload downwards unloads the
arm mount for as long as the acceleration lasts: the diagonally opposite wheel gains
≈ 1 kN at 1 rad/s² on the reference machine, while the posture it moves to takes load
off that same wheel (≈ 8 kN/rad). Once such a motion runs, stopping it gives the gain
back at once, so the plan keeps it running, and the posture gets worse every cycle,
until a brake or a turn that the margin would have carried lifts the wheel. The
plan's model is also wrong where it matters most for such a motion: the payload's
mass and COM are declared, not known.

So a free joint moves only in a direction whose *posture* effect — the steady load
change per unit of joint travel at the current motion, G = ∂TOF/∂F · ∂F/∂q (4 × nq)
[N/rad, N/m] from node 1's linearisation — raises the wheel that needs it, for every
payload in the declared box::

    s_j G_lj ≥ B_lj,  s_j ∈ {+1, −1}                                                (A3)

    B_ij = e_m |G^p_ij| + (1 + e_m) m̂ g √3 e_c |∂TOF_i/∂M| ‖∂R_p/∂q_j‖_F

with G^p = ∂TOF/∂F · ∂W/∂q the payload weight's own share (its wrench W at the payload
frame origin p, eq. X3 with f = −m̂ g (r31, r32, r33) in {B_C} axes), e_m the relative
mass error, e_c the COM error per axis [m] (a shift δ, |δ| ≤ √3 e_c, of the payload
point moves ∂p/∂q_j by (∂R_p/∂q_j) δ; the moment's derivative changes by at most
‖∂R_p/∂q_j‖ |δ| |f| and the load by |∂TOF_i/∂M| times that; a prismatic joint does not
rotate the payload: no COM term), m̂ the declared payload [kg]. The mass and COM
terms bound the gradient's error over the box (G is affine in m and, for fixed m, in
c). The wheel l that needs it: while the reference plan takes some wheel below
TOF_opt,i, the limiting wheel — the one whose planned load comes closest to (or
furthest below) TOF_min,i over the horizon; the trade against the other wheels is the
load rows' (a motion that raises the limiting wheel and lowers its neighbour, such as
a slew in a turn, is theirs to weigh). For ``RISK_HOLD_S`` after the last wheel came
clear of TOF_opt the hazard has not passed (the swing it set off may still be dying
down): l then ranges over every wheel that was below TOF_opt in that time.

A direction that is not open is closed to the joint's hull {0, q̇_0} (a motion already
running may be slowed, never sped up). This holds for the way back to the nominal's
posture too (eq. A2's return): while a wheel is at risk the return, a motion the
operator asked for earlier and ``tof_mpc`` would have dropped, is made only where its
posture backs it; once the hazard has passed it is open (and moving further away is
not). A free joint also stops short of its limits (``clear_of_limits``) and keeps the
tool above the band over its clearance (``clear_of_ground``, eq. C1).

Near lift-off the reaction decides (eq. A4). Starting a free joint at its acceleration
limit moves every wheel load at once by H_ij q̈_j, H = ∂TOF/∂F · ∂F/∂q̈ (4 × nq)
[N s²/rad, N s²/m] (the same linearisation), and the suspension's overshoot adds to it
(retracting the reference machine's telescope at 0.6 m/s² with the boom over the front
takes ≈ 0.2 kN off the rear wheel in the model; on a perturbed machine resting at
0.5 kN on that wheel the plant's wheel lifted within 0.1 s). Where the posture gain comes
with an opposite reaction, the plan trades the dip now for the gain later; above the
deep floor (eq. M5) that trade is the load rows' to weigh, below it the remaining load is
of the order of the dip itself and a lift-off is at stake. So while a wheel i's load at
node 1 of the reference plan is below its deep floor d_i = TOF_min,i − (1 − f_d)
TOF_min,i^preset, a free direction s_j is open only where its reaction does not unload
that wheel::

    s_j H_ij ≥ 0  for every i with TOF_1,i < d_i                                     (A4)

(closed as in A3: a motion already running may be slowed, which unloads nothing).
The chassis state, slope and IMU bias enter G through the linearisation at the
measured state; their error on G is not bounded here (the slope error moves the
weight's direction by a few degrees: a few per cent of G^p).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.physics.arm import tool_height
from tipguard.physics.orientation import gravity_row
from tipguard.physics.tool_force import tool_force_wrench_jacobian

#: forward-difference step of the payload frame's posture derivatives [rad, m]
POSE_FD_STEP = 1e-6
#: a wheel counts as at risk for this long after its loads were last below TOF_opt [s]:
#: the hazard has passed only when the swing it set off has died down (the load
#: feedback's dip hold, eq. L5, holds a dip as long)
RISK_HOLD_S = 1.0
#: a free joint stops this share of its range short of a joint limit [-]
LIMIT_CLEARANCE_SHARE = 0.05
#: a free joint keeps the tool this far above the tool clearance h_c (eq. C1) [m]
TOOL_BAND_M = 0.1
#: ... and a motion that would take it lower slows at this share of q̈_max [-]
TOOL_DECEL_SHARE = 0.5


@dataclass(frozen=True)
class PayloadBox:
    """The declared payload and its uncertainty box (eq. A3).

    Attributes:
        mass: m̂, the declared payload mass [kg].
        mass_error: e_m, relative half-width of the mass [-].
        com_error: e_c, half-width of the COM per axis of the payload frame [m].
    """

    mass: float
    mass_error: float
    com_error: float


def payload_jacobians(arm, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(∂p/∂q (3, nq) [m/rad, m/m], ‖∂R_p/∂q_j‖_F (nq,) [1/rad, 1/m]) of the payload
    frame at posture q, by forward differences of ``ArmModel.payload_pose``."""
    q = np.asarray(q, dtype=float)
    p0, r0 = arm.payload_pose(q)
    jac = np.empty((3, q.size))
    rot = np.empty(q.size)
    for j in range(q.size):
        dq = q.copy()
        dq[j] += POSE_FD_STEP
        p, r = arm.payload_pose(dq)
        jac[:, j] = (p - p0) / POSE_FD_STEP
        rot[j] = float(np.linalg.norm(r - r0)) / POSE_FD_STEP
    return jac, rot


def posture_effect(d_wrench: np.ndarray, d_q: np.ndarray) -> np.ndarray:
    """G = ∂TOF/∂F · ∂F/∂q (4, nq) [N/rad, N/m]: the loads' steady change per unit of
    joint travel (``d_wrench`` (4, 6), ``d_q`` (6, nq))."""
    return np.asarray(d_wrench, dtype=float) @ np.asarray(d_q, dtype=float)


def gradient_bound(d_wrench: np.ndarray, arm, q: np.ndarray, orientation: np.ndarray,
                   box: PayloadBox) -> np.ndarray:
    """B (4, nq) of eq. A3: the largest error of G over the declared payload box."""
    d_wrench = np.asarray(d_wrench, dtype=float)
    r31, r32, r33 = gravity_row(float(orientation[0]), float(orientation[1]),
                                float(orientation[2]))
    weight = -box.mass * arm.g * np.array([r31, r32, r33])
    jac, rot = payload_jacobians(arm, q)
    g_pay = d_wrench @ tool_force_wrench_jacobian(weight, jac)
    moment = np.linalg.norm(d_wrench[:, 3:], axis=1)  # |∂TOF_i/∂M| (4,)
    com = ((1.0 + box.mass_error) * box.mass * arm.g * np.sqrt(3.0) * box.com_error
           * np.outer(moment, rot))
    return box.mass_error * np.abs(g_pay) + com


def open_directions(gradient: np.ndarray, bound: np.ndarray, at_risk: np.ndarray,
                    offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(up, down) (nq,) bools: the joint may move in +q (resp. −q). With wheels to
    raise (``at_risk``, ``wheels_to_raise``), where eq. A3 backs the direction for each;
    else back towards the nominal's posture only (offset d = q − q^nom: back is −sign d;
    eq. A2's return once the hazard has passed)."""
    risk = np.asarray(at_risk, dtype=bool)
    offset = np.asarray(offset, dtype=float)
    if not risk.any():
        return offset < 0.0, offset > 0.0
    g, b = np.asarray(gradient)[risk], np.asarray(bound)[risk]
    return np.all(g >= b, axis=0), np.all(-g >= b, axis=0)


def reaction_backed(reaction: np.ndarray, tof: np.ndarray, deep_floor: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(up, down) (nq,) bools of eq. A4: with ``reaction`` H (4, nq), the loads
    ``tof`` (4,) [N] at node 1 and the deep floors d (4,) [N], the directions whose
    reaction does not unload any wheel below its deep floor (all open if none is)."""
    deep = np.asarray(tof, dtype=float) < np.asarray(deep_floor, dtype=float)
    h = np.asarray(reaction, dtype=float)[deep]
    return np.all(h >= 0.0, axis=0), np.all(h <= 0.0, axis=0)


def clear_of_limits(q0: np.ndarray, qd0: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                    qdd_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(up, down) (nq,) bools: a free joint may move towards q_max (resp. q_min) while
    its stopping point q_0 + q̇_0 |q̇_0| / (2 q̈_max) lies more than
    ``LIMIT_CLEARANCE_SHARE`` × (q_max − q_min) inside the limit. A heavy boom run into
    its end stop stops in an instant, and the impulse sets the chassis swinging on its
    springs; the nominal's own motions keep the joint-limit rows alone."""
    q0, qd0 = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)
    clearance = LIMIT_CLEARANCE_SHARE * (np.asarray(q_max) - np.asarray(q_min))
    stop = q0 + qd0 * np.abs(qd0) / (2.0 * np.asarray(qdd_max, dtype=float))
    return stop < np.asarray(q_max) - clearance, stop > np.asarray(q_min) + clearance


def tool_height_rates(arm, q: np.ndarray, z_c: float) -> tuple[float, np.ndarray]:
    """(h, ∂h/∂q (nq,) [m/rad, m/m]): the tool's working point's height above the ground
    plane of the tyre contacts, h = p_z + z_C in {B_C} (eq. C1), and its derivatives by
    forward differences."""
    q = np.asarray(q, dtype=float)
    h = tool_height(arm, q, z_c)
    rates = np.empty(q.size)
    for j in range(q.size):
        dq = q.copy()
        dq[j] += POSE_FD_STEP
        rates[j] = (tool_height(arm, dq, z_c) - h) / POSE_FD_STEP
    return h, rates


def clear_of_ground(height: float, rates: np.ndarray, qd0: np.ndarray,
                    decel: np.ndarray, h_min: float) -> tuple[np.ndarray, np.ndarray]:
    """(up, down) (nq,) bools: a free joint may move in a direction that lowers the tool
    (s_j ∂h/∂q_j < 0) only while the height at its stopping point, h + ∂h/∂q_j q̇_0,j
    |q̇_0,j| / (2 a_j) with the deceleration ``decel`` a_j, lies above ``h_min`` = h_c +
    ``TOOL_BAND_M`` [m]; a motion already running there is slowed at a_j
    (``slowed_box``). Eq. C1 scales the whole arm command by one factor once the tool is
    at h_c, the joints the nominal moves too: a free joint that took the tool down there
    would hold the task."""
    rates, qd0 = np.asarray(rates, dtype=float), np.asarray(qd0, dtype=float)
    stop = height + rates * qd0 * np.abs(qd0) / (2.0 * np.asarray(decel, dtype=float))
    above = stop > h_min
    return (rates >= 0.0) | above, (rates <= 0.0) | above


def slowed_box(lo: np.ndarray, hi: np.ndarray, qd0: np.ndarray, up: np.ndarray,
               down: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box (lo, hi) with a direction that is not open (``up``, ``down``) closed to
    {0, q̇_0 slowed by ``step``} (a_j Δt_c): a motion running that way slows down at
    a_j, one control period at a time, and does not start again."""
    step = np.asarray(step, dtype=float)
    hi = np.where(up, hi, np.minimum(hi, np.maximum(0.0, qd0 - step)))
    lo = np.where(down, lo, np.maximum(lo, np.minimum(0.0, qd0 + step)))
    return lo, hi


def risk_timers(timers: np.ndarray, below: np.ndarray, dt: float) -> np.ndarray:
    """The time since each wheel was last at risk [s] (4,): 0 where ``below`` (the plan
    takes it below TOF_opt), else the last value + dt."""
    return np.where(np.asarray(below, dtype=bool), 0.0, np.asarray(timers) + dt)


def wheels_to_raise(risk_age: np.ndarray, tof: np.ndarray, tof_min: np.ndarray
                    ) -> np.ndarray:
    """The wheels l of eq. A3 (4,) bools: the limiting wheel, argmin_i min_k (TOF_k,i −
    TOF_min,i) of the reference plan's loads ``tof`` (N, 4) [N], while a wheel is below
    TOF_opt now (``risk_age`` 0); else the wheels at risk within ``RISK_HOLD_S``; none
    once the hazard has passed."""
    age = np.asarray(risk_age, dtype=float)
    if np.any(age == 0.0):
        slack = np.min(np.asarray(tof, dtype=float), axis=0) - np.asarray(tof_min)
        return np.arange(age.size) == int(np.argmin(slack))
    return age < RISK_HOLD_S


def gated_box(lo: np.ndarray, hi: np.ndarray, qd0: np.ndarray, up: np.ndarray,
              down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free box (lo, hi) of eq. A1 with a direction that is not open (``up``,
    ``down``) closed to the hull {0, q̇_0}: a motion already running may be slowed,
    not sped up."""
    hi = np.where(up, hi, np.minimum(hi, np.maximum(0.0, qd0)))
    lo = np.where(down, lo, np.maximum(lo, np.minimum(0.0, qd0)))
    return lo, hi

