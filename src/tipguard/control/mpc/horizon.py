"""The prediction grid of ``tof_mpc`` and the node states of a plan.

N intervals of lengths Δt_0 (``node_dt``, or the control period with
``first_interval_control``) and Δt_1..N-1 = ``node_dt``; node k = 1..N is the end of
interval k-1, at t_k = Σ_{j<k} Δt_j. A plan is the accelerations u_j = (ξ̇_j, q̈_j)
[m/s², m/s², rad/s², joint units/s²], j = 0..N-1, constant over interval j:

    ξ_{k+1} = ξ_k + Δt_k ξ̇_k,   q̇_{k+1} = q̇_k + Δt_k q̈_k,
    q_{k+1} = q_k + Δt_k q̇_k + ½ Δt_k² q̈_k,   ψ_{k+1} = ψ_k + Δt_k ψ̇_k + ½ Δt_k² ψ̈_k,

so the node states are affine in u: velocities v_k = v_0 + S_v u, positions
q_k = q_0 + t_k q̇_0 + S_q u with S_v[k, j] = Δt_j (j < k) and S_q[k, j] =
Δt_j (t_k − t_{j+1}) + ½ Δt_j² (``Horizon.sv``, ``Horizon.sq``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.control.mpc.config import HorizonSettings


def mv(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a @ x without BLAS: on a loaded 2-core machine a threaded BLAS call on these
    small matrices costs milliseconds of thread synchronisation."""
    return np.einsum("ij,j->i", a, x)


def mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b without BLAS (see ``mv``)."""
    return np.einsum("ij,jk->ik", a, b)


def tiled(v: np.ndarray | tuple[float, ...], n: int) -> np.ndarray:
    """The rows (n, len(v)) of n copies of the 1-D ``v``: ``np.tile(v, (n, 1))`` (its
    ``reshape(-1)`` is ``np.tile(v, n)``) in one call instead of its Python steps."""
    return np.repeat(np.asarray(v)[None, :], n, axis=0)


@dataclass(frozen=True)
class NodeStates:
    """The states at nodes 1..N (rows) of a plan.

    Attributes:
        xi: chassis velocities ξ_k [m/s, m/s, rad/s], (N, 3).
        qd: joint velocities q̇_k, (N, nq).
        q: joint positions q_k [rad, m], (N, nq).
        psi: heading ψ_k [rad], (N,).
    """

    xi: np.ndarray
    qd: np.ndarray
    q: np.ndarray
    psi: np.ndarray


@dataclass(frozen=True)
class Horizon:
    """The grid, its prediction matrices and the arm's re-linearisation nodes.

    Attributes:
        n: N, number of intervals; nq: arm joints; nu = 3 + nq inputs per interval.
        dts: Δt_j [s], (N,); times: t_k [s], (N+1,), t_0 = 0.
        dt_cmd: Δt_c, one control period, at most the first interval [s].
        sv, sq: S_v and S_q of the module docstring, (N, N).
        lin_nodes: nodes (0-based, node k+1 ↔ row k) where the arm is linearised.
        lin_of_node: per node, the index into ``lin_nodes`` of the nearest earlier one.
        extrapolated: per linearisation node, the other nodes taken from it (indices).
    """

    n: int
    nq: int
    dts: np.ndarray
    times: np.ndarray
    dt_cmd: float
    sv: np.ndarray
    sq: np.ndarray
    lin_nodes: np.ndarray
    lin_of_node: np.ndarray
    extrapolated: tuple[np.ndarray, ...] = ()

    @property
    def nu(self) -> int:
        return 3 + self.nq

    @classmethod
    def build(cls, settings: HorizonSettings, control_dt: float, nq: int) -> Horizon:
        n = settings.horizon_nodes
        dts = np.full(n, settings.node_dt)
        dts[0] = control_dt if settings.first_interval_control else settings.node_dt
        times = np.concatenate([[0.0], np.cumsum(dts)])
        sv = np.zeros((n, n))
        sq = np.zeros((n, n))
        for k in range(1, n + 1):
            for j in range(k):
                sv[k - 1, j] = dts[j]
                sq[k - 1, j] = dts[j] * (times[k] - times[j + 1]) + 0.5 * dts[j] ** 2
        lin = min(settings.arm_linearisation_nodes, n)
        lin_nodes = np.unique(np.round(np.linspace(0, n - 1, lin)).astype(int))
        lin_of_node = np.searchsorted(lin_nodes, np.arange(n), side="right") - 1
        extrapolated = tuple(np.flatnonzero((lin_of_node == i) & (np.arange(n) != m))
                             for i, m in enumerate(lin_nodes))
        return cls(n, nq, dts, times, min(control_dt, float(dts[0])), sv, sq, lin_nodes,
                   lin_of_node, extrapolated)

    def rollout(self, xi0: np.ndarray, q0: np.ndarray, qd0: np.ndarray, psi0: float,
                u: np.ndarray) -> NodeStates:
        """Node states k = 1..N for accelerations u (N, 3+nq) from (ξ_0, q_0, q̇_0, ψ_0)."""
        a_xi, a_q = u[:, :3], u[:, 3:]
        xi = xi0[None, :] + mm(self.sv, a_xi)
        qd = qd0[None, :] + mm(self.sv, a_q)
        q = q0[None, :] + self.times[1:, None] * qd0[None, :] + mm(self.sq, a_q)
        psi = psi0 + self.times[1:] * xi0[2] + mv(self.sq, a_xi[:, 2])
        return NodeStates(xi, qd, q, psi)

    def rate_limited(self, v0: np.ndarray, target: np.ndarray,
                     limit: np.ndarray) -> np.ndarray:
        """The plan (N, nu) that moves from v_0 towards ``target`` as fast as the
        acceleration limits allow: u_j = clip((target − v_j)/Δt_j, ±limit)."""
        # elementwise in Python floats: the IEEE operations of the array form
        # clip((target − v_j)/Δt_j, ±limit), v_{j+1} = v_j + Δt_j u_j, without its calls
        rows = []
        state = v0.tolist()
        goal, hi = target.tolist(), limit.tolist()
        for dt in self.dts.tolist():
            a = [min(max((g - v) / dt, -m), m) for g, v, m in zip(goal, state, hi, strict=True)]
            rows.append(a)
            state = [v + dt * x for v, x in zip(state, a, strict=True)]
        return np.array(rows)

    def shifted(self, u_prev: np.ndarray, first_interval_control: bool) -> np.ndarray:
        """The last plan shifted by one control period: the reference plan of this
        cycle (the first interval dropped and the last repeated; with a first interval
        of one control period, the first node_dt interval is kept twice)."""
        if self.n == 1:
            return u_prev.copy()
        head = u_prev[1:2] if first_interval_control else u_prev[1:]
        tail = u_prev[1:] if first_interval_control else u_prev[-1:]
        return np.vstack([head, tail])[: self.n]

    def velocities(self, v0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """v_k = v_0 + Σ_{j<k} Δt_j u_j, nodes 1..N, (N, nu)."""
        return v0[None, :] + np.cumsum(self.dts[:, None] * u, axis=0)
