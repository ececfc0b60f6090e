"""The per-cycle float paths equal the array formulas they replace, bit for bit.

tof_mpc's command chain (``tipguard.control.mpc.plan``), the tool-force wrench
(``tipguard.physics.tool_force``, eqs. X1, X3), the route angle of single twists
(``tipguard.control.route``) and the mount's quaternion (``tipguard.physics.arm``) are
computed on Python floats, where a dozen small array operations cost more than the
arithmetic. Each is compared here with its array form (``np.clip``, ``np.where``,
``np.cross``, ``np.linalg.norm``, pinocchio's ``Quaternion``) on the bytes of the
result, signed zeros and ties at the bounds included.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.mpc.plan import AT_CAP, clip_float, command_velocity, held_down
from tipguard.control.route import AT_REST, route_angle, route_metric
from tipguard.physics.arm import quaternion_coeffs
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.tool_force import tool_force_wrench, tool_force_wrench_jacobian

SETTINGS = settings(max_examples=300, deadline=None)
#: values that meet at the bounds: signed zeros, exact ties, tiny and large numbers
SPECIAL = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1e-9, -1e-9, 1e-12, 2.0, 1e3])
FLOATS = st.one_of(SPECIAL, st.floats(-10.0, 10.0, allow_nan=False))


def vectors(n: int) -> st.SearchStrategy[np.ndarray]:
    return st.lists(FLOATS, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=float))


@SETTINGS
@given(FLOATS, FLOATS, FLOATS)
def test_clip_float_is_np_clip_against_array_bounds(x: float, lo: float, hi: float) -> None:
    got = np.array([clip_float(x, lo, hi)] * 7)
    expected = np.clip(np.full(7, x), np.full(7, lo), np.full(7, hi))
    assert got.tobytes() == expected.tobytes()


def test_clip_float_passes_nan() -> None:
    assert np.isnan(clip_float(float("nan"), -1.0, 1.0))


def _command_velocity_arrays(v0: np.ndarray, v_first: np.ndarray, u0: np.ndarray,
                             u0_nom: np.ndarray, dt: float) -> np.ndarray:
    """w = clip(u_0/u_0^nom, 0, 1) (1 where |u_0^nom| <= 1e-9), v_0 + w (v^nom − v_0) +
    Δt_c (u_0 − w u_0^nom), as arrays."""
    big = np.abs(u0_nom) > 1e-9
    w = np.ones_like(u0)
    w[big] = np.clip(u0[big] / u0_nom[big], 0.0, 1.0)
    return v0 + w * (v_first - v0) + dt * (u0 - w * u0_nom)


@SETTINGS
@given(vectors(7), vectors(7), vectors(7), vectors(7), st.sampled_from([0.01, 0.02, 0.1]))
def test_command_velocity_is_its_array_formula(v0, v_first, u0, u0_nom, dt) -> None:
    got = command_velocity(v0, v_first, u0, u0_nom, dt)
    assert got.tobytes() == _command_velocity_arrays(v0, v_first, u0, u0_nom, dt).tobytes()


def _held_down_arrays(v_cmd, v0, u0, v1, cap1, hold_decel, dt):
    at_cap = np.isfinite(cap1) & (np.abs(v1[:3]) > cap1 - AT_CAP)
    own = v0[:3] + dt * u0[:3]
    slower = np.sign(v0[:3]) * np.maximum(np.abs(v0[:3]) - dt * hold_decel, 0.0)
    own = np.where(v0[:3] > 0.0, np.minimum(own, slower), np.maximum(own, slower))
    out = v_cmd.copy()
    out[:3] = np.where(at_cap, own, v_cmd[:3])
    return out


@SETTINGS
@given(vectors(7), vectors(7), vectors(7), vectors(7),
       st.lists(st.one_of(st.just(float("nan")), FLOATS), min_size=3, max_size=3),
       vectors(3).map(np.abs), st.sampled_from([0.01, 0.1]))
def test_held_down_is_its_array_formula(v_cmd, v0, u0, v1, cap1, hold, dt) -> None:
    cap = np.array(cap1, dtype=float)
    got = held_down(v_cmd, v0, u0, v1, cap, hold, dt)
    assert got.tobytes() == _held_down_arrays(v_cmd, v0, u0, v1, cap, hold, dt).tobytes()


@SETTINGS
@given(vectors(3), vectors(3), vectors(3))
def test_tool_force_wrench_is_the_cross_product(force, point, mount) -> None:
    """(X1): W = (f, (p − r_M) × f), against ``np.cross``."""
    expected = np.concatenate([force, np.cross(point - mount, force)])
    assert tool_force_wrench(force, point, mount).tobytes() == expected.tobytes()


@SETTINGS
@given(vectors(3), st.lists(vectors(3), min_size=1, max_size=6))
def test_tool_force_jacobian_is_the_cross_product(force, columns) -> None:
    """(X3): ∂W/∂q_j = (0, ∂p/∂q_j × f), against ``np.cross`` per column."""
    jac = np.stack(columns, axis=1)
    expected = np.zeros((6, jac.shape[1]))
    expected[3:] = np.cross(jac.T, force).T
    assert tool_force_wrench_jacobian(force, jac).tobytes() == expected.tobytes()


def _route_angle_arrays(twist: np.ndarray, nominal: np.ndarray) -> float:
    """θ = arccos(m(ξ)·m(ξ^nom) / (|m(ξ)| |m(ξ^nom)|)), 0 at rest, as arrays."""
    a, b = route_metric(twist), route_metric(nominal)
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    moving = (na >= AT_REST) & (nb >= AT_REST)
    cos = np.sum(a * b, axis=-1) / np.where(moving, na * nb, 1.0)
    return float(np.where(moving, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0))


@SETTINGS
@given(vectors(3), vectors(3), st.floats(-3.0, 3.0, allow_nan=False))
def test_route_angle_of_single_twists_is_its_array_formula(twist, nominal, scale) -> None:
    for other in (nominal, scale * twist):  # any pair, and pairs on one line
        got = np.float64(route_angle(twist, other))
        assert got.tobytes() == np.float64(_route_angle_arrays(twist, other)).tobytes()
    rows = route_angle(np.stack([twist, twist]), np.stack([nominal, nominal]))
    assert rows.tobytes() == np.array([_route_angle_arrays(twist, nominal)] * 2).tobytes()


ANGLES = st.floats(-np.pi, np.pi, allow_nan=False)


@SETTINGS
@given(ANGLES, ANGLES, ANGLES, vectors(9))
def test_quaternion_coeffs_is_pinocchio_quaternion(phi, theta, psi, entries) -> None:
    """Every branch of Shepperd's method: rotations of eq. 8 (any trace) and arbitrary
    matrices (the bindings apply the same formula to any 3×3)."""
    diagonal = [np.diag(d) for d in ([1.0, -1.0, -1.0], [-1.0, 1.0, -1.0],
                                     [-1.0, -1.0, 1.0], [0.0, 0.0, 0.0])]
    for r in [rotation_ground_from_chassis(phi, theta, psi), entries.reshape(3, 3),
              *diagonal]:
        got = np.array(quaternion_coeffs(r))
        assert got.tobytes() == np.asarray(pin.Quaternion(r).coeffs()).tobytes()
