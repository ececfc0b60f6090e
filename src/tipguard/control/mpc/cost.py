"""The objective of ``tof_mpc``'s QP (in the plan's accelerations u):

    min  Σ_k Δt_{k-1} [ |ξ_k − ξ_k^nom|²_{W_ξ} + |q̇_k − q̇_k^nom|²_{W_q̇} ]
         + Σ_j Δt_j |u_j − u_j^nom|²_{W_u} + Σ_k ρ_k 1ᵀs_k + ½ μ |s|² + ½ w_σ Σ_k Δt_{k-1} |t_k|²
         + ρ_q Σ s_q  (+ ρ_k 1ᵀs_s,k + ½ μ |s_s|², + ρ_k 1ᵀz_k + ½ μ c² |z|²)
         (+ Σ_k Δt_{k-1} |q_k − q_k^nom|²_{W_p}, the posture return of eq. A2)

with (ξ^nom, q̇^nom, u^nom) the nominal rate-limited by a_max and q̈_max, so that without
an active load row the plan is that nominal exactly. ρ_k = ρ (2 − (k−1)/(N−1)): with
equal weights Σ_k s_k is path-independent when every node is violated (the loads are
affine in ξ̇ and Σ Δt ξ̇ = ξ_N − ξ_0), so "violate now, recover later" would tie with
holding and re-planning would never recover. The deep tier's s' = c z, c = ρ/ρ', so z
costs ρ_k like s and ‖q‖∞ (OSQP's relative dual tolerance eps_rel ‖q‖∞) is unchanged.
The constant of the objective (the tracking cost of the nominal) is left out.
"""

from __future__ import annotations

import numpy as np

from tipguard.control.load_model import N_WHEELS
from tipguard.control.mpc.config import CostWeights
from tipguard.control.mpc.horizon import Horizon, mm
from tipguard.control.mpc.layout import VariableLayout


def node_weights(horizon: Horizon) -> np.ndarray:
    """Weight of node k in the tracking and σ terms: the length of the interval ending
    there, Δt_{k-1} [s], (N,)."""
    return horizon.dts


def slack_decay(horizon: Horizon) -> np.ndarray:
    """ρ_k / ρ = 2 − (k−1)/(N−1) per load row, (4N,)."""
    n = horizon.n
    return np.repeat(2.0 - np.arange(n) / max(n - 1, 1), N_WHEELS)


def hessian(horizon: Horizon, layout: VariableLayout, cost: CostWeights, w_v: np.ndarray,
            w_u: np.ndarray, deep_scale: float, w_p: np.ndarray | None = None) -> np.ndarray:
    """The Hessian P in the accelerations u (dense, size × size); ``w_v``, ``w_u`` the
    tracking and regularisation weights per input (nu,), ``w_p`` the posture-return
    weights per arm joint (nq,) (eq. A2; None: off)."""
    n, nu = horizon.n, horizon.nu
    w_node = node_weights(horizon)
    p = np.zeros((layout.size, layout.size))
    m_track = horizon.sv.T @ np.diag(w_node) @ horizon.sv  # (n, n) over intervals
    for c in range(nu):
        idx = np.arange(n) * nu + c
        p[np.ix_(idx, idx)] += 2.0 * w_v[c] * m_track
    if w_p is not None:
        m_posture = horizon.sq.T @ np.diag(w_node) @ horizon.sq
        for c in range(horizon.nq):
            idx = np.arange(n) * nu + 3 + c
            p[np.ix_(idx, idx)] += 2.0 * w_p[c] * m_posture
    for j in range(n):
        for c in range(nu):
            p[j * nu + c, j * nu + c] += 2.0 * w_u[c] * horizon.dts[j]
    s0, t0 = layout.s.start, layout.t.start
    for k in range(n):
        for i in range(N_WHEELS):
            p[t0 + 4 * k + i, t0 + 4 * k + i] += cost.w_sigma * w_node[k]
            p[s0 + 4 * k + i, s0 + 4 * k + i] += cost.slack_quadratic
    for r in range(layout.sq.start, layout.sq.stop):
        p[r, r] += cost.slack_quadratic
    for r in range(layout.ss.start, layout.ss.stop):
        p[r, r] += cost.slack_quadratic
    for r in range(layout.sd.start, layout.sd.stop):
        p[r, r] += cost.slack_quadratic * deep_scale ** 2
    return p


def constant_gradient(horizon: Horizon, layout: VariableLayout, cost: CostWeights
                      ) -> np.ndarray:
    """The linear cost's constant part: the slack penalties (size,)."""
    q = np.zeros(layout.size)
    decay = slack_decay(horizon)
    q[layout.s] = cost.rho_slack * decay
    q[layout.sq] = cost.rho_joint
    if layout.ss.stop > layout.ss.start:
        q[layout.ss] = cost.rho_slack * decay
    if layout.sd.stop > layout.sd.start:
        q[layout.sd] = cost.rho_slack * decay  # ρ'_k s' = ρ' c z = ρ_k z
    return q


def tracking_gradient(horizon: Horizon, w_v: np.ndarray, w_u: np.ndarray, v0: np.ndarray,
                      u_nom: np.ndarray) -> np.ndarray:
    """The linear cost of the plan's block (N·nu,): tracking of the rate-limited
    nominal's node velocities v_k^nom and regularisation of u − u^nom."""
    v_nom = v0[None, :] + mm(horizon.sv, u_nom)  # (n, nu)
    err = v0[None, :] - v_nom  # offsets at u = 0
    lin_track = 2.0 * w_v[None, :] * mm(horizon.sv.T, node_weights(horizon)[:, None] * err)
    lin_reg = -2.0 * w_u[None, :] * horizon.dts[:, None] * u_nom
    return (lin_track + lin_reg).reshape(-1)


def posture_gradient(horizon: Horizon, w_p: np.ndarray, offset: np.ndarray,
                     u_nom: np.ndarray) -> np.ndarray:
    """The linear cost of the posture return (eq. A2) on the plan's block (N·nu,).

    The posture error at node k is e_k = q_k − q_k^nom = S_q,k (u − u^nom)_arm + d, with
    d = q − q^nom now (``offset``, (nq,) [rad, m]): ½ uᵀP u + gᵀu with g = 2 w_p S_qᵀ
    W (d − S_q u^nom_arm), W = diag(Δt_{k-1})."""
    n, nu = horizon.n, horizon.nu
    err0 = offset[None, :] - mm(horizon.sq, u_nom[:, 3:])  # e_k at u = 0, (n, nq)
    g = np.zeros((n, nu))
    g[:, 3:] = 2.0 * w_p[None, :] * mm(horizon.sq.T, node_weights(horizon)[:, None] * err0)
    return g.reshape(-1)
