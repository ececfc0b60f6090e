"""tof_mpc: linearisation vs finite differences, the plan against its constraints
(recomputed with the numpy load formula and the arm model, not the QP's own model),
a safe situation left alone, direction selectivity, solver selection, ADMM iteration
counts against a tight reference solve."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from tipguard.control.base import ControllerContext, Cycle, angles_from_rotation
from tipguard.control.load_model import LoadModel
from tipguard.control.mpc import QpResult, TofMpc, TofMpcConfig
from tipguard.control.mpc.horizon import NodeStates
from tipguard.control.mpc.linear_model import affine_loads, stop_loads
from tipguard.control.mpc.plan import command_velocity
from tipguard.control.testing import make_observation
from tipguard.models import load_arm
from tipguard.observation import Command
from tipguard.physics.loads import wheel_loads
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState

#: arm slewed to the front-left, payload 350 kg: RR ≈ 860 N, extension lowers it
CRITICAL_Q = np.array([0.785, 0.26, -0.44, 0.3])
#: same slew, payload 200 kg, telescope at 0.6 m: RR ≈ 1430 N, ≈ 1700 N less per metre out
SELECTIVE_Q = np.array([0.785, 0.26, -0.44, 0.6])
#: arm forward, folded, no payload: every wheel > 5 kN
SAFE_Q = np.array([0.0, 0.3, -0.5, 0.0])
MARGINS = {"tof_min": (500.0,) * 4, "tof_opt": (1500.0,) * 4}


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def make_mpc(models, **overrides) -> TofMpc:
    machine, arm = models
    # Unit tests check the plan, not the clock: a generous CPU budget keeps a busy CI
    # machine from turning a slow solve into a time-out fault (timing: benchmarks/).
    budget = {"time_limit_ms": 1e3, "cold_time_limit_ms": 1e3}
    cfg = TofMpcConfig(**{**MARGINS, **budget, **overrides})
    return TofMpc(cfg, ControllerContext(machine, arm, 0.01, LoadModel(machine)))


def cycle_at(q, nominal: Command, previous: Command, *, payload=350.0, rotation=None,
             twist=(0.0, 0.0, 0.0)) -> Cycle:
    obs = make_observation(0.0, rotation=rotation, twist=twist, arm_q=q, payload_mass=payload)
    return Cycle(obs, nominal, previous, angles_from_rotation(obs.rotation))


def plan_rollout(mpc: TofMpc, cycle: Cycle, u: np.ndarray) -> NodeStates:
    """The node states of the plan u from the cycle's reference state."""
    return mpc.horizon.rollout(cycle.previous.twist, np.asarray(cycle.obs.arm_q),
                               cycle.previous.arm_qd, float(cycle.orientation[2]), u)


def node_loads(mpc: TofMpc, cycle: Cycle, roll: NodeStates, k: int,
               a: np.ndarray) -> np.ndarray:
    """Loads at node k's state (``roll``) with the accelerations a = (ξ̇, q̈), from the
    numpy formula + the arm's RNEA: an evaluation independent of the QP's model (4,)."""
    xi = roll.xi[k]
    orient = np.array([cycle.orientation[0], cycle.orientation[1], roll.psi[k]])
    w = mpc.context.arm.wrench_on_chassis(roll.q[k], roll.qd[k], a[3:],
                                          rotation_ground_from_chassis(*orient), [0.0, 0.0, xi[2]],
                                          [xi[0], xi[1], 0.0], [a[0], a[1], 0.0],
                                          [0.0, 0.0, a[2]])
    state = ChassisState.from_vectors(orient, xi, a[:3])
    return wheel_loads(mpc.context.machine, state, w).total


def recompute_plan_loads(mpc: TofMpc, cycle: Cycle, u: np.ndarray) -> np.ndarray:
    """Loads of the plan u from the numpy formula + the arm's RNEA at each node (N, 4)."""
    roll = plan_rollout(mpc, cycle, u)
    return np.array([node_loads(mpc, cycle, roll, k, u[k]) for k in range(mpc.n)])


def central_jacobian(f, x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """Central finite differences of f (an array of x's shape -> a vector) w.r.t. x."""
    flat = x.ravel()
    cols = []
    for i in range(flat.size):
        up, um = flat.copy(), flat.copy()
        up[i] += h
        um[i] -= h
        cols.append((f(up.reshape(x.shape)) - f(um.reshape(x.shape))) / (2 * h))
    return np.stack(cols, axis=1)


def test_load_linearisation_matches_finite_differences(models):
    mpc = make_mpc(models, arm_linearisation_nodes=10)
    models[1].set_payload(350.0)
    rot = rotation_ground_from_chassis(0.05, -0.04, 0.3)
    cyc = cycle_at(CRITICAL_Q, Command([0.5, 0, 0], [0.2, 0, 0, 0.1]),
                   Command([0.3, 0.1, 0.2], [0.1, 0.05, -0.1, 0.1]), rotation=rot)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(mpc.n, mpc.nu)) * 0.3
    pred = mpc.predict_loads(cyc, u)
    model = affine_loads(mpc.horizon, pred, u, 0.0, u[0])
    lmat, c = model.l_mat, model.c
    assert np.allclose(c + lmat @ u.ravel(), pred.loads.tof.ravel(), atol=1e-6)
    fd = central_jacobian(lambda x: mpc.predict_loads(cyc, x).loads.tof.ravel(), u)
    assert np.max(np.abs(fd - lmat)) < 1e-3 * max(1.0, np.max(np.abs(fd)))


def test_dynamic_factor_amplifies_the_direct_acceleration_terms(models):
    """eq. M1: with κ the affine loads gain κ (N_k(u_k) − N_k(u_cur)) at every node k,
    where N_k(a) is the numpy load formula + the arm's RNEA at node k's state (the
    rollout of u) with the accelerations a — an independent evaluation; κ = 0 and
    u = u_cur everywhere leave the model as it is."""
    models[1].set_payload(350.0)
    rot = rotation_ground_from_chassis(0.05, -0.04, 0.3)
    cyc = cycle_at(CRITICAL_Q, Command([0.5, 0, 0], [0.2, 0, 0, 0.1]),
                   Command([0.3, 0.1, 0.2], [0.1, 0.05, -0.1, 0.1]), rotation=rot)
    rng = np.random.default_rng(2)
    plain = make_mpc(models, arm_linearisation_nodes=10)
    amplified = make_mpc(models, arm_linearisation_nodes=10, dynamic_factor=0.6)
    u = rng.normal(size=(plain.n, plain.nu)) * 0.3
    u_cur = rng.normal(size=plain.nu) * 0.3
    pred = plain.predict_loads(cyc, u)
    m_plain = affine_loads(plain.horizon, pred, u, plain.cfg.rows.dynamic_factor, u_cur)
    m_amp = affine_loads(amplified.horizon, pred, u, amplified.cfg.rows.dynamic_factor, u_cur)
    lmat, c, lamp, camp = m_plain.l_mat, m_plain.c, m_amp.l_mat, m_amp.c
    gain = (camp + lamp @ u.ravel() - (c + lmat @ u.ravel())).reshape(plain.n, 4)
    roll = plan_rollout(plain, cyc, u)

    expected = np.array([0.6 * (node_loads(plain, cyc, roll, k, u[k])
                                - node_loads(plain, cyc, roll, k, u_cur))
                         for k in range(plain.n)])
    assert np.max(np.abs(expected)) > 100.0  # the test has something to see
    np.testing.assert_allclose(gain, expected, atol=1e-6 * np.max(np.abs(expected)) + 1e-6)
    same = np.tile(u_cur, (plain.n, 1))  # executing u_cur throughout: nothing changes
    np.testing.assert_allclose(camp + lamp @ same.ravel(), c + lmat @ same.ravel(),
                               atol=1e-6)


def test_casadi_and_numpy_load_backends_agree(models):
    machine = models[0]
    cas, num = LoadModel(machine, backend="casadi"), LoadModel(machine, backend="numpy")
    rng = np.random.default_rng(2)
    o = rng.uniform(-0.2, 0.2, (5, 3))
    xi, xid = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    w = rng.normal(size=(5, 6)) * 3000.0
    a, b = cas.evaluate_many(o, xi, xid, w), num.evaluate_many(o, xi, xid, w)
    for name in ("tof", "terms", "d_xi", "d_xi_dot", "d_wrench"):
        assert np.allclose(getattr(a, name), getattr(b, name), atol=1e-6), name
    assert np.allclose(a.d_orientation, b.d_orientation, atol=1e-3)


def test_plan_satisfies_its_constraints(models):
    """Feasible case (slack 0): the returned plan keeps TOF >= TOF_min at every node when
    its loads are recomputed with the numpy formula, within the linearisation error, and
    respects the velocity, acceleration and joint limits."""
    mpc = make_mpc(models, tof_min=(1200.0,) * 4, tof_opt=(2000.0,) * 4, selective=False,
                   arm_linearisation_nodes=10)
    arm = models[1]
    arm.set_payload(350.0)
    q = np.array([0.785, 0.26, -0.44, 0.0])  # RR ≈ 1.5 kN; nominal extends towards 1.2 m
    cyc = cycle_at(q, Command([0.8, 0, -0.3], [0.1, 0, 0, 0.3]), Command.stop(4))
    for _ in range(3):  # converge the real-time iteration on a frozen state
        out = mpc.compute(cyc)
        assert out.fault is None, out.fault
        u = out.plan.u
        cyc = Cycle(cyc.obs, cyc.nominal, cyc.previous, cyc.orientation)
    assert float(out.plan.slack.max()) < 1.0  # feasible: no slack [N]
    loads = recompute_plan_loads(mpc, cyc, u)
    assert np.all(loads >= np.asarray(mpc.cfg.tof_min)[None, :] - 30.0), loads.min(axis=0)
    roll = mpc.horizon.rollout(cyc.previous.twist, q, cyc.previous.arm_qd, 0.0, u)
    tol = 1e-3
    assert np.all(np.abs(u[:, :3]) <= mpc.a_max + tol)
    assert np.all(np.abs(u[:, 3:]) <= arm.qdd_max + tol)
    assert np.all(np.abs(roll.xi) <= mpc.v_max + tol)
    assert np.all(np.abs(roll.qd) <= arm.qd_max + tol)
    assert np.all(roll.q <= arm.q_max + tol) and np.all(roll.q >= arm.q_min - tol)
    # the nominal would break the margin, the plan does not: it deviates later in the
    # horizon (the first command may still equal the rate-limited nominal)
    nominal_loads = out.plan.nominal_loads
    assert nominal_loads.min() < 1200.0 - 100.0
    u_nom = mpc.problem(cyc).u_nom
    roll_nom = mpc.horizon.rollout(cyc.previous.twist, q, cyc.previous.arm_qd, 0.0, u_nom)
    deviation = max(np.abs(roll.qd - roll_nom.qd).max(),
                    np.abs(roll.xi - roll_nom.xi).max())
    assert deviation > 0.01


def test_safe_situation_passes_nominal_unchanged(models):
    mpc = make_mpc(models)
    models[1].set_payload(0.0)
    nominal = Command([0.6, 0.0, 0.1], [0.05, 0.02, 0.0, 0.0])
    cyc = cycle_at(SAFE_Q, nominal, nominal, payload=0.0, twist=nominal.twist)
    out = mpc.compute(cyc)
    assert out.fault is None and not out.limited
    assert np.allclose(out.command.twist, nominal.twist, atol=2e-3)
    assert np.allclose(out.command.arm_qd, nominal.arm_qd, atol=2e-3)


def kinematic_loop(mpc: TofMpc, q0, nominal: Command, steps: int, payload=350.0,
                   rotation=None):
    """Close the loop on an ideal plant (q integrates the command); numpy loads per step
    (chassis at rest, level or at ``rotation``)."""
    q = np.array(q0, dtype=float)
    prev = Command.stop(4)
    commands, loads = [], []
    arm = mpc.context.arm
    rot = np.eye(3) if rotation is None else rotation
    state = (ChassisState.from_vectors() if rotation is None
             else ChassisState.from_vectors(np.array(angles_from_rotation(rotation))))
    for _ in range(steps):
        cyc = cycle_at(q, nominal, prev, payload=payload, rotation=rotation)
        out = mpc.compute(cyc)
        assert out.fault is None, out.fault
        cmd = out.command
        qdd = (cmd.arm_qd - prev.arm_qd) / 0.01
        w = arm.wrench_on_chassis(q, cmd.arm_qd, qdd, rot, np.zeros(3), np.zeros(3),
                                  np.zeros(3), np.zeros(3))
        loads.append(wheel_loads(mpc.context.machine, state, w).total)
        commands.append(cmd.arm_qd.copy())
        q = q + 0.01 * cmd.arm_qd
        prev = cmd
    return np.array(commands), np.array(loads), q


def test_startup_solves_have_the_cold_time_limit(models):
    """Until a solve has converged (OSQP status "solved"), every solve has the cold time
    limit: its warm start is an unconverged iterate (the nominal overreach_pickup's
    second cycle takes 170 ADMM iterations, 350 with ``planned_lift_mass_error`` = 0.3,
    up to 10.8 ms against the 10 ms limit, after a first one that ends at max_iter).
    Once one has converged, the next is held to ``time_limit_ms``."""
    nominal = Command(np.zeros(3), np.array([0.0, 0.0, 0.0, 0.2]))
    q = np.array([0.785, 0.26, -0.44, 0.3])
    # 10 iterations: not converged, accepted (``accept_inaccurate``)
    mpc = make_mpc(models, max_iter=10, time_limit_ms=1e-3, cold_time_limit_ms=1e3)
    prev = Command.stop(4)
    for _ in range(3):
        out = mpc.compute(cycle_at(q, nominal, prev))
        assert out.fault is None, out.fault
        assert out.info["status"] in ("maximum iterations reached", "solved inaccurate")
        prev = out.command
    settled = make_mpc(models, time_limit_ms=1e-3, cold_time_limit_ms=1e3)
    first = settled.compute(cycle_at(q, nominal, Command.stop(4)))
    assert first.info["status"] == "solved", first.info
    second = settled.compute(cycle_at(q, nominal, first.command))
    assert second.info["status"].startswith("time-out: CPU time"), second.info


def slow_second_solve(models, deadline_fraction: float,
                      clock_scale: float = 1.0, time_limit_ms: float = 2.0):
    """The second cycle of a drive-and-slew plan with the margins far above the loads,
    after a converged first, at an accuracy of 1e-12 (≈ 290 ADMM iterations) against a
    ``time_limit_ms`` time-out (2 ms). The thread's CPU clock is replaced by one that
    advances ``clock_scale`` × 0.014 ms per ADMM iteration OSQP reports (≈ 4 ms for the
    solve at scale 1), so the deadline logic is tested independently of the machine's
    speed and load."""
    nominal = Command(np.array([0.5, 0.0, 0.3]), np.array([0.0, -0.1, 0.2, 0.3]))
    q = np.array([0.0, 0.26, -0.44, 0.6])
    mpc = make_mpc(models, tof_min=(4000.0,) * 4, tof_opt=(5000.0,) * 4,
                   deadline_fraction=deadline_fraction)
    first = mpc.compute(cycle_at(q, nominal, Command.stop(4)))
    assert first.info["status"] == "solved", first.info
    mpc.solver.prob.update_settings(eps_abs=1e-12, eps_rel=1e-12, polishing=False)
    mpc.solver.realtime = dataclasses.replace(mpc.solver.realtime, time_limit_ms=time_limit_ms)
    mpc.solver.settings = dataclasses.replace(mpc.solver.settings, max_iter=20000)
    iterations = [0]
    solve = mpc.solver.prob.solve

    def counted_solve(*args, **kwargs):
        res = solve(*args, **kwargs)
        iterations[0] += int(res.info.iter)
        return res

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mpc.solver.prob, "solve", counted_solve)
        patch.setattr(time, "thread_time", lambda: clock_scale * 14e-6 * iterations[0])
        return mpc.compute(cycle_at(q, nominal, first.command))


def test_a_solve_at_its_deadline_stops_with_an_accepted_iterate(models):
    """``deadline_fraction``: the solve stops at that share of the CPU time-out, and its
    iterate is used (it passes the constraint check). The same solve without a deadline
    runs past the time-out: "time-out", the fallback (``slow_second_solve``: ≈ 290
    iterations, ≈ 4 ms, against 2 ms)."""
    held = slow_second_solve(models, 0.5)
    assert held.fault is None and held.info["status"] == "run time limit reached", held.info
    assert 0 < held.info["iterations"] < 290 and "fallback" not in held.info
    assert np.all(np.isfinite(held.command.arm_qd))
    late = slow_second_solve(models, 0.0)
    assert late.info["status"].startswith("time-out: CPU time"), late.info
    assert "fallback" in late.info


def test_the_deadline_is_the_threads_cpu_time(models, monkeypatch):
    """The budget is read from this thread's CPU clock (``time.thread_time``), not the
    wall clock: with that clock running at ¼ of the rate the same solve runs ≥ 2× the
    iterations before its deadline, and still no time-out and no fallback."""
    plain = slow_second_solve(models, 0.5)
    slow = slow_second_solve(models, 0.5, clock_scale=0.25)
    assert plain.info["status"] == "run time limit reached", plain.info
    assert slow.fault is None and "fallback" not in slow.info, slow.info
    assert not slow.info["status"].startswith("time-out"), slow.info  # an accepted status
    assert slow.info["iterations"] >= 2 * plain.info["iterations"], (slow.info, plain.info)


def test_the_chunked_solve_is_one_admm_run(models, monkeypatch):
    """ADMM runs in chunks of ``CHUNK_ITERATIONS`` with the CPU deadline checked between
    them: the chunks continue one run exactly — the same iteration count and the same
    command, bit for bit, as one uninterrupted OSQP call (no deadline, time-out far)."""
    from tipguard.control.mpc import solver

    chunked = slow_second_solve(models, 0.0, time_limit_ms=1e4)
    assert chunked.info["iterations"] > 3 * solver.CHUNK_ITERATIONS, chunked.info
    monkeypatch.setattr(solver, "CHUNK_ITERATIONS", 10**6)
    whole = slow_second_solve(models, 0.0, time_limit_ms=1e4)
    assert whole.info["status"] == chunked.info["status"] == "solved", (whole.info,
                                                                        chunked.info)
    assert whole.info["iterations"] == chunked.info["iterations"]
    assert np.array_equal(whole.command.twist, chunked.command.twist)
    assert np.array_equal(whole.command.arm_qd, chunked.command.arm_qd)


def test_direction_selective(models):
    """Near the margin (RR ≈ 1430 N, TOF_min = 1000 N): retracting the telescope (raises RR)
    passes unchanged; extending (lowers RR) is stopped before RR crosses TOF_min and
    before the joint limit, although the nominal asks for 0.2 m/s throughout."""
    models[1].set_payload(200.0)
    mpc = make_mpc(models, tof_min=(1000.0,) * 4, tof_opt=(2000.0,) * 4)
    qdd = float(models[1].qdd_max[3])
    ramp = int(np.ceil(0.2 / qdd / 0.01)) + 2
    retract = Command([0, 0, 0], [0, 0, 0, -0.2])
    cmds, loads, _ = kinematic_loop(mpc, SELECTIVE_Q, retract, 100, payload=200.0)
    # after the q̈_max ramp: exactly the nominal
    assert np.allclose(cmds[ramp:], retract.arm_qd, atol=2e-3)
    assert loads[-1, 2] > loads[0, 2] + 200.0
    mpc.reset()
    extend = Command([0, 0, 0], [0, 0, 0, 0.2])
    cmds, loads, q_end = kinematic_loop(mpc, SELECTIVE_Q, extend, 300, payload=200.0)
    assert cmds[:, 3].max() > 0.1  # it did move towards the nominal first
    assert abs(cmds[-1, 3]) < 0.01  # and stopped (an exponential approach, ≈ 0.35 s)
    # braking the telescope itself lowers RR (its inertia): the plan rides the margin and
    # the loop overshoots it by the dynamic effect it meets at the boundary (≈ 100 N)
    assert loads[:, 2].min() > 1000.0 - 150.0
    assert q_end[3] < float(models[1].q_max[3]) - 0.1


def test_qpsolvers_backend_matches_direct_osqp(models):
    models[1].set_payload(350.0)
    nominal = Command([0.3, 0, 0], [0.1, 0, 0, 0.2])
    cyc = cycle_at(CRITICAL_Q, nominal, Command([0.3, 0, 0], [0.1, 0, 0, 0.2]))
    direct = make_mpc(models, eps_abs=1e-5, eps_rel=1e-5).compute(cyc)
    viaqp = make_mpc(models, solver="qpsolvers:osqp").compute(cyc)
    assert direct.fault is None and viaqp.fault is None
    assert np.allclose(direct.command.twist, viaqp.command.twist, atol=5e-3)
    assert np.allclose(direct.command.arm_qd, viaqp.command.arm_qd, atol=5e-3)


def _capture_qps(mpc: TofMpc) -> list[dict]:
    """Record the QP data and OSQP's answer of every solve of ``mpc`` (direct OSQP)."""
    record: list[dict] = []
    solve = mpc.solver.solve

    def spy(qp, x0, y0, **kwargs):
        res = solve(qp, x0, y0, **kwargs)
        record.append(dict(a=qp.ax.copy(), q=qp.q.copy(),
                           l=qp.lower.copy(), u=qp.upper.copy(), res=res))
        return res

    mpc.solver.solve = spy
    return record


def _reference_solution(mpc: TofMpc, qp: dict) -> np.ndarray:
    """The same QP solved cold to 1e-8 (an independent OSQP instance, no warm start)."""
    import osqp
    import scipy.sparse as sp

    a = mpc.structure.a_pattern.copy()
    a.data[:] = qp["a"]  # the CSC values of this pattern
    prob = osqp.OSQP()
    prob.setup(sp.csc_matrix(mpc.structure.p_upper), qp["q"], a, qp["l"], qp["u"], verbose=False,
               eps_abs=1e-8, eps_rel=1e-8, max_iter=200000, polishing=True)
    res = prob.solve(raise_error=False)
    assert str(res.info.status) == "solved"
    return np.asarray(res.x)


@pytest.mark.parametrize("case", ["deep_violation", "riding_margin"])
def test_admm_converges_in_few_iterations(models, case):
    """With the shipped penalty (ρ, μ) and OSQP settings every warm solve of a closed
    loop converges ("solved", not max-iter / inaccurate; a poorly conditioned penalty made
    campaign runs time out at max_iter) in far fewer than max_iter iterations, both with a wheel
    ≈ 640 N below TOF_min (the exact penalty active at every node: large duals) and
    riding the margin (plan ≈ nominal, a guard for the easy regime). Iteration counts are
    deterministic (fixed ``adaptive_rho_interval``), not timing. The accepted plan equals
    a cold 1e-8 solve of the same QP within OSQP's tolerance (node velocities [m/s,
    rad/s]). Measured: deep case max 120 iterations (p50 10); with ρ = 10 /kN,
    μ = 1000 /kN² and OSQP's duality-gap test on it was 590."""
    defaults = TofMpcConfig()
    margins = {"tof_min": defaults.tof_min, "tof_opt": defaults.tof_opt}
    if case == "deep_violation":
        q0, payload, nominal = CRITICAL_Q, 350.0, Command([0.3, 0, -0.2], [0.1, 0, 0, 0.2])
    else:
        q0, payload, nominal = SELECTIVE_Q, 200.0, Command([0, 0, 0], [0, 0, 0, 0.2])
        margins = {"tof_min": (1000.0,) * 4, "tof_opt": (2000.0,) * 4}
    models[1].set_payload(payload)
    mpc = make_mpc(models, **margins)
    record = _capture_qps(mpc)
    _, loads, _ = kinematic_loop(mpc, q0, nominal, 60, payload=payload)
    if case == "deep_violation":
        assert loads[:, 2].min() < float(defaults.tof_min[2]) - 400.0  # really below
    its = np.array([r["res"].iterations for r in record])
    statuses = {r["res"].status for r in record}
    assert statuses == {"solved"}, statuses
    assert its.max() <= 250, (np.percentile(its, 50), its.max())
    nv = mpc.n * mpc.nu
    for qp in record[::15]:
        ref = _reference_solution(mpc, qp)
        assert np.abs(qp["res"].x[:nv] - ref[:nv]).max() < 0.02


def test_command_keeps_the_plans_share_of_the_nominal_step():
    """v_c = v_0 + w (v_nom − v_0) + Δt_c (u_0 − w u_nom), w = clip(u_0/u_nom, 0, 1):
    the nominal exactly when the plan is the nominal plan, a hold when the plan holds a
    ramped nominal (adding only the plan's correction to the nominal step would pass 90 %
    of each ramp step), the plan's
    own acceleration when it departs the other way."""
    v0 = np.array([1.5, 0.0, 0.2])
    dt = 0.01
    # a ramped brake: nominal 0.0075 m/s lower this cycle; over node_dt = 0.1 s the
    # nominal plan's first acceleration is −0.075 m/s²
    v_first = np.array([1.4925, 0.0, 0.2])
    u_nom = np.array([-0.075, 0.0, 0.0])
    same = command_velocity(v0, v_first, u_nom, u_nom, dt)
    np.testing.assert_allclose(same, v_first, atol=1e-15)  # plan = nominal: transparent
    hold = command_velocity(v0, v_first, np.zeros(3), u_nom, dt)
    np.testing.assert_allclose(hold, v0, atol=1e-15)  # plan holds: no step at all
    half = command_velocity(v0, v_first, 0.5 * u_nom, u_nom, dt)
    np.testing.assert_allclose(half, v0 + 0.5 * (v_first - v0), atol=1e-15)
    # the plan brakes harder than the nominal (same direction, w = 1): nominal + extra
    hard = command_velocity(v0, v_first, np.array([-1.0, 0.0, 0.0]), u_nom, dt)
    np.testing.assert_allclose(hard, v_first + dt * np.array([-1.0 + 0.075, 0.0, 0.0]))
    # the plan reverses a nominal acceleration (w = 0): its own acceleration
    rev = command_velocity(v0, np.array([1.51, 0.0, 0.2]), np.array([-0.5, 0, 0]),
                                   np.array([0.1, 0.0, 0.0]), dt)
    np.testing.assert_allclose(rev, v0 + dt * np.array([-0.5, 0.0, 0.0]))


def test_stopping_reserve_rows_are_the_loads_of_a_stop_from_each_node(models):
    """eq. M2: c_s + L_s u equals, at every node k, the numpy load formula + the arm's RNEA
    at node k's state (the rollout of u) with the accelerations −v_k / T_s — an
    independent evaluation — and L_s matches finite differences of that evaluation."""
    models[1].set_payload(350.0)
    rot = rotation_ground_from_chassis(0.05, -0.04, 0.3)
    cyc = cycle_at(CRITICAL_Q, Command([0.5, 0, 0], [0.2, 0, 0, 0.1]),
                   Command([0.6, 0.1, 0.2], [0.1, 0.05, -0.1, 0.1]), rotation=rot)
    mpc = make_mpc(models, arm_linearisation_nodes=10, stop_time=1.5)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(mpc.n, mpc.nu)) * 0.3
    v0 = np.concatenate([cyc.previous.twist, cyc.previous.arm_qd])

    def stop_evaluated(plan: np.ndarray) -> np.ndarray:
        roll = plan_rollout(mpc, cyc, plan)
        return np.concatenate([
            node_loads(mpc, cyc, roll, k, -np.concatenate([roll.xi[k], roll.qd[k]]) / 1.5)
            for k in range(mpc.n)])

    ev = mpc.predict_loads(cyc, u).loads
    model = affine_loads(mpc.horizon, mpc.predict_loads(cyc, u), u, 0.0, u[0])
    l_stop, c_stop = stop_loads(mpc.horizon, model, v0, 1.5)
    expected = stop_evaluated(u)
    plan = (c_stop + l_stop @ u.ravel())
    # the stop lowers some load by more than the test's tolerance: it has something to see
    assert np.max(np.abs(expected - ev.tof.ravel())) > 200.0
    np.testing.assert_allclose(plan, expected, atol=1e-6 * np.max(np.abs(expected)))
    # Jacobian: the state terms are linearised at the plan's own accelerations, so take
    # a plan that is itself a stop (u_{k-1} = -v_k / T_s, i.e. -v_{k-1} / (T_s + dt)):
    # there the linearisation point is the stop's, and L_s must match finite differences
    stop_plan = np.zeros_like(u)
    v = v0.copy()
    for j in range(mpc.n):
        stop_plan[j] = -v / (1.5 + mpc.horizon.dts[j])
        v = v + mpc.horizon.dts[j] * stop_plan[j]
    pred = mpc.predict_loads(cyc, stop_plan)
    ev = pred.loads
    l_stop, c_stop = stop_loads(mpc.horizon, affine_loads(mpc.horizon, pred, stop_plan, 0.0,
                                                          stop_plan[0]), v0, 1.5)
    np.testing.assert_allclose(c_stop + l_stop @ stop_plan.ravel(), ev.tof.ravel(),
                               atol=1e-6 * np.max(np.abs(expected)))
    fd = central_jacobian(stop_evaluated, stop_plan)
    assert np.max(np.abs(fd - l_stop)) < 1e-3 * max(1.0, np.max(np.abs(fd)))


#: nose down a 12° slope, arm forward and out with 600 kg: the rear wheels ≈ 965 N at
#: rest, below TOF_min = 1500 N
DOWNHILL_Q = np.array([0.0, 0.26, -0.44, 0.6])
DOWNHILL_ROT = (0.0, 0.21, 0.0)


def _drive_trace(models, nominal_vx, steps: int, v_start: float, **overrides) -> np.ndarray:
    """v_x commanded cycle by cycle on the downhill machine; the loop runs on the model
    (the command becomes the next reference). ``nominal_vx(k)`` is the nominal at step k."""
    models[1].set_payload(600.0)
    rot = rotation_ground_from_chassis(*DOWNHILL_ROT)
    mpc = make_mpc(models, tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4, **overrides)
    previous = Command([v_start, 0.0, 0.0], [0.0] * 4)
    out_v = []
    for k in range(steps):
        cyc = cycle_at(DOWNHILL_Q, Command([nominal_vx(k), 0.0, 0.0], [0.0] * 4), previous,
                       payload=600.0, rotation=rot, twist=tuple(previous.twist))
        out = mpc.compute(cyc)
        assert out.fault is None, out.fault
        previous = out.command
        out_v.append(float(previous.twist[0]))
    return np.array(out_v)


def test_stopping_reserve_slows_the_gain_of_speed_a_stop_could_not_shed(models):
    """Nose down a 12° slope, arm forward and out with 600 kg: the rear wheels carry
    ≈ 965 N at rest, above the reserve's floor (750 N, f_s = 0.5) and below TOF_min.
    Driving forward raises them while it accelerates (so the TOF_min rows let it go),
    but a stop from v unloads them by ≈ 476 N s/m · v / T_s, below the floor beyond
    ≈ 0.45 m/s. Without the reserve the plan reaches the nominal 0.8 m/s at a_max
    (0.8 s); with it (T_s = 1 s) the speed beyond what it could shed is gained slowly
    (the bound follows the plan once short of the floor: "no worse than now"): still
    below 0.7 m/s after 1.5 s. Already at 0.8 m/s the reserve does not brake, and
    reversing (its stop loads the rear) is not limited by it. The loop runs on the model
    (the command becomes the next reference)."""
    models[1].set_payload(600.0)
    rest = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    ev = make_mpc(models, tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4).predict_loads(
        cycle_at(DOWNHILL_Q, rest, rest, payload=600.0,
                 rotation=rotation_ground_from_chassis(*DOWNHILL_ROT)), np.zeros((10, 7))).loads
    assert 750.0 < ev.tof[0, 2:].min() and ev.tof[0, 2:].max() < 1200.0  # as described

    def speed_after(v_x: float, stop_time: float, v_start: float = 0.0) -> float:
        return float(_drive_trace(models, lambda k: v_x, 150, v_start,
                                  stop_time=stop_time)[-1])

    free, slowed = speed_after(0.8, 0.0), speed_after(0.8, 1.0)
    assert free > 0.79, free  # without the reserve: the nominal, after the a_max ramp
    assert 0.3 < slowed < 0.7, slowed  # with it: the gain beyond ≈ 0.45 m/s is slow
    assert speed_after(0.8, 1.0, v_start=0.8) > 0.79  # at speed: no brake from the reserve
    # reversing: its stop loads the rear, so the reserve changes nothing (the TOF_min rows
    # hold it: accelerating backwards unloads the rear)
    assert speed_after(-0.8, 1.0) == pytest.approx(speed_after(-0.8, 0.0), abs=1e-3)


def test_stop_priority_slows_a_motion_the_operator_stops(models):
    """eq. M3. Driving downhill at 0.8 m/s with the rear wheels already below TOF_min,
    every brake unloads them further, so without ``hold_decel`` the plan holds the speed
    after the operator's stop (the exact penalty outweighs the tracking). With
    a_h = 0.25 m/s² the speed falls at least at a_h and never faster than a_max. A
    ramped stop (the nominal 0.0075 m/s lower each cycle, 0.75 m/s²) is not followed at
    the ramp's rate: the plan's own (≈ a_h), where the share formula alone would take
    the nominal's step every cycle. Speed the operator keeps is not touched."""
    stop = _drive_trace(models, lambda k: 0.0, 150, 0.8)
    assert stop[-1] > 0.7, stop[-1]  # held: the reason for eq. M3
    a_h = 0.25
    held = _drive_trace(models, lambda k: 0.0, 150, 0.8, hold_decel=(a_h, 0.15, 0.2))
    decel = -np.diff(np.concatenate([[0.8], held])) / 0.01
    assert decel.min() > a_h - 1e-3 and decel.max() < 1.0 + 1e-6
    assert held[-1] < 0.8 - a_h * 1.5 + 1e-3
    ramp = _drive_trace(models, lambda k: max(0.0, 0.8 - 0.0075 * (k + 1)), 100, 0.8,
                        hold_decel=(a_h, 0.15, 0.2))
    decel = -np.diff(np.concatenate([[0.8], ramp])) / 0.01
    assert decel.min() > a_h - 1e-3
    assert ramp[-1] > 0.8 - 0.5 * 1.0, ramp[-1]  # well behind the ramp (at 0 by k = 106)
    cruise = _drive_trace(models, lambda k: 0.8, 50, 0.8, hold_decel=(a_h, 0.15, 0.2))
    np.testing.assert_allclose(cruise, 0.8, atol=1e-3)


def test_start_inhibit_keeps_a_machine_at_rest_that_could_not_stop_gently(models):
    """eq. M4. The downhill machine's rear wheels carry ≈ 965 N at rest and a stop
    unloads them by ≈ 476 N per m/s². The stop the inhibit assumes is the slowest the
    machine will make, a_s = max(a_h, a_min): the stop priority's a_h = 0.25 m/s² and the
    honoured floor a_min = ``stop_decel_min``. With a_min = 0.5 m/s² the stop leaves
    ≈ 727 N: the plan does not set off downhill with the floor at f_c = 0.5 (750 N)
    (forward: its stop unloads the rear), and does with f_c = 0.4 (600 N), exactly as
    without the inhibit. Were the stop only a_h (a_min = 0.25 m/s², ≈ 846 N left) it
    would set off at f_c = 0.5 too. Reversing (its stop loads the rear) is not
    inhibited. A machine already moving whose stop leaves < 900 N (f_c = 0.6) gains no
    speed (eq. M4's continue check: 0.8 m/s kept with 1.2 asked) and is not braked."""
    base = {"hold_decel": (0.25, 0.15, 0.2), "stop_time": 2.0}
    held = _drive_trace(models, lambda k: 0.8, 100, 0.0, start_floor_fraction=0.5, **base)
    np.testing.assert_allclose(held, 0.0, atol=1e-9)
    free = _drive_trace(models, lambda k: 0.8, 100, 0.0, **base)
    assert free[-1] > 0.3
    np.testing.assert_allclose(
        _drive_trace(models, lambda k: 0.8, 100, 0.0, start_floor_fraction=0.4, **base),
        free, atol=1e-9)
    gentle = {**base, "stop_decel_min": (0.25, 0.15, 0.2)}
    np.testing.assert_allclose(
        _drive_trace(models, lambda k: 0.8, 100, 0.0, start_floor_fraction=0.5, **gentle),
        _drive_trace(models, lambda k: 0.8, 100, 0.0, **gentle), atol=1e-9)
    back = _drive_trace(models, lambda k: -0.8, 100, 0.0, start_floor_fraction=0.6, **base)
    np.testing.assert_allclose(back, _drive_trace(models, lambda k: -0.8, 100, 0.0, **base),
                               atol=1e-9)
    moving = _drive_trace(models, lambda k: 1.2, 50, 0.8, start_floor_fraction=0.6, **base)
    assert _drive_trace(models, lambda k: 1.2, 50, 0.8, **base)[-1] > 0.95
    np.testing.assert_allclose(moving, 0.8, atol=1e-6)


def test_deep_tier_keeps_a_dip_from_being_traded_for_a_later_gain(models):
    """eq. M5. Arm forward and raised with 646 kg on a slope that leaves the rear-left
    wheel ≈ 810 N (below TOF_min = 1500 N); the nominal slews to the left at 0.4 rad/s.
    The slewed arm loads that wheel later, but the slew's start unloads it at once (the
    reaction of the payload's tangential acceleration). Without the tier the plan starts
    at ≈ q̈_max and the wheel dips to ≈ 300 N (a diagonal_reach_turn draw of the campaign
    lifted that way); with the deep floor at 450 N (f_d = 0.3) or 750 N (f_d = 0.5) the dip
    stays within the linearisation error of it, and the slew still goes on. Loads from
    the numpy formula + the arm's RNEA on the commands (the loop runs on the model)."""
    q0 = np.array([0.0, 1.3, 0.0, 0.3])
    rot = rotation_ground_from_chassis(0.17, 0.22, 0.0)
    state = ChassisState.from_vectors(np.array(angles_from_rotation(rot)))
    nominal = Command([0.0, 0.0, 0.0], [0.4, 0.0, 0.0, 0.0])
    arm = models[1]

    def slew(deep: float) -> tuple[np.ndarray, np.ndarray]:
        arm.set_payload(646.0)
        mpc = make_mpc(models, tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4,
                       deep_floor_fraction=deep)
        cmds, loads, _ = kinematic_loop(mpc, q0, nominal, 80, payload=646.0, rotation=rot)
        return loads[:, 3], cmds[:, 0]

    models[1].set_payload(646.0)
    rest = wheel_loads(models[0], state, arm.wrench_on_chassis(
        q0, np.zeros(4), np.zeros(4), rot, *([np.zeros(3)] * 4))).total[3]
    assert 700.0 < rest < 900.0, rest  # as described
    free, free_rate = slew(0.0)
    assert free.min() < 350.0, free.min()
    for deep, floor in ((0.3, 450.0), (0.5, 750.0)):
        loads, rates = slew(deep)
        assert loads.min() > floor - 40.0, (deep, loads.min())
        assert rates[-1] > 0.05, (deep, rates[-1])  # not held
        assert rates.sum() <= free_rate.sum() + 1e-6  # and not faster than without


def test_fallback_stand_in_is_used_while_no_worse_than_now(models):
    """An unsolved QP: the last plan stands in while its loads stay ≥
    min(0.5 TOF_min, its node-1 load) per wheel. A wheel resting at 600 N (below 750 N)
    that the stand-in keeps there is bridged; one it takes from 600 to 500 N, or from
    900 N across 750 N, latches the stop (fault)."""
    models[1].set_payload(0.0)
    nominal = Command([0.3, 0.0, 0.0], [0.0] * 4)
    cycle = cycle_at(SAFE_Q, nominal, nominal, payload=0.0, twist=nominal.twist)

    def fallback(wheel_rr: np.ndarray):
        mpc = make_mpc(models, tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4)
        assert mpc.compute(cycle).fault is None
        tof = np.full((mpc.n, 4), 5000.0)
        tof[:, 2] = wheel_rr
        real = mpc.predict_loads

        def predicted(*args):
            p = real(*args)
            return dataclasses.replace(p, loads=dataclasses.replace(p.loads, tof=tof))

        mpc.predict_loads = predicted
        mpc.solver.solve = lambda *args, **kwargs: QpResult(False, "injected", None, None)
        return mpc.compute(cycle)

    reason = "QP not solved: injected"
    level = fallback(np.full(10, 600.0))
    assert level.fault is None and level.limited and level.plan.fallback == reason
    assert level.info["fallback"] == reason
    assert fallback(np.linspace(600.0, 500.0, 10)).fault == reason
    assert fallback(np.linspace(900.0, 700.0, 10)).fault == reason
    assert fallback(np.linspace(900.0, 760.0, 10)).fault is None


def test_stop_priority_holds_a_ramped_stop_also_from_an_inexact_plan(models):
    """eq. M3's command on an inexact solve (10 ADMM iterations, no polish): the plan's
    node-1 velocity lands a few mm/s past the cap r_1, and the command must still slow
    at the plan's own rate, at least a_h, not follow the nominal's ramped stop
    (0.75 m/s²; the command formula of 959fcca did, at 0.56 m/s² mean: diagonal
    variants 105 and 280 lifted their rear wheel that way)."""
    a_h = 0.25
    ramp = _drive_trace(models, lambda k: max(0.0, 0.8 - 0.0075 * (k + 1)), 100, 0.8,
                        hold_decel=(a_h, 0.15, 0.2), max_iter=10, polish=False)
    decel = -np.diff(np.concatenate([[0.8], ramp])) / 0.01
    assert decel.min() > a_h - 1e-3, decel.min()
    assert decel.mean() < a_h + 0.05, decel.mean()
    assert ramp[-1] > 0.5, ramp[-1]  # the ramp reaches 0.05 m/s by then
