"""The QP of one cycle: fixed structure, per-cycle values, and the change of variables.

The problem is written in the plan's accelerations u (``tipguard.control.mpc.rows``,
``tipguard.control.mpc.cost``); the solver works on the node velocities
v_k = (ξ_{k+1}, q̇_{k+1}), u = T_u v + u_off with u_j = (v_j − v_{j−1}) / Δt_j and
v_{−1} = (ξ_0, q̇_0): the same QP, with a diagonal tracking Hessian, on which ADMM
converges in tens of iterations instead of hundreds (the prefix sums of u make the
tracking Hessian dense and ill-conditioned). The sparsity pattern of A (velocity form)
is fixed: the load and stopping-reserve rows of node k depend on the intervals j ≤ k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from tipguard.control.load_model import N_WHEELS
from tipguard.control.mpc.horizon import Horizon, mv
from tipguard.control.mpc.layout import RowLayout, VariableLayout
from tipguard.control.mpc.rows import INF, Rows


@dataclass(frozen=True)
class Qp:
    """One cycle's QP in the solver's variables: min ½ xᵀP x + qᵀx, l ≤ A x ≤ u.

    Attributes:
        ax: the values of A on its fixed sparsity pattern, in CSC order
            (``QpStructure.a_pattern``).
        q, lower, upper: the linear cost and the row bounds.
        structure: the ``QpStructure`` it belongs to (pattern, P).
    """

    ax: np.ndarray
    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    structure: QpStructure

    def matrix(self) -> sp.csc_matrix:
        """A as a sparse matrix."""
        pattern = self.structure.a_pattern
        return sp.csc_matrix((self.ax, pattern.indices, pattern.indptr), shape=pattern.shape)

    def times(self, x: np.ndarray) -> np.ndarray:
        """A x, summed over the nonzeros of the fixed pattern (no matrix is built)."""
        st = self.structure
        return np.bincount(st.a_rows, weights=self.ax * x[st.a_cols], minlength=st.rows.size)


@dataclass(frozen=True)
class BlockScatter:
    """Where a row family's per-cycle plan block lands in the CSC values of A.

    Attributes:
        rows: the family's rows.
        positions: indices into the CSC values; sources: the matching flat indices into
            the family's velocity-form block (rows × N·nu).
    """

    rows: slice
    positions: np.ndarray
    sources: np.ndarray


@dataclass(frozen=True)
class QpStructure:
    """What does not change between cycles.

    Attributes:
        horizon, variables, rows: the grid and the layouts.
        a_const: the constant coefficients of A in u (the load and reserve rows' plan
            block is filled each cycle).
        p_u: P in u (dense); p_upper: the upper triangle of P in v (the solver's).
        a_pattern: the sparsity pattern of A in v (CSC, values 1); a_rows, a_cols: the
            row and column of each of its entries; ax_const: the constant values on it
            (zeros where the per-cycle blocks go).
        scatter: per family with per-cycle coefficients (``load``, ``stop``, ``path``),
            its ``BlockScatter``.
        first_const: the constant coefficients of the first interval's columns in u
            (rows × nu): the bounds' shift by u_off.
        q_const: the constant linear cost (slack penalties).
        deep_scale: c = ρ/ρ' of the deep tier.
    """

    horizon: Horizon
    variables: VariableLayout
    rows: RowLayout
    a_const: np.ndarray
    p_u: np.ndarray
    p_upper: np.ndarray
    a_pattern: sp.csc_matrix
    a_rows: np.ndarray
    a_cols: np.ndarray
    ax_const: np.ndarray
    scatter: dict[str, BlockScatter]
    first_const: np.ndarray
    q_const: np.ndarray
    deep_scale: float

    @classmethod
    def build(cls, horizon: Horizon, variables: VariableLayout, rows: RowLayout,
              p_u: np.ndarray, q_const: np.ndarray, deep_scale: float) -> QpStructure:
        a, mask = _constant_rows(horizon, variables, rows, deep_scale)
        n, nu = horizon.n, horizon.nu
        d_n = np.diag(1.0 / horizon.dts) - np.diag(1.0 / horizon.dts[1:], -1)
        t_full = np.eye(variables.size)
        t_full[: n * nu, : n * nu] = np.kron(d_n, np.eye(nu))
        p_v = t_full.T @ p_u @ t_full
        mask_v = (mask.astype(float) @ np.abs(t_full)) != 0.0
        index = np.flatnonzero(mask_v.T)  # CSC order: column-major flat indices
        row_of, col_of = index % rows.size, index // rows.size
        a_v = a.copy()
        a_v[:, : n * nu] = _to_velocity(horizon, a[:, : n * nu])
        scatter = {}
        for key in ("load", "stop", "path"):
            block = getattr(rows, key)
            sel = np.flatnonzero((row_of >= block.start) & (row_of < block.stop)
                                 & (col_of < n * nu))
            scatter[key] = BlockScatter(block, sel, (row_of[sel] - block.start) * (n * nu)
                                        + col_of[sel])
        pattern = sp.csc_matrix(mask_v.astype(float))
        return cls(horizon, variables, rows, a, p_u, np.triu(p_v), pattern, row_of, col_of,
                   a_v.T.ravel()[index], scatter,
                   np.ascontiguousarray(a[:, :nu]), q_const, deep_scale)

    def to_velocity(self, a_u: np.ndarray) -> np.ndarray:
        """a @ T_u (``_to_velocity``)."""
        return _to_velocity(self.horizon, a_u)

    def assemble(self, families: dict[str, Rows], q_plan: np.ndarray, v0: np.ndarray) -> Qp:
        """The cycle's QP in the solver's variables from its row families (keyed by the
        ``RowLayout`` field they fill) and the plan block's linear cost (in u). The
        per-cycle coefficients go straight into the CSC values of A; the first
        interval's columns shift the bounds by u_off."""
        nu = self.horizon.nu
        ax = self.ax_const.copy()
        first = self.first_const.copy()
        lower_u = np.empty(self.rows.size)
        lower_u.fill(-INF)
        upper_u = np.empty(self.rows.size)
        upper_u.fill(INF)
        for key, family in families.items():
            rows = getattr(self.rows, key)
            if family.coefficients is not None:
                where = self.scatter[key]
                ax[where.positions] = self.to_velocity(family.coefficients).ravel()[
                    where.sources]
                first[rows] = family.coefficients[:, :nu]
            lower_u[rows] = family.lower
            upper_u[rows] = family.upper
        q_u = self.q_const.copy()
        q_u[: self.horizon.n * nu] += q_plan
        # u = T_u v + u_off: u_off is −v_0/Δt_0 in the first interval only
        z_off = -v0 / self.horizon.dts[0]
        shift = mv(first, z_off)
        g = q_u + mv(self.p_u[:, :nu], z_off)
        q_v = g.copy()
        q_v[: self.horizon.n * nu] = self.to_velocity(g[None, : self.horizon.n * nu])[0]
        return Qp(ax, q_v, lower_u - shift, upper_u - shift, self)

    def plan_of(self, x: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """The accelerations u (N, nu) of a solution x (velocity variables)."""
        n, nu = self.horizon.n, self.horizon.nu
        v_blocks = x[: n * nu].reshape(n, nu)
        return np.diff(np.vstack([v0[None, :], v_blocks]), axis=0) / self.horizon.dts[:, None]

    def warm_start(self, u_ref: np.ndarray, v0: np.ndarray, x_prev: np.ndarray | None
                   ) -> np.ndarray:
        """The solver's start (velocity variables) from the reference plan, the slacks
        from the last solution."""
        x = np.zeros(self.variables.size) if x_prev is None else x_prev.copy()
        x[: self.horizon.n * self.horizon.nu] = self.horizon.velocities(v0, u_ref).reshape(-1)
        return x


def _to_velocity(horizon: Horizon, a_u: np.ndarray) -> np.ndarray:
    """a @ T_u for the block-bidiagonal T_u = kron(D, I) (no BLAS, O(rows·N·nu)):
    column block j is a_j/Δt_j − a_{j+1}/Δt_{j+1}."""
    n, nu = horizon.n, horizon.nu
    blocks = a_u.reshape(a_u.shape[0], n, nu) / horizon.dts[None, :, None]
    out = blocks.copy()
    out[:, :-1, :] -= blocks[:, 1:, :]
    return out.reshape(a_u.shape[0], n * nu)


def _constant_rows(horizon: Horizon, var: VariableLayout, rows: RowLayout,
                   deep_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The constant coefficients of A in u and the pattern of the per-cycle ones."""
    n, nu, nq = horizon.n, horizon.nu, horizon.nq
    a = np.zeros((rows.size, var.size))
    mask = np.zeros_like(a, dtype=bool)
    stop, deep = rows.stop.stop > rows.stop.start, var.sd.stop > var.sd.start
    path = rows.path.stop > rows.path.start
    for k in range(n):
        if path:  # node k+1's twist: the chassis columns of the intervals j <= k
            chassis = (np.arange(k + 1)[:, None] * nu + np.arange(3)[None, :]).ravel()
            mask[rows.path.start + 2 * k: rows.path.start + 2 * k + 2, chassis] = True
        cols = np.arange((k + 1) * nu)  # node k+1 depends on intervals j <= k
        for i in range(N_WHEELS):
            r, w = rows.load.start + 4 * k + i, 4 * k + i
            mask[r, cols] = True
            a[r, var.s.start + w] = 1.0
            a[r, var.t.start + w] = 1.0
            if deep:
                a[r, var.sd.start + w] = deep_scale
            if stop:
                mask[rows.stop.start + w, cols] = True
                a[rows.stop.start + w, var.ss.start + w] = 1.0
    plan_cols = np.arange(n) * nu
    for k in range(n):
        for c in range(3):
            a[rows.xi.start + 3 * k + c, plan_cols + c] = horizon.sv[k]
        for c in range(nq):
            a[rows.qd.start + nq * k + c, plan_cols + 3 + c] = horizon.sv[k]
            a[rows.qlo.start + nq * k + c, plan_cols + 3 + c] = horizon.sq[k]
            a[rows.qhi.start + nq * k + c, plan_cols + 3 + c] = horizon.sq[k]
            a[rows.qlo.start + nq * k + c, var.sq.start + c] = 1.0
            a[rows.qhi.start + nq * k + c, var.sq.start + c] = -1.0
    a[rows.u, var.v] = np.eye(n * nu)
    a[rows.st, var.s.start: var.t.stop] = np.eye(2 * N_WHEELS * n)
    a[rows.sq, var.sq] = np.eye(nq)
    a[rows.ss, var.ss] = np.eye(var.ss.stop - var.ss.start)
    a[rows.sd, var.sd] = np.eye(var.sd.stop - var.sd.start)
    return a, mask | (a != 0.0)
