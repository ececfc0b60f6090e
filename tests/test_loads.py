"""The wheel-load formula against an independent Newton-Euler solve, the printed paper
terms, and its invariants (sums, symmetry, batching)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from newton_euler import LOAD_INPUTS, MACHINE_PARAMS, newton_euler_loads, random_machine_params
from tipguard import (
    TERM_GROUPS,
    TERM_NAMES,
    WHEEL_NAMES,
    ChassisState,
    Machine,
    ValidationError,
    lightest_wheel,
    load_margins,
    wheel_loads,
)
from tipguard.physics.loads import load_triples

FULL_INERTIA = [[900.0, 30.0, -120.0], [30.0, 2000.0, 40.0], [-120.0, 40.0, 2300.0]]


def state_of(orientation, xi, xi_dot) -> ChassisState:
    return ChassisState.from_vectors(orientation, xi, xi_dot)


# -- against Newton-Euler --------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_loads_match_independent_newton_euler(params, inputs):
    machine = Machine(**params)
    orientation, xi, xi_dot, wrench = inputs
    expected, scale = newton_euler_loads(machine, orientation, xi, xi_dot, wrench)
    got = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench)
    assert np.max(np.abs(got.total - expected)) <= 1e-9 * scale
    assert np.max(np.abs(got.terms.sum(axis=-1) - expected)) <= 1e-9 * scale


def test_batched_loads_match_newton_euler_per_state():
    rng = np.random.default_rng(7)
    machine = Machine(**random_machine_params(rng))
    from newton_euler import random_inputs

    orientation, xi, xi_dot, wrench = random_inputs(rng, 50)
    got = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench)
    for n in range(50):
        expected, scale = newton_euler_loads(machine, orientation[n], xi[n], xi_dot[n], wrench[n])
        assert np.max(np.abs(got.total[n] - expected)) <= 1e-9 * scale


# -- the printed paper terms at D = 0.5 --------------------------------------------------


def paper_terms(machine: Machine, state: ChassisState, wrench) -> np.ndarray:
    """Eqs. 68-111 typed in as printed (D = 0.5), rows FL, FR, RR, RL."""
    g, m, m_w, r_w, zc = machine.g, machine.m_bc, machine.m_w, machine.r_w, machine.z_c
    l1, l2, w = machine.l1, machine.l2, machine.w
    L = l1 + l2
    x_ca, y_ca, z_ca = machine.x_ca, machine.y_ca, machine.z_ca
    i_xz, i_yz = machine.inertia[0, 2], machine.inertia[1, 2]
    f_x, f_y, f_z, m_x, m_y, _ = wrench
    phi, theta, psi = state.phi, state.theta, state.psi
    r31 = -math.sin(theta) * math.cos(psi) + math.cos(theta) * math.sin(phi) * math.sin(psi)
    r32 = math.sin(theta) * math.sin(psi) + math.cos(theta) * math.sin(phi) * math.cos(psi)
    r33 = math.cos(theta) * math.cos(phi)
    vx, vy, pd = state.vx, state.vy, state.psi_dot
    vxd, vyd, pdd = state.vx_dot, state.vy_dot, state.psi_ddot
    k = g * (m_w * r_w + 0.25 * m * zc)
    h = z_ca + zc
    z = np.zeros((4, 11))
    z[:, 0] = [  # eqs. 68-71
        g * (m / 2 * l1 / L + m_w) * r33 - k / w * r32 - 2 * k / L * r31,
        g * (m / 2 * l1 / L + m_w) * r33 + k / w * r32 - 2 * k / L * r31,
        g * (m / 2 * l2 / L + m_w) * r33 + k / w * r32 + 2 * k / L * r31,
        g * (m / 2 * l2 / L + m_w) * r33 - k / w * r32 + 2 * k / L * r31,
    ]
    z[:, 1] = np.array([0.5, 0.5, -0.5, -0.5]) * h / L * f_x  # eqs. 72-75
    z[:, 2] = np.array([0.25, -0.25, -0.25, 0.25]) * h / w * f_y  # eqs. 76-79
    z[:, 3] = [  # eqs. 80-83
        -0.5 * ((l1 + x_ca) / L + 0.5 * y_ca / w) * f_z,
        -0.5 * ((l1 + x_ca) / L - 0.5 * y_ca / w) * f_z,
        -0.5 * ((l2 - x_ca) / L - 0.5 * y_ca / w) * f_z,
        -0.5 * ((l2 - x_ca) / L + 0.5 * y_ca / w) * f_z,
    ]
    z[:, 4] = np.array([-1, 1, 1, -1]) * m_x / (4 * w)  # eqs. 84-87
    z[:, 5] = np.array([0.5, 0.5, -0.5, -0.5]) * m_y / L  # eqs. 88-91
    z[:, 6] = np.array([-1, -1, 1, 1]) * m / 2 * zc / L * vxd  # eqs. 92-95
    z[:, 7] = np.array([-1, 1, 1, -1]) * m / 4 * zc / w * vyd  # eqs. 96-99
    z[:, 8] = [  # eqs. 100-103
        m / 2 * zc * (-vx / (2 * w) + vy / L) * pd,
        m / 2 * zc * (vx / (2 * w) + vy / L) * pd,
        -m / 2 * zc * (-vx / (2 * w) + vy / L) * pd,
        -m / 2 * zc * (vx / (2 * w) + vy / L) * pd,
    ]
    z[:, 9] = [  # eqs. 104-107
        -0.5 * (i_xz / L + i_yz / (2 * w)) * pd**2,
        -0.5 * (i_xz / L - i_yz / (2 * w)) * pd**2,
        0.5 * (i_xz / L + i_yz / (2 * w)) * pd**2,
        0.5 * (i_xz / L - i_yz / (2 * w)) * pd**2,
    ]
    z[:, 10] = [  # eqs. 108-111
        -0.5 * (i_yz / L - i_xz / (2 * w)) * pdd,
        -0.5 * (i_yz / L + i_xz / (2 * w)) * pdd,
        0.5 * (i_yz / L - i_xz / (2 * w)) * pdd,
        0.5 * (i_yz / L + i_xz / (2 * w)) * pdd,
    ]
    return z


@pytest.mark.parametrize("seed", range(5))
def test_terms_equal_printed_paper_terms_at_half_split(seed):
    rng = np.random.default_rng(seed)
    params = random_machine_params(rng)
    params["d_split"] = 0.5
    params["w_front"] = params["w"]  # the paper's symmetric chassis
    machine = Machine(**params)
    from newton_euler import random_inputs

    orientation, xi, xi_dot, wrench = random_inputs(rng)
    state = state_of(orientation, xi, xi_dot)
    got = wheel_loads(machine, state, wrench).terms
    expected = paper_terms(machine, state, wrench)
    scale = np.max(np.abs(expected), axis=0)  # per-term magnitude
    assert np.all(np.abs(got - expected) <= 1e-12 * np.maximum(scale, 1.0))
    # every term is exercised (non-zero) by these inputs
    assert np.all(scale > 0.0)


def test_table1_level_static_is_quarter_chassis_plus_wheel():
    machine = Machine.table1()
    loads = wheel_loads(machine, ChassisState(), np.zeros(6))
    expected = (machine.m_bc / 4 + machine.m_w) * machine.g
    np.testing.assert_allclose(loads.total, expected, rtol=1e-14)
    assert expected == pytest.approx(5982.026)


# -- invariants --------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_sum_of_loads_is_b3_and_terms_sum_to_totals(params, inputs):
    machine = Machine(**params)
    orientation, xi, xi_dot, wrench = inputs
    loads = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench)
    r33 = math.cos(orientation[0]) * math.cos(orientation[1])
    b3 = machine.g * (machine.m_bc + 4 * machine.m_w) * r33 - wrench[2]  # eq. 61
    scale = np.max(np.abs(loads.terms))
    assert abs(loads.total.sum() - b3) <= 1e-11 * scale
    assert np.max(np.abs(loads.terms.sum(-1) - loads.total)) <= 1e-12 * scale


def mirror_machine(machine: Machine) -> Machine:
    s = np.diag([1.0, -1.0, 1.0])
    return machine.replace(y_ca=-machine.y_ca, inertia=s @ machine.inertia @ s)


@settings(max_examples=100, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_mirror_symmetry_swaps_left_and_right(params, inputs):
    machine = Machine(**params)
    orientation, xi, xi_dot, wrench = inputs
    loads = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench)
    # mirror y -> -y: roll angle and heading flip (r32 -> -r32), so do v_y, yaw rate,
    # f_y, and the axial-vector moments m_x, m_z.
    m_orient = orientation * [-1.0, 1.0, -1.0]
    m_xi = xi * [1.0, -1.0, -1.0]
    m_xi_dot = xi_dot * [1.0, -1.0, -1.0]
    m_wrench = wrench * [1.0, -1.0, 1.0, -1.0, 1.0, -1.0]
    mirrored = wheel_loads(
        mirror_machine(machine), state_of(m_orient, m_xi, m_xi_dot), m_wrench
    )
    swap = [1, 0, 3, 2]  # FL<->FR, RR<->RL
    scale = np.max(np.abs(loads.terms))
    assert np.max(np.abs(mirrored.total[swap] - loads.total)) <= 1e-11 * scale
    assert np.max(np.abs(mirrored.terms[swap] - loads.terms)) <= 1e-11 * scale


@settings(max_examples=100, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS)
def test_default_split_is_rigid_chassis_on_equal_springs(params, inputs):
    """The default D = w_f² / (w_f² + w_r²) (eq. T2) is the load split of a rigid chassis on
    four equal springs, for unequal front and rear tracks too (0.5 when equal)."""
    machine = Machine(**{**params, "d_split": None})
    assert machine.d_split == pytest.approx(params["w_front"] ** 2
                                            / (params["w_front"] ** 2 + params["w"] ** 2))
    orientation, xi, xi_dot, wrench = inputs
    springs, scale = newton_euler_loads(machine, orientation, xi, xi_dot, wrench, "springs")
    got = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench).total
    assert np.max(np.abs(got - springs)) <= 1e-9 * scale


def test_d_split_moves_lateral_difference_between_axles():
    machine = Machine.table1(inertia=FULL_INERTIA)
    state = ChassisState(phi=0.2, theta=-0.1, psi=0.4, vx=1.0, psi_dot=0.3)
    wrench = [1e3, 2e3, -8e3, 3e3, -1e3, 50.0]
    for d in (0.0, 0.3, 1.0):
        loads = wheel_loads(machine.replace(d_split=d), state, wrench).total
        fl, fr, rr, rl = loads
        total_diff = fr + rr - fl - rl
        assert fr - fl == pytest.approx(d * total_diff, abs=1e-9 * 1e4)  # eq. 57
    a = wheel_loads(machine.replace(d_split=0.0), state, wrench).total
    b = wheel_loads(machine.replace(d_split=1.0), state, wrench).total
    np.testing.assert_allclose(a[0] + a[1], b[0] + b[1], rtol=1e-12)  # axle sums keep
    np.testing.assert_allclose(a[0] + a[3], b[0] + b[3], rtol=1e-12)  # left sum keeps


def test_loads_depend_on_velocity_only_through_yaw_rate():
    machine = Machine.table1(inertia=FULL_INERTIA)
    wrench = [1e3, 2e3, -8e3, 3e3, -1e3, 50.0]
    a = wheel_loads(machine, ChassisState(phi=0.1, vx=0.0, vy=0.0, vx_dot=0.5), wrench)
    b = wheel_loads(machine, ChassisState(phi=0.1, vx=3.0, vy=-2.0, vx_dot=0.5), wrench)
    np.testing.assert_allclose(a.total, b.total, rtol=1e-14)
    c = wheel_loads(machine, ChassisState(phi=0.1, vx=3.0, psi_dot=0.4, vx_dot=0.5), wrench)
    assert np.max(np.abs(c.total - a.total)) > 100.0
    # yaw moment m_z has no effect
    d = wheel_loads(machine, ChassisState(phi=0.1, vx_dot=0.5), [1e3, 2e3, -8e3, 3e3, -1e3, 9e4])
    np.testing.assert_allclose(d.total, a.total, rtol=1e-14)


def test_static_arm_weight_puts_centre_of_pressure_under_combined_com():
    """Level ground, at rest: an arm of mass m_a hanging at the mount (f_z = -m_a g) moves
    the centre of pressure of the four loads to below the combined COM of chassis,
    wheels and arm."""
    machine = Machine.table1(inertia=FULL_INERTIA, l1=1.3, l2=0.9, y_ca=0.2)
    m_a = 900.0
    loads = wheel_loads(machine, ChassisState(), [0.0, 0.0, -m_a * machine.g, 0.0, 0.0, 0.0])
    p = machine.p_wheels_in_chassis
    cop = (loads.total[:, None] * p[:, :2]).sum(0) / loads.total.sum()
    masses = [machine.m_bc, *([machine.m_w] * 4), m_a]
    points = [np.zeros(2), *p[:, :2], np.array([machine.x_ca, machine.y_ca])]
    com = sum(mi * pi for mi, pi in zip(masses, points, strict=True)) / sum(masses)
    np.testing.assert_allclose(cop, com, atol=1e-12)
    assert loads.total.sum() == pytest.approx(machine.g * sum(masses), rel=1e-13)


# -- batching and the scalar fast path ---------------------------------------------------


def test_batched_equals_looped_scalar_calls():
    rng = np.random.default_rng(3)
    machine = Machine(**random_machine_params(rng))
    from newton_euler import random_inputs

    orientation, xi, xi_dot, wrench = random_inputs(rng, 40)
    batch = wheel_loads(machine, state_of(orientation, xi, xi_dot), wrench)
    assert batch.total.shape == (40, 4)
    assert batch.terms.shape == (40, 4, 11)
    for n in range(40):
        single = wheel_loads(
            machine, state_of(orientation[n], xi[n], xi_dot[n]), tuple(wrench[n].tolist())
        )
        assert single.total.shape == (4,)
        assert single.terms.shape == (4, 11)
        np.testing.assert_allclose(single.total, batch.total[n], rtol=1e-12, atol=1e-8)
        np.testing.assert_allclose(single.terms, batch.terms[n], rtol=1e-12, atol=1e-8)


def test_scalar_fast_path_equals_array_path():
    machine = Machine.table1(inertia=FULL_INERTIA, d_split=0.3)
    values = dict(
        phi=0.1, theta=-0.2, psi=2.0, vx=1.5, vy=-0.3, psi_dot=0.4,
        vx_dot=0.2, vy_dot=-0.5, psi_ddot=0.7,
    )  # fmt: skip
    wrench = np.array([500.0, -800.0, -9000.0, 1200.0, -3000.0, 100.0])
    scalar_state = ChassisState(**values)
    assert scalar_state.is_scalar
    array_state = ChassisState(**{k: np.array([v]) for k, v in values.items()})
    fast = wheel_loads(machine, scalar_state, wrench)
    slow = wheel_loads(machine, array_state, wrench)
    zero_d = wheel_loads(machine, scalar_state, wrench[None, :])  # array path, shape (1,)
    np.testing.assert_allclose(fast.total, slow.total[0], rtol=1e-13)
    np.testing.assert_allclose(fast.terms, slow.terms[0], rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(fast.total, zero_d.total[0], rtol=1e-13)
    # list / tuple / integer wrench inputs all accepted
    np.testing.assert_allclose(
        wheel_loads(machine, scalar_state, [0, 0, -1000, 0, 0, 0]).total,
        wheel_loads(machine, scalar_state, np.array([0.0, 0, -1000, 0, 0, 0])).total,
    )


def test_broadcasting_state_and_wrench():
    machine = Machine.table1(inertia=FULL_INERTIA)
    phi = np.linspace(-0.3, 0.3, 5)[:, None]
    psi = np.linspace(-3, 3, 3)
    state = ChassisState(phi=phi, psi=psi, vx=1.0, psi_dot=0.2)
    assert state.shape == (5, 3)
    wrench = np.random.default_rng(0).normal(size=(5, 3, 6)) * 1e3
    loads = wheel_loads(machine, state, wrench)
    assert loads.total.shape == (5, 3, 4)
    assert loads.terms.shape == (5, 3, 4, 11)
    one = wheel_loads(
        machine, ChassisState(phi=float(phi[2, 0]), psi=float(psi[1]), vx=1.0, psi_dot=0.2),
        wrench[2, 1],
    )  # fmt: skip
    np.testing.assert_allclose(loads.total[2, 1], one.total, rtol=1e-12)
    # a single wrench over a batch of states
    loads2 = wheel_loads(machine, state, wrench[2, 1])
    np.testing.assert_allclose(loads2.total[2, 1], one.total, rtol=1e-12)
    with pytest.raises(ValidationError) as err:
        wheel_loads(machine, state, np.zeros((4, 6)))
    assert err.value.field == "wrench"


def test_load_triples_shared_by_math_and_numpy_backends():
    machine = Machine.table1(inertia=FULL_INERTIA)
    c = machine.load_constants
    args = ((0.1, 0.2, 0.3), (1.0, 0.5, 0.2), (0.3, 0.1, -0.2), (1, 2, 3, 4, 5, 6))
    a = np.array(load_triples(c, *args, ops=math), dtype=float)
    b = np.array(
        [[float(np.asarray(v)) for v in t] for t in load_triples(c, *args, ops=np)], dtype=float
    )
    assert a.shape == (11, 3)
    np.testing.assert_allclose(a, b, rtol=1e-15)


def test_pickle_round_trip_materialises_terms():
    machine = Machine.table1(inertia=FULL_INERTIA)
    state = ChassisState(phi=np.linspace(-0.2, 0.2, 4))
    loads = wheel_loads(machine, state, [0, 0, -5e3, 0, 0, 0])
    back = pickle.loads(pickle.dumps(loads))
    np.testing.assert_array_equal(back.total, loads.total)
    np.testing.assert_array_equal(back.terms, loads.terms)
    assert pickle.loads(pickle.dumps(machine)) == machine


# -- helpers: lightest wheel, margins, dominant terms ------------------------------------


def test_names_and_groups():
    assert WHEEL_NAMES == ("FL", "FR", "RR", "RL")
    assert len(TERM_NAMES) == 11 and len(set(TERM_NAMES)) == 11
    assert sorted(i for g in TERM_GROUPS.values() for i in g) == list(range(11))
    assert TERM_GROUPS["static"] == (0,)


def test_lightest_wheel_and_margins():
    machine = Machine.table1()
    # arm towards the front left (docs/PHYSICS.md): the rear right unloads
    state = ChassisState(phi=0.05)
    wrench = [0.0, 0.0, -9000.0, 6000.0, -6000.0, 0.0]
    loads = wheel_loads(machine, state, wrench)
    idx, name = lightest_wheel(loads)
    assert name == WHEEL_NAMES[idx] == WHEEL_NAMES[int(np.argmin(loads.total))]
    assert loads.lightest() == (idx, name)
    np.testing.assert_allclose(load_margins(loads, 1000.0), loads.total - 1000.0)
    per_wheel = np.array([1000.0, 2000.0, 3000.0, 4000.0])
    np.testing.assert_allclose(loads.margins(per_wheel), loads.total - per_wheel)
    np.testing.assert_allclose(load_margins(loads.total, per_wheel), loads.total - per_wheel)
    batch = wheel_loads(machine, ChassisState(phi=np.array([-0.3, 0.0, 0.3])), wrench)
    idx_b, names_b = batch.lightest()
    assert idx_b.shape == (3,) and names_b.shape == (3,)
    assert list(names_b) == [WHEEL_NAMES[i] for i in np.argmin(batch.total, axis=-1)]
    for bad in (np.nan, [1.0, 2.0, 3.0], np.inf):
        with pytest.raises(ValidationError) as err:
            load_margins(loads, bad)
        assert err.value.field == "tof_min"


def test_dominant_terms_sorted_by_magnitude():
    machine = Machine.table1(inertia=FULL_INERTIA)
    state = ChassisState(phi=0.1, psi_dot=0.5, vx=2.0, vx_dot=-1.5)
    loads = wheel_loads(machine, state, [4e3, 0, -9e3, 2e3, -5e3, 0])
    dom = loads.dominant_terms(4)
    assert dom.indices.shape == (4, 4) and dom.values.shape == (4, 4)
    mags = np.abs(dom.values)
    assert np.all(np.diff(mags, axis=-1) <= 0.0)
    for i in range(4):
        rest = np.delete(np.abs(loads.terms[i]), dom.indices[i])
        assert mags[i, -1] >= rest.max()
        assert list(dom.names[i]) == [TERM_NAMES[k] for k in dom.indices[i]]
    np.testing.assert_allclose(loads.group_totals().sum(-1), loads.total, rtol=1e-12)
    for bad in (0, 12, 2.5, True):
        with pytest.raises(ValidationError):
            loads.dominant_terms(bad)


@pytest.mark.parametrize(
    "wrench",
    [[0, 0, np.nan, 0, 0, 0], [0, 0, 0, np.inf, 0, 0], np.zeros(5), np.zeros((2, 7)), "abc"],
)
def test_bad_wrench_raises(wrench):
    machine = Machine.table1()
    with pytest.raises(ValidationError) as err:
        wheel_loads(machine, ChassisState(), wrench)
    assert err.value.field == "wrench"
    with pytest.raises(ValidationError) as err:
        wheel_loads(machine, ChassisState(phi=np.zeros(2)), wrench)
    assert err.value.field == "wrench"


def test_bad_machine_or_state_type_raises():
    with pytest.raises(ValidationError) as err:
        wheel_loads("table1", ChassisState(), None)
    assert err.value.field == "machine"
    with pytest.raises(ValidationError) as err:
        wheel_loads(Machine.table1(), (0.0, 0.0, 0.0), None)
    assert err.value.field == "state"


@given(st.integers(1, 30))
def test_batch_of_identical_states_is_uniform(n):
    machine = Machine.table1(inertia=FULL_INERTIA)
    state = ChassisState(phi=np.full(n, 0.1), psi_dot=0.3, vx=1.0)
    loads = wheel_loads(machine, state, None)
    np.testing.assert_allclose(loads.total, np.broadcast_to(loads.total[0], (n, 4)), rtol=0)
