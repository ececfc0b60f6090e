"""tof_mpc's QP as the solver gets it, against the plain QP in the plan's accelerations.

On a recorded stream of cycles (a closed-loop run of the shipped diagonal_reach_turn,
tof_mpc on its iteration budget), two formulations computed in the same test:

- the controller's QP (node velocities, the per-cycle coefficients scattered into the
  CSC values of a fixed pattern) and the dense QP in the accelerations u assembled here
  from the same row families have the same optimum plan;
- every accepted solution is within the stated accuracy of a cold solve at 1e-9.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from tipguard.control.mpc import TofMpc
from tipguard.control.mpc.rows import INF
from tipguard.control.mpc.solver import POLISH_FAILED
from tipguard.control.presets import repeatable_text
from tipguard.experiments.runner import make_supervisor, run_scenario
from tipguard.experiments.scenario_file import load_scenario

#: length of the recorded stream [s]
STREAM_S = 4.0
#: the stated accuracy of an accepted plan: its first node's velocities against the
#: optimum [m/s, rad/s], and its largest row violation [QP units: kN, m/s, m/s², ...]
FIRST_NODE_TOL = 1e-3
VIOLATION_TOL = 1e-3


def tight(p_upper: sp.spmatrix, q: np.ndarray, a: sp.spmatrix, lower: np.ndarray,
          upper: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """A cold OSQP solve to ``eps``, polished."""
    prob = osqp.OSQP()
    prob.setup(sp.csc_matrix(p_upper), q, sp.csc_matrix(a), lower, upper, verbose=False,
               eps_abs=eps, eps_rel=eps, max_iter=10**6, polishing=True,
               check_dualgap=False)
    res = prob.solve(raise_error=False)
    assert str(res.info.status) == "solved", res.info.status
    return np.asarray(res.x)


@pytest.fixture(scope="module")
def replay(tmp_path_factory) -> tuple[TofMpc, list[dict]]:
    """The controller and, per cycle, its row families, QP and accepted solution."""
    preset = tmp_path_factory.mktemp("mpc") / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"), encoding="utf-8")
    scenario = load_scenario("diagonal_reach_turn")
    sup = make_supervisor(scenario, preset)
    ctl = sup.controller
    records: list[dict] = []
    families, solve = ctl.row_families, ctl.solver.solve

    def spy_families(problem, *args):
        out = families(problem, *args)
        records.append({"families": out[0], "q_plan": out[1], "v0": problem.v0})
        return out

    def spy_solve(qp, x0, y0, **kwargs):
        res = solve(qp, x0, y0, **kwargs)
        records[-1].update(qp=qp, result=res)
        return res

    ctl.row_families, ctl.solver.solve = spy_families, spy_solve
    run_scenario(scenario, preset, supervisor=sup, progress=False, duration=STREAM_S)
    assert len(records) >= 0.9 * STREAM_S / scenario.control_dt
    return ctl, records


def acceleration_qp(ctl: TofMpc, record: dict) -> tuple[np.ndarray, ...]:
    """(P, q, A, l, u) of the cycle's QP in the accelerations u, dense, from its row
    families: A = the constant rows with each family's coefficients on the plan block."""
    st = ctl.structure
    plan = slice(0, ctl.n * ctl.nu)
    a = st.a_const.copy()
    lower, upper = np.full(st.rows.size, -INF), np.full(st.rows.size, INF)
    for key, family in record["families"].items():
        rows = getattr(st.rows, key)
        if family.coefficients is not None:
            a[rows, plan] = family.coefficients
        lower[rows], upper[rows] = family.lower, family.upper
    q = st.q_const.copy()
    q[plan] += record["q_plan"]
    return np.triu(st.p_u), q, a, lower, upper


def test_the_solvers_qp_has_the_optimum_of_the_acceleration_form(replay):
    """The velocity-form QP (scattered into the CSC values) and the dense
    acceleration-form QP (solved to 1e-7 and polished: ADMM converges slowly on it, the
    reason the solver gets the velocity form): the same plan u (N, nu) [m/s², rad/s²]."""
    ctl, records = replay
    st = ctl.structure
    compared = 0
    for record in records[::10]:
        qp = record["qp"]
        x_v = tight(st.p_upper, qp.q, qp.matrix(), qp.lower, qp.upper)
        u_v = st.plan_of(x_v, record["v0"])
        x_u = tight(*acceleration_qp(ctl, record), eps=1e-7)
        u_u = x_u[: ctl.n * ctl.nu].reshape(ctl.n, ctl.nu)
        np.testing.assert_allclose(u_v, u_u, atol=1e-5)
        compared += np.abs(u_u).max() > 0.05  # a plan that moves
    assert compared >= 10


def test_every_accepted_plan_is_within_the_stated_accuracy(replay):
    """Each accepted solution against a tight solve of its QP: first node velocities
    within FIRST_NODE_TOL, rows violated by at most VIOLATION_TOL; a polish failure is
    refined (status "solved": polished, or converged to REFINE_EPS)."""
    ctl, records = replay
    st = ctl.structure
    refined = 0
    for record in records:
        qp, res = record["qp"], record["result"]
        assert res.ok and res.status == "solved", res.status
        refined += res.refined
        assert not (res.polish == POLISH_FAILED and not res.refined)
        ax = qp.times(res.x)
        assert max(float((qp.lower - ax).max()), float((ax - qp.upper).max())) <= VIOLATION_TOL
        ref = tight(st.p_upper, qp.q, qp.matrix(), qp.lower, qp.upper)
        assert np.abs(res.x[: ctl.nu] - ref[: ctl.nu]).max() <= FIRST_NODE_TOL
    assert refined >= 1  # the stream has polish failures: the refinement was exercised
