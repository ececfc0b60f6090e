"""Machine and ChassisState validation, and the eq. 8 orientation helpers."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from newton_euler import MACHINE_PARAMS, rot_x, rot_y, rot_z
from tipguard import (
    ChassisState,
    Machine,
    ValidationError,
    rotation_ground_from_chassis,
    slope_angles_from_rotation,
)
from tipguard.physics.orientation import gravity_row, gravity_row_jacobian
from tipguard.physics.state import STATE_FIELDS

# -- Machine -----------------------------------------------------------------------------


def test_table1_values():
    m = Machine.table1()
    assert (m.m_bc, m.l1, m.l2, m.w, m.m_w, m.r_w, m.z_c) == (
        2200.0, 1.15, 1.15, 0.875, 60.0, 0.35, 0.45,
    )  # fmt: skip
    assert (m.x_ca, m.y_ca, m.z_ca, m.d_split, m.g) == (0.5, 0.0, 0.25, 0.5, 9.8066)
    np.testing.assert_array_equal(m.inertia, np.diag([100.0, 1200.0, 1000.0]))
    assert m.inertia.flags.writeable is False
    assert m.total_mass == 2440.0
    full = Machine.table1(inertia=[[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]])
    assert full.inertia[0, 2] == -120.0 and full.inertia.dtype == float
    assert Machine.table1(l1=1.3).l1 == 1.3


def test_wheel_contact_points_order_and_height():
    m = Machine.table1(l1=1.3, l2=0.9)
    p = m.p_wheels_in_chassis
    np.testing.assert_array_equal(
        p,
        [[0.9, 0.875, -0.45], [0.9, -0.875, -0.45], [-1.3, -0.875, -0.45], [-1.3, 0.875, -0.45]],
    )
    np.testing.assert_array_equal(m.p_mount_in_chassis, [0.5, 0.0, 0.25])


def test_equality_hash_and_replace():
    a = Machine.table1()
    b = Machine.table1(inertia=np.diag([100.0, 1200.0, 1000.0]))
    assert a == b and hash(a) == hash(b)
    c = a.replace(d_split=0.3)
    assert c != a and c.d_split == 0.3 and a.d_split == 0.5
    assert len({a, b, c}) == 2
    with pytest.raises(ValidationError) as err:
        a.replace(d_split=2.0)
    assert err.value.field == "Machine.d_split"
    with pytest.raises(ValidationError) as err:
        a.replace(mass=1.0)
    assert err.value.field == "Machine.mass"
    with pytest.raises(ValidationError):
        Machine.table1(colour="red")
    with pytest.raises(AttributeError):
        a.m_bc = 1.0  # type: ignore[misc]


def test_load_constants_cached_per_machine():
    m = Machine.table1()
    assert m.load_constants is m.load_constants
    a = m.load_constants.load_map
    # the map sends (b1, b2, b3) = (0, 0, W) to the static split of eq. 58
    np.testing.assert_allclose(np.array([0.0, 0.0, 4.0]) @ a, [1.0, 1.0, 1.0, 1.0])


NON_POSITIVE = [0.0, -1.0, np.nan, np.inf, -np.inf, "1.0", None, True]
NON_FINITE = [np.nan, np.inf, -np.inf, "0", None]

BAD_VALUES: list[tuple[str, object]] = (
    [(f, v) for f in ("m_bc", "l1", "l2", "w", "m_w", "r_w", "z_c", "g") for v in NON_POSITIVE]
    + [(f, v) for f in ("x_ca", "y_ca", "z_ca") for v in NON_FINITE]
    + [("d_split", v) for v in (-0.01, 1.01, np.nan, np.inf, "0.5")]
    + [("w_front", v) for v in NON_POSITIVE if v is not None]
    + [
        ("inertia", [[1.0, 0.0], [0.0, 1.0]]),  # shape
        ("inertia", np.diag([1.0, 1.0, np.nan])),  # not finite
        ("inertia", [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # not symmetric
        ("inertia", np.diag([1.0, -1.0, 1.0])),  # not positive definite
        ("inertia", np.diag([1.0, 0.0, 1.0])),  # semi-definite
        ("inertia", [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # indefinite
        ("inertia", "diag"),
    ]
)


@pytest.mark.parametrize(("field", "value"), BAD_VALUES)
def test_invalid_machine_field_raises_naming_it(field, value):
    with pytest.raises(ValidationError) as err:
        Machine.table1(**{field: value})
    assert err.value.field == f"Machine.{field}"
    assert isinstance(err.value, ValueError)
    assert field in str(err.value) and err.value.allowed


@pytest.mark.parametrize("field", ["x_ca", "y_ca", "z_ca"])
def test_mount_coordinates_take_any_sign(field):
    assert getattr(Machine.table1(**{field: -0.7}), field) == -0.7


@settings(max_examples=50, deadline=None)
@given(params=MACHINE_PARAMS)
def test_random_valid_machines_accepted(params):
    m = Machine(**params)
    assert np.all(np.linalg.eigvalsh(m.inertia) > 0)
    assert m == m.replace()


# -- ChassisState ------------------------------------------------------------------------


def test_state_defaults_and_shape():
    s = ChassisState()
    assert s.shape == () and s.is_scalar
    assert all(getattr(s, f) == 0.0 and type(getattr(s, f)) is float for f in STATE_FIELDS)
    b = ChassisState(phi=np.zeros((4, 1)), vx=np.ones(3), psi_dot=0.2)
    assert b.shape == (4, 3) and not b.is_scalar
    assert b.xi.shape == (4, 3, 3) and b.orientation.shape == (4, 3, 3)
    np.testing.assert_array_equal(b.xi[..., 0], 1.0)
    np.testing.assert_array_equal(b.xi[..., 2], 0.2)
    assert b[1, 2].is_scalar and b[1, 2].vx == 1.0 and b[1, 2].psi_dot == 0.2
    assert ChassisState(phi=np.float64(0.1)).is_scalar  # numpy scalars become floats
    assert ChassisState(phi=1).phi == 1.0


def test_state_from_vectors_and_rotation():
    o = np.array([[0.1, -0.2, 1.0], [0.0, 0.3, -2.0]])
    xi = np.array([1.0, 0.5, 0.2])
    s = ChassisState.from_vectors(o, xi, np.zeros(3))
    assert s.shape == (2,)
    np.testing.assert_allclose(s.orientation, o)
    r = rotation_ground_from_chassis(o[:, 0], o[:, 1], o[:, 2])
    s2 = ChassisState.from_rotation(r, xi)
    np.testing.assert_allclose(s2.orientation, o, atol=1e-12)
    single = ChassisState.from_vectors([0.1, 0.2, 0.3], xi)
    assert single.is_scalar and single.psi == 0.3
    with pytest.raises(ValidationError) as err:
        ChassisState.from_vectors([0.1, 0.2])
    assert err.value.field == "ChassisState.orientation"


@pytest.mark.parametrize("field", STATE_FIELDS)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, np.array([0.0, np.nan]), "x", True])
def test_invalid_state_field_raises_naming_it(field, value):
    with pytest.raises(ValidationError) as err:
        ChassisState(**{field: value})
    assert err.value.field == f"ChassisState.{field}"


def test_state_shapes_must_broadcast():
    with pytest.raises(ValidationError) as err:
        ChassisState(phi=np.zeros(3), psi=np.zeros(4))
    assert err.value.field == "ChassisState.shape"
    with pytest.raises(ValidationError) as err:
        ChassisState().replace(speed=1.0)
    assert err.value.field == "ChassisState.speed"


# -- orientation (eq. 8) -----------------------------------------------------------------

angles = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(phi=angles, theta=angles, psi=angles)
def test_rotation_is_ry_rx_rz(phi, theta, psi):
    r = rotation_ground_from_chassis(phi, theta, psi)
    np.testing.assert_allclose(r, rot_y(theta) @ rot_x(phi) @ rot_z(psi), atol=1e-14)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0)
    # gravity row on three backends
    for ops in (math, np):
        np.testing.assert_allclose(gravity_row(phi, theta, psi, ops), r[2], atol=1e-15)
    sx = ca.SX.sym("a", 3)
    f = ca.Function("g", [sx], [ca.vertcat(*gravity_row(sx[0], sx[1], sx[2], ca))])
    np.testing.assert_allclose(np.array(f([phi, theta, psi])).ravel(), r[2], atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(phi=angles, theta=angles, psi=angles)
def test_gravity_row_jacobian_matches_finite_differences(phi, theta, psi):
    jac = np.array(gravity_row_jacobian(phi, theta, psi, math))
    x = np.array([phi, theta, psi])
    h = 1e-6
    fd = np.empty((3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd[:, k] = (np.array(gravity_row(*(x + e))) - np.array(gravity_row(*(x - e)))) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=1e-9)
    batched = np.array(gravity_row_jacobian(np.full(2, phi), np.full(2, theta), psi, np), float)
    np.testing.assert_allclose(batched[..., 1], jac, atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    phi=st.floats(-1.5, 1.5, allow_nan=False),
    theta=st.floats(-math.pi, math.pi, allow_nan=False),
    psi=st.floats(-math.pi, math.pi, allow_nan=False),
)
def test_slope_angles_round_trip(phi, theta, psi):
    r = rotation_ground_from_chassis(phi, theta, psi)
    p2, t2, s2 = slope_angles_from_rotation(r)
    assert all(type(a) is float for a in (p2, t2, s2))
    # the angles reproduce the matrix (and the canonical angles themselves)
    np.testing.assert_allclose(rotation_ground_from_chassis(p2, t2, s2), r, atol=1e-12)
    assert p2 == pytest.approx(phi, abs=1e-9)
    assert math.cos(t2 - theta) == pytest.approx(1.0, abs=1e-12)
    assert math.cos(s2 - psi) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_angles_of_random_rotations_reproduce_them(seed):
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    angles_ = slope_angles_from_rotation(q)
    np.testing.assert_allclose(rotation_ground_from_chassis(*angles_), q, atol=1e-10)


def test_slope_angles_batched_and_gimbal_lock():
    phi = np.array([0.1, -0.4, math.pi / 2, -math.pi / 2])
    theta = np.array([0.2, 1.0, 0.0, 0.0])
    psi = np.array([-2.0, 3.0, 0.7, -1.1])
    r = rotation_ground_from_chassis(phi, theta, psi)
    assert r.shape == (4, 3, 3)
    p2, t2, s2 = slope_angles_from_rotation(r)
    np.testing.assert_allclose(rotation_ground_from_chassis(p2, t2, s2), r, atol=1e-12)
    np.testing.assert_allclose(s2, psi, atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [np.eye(2), np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.full((3, 3), np.nan), np.zeros(3)],
)
def test_slope_angles_reject_non_rotations(bad):
    with pytest.raises(ValidationError) as err:
        slope_angles_from_rotation(bad)
    assert err.value.field == "rotation"
