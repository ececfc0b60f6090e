"""tof_mpc's objective: where the room ahead is short, the plan still moves now.

The plan block of the QP (tracking Hessian and gradient of ``tipguard.control.mpc.cost``)
is solved alone with OSQP under the acceleration box and one stand-in for a load row at
the end of the horizon: the slew may turn at most D before the horizon ends. Without
that row the plan is the rate-limited nominal exactly; with it, the first node — the one
the command executes — still moves towards the operator's command: a machine with room
to move moves.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import ControllerContext
from tipguard.control.load_model import LoadModel
from tipguard.control.mpc import TofMpc, TofMpcConfig
from tipguard.control.mpc.cost import hessian, tracking_gradient
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model

SLEW = 3  # the slew's input index: (v_x, v_y, ψ̇, slew, lift, tilt, extend)


@pytest.fixture(scope="module")
def mpc() -> TofMpc:
    machine = machine_from_model()
    return TofMpc(TofMpcConfig(), ControllerContext(machine, load_arm(), 0.01,
                                                    LoadModel(machine)))


def plan_with_room(mpc: TofMpc, target: float, room: float | None) -> np.ndarray:
    """Accelerations u (N, nu) of the tracking objective from rest, the slew asked to
    turn at ``target`` [rad/s], with its turn over the horizon bounded by ``room`` [rad]
    (None: no such row)."""
    h, nu = mpc.horizon, mpc.nu
    v0, goal = np.zeros(nu), np.zeros(nu)
    goal[SLEW] = target
    u_nom = h.rate_limited(v0, goal, mpc.a_limits)
    size = h.n * nu
    p = hessian(h, mpc.variables, mpc.cfg.cost, mpc.w_v, mpc.w_u, 1.0)[:size, :size]
    q = tracking_gradient(h, mpc.w_v, mpc.w_u, v0, u_nom, goal)
    rows, lo, hi = [sp.identity(size)], [-np.tile(mpc.a_limits, h.n)], [np.tile(
        mpc.a_limits, h.n)]
    if room is not None:  # sign(target) Δq_slew(t_N) = Σ_j sq[N-1, j] |u_j,slew| <= room
        row = np.zeros(size)
        row[SLEW::nu] = np.sign(target) * h.sq[-1]
        rows.append(sp.csc_matrix(row[None, :]))
        lo.append(np.array([-np.inf]))
        hi.append(np.array([room]))
    solver = osqp.OSQP()
    solver.setup(sp.triu(sp.csc_matrix(p)).tocsc(), q, sp.vstack(rows).tocsc(),
                 np.concatenate(lo), np.concatenate(hi), eps_abs=1e-9, eps_rel=1e-9,
                 max_iter=100000, polishing=True, verbose=False)
    result = solver.solve(raise_error=False)
    assert result.info.status == "solved"
    return result.x.reshape(h.n, nu)


def test_without_a_limiting_row_the_plan_is_the_rate_limited_nominal(mpc) -> None:
    goal = np.zeros(mpc.nu)
    goal[SLEW] = -0.4
    u = plan_with_room(mpc, -0.4, None)
    np.testing.assert_allclose(u, mpc.horizon.rate_limited(np.zeros(mpc.nu), goal,
                                                           mpc.a_limits), atol=1e-5)


@settings(max_examples=15, deadline=None)
@given(share=st.floats(0.25, 0.8), target=st.sampled_from([-0.4, -0.2, 0.3]))
def test_short_room_ahead_still_moves_the_first_node(mpc, share, target) -> None:
    """Room for ``share`` of the nominal's turn over the horizon: the row binds, and the
    first node — the one the command executes — moves in the operator's direction, at
    least a quarter as fast as the nominal's first node. (Tracking the rate-limited ramp
    instead, the offset the room asks for falls on the first nodes: they are held, or
    turned back, while the later ones move.)"""
    h = mpc.horizon
    nominal = h.sv @ plan_with_room(mpc, target, None)[:, SLEW]
    nominal_turn = abs(float(h.sq[-1] @ plan_with_room(mpc, target, None)[:, SLEW]))
    u = plan_with_room(mpc, target, share * nominal_turn)[:, SLEW]
    assert abs(float(h.sq[-1] @ u)) == pytest.approx(share * nominal_turn, rel=1e-3)
    first = float(h.sv[0] @ u) * np.sign(target)
    assert first >= 0.25 * abs(float(nominal[0]))
