"""The wheel loads of a plan: nonlinear prediction and the affine model the QP uses.

The loads at node k = 1..N (end of interval k-1, accelerations u_{k-1}) are linearised
about the reference plan (the last solution shifted, rolled out from the current state):

    TOF_k ≈ TOF̄_k + G_ξ δξ_k + G_q δq_k + G_q̇ δq̇_k + G_ψ δψ_k + H_ξ̇ δξ̇_{k-1} + H_q̈ δq̈_{k-1},
    G_ξ = ∂TOF/∂ξ + ∂TOF/∂F ∂F/∂ξ,   G_q = ∂TOF/∂F ∂F/∂q,   G_q̇ = ∂TOF/∂F ∂F/∂q̇,
    G_ψ = ∂TOF/∂ψ + ∂TOF/∂F ∂F/∂ψ,   H_ξ̇ = ∂TOF/∂ξ̇ + ∂TOF/∂F ∂F/∂ξ̇,   H_q̈ = ∂TOF/∂F ∂F/∂q̈,

with F = ^{B_M}F the arm wrench on the chassis (eq. 62, pinocchio derivatives) and
∂TOF/∂(·) from the casadi Function of eqs. 64-111. With the node states of
``tipguard.control.mpc.horizon`` this is TOF (4N) = c + L u [N].

**An external force on the tool** (``Cycle.external``: f̂ estimated from the strut loads,
``tipguard.supervision.external_force``) is carried over the horizon with the
constant-disturbance model: f̂ is held constant in {B_C} axes, and every linearisation
node m adds its wrench at that node's tool point and its posture derivative
(``tipguard.physics.tool_force``, eqs. X1, X3),

    F_m ← F_m + W(f̂, p(q_m)),   ∂F/∂q|_m ← ∂F/∂q|_m + ∂W/∂q(f̂, ∂p/∂q|_m),

∂p/∂q by forward differences of the arm's ``tool_position`` (step ``TOOL_FD_STEP``), so
the predicted loads of every node include the force where the plan takes the tool.

**Wheels that keep the release floor** (``ExternalForce.held``: the wheels whose margin
is the loads the force would leave if it vanished, eq. L6 of
``tipguard.supervision.external_force``) hold the force's share at its value at the
current posture p_0 over the whole plan,

    TOF_k,i ← TOF_k,i + ∂TOF_i/∂F · (W(f̂, p_0) − W_k),   G_q,i ← G_q,i − ∂TOF_i/∂F ∂W/∂q|_k,

W_k the force's wrench in node k's F_k. Their rows then move with the plan as the loads
without the force do: a motion that raises the force's share (a support under the tool
propping the machine further as the tool reaches out) is not credited against the loads
the machine keeps when the force is gone.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tipguard.control.base import ControllerContext, Cycle
from tipguard.control.load_model import N_WHEELS, LoadEvaluation
from tipguard.control.mpc.horizon import Horizon, NodeStates, mv
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.tool_force import tool_force_wrench, tool_force_wrench_jacobian

#: forward-difference step of the tool point's posture derivative ∂p/∂q [rad, m]
TOOL_FD_STEP = 1e-6


@dataclass(frozen=True)
class Prediction:
    """The nonlinear loads of a plan from the cycle's state.

    Attributes:
        loads: loads and Jacobians at nodes 1..N (``LoadEvaluation``, leading axis N).
        states: the node states.
        lins: per node, the arm linearisation its wrench was taken from.
    """

    loads: LoadEvaluation
    states: NodeStates
    lins: list[Any]
    #: the wheels whose share of the force is held at the current posture (4,) bool
    held: np.ndarray | None = None
    #: ∂W/∂q of the force per node, (N, 6, nq), with ``held``
    force_d_q: np.ndarray | None = None


def tool_force_terms(arm: Any, q: np.ndarray, force: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(W(f̂, p(q)) [N, N·m] (6,), ∂W/∂q [N/rad, N·m/rad] (6, nq)) of the tool force f̂
    at posture q (eqs. X1, X3; ∂p/∂q by forward differences)."""
    q = np.asarray(q, dtype=float)
    p0 = np.asarray(arm.tool_position(q), dtype=float)
    jac = np.empty((3, q.size))
    for j in range(q.size):
        dq = q.copy()
        dq[j] += TOOL_FD_STEP
        jac[:, j] = (np.asarray(arm.tool_position(dq), dtype=float) - p0) / TOOL_FD_STEP
    return (tool_force_wrench(force, p0, arm.mount_in_chassis),
            tool_force_wrench_jacobian(force, jac))


def _arm_wrenches(context: ControllerContext, horizon: Horizon, orientation: np.ndarray,
                  states: NodeStates, u: np.ndarray, force: np.ndarray | None = None
                  ) -> tuple[np.ndarray, list[Any], list[tuple[np.ndarray, np.ndarray]]]:
    """(wrench per node, first-order from the nearest earlier linearisation node; the
    linearisation of each node; the force's own (W, ∂W/∂q) per linearisation node).
    With ``force`` (f̂ on the tool [N], {B_C} axes) its wrench and posture derivative
    are added at every linearisation node (``tool_force_terms``); without, the last list
    is empty."""
    arm = context.arm
    lins, force_terms = [], []
    for m in horizon.lin_nodes:
        rot = rotation_ground_from_chassis(orientation[0], orientation[1], states.psi[m])
        lin = arm.linearise(states.q[m], states.qd[m], u[m, 3:], rot, states.xi[m], u[m, :3])
        if force is not None:
            terms = tool_force_terms(arm, states.q[m], force)
            lin = replace(lin, wrench=lin.wrench + terms[0], d_q=lin.d_q + terms[1])
            force_terms.append(terms)
        lins.append(lin)
    wrench = np.zeros((horizon.n, 6))
    for li, m in enumerate(horizon.lin_nodes.tolist()):
        lin = lins[li]
        wrench[m] = lin.wrench
        ks = horizon.extrapolated[li]  # the later nodes taken from node m
        if ks.size == 0:
            continue
        # all of them at once: per node the products and sums of A (x_k − x_m) in the
        # same order (a stacked matmul is one matrix-vector product per node)
        wrench[ks] = (lin.wrench + _per_node(lin.d_q, states.q[ks] - states.q[m])
                      + _per_node(lin.d_qd, states.qd[ks] - states.qd[m])
                      + _per_node(lin.d_qdd, u[ks, 3:] - u[m, 3:])
                      + _per_node(lin.d_xi, states.xi[ks] - states.xi[m])
                      + _per_node(lin.d_xi_dot, u[ks, :3] - u[m, :3])
                      + lin.d_orientation[:, 2] * (states.psi[ks] - states.psi[m])[:, None])
    return wrench, [lins[li] for li in horizon.lin_of_node.tolist()], force_terms


def _per_node(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a x_k for every row x_k of x (K, c): (K, rows)."""
    return np.matmul(a, x[:, :, None])[:, :, 0]


def _held_share(context: ControllerContext, horizon: Horizon, q0: np.ndarray,
                force: np.ndarray, states: NodeStates,
                force_terms: list[tuple[np.ndarray, np.ndarray]]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(W(f̂, p_0) − W_k (N, 6), ∂W/∂q|_k (N, 6, nq)) of the module docstring: the
    change that holds the force's wrench at the current posture, and the posture
    derivative the held rows drop; W_k first-order from the node's linearisation node,
    as in ``_arm_wrenches``."""
    now = tool_force_terms(context.arm, q0, force)[0]
    delta = np.empty((horizon.n, 6))
    d_q = np.empty((horizon.n, 6, q0.size))
    for k in range(horizon.n):
        li = horizon.lin_of_node[k]
        w_m, d_m = force_terms[li]
        delta[k] = now - (w_m + d_m @ (states.q[k] - states.q[horizon.lin_nodes[li]]))
        d_q[k] = d_m
    return delta, d_q


def predict(context: ControllerContext, horizon: Horizon, cycle: Cycle, u: np.ndarray,
            xi0: np.ndarray, qd0: np.ndarray) -> Prediction:
    """Nonlinear loads at nodes 1..N of the plan u (N, 3+nq) from (ξ_0, q̇_0) and the
    cycle's measured joint positions and heading; with ``cycle.external`` the force on
    the tool is in every node's wrench, and the wheels it marks ``held`` keep its share
    at the current posture (module docstring)."""
    q0 = np.asarray(cycle.obs.arm_q, dtype=float)
    states = horizon.rollout(xi0, q0, qd0, float(cycle.orientation[2]), u)
    force, held = None, None
    if cycle.external is not None and hasattr(context.arm, "tool_position"):
        force = np.asarray(cycle.external.force, dtype=float)
        held = np.asarray(cycle.external.held, dtype=bool).reshape(-1)
        if held.size != N_WHEELS or not held.any():
            held = None
    wrench, lins, force_terms = _arm_wrenches(context, horizon, cycle.orientation, states,
                                              u, force)
    o = np.repeat(cycle.orientation[None, :], horizon.n, axis=0)
    o[:, 2] = states.psi
    ev = context.loads.evaluate_many(o, states.xi, u[:, :3], wrench)
    if held is None or force is None:
        return Prediction(ev, states, lins)
    delta, d_q = _held_share(context, horizon, q0, force, states, force_terms)
    tof = np.array(ev.tof, dtype=float)
    tof[:, held] += np.einsum("kiw,kw->ki", ev.d_wrench[:, held], delta)
    return Prediction(replace(ev, tof=tof), states, lins, held, d_q)


@dataclass(frozen=True)
class AffineLoads:
    """TOF (4N) = c + L u about the reference plan [N], u flattened (N·nu).

    Attributes:
        l_mat: L (4N, N·nu), with the dynamic factor κ (eq. M1) on the direct terms.
        c: c (4N,), with κ.
        rigid_l, rigid_c: L and c of the rigid model (no κ): the stopping reserve and
            the start inhibit are built from it.
        direct: A_k = [H_ξ̇, H_q̈] = ∂TOF_k/∂u_{k−1}, (N, 4, nu).
    """

    l_mat: np.ndarray
    c: np.ndarray
    rigid_l: np.ndarray
    rigid_c: np.ndarray
    direct: np.ndarray

    def at(self, u: np.ndarray) -> np.ndarray:
        """The model's loads c + L u of the plan u (N, nu), (N, 4) [N]."""
        return (self.c + mv(self.l_mat, u.reshape(-1))).reshape(-1, N_WHEELS)


#: the column blocks of ``_per_node_jacobians``' stacked wrench Jacobian, in order
_STACKED = ("d_xi", "d_q", "d_qd", "d_xi_dot")


def _per_node_jacobians(horizon: Horizon, lins: list[Any]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[∂F/∂ξ, ∂F/∂q, ∂F/∂q̇, ∂F/∂ξ̇] of every node side by side (N, 6, 6 + 2 nq), ∂F/∂q̈
    (N, 6, nq) in the memory layout the arm model gives it (the contraction's summation
    order follows the layout) and ∂F/∂ψ (N, 6): stacked once per linearisation node and
    repeated for the nodes extrapolated from it."""
    firsts = [lins[m] for m in horizon.lin_nodes] if len(lins) == horizon.n else []
    shared = bool(firsts) and all(lin is firsts[i] for lin, i in zip(
        lins, horizon.lin_of_node, strict=True))
    stacked = firsts if shared else lins
    nq = horizon.nq
    cols = np.empty((len(stacked), 6, 6 + 2 * nq))
    psi = np.empty((len(stacked), 6))
    edges = (0, 3, 3 + nq, 3 + 2 * nq, 6 + 2 * nq)
    for li, lin in enumerate(stacked):
        for name, a, b in zip(_STACKED, edges[:-1], edges[1:], strict=True):
            cols[li, :, a:b] = getattr(lin, name)
        psi[li] = lin.d_orientation[:, 2]
    qdd = np.stack([lin.d_qdd for lin in stacked])
    if shared:
        sel = horizon.lin_of_node
        return cols[sel], qdd[sel], psi[sel]
    return cols, qdd, psi


def affine_loads(horizon: Horizon, prediction: Prediction, u_ref: np.ndarray,
                 kappa: float, u_cur: np.ndarray) -> AffineLoads:
    """The affine loads about ``u_ref`` (module docstring), with the dynamic factor κ of
    eq. M1 on the direct acceleration terms about ``u_cur`` (the acceleration being
    executed, (nu,)): TOF_k(u) = c_k + L_k u + κ A_k (u_{k−1} − u_cur)."""
    n, nu = horizon.n, horizon.nu
    nq = nu - 3
    ev, lins = prediction.loads, prediction.lins
    d_w = ev.d_wrench  # (n, 4, 6)
    w_cols, w_qdd, w_psi = _per_node_jacobians(horizon, lins)
    # ∂TOF/∂F ∂F/∂(ξ, q, q̇, ξ̇) in one contraction (per column the sums of the separate
    # products), split into its column blocks
    g_all = np.einsum("kiw,kwc->kic", d_w, w_cols)
    g_xi = ev.d_xi + g_all[:, :, :3]
    g_q = g_all[:, :, 3: 3 + nq]
    if prediction.held is not None and prediction.force_d_q is not None:
        held = prediction.held
        g_q[:, held] -= np.einsum("kiw,kwc->kic", d_w[:, held], prediction.force_d_q)
    g_qd = g_all[:, :, 3 + nq: 3 + 2 * nq]
    g_psi = ev.d_orientation[:, :, 2] + np.einsum("kiw,kw->ki", d_w, w_psi)
    h_xid = ev.d_xi_dot + g_all[:, :, 3 + 2 * nq:]
    h_qdd = np.einsum("kiw,kwc->kic", d_w, w_qdd)
    sv, sq = horizon.sv, horizon.sq
    lmat = np.zeros((n, N_WHEELS, n, nu))
    lmat[:, :, :, :3] += g_xi[:, :, None, :] * sv[:, None, :, None]
    lmat[:, :, :, 2] += g_psi[:, :, None] * sq[:, None, :]
    lmat[:, :, :, 3:] += (g_q[:, :, None, :] * sq[:, None, :, None]
                          + g_qd[:, :, None, :] * sv[:, None, :, None])
    idx = np.arange(n)
    lmat[idx, :, idx, :3] += h_xid
    lmat[idx, :, idx, 3:] += h_qdd
    flat = lmat.reshape(N_WHEELS * n, n * nu)  # a view of lmat
    c = ev.tof.reshape(-1) - mv(flat, u_ref.reshape(-1))
    direct = np.concatenate([h_xid, h_qdd], axis=2)
    if kappa <= 0.0:
        return AffineLoads(flat, c, flat, c, direct)
    rigid = flat.copy()  # κ amends lmat (and so flat) in place
    lmat[idx, :, idx, :3] += kappa * h_xid
    lmat[idx, :, idx, 3:] += kappa * h_qdd
    c_k = c - kappa * (np.einsum("kic,c->ki", h_xid, u_cur[:3])
                       + np.einsum("kic,c->ki", h_qdd, u_cur[3:])).reshape(-1)
    return AffineLoads(flat, c_k, rigid, c, direct)


def stop_loads(horizon: Horizon, model: AffineLoads, v0: np.ndarray, stop_time: float,
               direction: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The stopping-reserve loads TOF^stop (4N) = c_s + L_s u of eq. M2 [N]: the loads at
    node k's state with the accelerations −v_k / T_s instead of u_{k−1}, from the rigid
    model; v0 = (ξ_0, q̇_0),

        TOF_k^stop(u) = TOF_k(u) − A_k u_{k−1} − A_k⁺ v_k(u) / T_s,
        v_k(u) = v_0 + Σ_{j<k} Δt_j u_j.

    With ``direction`` (the sign of each velocity component, (nu,)) only the components
    whose stop unloads wheel i count in its row (A⁺: A_k,ic d_c > 0), so no motion can
    raise a reserve by the stop it would need."""
    n, nu = horizon.n, horizon.nu
    h = model.direct
    inv_t = 1.0 / stop_time
    l_stop = model.rigid_l.reshape(n, N_WHEELS, n, nu).copy()
    idx = np.arange(n)
    l_stop[idx, :, idx, :] -= h  # the plan's own accelerations do not count
    h_stop = h if direction is None else h * (h * direction[None, None, :] > 0.0)
    l_stop -= inv_t * h_stop[:, :, None, :] * horizon.sv[:, None, :, None]
    c_stop = model.rigid_c - inv_t * np.einsum("kic,c->ki", h_stop, v0).reshape(-1)
    return l_stop.reshape(N_WHEELS * n, n * nu), c_stop
