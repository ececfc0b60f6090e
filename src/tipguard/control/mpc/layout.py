"""Where each variable and each row family sits in the QP of ``tof_mpc``.

Variables (in this order; the stopping-reserve and deep-tier blocks are empty when off):

    v   (N·nu)  the plan: accelerations u_j in the problem, node velocities v_k in the
                solver (``tipguard.control.mpc.qp``: u_j = (v_j − v_{j−1}) / Δt_j);
    s   (4N)    slack of TOF_k,i ≥ TOF_min,i;
    t   (4N)    σ shortfall below the target τ_k (eq. 114, one-sided);
    sq  (nq)    slack of the joint-position limits;
    ss  (4N)    slack of the stopping-reserve rows (eq. M2);
    sd  (4N)    deep-tier slack, scaled (eq. M5: s' = (ρ/ρ') z).

Rows (in this order):

    load (4N)   TOF_k + s_k (+ s'_k) + t_k ≥ τ_k;
    xi (3N), qd (nq N)   velocity boxes;  qlo, qhi (nq N)   joint-position limits;
    u (nu N)    acceleration boxes;  st (8N)   bounds of s and t;  sq (nq)   s_q ≥ 0;
    stop (4N)   stopping reserve;  ss (4N)   s_s ≥ 0;  sd (4N)   z ≥ 0;
    path (2N)   path preservation (eq. P1): e_k,1ᵀ ξ_k = e_k,2ᵀ ξ_k = 0 (empty when off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.control.load_model import N_WHEELS


@dataclass(frozen=True)
class VariableLayout:
    """Slices of the variable blocks (module docstring); ``size`` variables in all."""

    v: slice
    s: slice
    t: slice
    sq: slice
    ss: slice
    sd: slice
    size: int

    @classmethod
    def build(cls, n: int, nu: int, nq: int, stop: bool, deep: bool) -> VariableLayout:
        sizes = {"v": n * nu, "s": N_WHEELS * n, "t": N_WHEELS * n, "sq": nq,
                 "ss": N_WHEELS * n if stop else 0, "sd": N_WHEELS * n if deep else 0}
        blocks, start = {}, 0
        for key, size in sizes.items():
            blocks[key] = slice(start, start + size)
            start += size
        return cls(**blocks, size=start)


@dataclass(frozen=True)
class RowLayout:
    """Slices of the row families (module docstring); ``size`` rows in all."""

    load: slice
    xi: slice
    qd: slice
    qlo: slice
    qhi: slice
    u: slice
    st: slice
    sq: slice
    stop: slice
    ss: slice
    sd: slice
    path: slice
    size: int

    @classmethod
    def build(cls, n: int, nu: int, nq: int, stop: bool, deep: bool,
              path: bool = False) -> RowLayout:
        ns = N_WHEELS * n if stop else 0
        sizes = {"load": N_WHEELS * n, "xi": 3 * n, "qd": nq * n, "qlo": nq * n,
                 "qhi": nq * n, "u": nu * n, "st": 2 * N_WHEELS * n, "sq": nq,
                 "stop": ns, "ss": ns, "sd": N_WHEELS * n if deep else 0,
                 "path": 2 * n if path else 0}
        blocks, start = {}, 0
        for key, size in sizes.items():
            blocks[key] = slice(start, start + size)
            start += size
        return cls(**blocks, size=start)

    @property
    def s_bounds(self) -> slice:
        """The rows bounding s (the first half of ``st``)."""
        return slice(self.st.start, (self.st.start + self.st.stop) // 2)

    @property
    def t_bounds(self) -> slice:
        """The rows bounding t (the second half of ``st``)."""
        return slice((self.st.start + self.st.stop) // 2, self.st.stop)

    @property
    def hard(self) -> np.ndarray:
        """Indices of the hard rows (velocity and acceleration boxes): what an accepted
        solution must satisfy to ``constraint_tol``; the other rows have slacks."""
        return np.concatenate([np.arange(r.start, r.stop) for r in (self.xi, self.qd, self.u)])
