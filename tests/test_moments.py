"""TOM / ITOM about the support-polygon edges: the edge-moment identity against the
wheel loads (two independent computations), TOM = ITOM without chassis motion, the
inertial terms by hand, the one-wheel lift-off blind spot, and input validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.physics.force_angle import force_angle_for_machine
from tipguard.physics.loads import lightest_wheel, load_margins, wheel_load_jacobians, wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.moments import (
    EDGE_NAMES,
    EDGE_WHEELS,
    OFF_EDGE_WHEELS,
    TipoverMoments,
    edge_geometry,
    itom_jacobians,
    tipover_moments,
)
from tipguard.physics.state import STATE_FIELDS, ChassisState

u = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def machines(draw: st.DrawFn) -> Machine:
    """Random machines: l1 ≠ l2, full inertia tensors (diagonally dominant, so SPD),
    any arm mount, any D in [0, 1]."""
    diag = [draw(st.floats(50.0, 3000.0)) for _ in range(3)]
    off = [draw(u) * 0.3 * min(diag) for _ in range(3)]
    inertia = [[diag[0], off[0], off[1]], [off[0], diag[1], off[2]],
               [off[1], off[2], diag[2]]]
    return Machine(
        m_bc=draw(st.floats(500.0, 5000.0)), l1=draw(st.floats(0.5, 2.0)),
        l2=draw(st.floats(0.5, 2.0)), w=draw(st.floats(0.4, 1.5)),
        m_w=draw(st.floats(10.0, 200.0)), r_w=draw(st.floats(0.2, 0.6)),
        z_c=draw(st.floats(0.2, 1.5)), x_ca=draw(u), y_ca=draw(u),
        z_ca=draw(st.floats(-0.2, 1.0)), inertia=inertia,
        d_split=draw(st.floats(0.0, 1.0)),
    )  # fmt: skip


@st.composite
def states(draw: st.DrawFn, moving: bool = True) -> ChassisState:
    fields = dict(phi=0.4 * draw(u), theta=0.4 * draw(u), psi=3.1 * draw(u),
                  vx=3.0 * draw(u), vy=draw(u))
    if moving:
        fields |= dict(psi_dot=0.8 * draw(u), vx_dot=2.0 * draw(u), vy_dot=2.0 * draw(u),
                       psi_ddot=2.0 * draw(u))
    return ChassisState(**fields)


wrenches = st.tuples(u, u, u, u, u, u).map(
    lambda c: np.array([3000.0 * c[0], 3000.0 * c[1], -10000.0 * abs(c[2]),
                        8000.0 * c[3], 8000.0 * c[4], 3000.0 * c[5]]))


def _from_loads(machine: Machine, loads: np.ndarray) -> np.ndarray:
    """-d_e × (sum of the loads of the two wheels off edge e) [N·m], (..., 4)."""
    d = edge_geometry(machine).distances
    return np.stack([-d[e] * loads[..., list(OFF_EDGE_WHEELS[e])].sum(axis=-1)
                     for e in range(4)], axis=-1)


def _scale(machine: Machine, wrench: np.ndarray) -> float:
    lever = machine.l1 + machine.l2 + 2.0 * machine.w + machine.z_c + 2.0
    return float(machine.total_mass * machine.g * lever + np.abs(wrench).sum() * lever)


# ----------------------------------------------------------------- geometry


def test_edge_geometry_of_table1() -> None:
    machine = Machine.table1(l1=1.3)
    geo = edge_geometry(machine)
    assert EDGE_NAMES == ("front", "right", "rear", "left")
    assert EDGE_WHEELS == ((0, 1), (1, 2), (2, 3), (3, 0))
    # tipping axes: front +y, right +x, rear -y, left -x (a positive moment rolls out)
    np.testing.assert_allclose(geo.axes, [[0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0]])
    np.testing.assert_allclose(geo.distances, [2.45, 1.75, 2.45, 1.75], rtol=1e-15)


# ----------------------------------------------------------------- the identity


@settings(max_examples=150, deadline=None)
@given(machines(), states(), wrenches)
def test_itom_equals_minus_distance_times_off_edge_loads(
        machine: Machine, state: ChassisState, wrench: np.ndarray) -> None:
    # ITOM (forces summed about each edge) against eqs. 57-111 (wheel_loads): Newton-
    # Euler about the edge leaves only the off-edge normal loads, ITOM_e = -d_e ΣN_off.
    # Holds for any D: it uses only axle and side sums.
    itom = tipover_moments(machine, state, wrench).itom
    loads = wheel_loads(machine, state, wrench).total
    np.testing.assert_allclose(itom, _from_loads(machine, loads), rtol=1e-10,
                               atol=1e-11 * _scale(machine, wrench))


@settings(max_examples=40, deadline=None)
@given(machines(), wrenches)
def test_identity_on_batches(machine: Machine, wrench: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    fields = {name: rng.uniform(-0.3, 0.3, (3, 1)) for name in STATE_FIELDS}
    state = ChassisState(**fields)
    wrench_batch = wrench * rng.uniform(0.0, 1.5, (1, 4, 1))
    tm = tipover_moments(machine, state, wrench_batch)
    assert tm.itom.shape == (3, 4, 4) and tm.itom_overall.shape == (3, 4)
    loads = wheel_loads(machine, state, wrench_batch).total
    np.testing.assert_allclose(tm.itom, _from_loads(machine, loads), rtol=1e-10,
                               atol=1e-11 * _scale(machine, wrench))
    # batch path = single-state path
    for i in range(3):
        one_state = ChassisState(**{n: float(fields[n][i, 0]) for n in STATE_FIELDS})
        for j in range(4):
            one = tipover_moments(machine, one_state, wrench_batch[0, j])
            np.testing.assert_allclose(tm.itom[i, j], one.itom, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(tm.tom[i, j], one.tom, rtol=1e-12, atol=1e-9)
            assert int(tm.itom_edge[i, j]) == int(one.itom_edge)


@settings(max_examples=80, deadline=None)
@given(machines(), states(moving=False), wrenches)
def test_tom_equals_itom_when_the_chassis_does_not_accelerate(
        machine: Machine, state: ChassisState, wrench: np.ndarray) -> None:
    # constant velocity, no yaw: no chassis inertial force, no Euler terms
    tm = tipover_moments(machine, state, wrench)
    np.testing.assert_allclose(tm.tom, tm.itom, rtol=0.0, atol=1e-12 * _scale(machine, wrench))
    np.testing.assert_array_equal(tm.tom_edge, tm.itom_edge)
    # and in this case the static TOM alone already matches the loads
    loads = wheel_loads(machine, state, wrench).total
    np.testing.assert_allclose(tm.tom, _from_loads(machine, loads), rtol=1e-10,
                               atol=1e-11 * _scale(machine, wrench))


def test_inertial_terms_by_hand() -> None:
    # Forward acceleration a: the d'Alembert force -m_bc a at the chassis COM, z_c above
    # the ground, pitches the machine backwards: ITOM - TOM = -m_bc a z_c about the
    # front edge (more stable) and +m_bc a z_c about the rear edge; 0 about the sides.
    machine = Machine.table1(inertia=[[100.0, 0.0, 30.0], [0.0, 1200.0, -20.0],
                                      [30.0, -20.0, 1000.0]])
    a = 1.5
    tm = tipover_moments(machine, ChassisState(vx_dot=a), None)
    k = 2200.0 * a * 0.45
    np.testing.assert_allclose(tm.inertial, [-k, 0.0, k, 0.0], atol=1e-9)
    # Yaw acceleration ψ̈ with I_xz = 30, I_yz = -20: Euler moment (I_xz, I_yz, I_zz) ψ̈
    # acts on the chassis as -(30, -20, 1000) ψ̈; about the front axis (+y) that is
    # +20 ψ̈, about the right axis (+x) -30 ψ̈.
    tm = tipover_moments(machine, ChassisState(psi_ddot=2.0), None)
    np.testing.assert_allclose(tm.inertial, [40.0, -60.0, -40.0, 60.0], atol=1e-9)
    # Yaw rate ψ̇ with v_x: centripetal a_y = v_x ψ̇; the d'Alembert force -m_bc v_x ψ̇
    # (to the right for v_x ψ̇ > 0) tips right: +m_bc v_x ψ̇ z_c on the right edge,
    # plus ω × Iω = ψ̇² (-I_yz, I_xz, 0) = ψ̇² (20, 30, 0) acting as -ψ̇² (20, 30, 0).
    tm = tipover_moments(machine, ChassisState(vx=2.0, psi_dot=0.5), None)
    k = 2200.0 * 2.0 * 0.5 * 0.45
    np.testing.assert_allclose(tm.inertial, [-7.5, k - 5.0, 7.5, -k + 5.0], atol=1e-9)


# ----------------------------------------------------------------- Jacobians


@settings(max_examples=60, deadline=None)
@given(machines(), states(), wrenches)
def test_itom_jacobians_against_finite_differences_and_loads(
        machine: Machine, state: ChassisState, wrench: np.ndarray) -> None:
    jac = itom_jacobians(machine, state, wrench)
    h = 1e-5
    names = (("vx", "vy", "psi_dot"), ("vx_dot", "vy_dot", "psi_ddot"))
    for block, group in zip((jac.d_xi, jac.d_xi_dot), names, strict=True):
        for k, name in enumerate(group):
            value = getattr(state, name)
            up = tipover_moments(machine, state.replace(**{name: value + h}), wrench).itom
            down = tipover_moments(machine, state.replace(**{name: value - h}), wrench).itom
            np.testing.assert_allclose(block[:, k], (up - down) / (2 * h), rtol=1e-6,
                                       atol=1e-6 * (1.0 + np.abs(block).max()), err_msg=name)
    for k in range(6):
        step = np.zeros(6)
        step[k] = 1.0
        up = tipover_moments(machine, state, wrench + step).itom
        down = tipover_moments(machine, state, wrench - step).itom
        np.testing.assert_allclose(jac.d_wrench[:, k], (up - down) / 2.0, rtol=1e-9,
                                   atol=1e-9 * _scale(machine, wrench))
    # and the same derivatives through the wheel loads: ∂ITOM_e = -d_e Σ ∂N_off
    load_jac = wheel_load_jacobians(machine, state, wrench)
    for ours, theirs in ((jac.d_xi, load_jac.d_xi), (jac.d_xi_dot, load_jac.d_xi_dot),
                         (jac.d_wrench, load_jac.d_wrench)):
        via_loads = np.stack([_from_loads(machine, theirs[..., k]) for k in
                              range(theirs.shape[-1])], axis=-1)
        np.testing.assert_allclose(ours, via_loads, rtol=1e-9,
                                   atol=1e-9 * (1.0 + np.abs(ours).max()))


# ----------------------------------------------------------------- the blind spot


def test_one_wheel_lift_off_reads_stable_for_itom_but_tof_flags_it() -> None:
    # Table 1 chassis, level, at rest. A heavy static arm reaches towards the front-left:
    # 1000 kg at (1.5, 1.7) m horizontally from the mount, so f_z = -m g = -9806.6 N,
    # m = r × f: m_x = -m g · 1.7 = -16671.2 N·m, m_y = +m g · 1.5 = 14709.9 N·m.
    # By hand (eqs. 59-61, D = 0.5, y_CA = 0):
    #   b1 = -m_x = 16671.2,  b2 = x_CA f_z - m_y = -19613.2,  b3 = M g - f_z = 33734.7
    #   R = (l2 b3 + b2)/(l1 + l2) = 8339.9,  F = b3 - R = 25394.8
    #   RR = R/2 - b1/(4w) = 4169.9 - 4763.2 = -593.3 N  (lifted off)
    #   RL = 8933.1, FL = 17460.6, FR = 7934.2 N
    # ITOM about the left edge (off-edge FR, RR): -2w (FR + RR) = -12846.6 N·m < 0, and
    # every other edge has a positive off-edge sum: ITOM says "stable".
    machine = Machine.table1()
    mg = 1000.0 * machine.g
    wrench = np.array([0.0, 0.0, -mg, -1.7 * mg, 1.5 * mg, 0.0])
    state = ChassisState()
    loads = wheel_loads(machine, state, wrench)
    np.testing.assert_allclose(loads.total, [17460.62, 7934.21, -593.27, 8933.14], atol=0.01)
    assert loads.total[2] <= 0.0
    tm = tipover_moments(machine, state, wrench)
    assert float(tm.itom_overall) < 0.0 and bool(tm.stable)
    assert tm.critical_edge_name == "left"
    assert float(tm.itom_overall) == pytest.approx(-12846.65, abs=0.05)
    # TOF flags it: the lightest wheel is RR and its margin is negative
    assert lightest_wheel(loads) == (2, "RR")
    assert load_margins(loads, 500.0)[2] < 0.0
    # the Force-Angle measure shares the blind spot: its sign is that of -ITOM
    fa = force_angle_for_machine(machine, state, wrench)
    assert float(fa.beta) > 0.0


def test_itom_turns_positive_only_when_both_off_edge_wheels_unload() -> None:
    # Sweep a lateral arm moment: the left wheels unload one after the other
    # (RL first: the arm load, f_z at x_CA > 0 and m_y > 0, bears on the front axle).
    # ITOM_right (off-edge FL, RL) crosses zero only once FL + RL < 0.
    machine = Machine.table1()
    m_x = np.linspace(0.0, 60000.0, 601)
    wrench = np.zeros((601, 6))
    wrench[:, 2] = -3000.0
    wrench[:, 3] = m_x
    wrench[:, 4] = 3000.0
    loads = wheel_loads(machine, ChassisState(), wrench).total
    tm = tipover_moments(machine, ChassisState(), wrench)
    one_lifted = (np.min(loads[:, [0, 3]], axis=1) < 0.0) & (loads[:, [0, 3]].sum(axis=1) > 0.0)
    assert np.any(one_lifted)
    assert np.all(tm.itom[one_lifted, 1] < 0.0)
    assert np.all((tm.itom[:, 1] > 0.0) == (loads[:, [0, 3]].sum(axis=1) < 0.0))


# ----------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (("not a machine", ChassisState(), None), "machine"),
        ((Machine.table1(), {"phi": 0.0}, None), "state"),
        ((Machine.table1(), ChassisState(), np.zeros(5)), "wrench"),
        ((Machine.table1(), ChassisState(), 3.0), "wrench"),
        ((Machine.table1(), ChassisState(), [0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), "wrench"),
        ((Machine.table1(), ChassisState(), np.full((2, 6), np.inf)), "wrench"),
        ((Machine.table1(), ChassisState(), ["a", "b", "c", "d", "e", "f"]), "wrench"),
        ((Machine.table1(), ChassisState(phi=np.zeros(3)), np.zeros((4, 6))), "wrench"),
    ],
)
def test_invalid_inputs_raise(args: tuple, field: str) -> None:
    with pytest.raises(ValidationError) as info:
        tipover_moments(*args)
    assert info.value.field == field
    assert info.value.allowed


def test_result_is_frozen_and_named() -> None:
    tm = tipover_moments(Machine.table1(), ChassisState(phi=0.2), None)
    assert isinstance(tm, TipoverMoments)
    # at Θ = Ψ = 0, r32 = sin Φ: gravity in {B_C} has y = -g sin Φ < 0, pulling right
    assert tm.critical_edge_name == "right"
    with pytest.raises(AttributeError):
        tm.itom = np.zeros(4)  # type: ignore[misc]
