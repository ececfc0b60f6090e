"""The QP solvers of ``tof_mpc`` behind one interface: ``solve(qp, x0, y0, startup)``.

- ``OsqpSolver``: OSQP with the fixed sparsity pattern set up once, values updated
  each cycle, warm-started, solved in deterministic chunks of ADMM iterations under a
  CPU deadline;
- ``QpsolversSolver``: any solver of ``qpsolvers`` (dense inequality form, cold).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from tipguard.control.mpc.config import RealTimePolicy, SolverSettings
from tipguard.control.mpc.qp import Qp, QpStructure
from tipguard.control.mpc.rows import INF

#: ADMM iterations per OSQP call (a multiple of check_termination = 10 and
#: adaptive_rho_interval = 25: the chunks continue one ADMM run exactly); the CPU
#: deadline is checked between chunks (``OsqpSolver.solve``)
CHUNK_ITERATIONS = 50
#: the statuses of a chunk that stopped at its iteration count, to be continued
_UNFINISHED = ("solved inaccurate", "maximum iterations reached")
#: OSQP's polish status "failed" (1: polished, 0: not performed)
POLISH_FAILED = -1
#: the tolerance (eps_abs = eps_rel) an unpolished solution is refined to [-]
REFINE_EPS = 1e-5
#: statuses whose iterate may be used (with ``accept_inaccurate``; else "solved" only)
_USABLE = ("solved", "solved inaccurate", "maximum iterations reached",
           "run time limit reached")


@dataclass(frozen=True)
class QpResult:
    """A QP solution (found or not).

    Attributes:
        ok: the iterate may be used (an accepted status within the time-out).
        status: the solver's status, or "time-out: CPU time … ms > … ms".
        x, y: primal and dual iterate (None when not ok).
        iterations: ADMM iterations; solve_time_ms: wall time of update + solve [ms].
        polish: OSQP's polish status of the iterate (1 polished, −1 failed, 0 none).
        refined: a polish failure was refined (``OsqpSolver.solve``).
    """

    ok: bool
    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    iterations: int = 0
    solve_time_ms: float = 0.0
    polish: int = 0
    refined: bool = False


class QpSolver(Protocol):
    """What ``TofMpc`` needs from a solver."""

    def solve(self, qp: Qp, x0: np.ndarray | None, y0: np.ndarray | None,
              startup: bool = False) -> QpResult: ...


def _time_out(cpu_ms: float, limit_ms: float) -> str:
    """The status of a solve whose CPU time exceeds its time-out (not ok)."""
    return f"time-out: CPU time {cpu_ms:.3g} ms > {limit_ms:.3g} ms"


class OsqpSolver:
    """OSQP with a fixed sparsity pattern: P, A structure set once; values updated.

    Settings: termination on the primal and dual residuals only (``check_dualgap =
    False``): OSQP ≥ 1.0 also requires the duality gap within eps_abs + eps_rel·|objective
    terms|, and this QP's objective omits its constant (the tracking cost of the
    nominal), so |objective| ≈ 0 whenever the plan ≈ the nominal and that test ran ADMM to
    max_iter on solutions already accurate to eps (polishing then restores the active set
    exactly). ``adaptive_rho_interval`` = 25 iterations instead of OSQP's default, a
    fraction of the measured setup time: iteration counts do not depend on the machine's
    load.
    """

    def __init__(self, structure: QpStructure, settings: SolverSettings,
                 realtime: RealTimePolicy, accept_inaccurate: bool) -> None:
        import osqp  # the solver's own dependency, loaded with the controller

        self.settings = settings
        self.realtime = realtime
        self.accept_inaccurate = accept_inaccurate
        #: a solve has run since the setup (OSQP's iterate and ρ are no longer initial)
        self.used = False
        n_rows = structure.rows.size
        self.prob = osqp.OSQP()
        self.prob.setup(sp.csc_matrix(structure.p_upper), np.zeros(structure.variables.size),
                        structure.a_pattern,
                        -np.ones(n_rows) * INF, np.ones(n_rows) * INF,
                        warm_starting=True, polishing=settings.polish, verbose=False,
                        eps_abs=settings.eps_abs, eps_rel=settings.eps_rel,
                        max_iter=settings.max_iter, time_limit=1e3,
                        adaptive_rho=True, adaptive_rho_interval=25,
                        check_termination=10, check_dualgap=False, scaling=10)
        #: OSQP's max_iter setting as last set (``_chunks`` sets it only when it changes)
        self._max_iter = settings.max_iter

    def solve(self, qp: Qp, x0: np.ndarray | None, y0: np.ndarray | None,
              startup: bool = False) -> QpResult:
        """Update the values and solve.

        The time-out is the CPU time of this thread for update + solve
        (``time_limit_ms``; ``cold_time_limit_ms`` without a warm start, or while
        ``startup``: no solve has converged yet, so the warm start is an unconverged
        iterate — a planned lift from rest can take several hundred ADMM iterations
        after a first solve that ends at max_iter): on a real-time core it equals the
        wall time, and on a shared machine a descheduled process is not mistaken for a
        solver that failed to converge in time.

        **Deterministic iterations.** ADMM runs in chunks of ``CHUNK_ITERATIONS`` (a
        multiple of OSQP's termination-check and ρ-update intervals, so the chunks
        continue one ADMM run exactly: the same iterates as one uninterrupted solve), at
        most ``max_iter`` in all. The deadline (``deadline_fraction`` × the time-out left
        after the update, CPU time) is checked between chunks: a solve whose next chunk
        would pass it (at the solve's mean CPU time per iteration so far) stops there
        with its iterate, status "run time limit reached", used like a "maximum
        iterations reached" one (``accept_inaccurate``; the caller's constraint check
        decides). OSQP's own wall-clock ``time_limit`` is not used: it cuts solves at
        points that depend on the machine's load. A run changes with the load only where
        the CPU deadline itself binds. Without a deadline (0) ``max_iter`` bounds a
        runaway solve. The wall time is reported in ``solve_time_ms``.

        **Accuracy.** A "solved" iterate meets OSQP's tolerances eps_abs + eps_rel·‖·‖∞
        on the primal and dual residuals; polishing then solves the KKT system of its
        active set, which makes it exact. Where polishing fails, the iterate is only as
        accurate as those (loose) tolerances: measured up to 0.04 m/s off in the first
        node velocity and 0.16 kN past a load row. Such a solve is continued at
        ``REFINE_EPS`` (within the same deadline and another ``max_iter``) and polished
        again: every accepted "solved" iterate is then polished or converged to
        ``REFINE_EPS``; one cut by the deadline is a "run time limit reached" iterate.
        """
        t0 = time.perf_counter()
        c0 = time.thread_time()
        self.used = True
        cold = y0 is None
        limit = (self.realtime.cold_time_limit_ms if cold or startup
                 else self.realtime.time_limit_ms)
        self.prob.update(q=qp.q, l=qp.lower, u=qp.upper, Ax=qp.ax)
        if cold and x0 is not None:
            # a warm solve keeps OSQP's own last iterate (x, y consistent); a cold one
            # starts from the reference plan
            self.prob.warm_start(x=x0)
        fraction = self.realtime.deadline_fraction if self.accept_inaccurate else 0.0
        spent = (time.thread_time() - c0) * 1e3
        clock = _Budget(c0, spent, spent + fraction * (limit - spent), fraction > 0.0)
        status, res = self._chunks(clock, self.settings.max_iter)
        refined = False
        if status == "solved" and int(res.info.status_polish) == POLISH_FAILED:
            # converged to eps but not polished: continue the same run to REFINE_EPS and
            # polish again (an exact active set, or an iterate accurate to REFINE_EPS)
            self.prob.update_settings(eps_abs=REFINE_EPS, eps_rel=REFINE_EPS)
            status, res = self._chunks(clock, clock.iterations + self.settings.max_iter)
            self.prob.update_settings(eps_abs=self.settings.eps_abs,
                                      eps_rel=self.settings.eps_rel)
            refined = True
        elapsed = (time.perf_counter() - t0) * 1e3
        accepted = _USABLE if self.accept_inaccurate else ("solved",)
        if status in accepted and clock.spent > limit:
            status = _time_out(clock.spent, limit)
        ok = status in accepted
        return QpResult(ok, status, np.array(res.x) if ok else None,
                        np.array(res.y) if ok else None, clock.iterations, elapsed,
                        int(res.info.status_polish), refined)

    def _chunks(self, clock: _Budget, max_iter: int) -> tuple[str, Any]:
        """Run ADMM in chunks until it ends, ``max_iter`` iterations in all are done, or
        the next chunk would pass the deadline: (status, OSQP's last result)."""
        res = None
        while True:
            size = min(CHUNK_ITERATIONS, max_iter - clock.iterations)
            # after the first chunk: stop if the next one, at this solve's mean CPU time
            # per iteration so far, would pass the deadline
            if (clock.deadline_on and clock.iterations and res is not None
                    and clock.spent + clock.per_iteration() * size > clock.deadline):
                return "run time limit reached", res
            if size != self._max_iter:  # OSQP's settings call walks all its settings
                self.prob.update_settings(max_iter=size)
                self._max_iter = size
            res = self.prob.solve(raise_error=False)
            clock.iterations += int(res.info.iter)
            clock.spent = (time.thread_time() - clock.c0) * 1e3
            status = str(res.info.status)
            if status not in _UNFINISHED or clock.iterations >= max_iter:
                return status, res


@dataclass
class _Budget:
    """The CPU-time account of one solve (``OsqpSolver.solve``) [ms since c0]."""

    c0: float
    start: float
    deadline: float
    deadline_on: bool
    spent: float = 0.0
    iterations: int = 0

    def __post_init__(self) -> None:
        self.spent = self.start

    def per_iteration(self) -> float:
        return (self.spent - self.start) / self.iterations


class QpsolversSolver:
    """Any solver of ``qpsolvers`` (dense inequality form, no warm dual)."""

    def __init__(self, structure: QpStructure, name: str, realtime: RealTimePolicy) -> None:
        p = np.asarray(structure.p_upper)
        self.p_sparse = sp.csc_matrix(p + np.triu(p, 1).T)
        self.name = name
        self.realtime = realtime

    def solve(self, qp: Qp, x0: np.ndarray | None, y0: np.ndarray | None,
              startup: bool = False) -> QpResult:
        import qpsolvers  # optional dependency, only for this backend

        hi = qp.upper < INF / 10
        lo = qp.lower > -INF / 10
        a = qp.matrix()
        g = sp.vstack([a[hi], -a[lo]], format="csc")
        h = np.concatenate([qp.upper[hi], -qp.lower[lo]])
        t0 = time.perf_counter()
        c0 = time.thread_time()
        try:
            x = qpsolvers.solve_qp(self.p_sparse, qp.q, g, h, solver=self.name, initvals=x0)
        except Exception as exc:  # solver errors are reported, not raised, in the loop
            return QpResult(False, f"{self.name} error: {exc}", None, None)
        dt = (time.perf_counter() - t0) * 1e3
        cpu = (time.thread_time() - c0) * 1e3
        limit = self.realtime.cold_time_limit_ms
        if x is None:
            return QpResult(False, f"{self.name}: no solution", None, None, 0, dt)
        if cpu > limit:
            return QpResult(False, _time_out(cpu, limit), None, None, 0, dt)
        return QpResult(True, "solved", np.asarray(x), None, 0, dt)
