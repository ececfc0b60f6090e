"""Force-Angle measure (Papadopoulos & Rey eqs. 2-21): hand-checked planar cases, the
COM-height sensitivity, the moment/force-couple equivalence (eqs. 14-15), invariance
under rigid motions, agreement with the edge moments and the wheel loads, and input
validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.physics.force_angle import (
    ForceAngle,
    force_angle,
    force_angle_for_machine,
    machine_net_wrench,
    nominal_beta_for_machine,
)
from tipguard.physics.loads import wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.moments import OFF_EDGE_WHEELS, edge_geometry, tipover_moments
from tipguard.physics.state import ChassisState

# Rectangle, clockwise seen from above: FL, FR, RR, RL with l2 = 1.0, l1 = 1.5, w = 0.5.
RECT = np.array([[1.0, 0.5, 0.0], [1.0, -0.5, 0.0], [-1.5, -0.5, 0.0], [-1.5, 0.5, 0.0]])

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


def _rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


quaternions = st.tuples(finite, finite, finite, finite).filter(
    lambda q: float(np.linalg.norm(q)) > 0.1
)


@st.composite
def polygons(draw: st.DrawFn) -> np.ndarray:
    """A strictly convex polygon (3-7 points on an ellipse), clockwise seen from +z,
    around the origin (every gap < π, so the origin is inside), slightly non-planar."""
    n = draw(st.integers(3, 7))
    gaps = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    gaps = 2.0 * np.pi * gaps / gaps.sum()
    assume(gaps.max() < np.pi - 0.2)
    start = draw(st.floats(0.0, 2.0 * np.pi))
    angles = start - np.concatenate([[0.0], np.cumsum(gaps[:-1])])  # decreasing: clockwise
    rx = draw(st.floats(0.5, 2.0))
    ry = draw(st.floats(0.5, 2.0))
    bumps = np.array(draw(st.lists(st.floats(-0.02, 0.02), min_size=n, max_size=n)))
    return np.stack([rx * np.cos(angles), ry * np.sin(angles), bumps], axis=-1)


# ----------------------------------------------------------------- hand-checked cases


def test_rectangle_by_hand() -> None:
    # COM at (0, 0.1, 1.0), f_r = (0, 0, -1000) N, no moment. With the COM at height
    # h = 1 above the ground and horizontal distance e_i to edge i, l_i = (e_i, -1)
    # in the plane normal to the axis, f̂ = (0, -1): θ_i = atan(e_i / h), ||d_i|| = e_i,
    # β_i = θ_i e_i 1000.
    #   front (x = 1):    e = 1.0: θ = π/4 = 0.785398, β = 785.398 N·m
    #   right (y = -0.5): e = 0.6: θ = atan 0.6 = 0.540420, β = 324.252 N·m
    #   rear  (x = -1.5): e = 1.5: θ = atan 1.5 = 0.982794, β = 1474.191 N·m
    #   left  (y = 0.5):  e = 0.4: θ = atan 0.4 = 0.380506, β = 152.203 N·m  <- critical
    fa = force_angle(RECT, [0.0, 0.1, 1.0], [0.0, 0.0, -1000.0])
    np.testing.assert_allclose(fa.theta, [0.785398163, 0.540419500, 0.982793723, 0.380506377],
                               rtol=1e-8)
    np.testing.assert_allclose(fa.distance_norms, [1.0, 0.6, 1.5, 0.4], rtol=1e-12)
    np.testing.assert_allclose(fa.beta_axes, [785.398163, 324.251700, 1474.190585, 152.202551],
                               rtol=1e-8)
    assert int(fa.critical_axis) == 3
    assert float(fa.beta) == pytest.approx(152.202551, rel=1e-8)
    # axes (eqs. 4-5) are the stabilising directions: -y, -x, +y, +x
    np.testing.assert_allclose(fa.axes, [[0, -1, 0], [-1, 0, 0], [0, 1, 0], [1, 0, 0]], atol=0)
    # front axis normal from the COM (eq. 6): (1, 0, -1); d (eq. 16) points from the
    # axis back to the force line: (-1, 0, 0)
    np.testing.assert_allclose(fa.axis_normals[0], [1.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(fa.distances[0], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(fa.sigma, [1, 1, 1, 1])
    assert fa.beta_hat is None and fa.beta_nom is None


def test_triangle_by_hand() -> None:
    # Right triangle (0,0), (0,2), (2,0) at z = 0 (shoelace area -2: clockwise from
    # above). COM (0.5, 0.25, 1), f_r = (0, 0, -100) N.
    #   axis 0, edge x = 0:      e = 0.5:             θ = atan 0.5 = 0.463648, β = 23.1824
    #   axis 1, edge x + y = 2:  e = 1.25/√2 = 0.883883, θ = 0.723838,          β = 63.9790
    #   axis 2, edge y = 0:      e = 0.25:            θ = atan 0.25 = 0.244979, β = 6.12447
    tri = [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [2.0, 0.0, 0.0]]
    fa = force_angle(tri, [0.5, 0.25, 1.0], [0.0, 0.0, -100.0])
    e = np.array([0.5, 1.25 / math.sqrt(2.0), 0.25])
    np.testing.assert_allclose(fa.distance_norms, e, rtol=1e-12)
    np.testing.assert_allclose(fa.theta, np.arctan(e), rtol=1e-12)
    np.testing.assert_allclose(fa.beta_axes, [23.1824, 63.9790, 6.12447], rtol=1e-5)
    assert int(fa.critical_axis) == 2
    # d_0 = -l_0 + (l_0·f̂) f̂ with l_0 = (-0.5, 0, -1): (0.5, 0, 0)
    np.testing.assert_allclose(fa.distances[0], [0.5, 0.0, 0.0], atol=1e-12)


def test_sign_flip_once_the_net_force_leaves_the_support() -> None:
    # Rectangle, COM (0, 0.1, 1). A lateral force f_y pushes the line of action towards
    # the left edge (y = 0.5): it meets the ground at y = 0.1 + f_y/1000, leaving the
    # support at f_y = 400 N. At f_y = 600 N, in the plane normal to the left axis
    # (x): l = (0.4, -1), f = (0.6, -1)·1000 (y, z components):
    #   |θ| = atan 0.6 - atan 0.4 = 0.540420 - 0.380506 = 0.159913 rad,
    #   σ: (f̂ × l̂)·x̂ ∝ 0.6·(-1) - (-1)·0.4 = -0.2 < 0  ->  θ = -0.159913,
    #   ||d|| ||f|| = |moment about the edge| = 0.4·1000 - 1·600 = -200 -> 200 N·m,
    #   β_left = -0.159913 · 200 = -31.9826 N·m.
    fa = force_angle(RECT, [0.0, 0.1, 1.0], [0.0, 600.0, -1000.0])
    assert float(fa.theta[3]) == pytest.approx(-(math.atan(0.6) - math.atan(0.4)), rel=1e-12)
    assert float(fa.sigma[3]) == -1.0
    assert float(fa.distance_norms[3] * fa.force_norms[3]) == pytest.approx(200.0, rel=1e-12)
    assert float(fa.beta_axes[3]) == pytest.approx(-31.98262463, rel=1e-8)
    assert int(fa.critical_axis) == 3 and float(fa.beta) < 0.0 and not bool(fa.stable)
    # the sign flips exactly at f_y = 400 N, continuously (β = 0 there)
    fy = np.array([0.0, 200.0, 399.0, 400.0, 401.0, 600.0, 1000.0])
    forces = np.stack([np.zeros_like(fy), fy, np.full_like(fy, -1000.0)], axis=-1)
    sweep = force_angle(RECT, [0.0, 0.1, 1.0], forces)
    left = sweep.beta_axes[:, 3]
    assert np.all(np.diff(left) < 0.0)
    np.testing.assert_array_equal(np.sign(left[[0, 1, 2, 4, 5, 6]]), [1, 1, 1, -1, -1, -1])
    assert abs(float(left[3])) < 1e-9


def test_beta_weighs_by_heaviness() -> None:
    # eq. 19: same geometry, twice the force -> twice β (θ and d unchanged)
    a = force_angle(RECT, [0.2, 0.0, 0.8], [0.0, 30.0, -500.0])
    b = force_angle(RECT, [0.2, 0.0, 0.8], [0.0, 60.0, -1000.0])
    np.testing.assert_allclose(b.beta_axes, 2.0 * a.beta_axes, rtol=1e-12)
    np.testing.assert_allclose(b.theta, a.theta, rtol=1e-12)


# ----------------------------------------------------------------- COM height


@settings(max_examples=60, deadline=None)
@given(polygons(), st.floats(0.2, 3.0), st.floats(0.01, 2.0), finite, finite)
def test_beta_decreases_with_com_height(points: np.ndarray, h: float, dh: float,
                                        tx: float, ty: float) -> None:
    # Raising the COM along -f̂ keeps the line of action (so every moment about the
    # axes), d_i and ||f*_i|| fixed; each |θ_i| shrinks (Fig. 3), so β falls.
    force = 1000.0 * np.array([0.1 * tx, 0.1 * ty, -1.0])
    low = force_angle(points, [0.0, 0.0, h], force)
    assume(bool(np.all(low.beta_axes > 1e-6)))
    f_hat = force / np.linalg.norm(force)
    high = force_angle(points, np.array([0.0, 0.0, h]) - dh * f_hat, force)
    np.testing.assert_allclose(high.distance_norms, low.distance_norms, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(high.force_norms, low.force_norms, rtol=1e-12)
    assert np.all(np.abs(high.theta) < np.abs(low.theta))
    assert float(high.beta) < float(low.beta)


def test_beta_monotonic_in_com_height_sweep() -> None:
    heights = np.linspace(0.1, 5.0, 50)
    com = np.stack([np.full(50, 0.3), np.full(50, -0.1), heights], axis=-1)
    fa = force_angle(RECT, com, [0.0, 0.0, -2.0e4])
    assert np.all(np.diff(fa.beta) < 0.0)
    assert np.all(np.diff(fa.beta_axes, axis=0) < 0.0)


# ----------------------------------------------------------------- angular loads


@settings(max_examples=60, deadline=None)
@given(polygons(), st.floats(0.3, 2.0), finite, finite, finite, finite, finite)
def test_moment_couple_equivalence(points: np.ndarray, h: float, tx: float, ty: float,
                                   m1: float, m2: float, gam: float) -> None:
    com = np.array([0.1 * tx, 0.1 * ty, h])
    force = np.array([50.0 * tx, -40.0 * ty, -1000.0])
    base = force_angle(points, com, force)
    for i in range(base.n_axes):
        a_hat, l_i = base.axes[i], base.axis_normals[i]
        # A force pair: g at the COM and -g at the foot of l_i on axis i, with g normal
        # to both the axis and l_i. The member on the axis cannot tip about it, so the
        # pair acts on axis i as the pure moment n = (l_i) × (-g) does (eqs. 14-15).
        g = 300.0 * gam * np.cross(a_hat, l_i / np.linalg.norm(l_i))
        n = np.cross(l_i, -g)
        with_moment = force_angle(points, com, force, n)
        with_pair = force_angle(points, com, force + g)
        assert float(with_moment.beta_axes[i]) == pytest.approx(
            float(with_pair.beta_axes[i]), rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(with_moment.couple_forces[i], g, atol=1e-9)
    # a general moment: the couple member (eq. 14) has the minimum magnitude
    # ||n_i|| / ||l_i||, is normal to l_i and â_i, and with -f_ni on the axis it
    # reproduces n_i about the COM
    moment = np.array([400.0 * m1, -300.0 * m2, 200.0 * gam])
    fa = force_angle(points, com, force, moment)
    for i in range(fa.n_axes):
        a_hat, l_i, f_n = fa.axes[i], fa.axis_normals[i], fa.couple_forces[i]
        n_i = np.dot(moment, a_hat) * a_hat
        assert np.linalg.norm(f_n) == pytest.approx(
            np.linalg.norm(n_i) / np.linalg.norm(l_i), rel=1e-9, abs=1e-12)
        assert abs(np.dot(f_n, l_i)) < 1e-9 and abs(np.dot(f_n, a_hat)) < 1e-9
        np.testing.assert_allclose(np.cross(l_i, -f_n), n_i, atol=1e-9)
        # ||d_i|| ||f*_i|| is the magnitude of the moment of (f_r, n_r) about axis i,
        # computed directly; σ_i is its sign along the stabilising â_i
        about_axis = np.dot(np.cross(-l_i, force) + moment, a_hat)
        assert fa.distance_norms[i] * fa.force_norms[i] == pytest.approx(
            abs(about_axis), rel=1e-9, abs=1e-9)
        if abs(about_axis) > 1e-6:
            assert fa.sigma[i] == np.sign(about_axis)


def test_moment_normal_to_an_axis_does_not_change_it() -> None:
    com, force = [0.1, 0.0, 1.0], [0.0, 0.0, -1000.0]
    base = force_angle(RECT, com, force)
    # front axis is along -y: a moment about x or z leaves β_front unchanged
    fa = force_angle(RECT, com, force, [500.0, 0.0, -700.0])
    assert float(fa.beta_axes[0]) == pytest.approx(float(base.beta_axes[0]), rel=1e-12)
    # a moment about -y (the front axis' stabilising direction) raises β_front
    fa = force_angle(RECT, com, force, [0.0, -500.0, 0.0])
    assert float(fa.beta_axes[0]) > float(base.beta_axes[0])


# ----------------------------------------------------------------- invariance


@settings(max_examples=60, deadline=None)
@given(polygons(), quaternions, finite, finite, finite, st.floats(0.3, 2.0),
       finite, finite, finite)
def test_invariant_under_rigid_motion(points: np.ndarray, q: tuple[float, ...], t1: float,
                                      t2: float, t3: float, h: float, m1: float, m2: float,
                                      m3: float) -> None:
    rot = _rotation(q)
    shift = 10.0 * np.array([t1, t2, t3])
    com = np.array([0.2 * t2, -0.2 * t1, h])
    force = np.array([100.0 * t3, 80.0 * t1, -1000.0])
    moment = np.array([300.0 * m1, 300.0 * m2, 300.0 * m3])
    a = force_angle(points, com, force, moment)
    b = force_angle(points @ rot.T + shift, rot @ com + shift, rot @ force, rot @ moment)
    np.testing.assert_allclose(b.beta_axes, a.beta_axes, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(b.theta, a.theta, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.distance_norms, a.distance_norms, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.axes, a.axes @ rot.T, atol=1e-9)
    np.testing.assert_allclose(b.effective_forces, a.effective_forces @ rot.T, atol=1e-7)
    np.testing.assert_allclose(b.distances, a.distances @ rot.T, atol=1e-9)
    if np.sort(a.beta_axes)[1] - np.sort(a.beta_axes)[0] > 1e-6:
        assert int(b.critical_axis) == int(a.critical_axis)


# ----------------------------------------------------------------- batching


def test_batched_equals_single_state_path() -> None:
    rng = np.random.default_rng(7)
    com = np.column_stack([rng.uniform(-0.3, 0.3, (5, 2)), rng.uniform(0.5, 1.5, 5)])
    force = np.column_stack([rng.uniform(-300, 300, (5, 2)), rng.uniform(-2000, -500, 5)])
    moment = rng.uniform(-400, 400, (5, 3))
    batch = force_angle(RECT, com[:, None, :], force[None, :, :], moment[None, :, :])
    assert batch.beta.shape == (5, 5) and batch.theta.shape == (5, 5, 4)
    assert batch.axes.shape == (5, 5, 4, 3) and batch.critical_axis.shape == (5, 5)
    for i in range(5):
        for j in range(5):
            one = force_angle(RECT, com[i], force[j], moment[j])
            for name in ("beta_axes", "theta", "sigma", "distances", "effective_forces",
                         "couple_forces", "axis_normals", "axes"):
                np.testing.assert_allclose(getattr(batch, name)[i, j], getattr(one, name),
                                           rtol=1e-12, atol=1e-9, err_msg=name)
            assert int(batch.critical_axis[i, j]) == int(one.critical_axis)
    # batched support polygons too
    polys = np.stack([RECT, RECT * 1.1])
    two = force_angle(polys, [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(two.beta_axes[1], force_angle(RECT * 1.1, [0, 0, 1],
                                                             [0, 0, -1]).beta_axes)


def test_beta_nom_normalisation() -> None:
    fa = force_angle(RECT, [0.0, 0.1, 1.0], [0.0, 0.0, -1000.0], beta_nom=304.405)
    assert fa.beta_nom == 304.405
    np.testing.assert_allclose(fa.beta_hat_axes, fa.beta_axes / 304.405)
    assert float(fa.beta_hat) == pytest.approx(152.202551 / 304.405, rel=1e-8)


def test_degenerate_states_are_critical_not_errors() -> None:
    # zero net force: heaviness zero, β = 0 on every axis (θ = 0 by convention)
    fa = force_angle(RECT, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(fa.beta_axes, 0.0)
    np.testing.assert_array_equal(fa.theta, 0.0)
    # net force exactly along the front axis normal: θ_front = 0, β_front = 0
    fa = force_angle(RECT, [0.0, 0.0, 1.0], [1000.0, 0.0, -1000.0])
    assert abs(float(fa.theta[0])) < 1e-12 and abs(float(fa.beta_axes[0])) < 1e-9


# ----------------------------------------------------------------- validation


BAD_POLYGONS = {
    "two points": [[0, 0, 0], [1, 0, 0]],
    "nan": [[1, 1, 0], [1, -1, 0], [-1, -1, np.nan], [-1, 1, 0]],
    "repeated point": [[1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]],
    "collinear": [[0, 0, 0], [1, 0, 0], [2, 0, 0]],
    "collinear vertex": [[1, 1, 0], [1, 0, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]],
    "non-convex dart": [[1, 1, 0], [0, 0.2, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]],
    "pentagram": [[math.cos(-4 * math.pi * k / 5), math.sin(-4 * math.pi * k / 5), 0]
                  for k in range(5)],
    "counter-clockwise": [[-1, 1, 0], [-1, -1, 0], [1, -1, 0], [1, 1, 0]],
    "crossed order": [[1, 1, 0], [-1, -1, 0], [1, -1, 0], [-1, 1, 0]],
    "wrong width": [[1, 1], [1, -1], [-1, -1], [-1, 1]],
    "not numeric": "square",
}


@pytest.mark.parametrize("name", sorted(BAD_POLYGONS))
def test_invalid_support_points_raise(name: str) -> None:
    with pytest.raises(ValidationError) as info:
        force_angle(BAD_POLYGONS[name], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    assert info.value.field == "support_points"
    assert isinstance(info.value, ValueError) and info.value.allowed


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"com": [0.0, np.nan, 1.0]}, "com"),
        ({"com": [0.0, 1.0]}, "com"),
        ({"com": [0.0, 0.0, 0.0]}, "com"),  # in the support plane
        ({"net_force": [0.0, np.inf, -1.0]}, "net_force"),
        ({"net_force": [[0.0, 0.0, -1.0, 0.0]]}, "net_force"),
        ({"net_force": object()}, "net_force"),
        ({"net_moment": [1.0, 2.0]}, "net_moment"),
        ({"net_moment": [1.0, np.nan, 0.0]}, "net_moment"),
        ({"beta_nom": 0.0}, "beta_nom"),
        ({"beta_nom": -3.0}, "beta_nom"),
        ({"beta_nom": np.nan}, "beta_nom"),
        ({"beta_nom": "big"}, "beta_nom"),
        ({"com": np.ones((2, 3)), "net_force": np.ones((3, 3))},
         "com/net_force/net_moment/support_points"),
    ],
)
def test_invalid_inputs_raise(kwargs: dict, field: str) -> None:
    args = {"com": [0.0, 0.0, 1.0], "net_force": [0.0, 0.0, -1.0]} | kwargs
    with pytest.raises(ValidationError) as info:
        force_angle(RECT, **args)
    assert info.value.field == field


# ----------------------------------------------------------------- the machine


def _machine(l1: float = 1.3, d_split: float = 0.3) -> Machine:
    inertia = [[150.0, 5.0, 40.0], [5.0, 1200.0, -25.0], [40.0, -25.0, 1000.0]]
    return Machine.table1(inertia=inertia, l1=l1, d_split=d_split, y_ca=0.1)


@st.composite
def machine_cases(draw: st.DrawFn) -> tuple[Machine, ChassisState, np.ndarray]:
    u = st.floats(-1.0, 1.0)
    diag = [draw(st.floats(50.0, 3000.0)) for _ in range(3)]
    off = [draw(u) * 0.3 * min(diag) for _ in range(3)]
    inertia = [[diag[0], off[0], off[1]], [off[0], diag[1], off[2]],
               [off[1], off[2], diag[2]]]
    machine = Machine(
        m_bc=draw(st.floats(500.0, 5000.0)), l1=draw(st.floats(0.5, 2.0)),
        l2=draw(st.floats(0.5, 2.0)), w=draw(st.floats(0.4, 1.5)),
        m_w=draw(st.floats(10.0, 200.0)), r_w=draw(st.floats(0.2, 0.6)),
        z_c=draw(st.floats(0.2, 1.5)), x_ca=draw(u), y_ca=draw(u),
        z_ca=draw(st.floats(0.0, 1.0)), inertia=inertia, d_split=draw(st.floats(0.0, 1.0)),
    )  # fmt: skip
    state = ChassisState(
        phi=0.3 * draw(u), theta=0.3 * draw(u), psi=3.0 * draw(u), vx=3.0 * draw(u),
        vy=draw(u), psi_dot=0.5 * draw(u), vx_dot=draw(u), vy_dot=draw(u),
        psi_ddot=draw(u),
    )  # fmt: skip
    wrench = np.array([2000.0 * draw(u), 2000.0 * draw(u), -8000.0 * abs(draw(u)),
                       5000.0 * draw(u), 5000.0 * draw(u), 2000.0 * draw(u)])
    return machine, state, wrench


@settings(max_examples=80, deadline=None)
@given(machine_cases())
def test_machine_force_angle_matches_edge_moments_and_wheel_loads(
        case: tuple[Machine, ChassisState, np.ndarray]) -> None:
    # Three independent routes to the moment about each edge: the Force-Angle
    # ||d_i|| ||f*_i|| (from f_r, n_r at the system COM), the ITOM (forces summed about
    # each edge) and -d_e Σ N_off from the wheel loads (eqs. 57-111).
    machine, state, wrench = case
    fa = force_angle_for_machine(machine, state, wrench)
    tm = tipover_moments(machine, state, wrench)
    loads = wheel_loads(machine, state, wrench).total
    geo = edge_geometry(machine)
    from_loads = np.array([-geo.distances[e] * loads[list(OFF_EDGE_WHEELS[e])].sum()
                           for e in range(4)])
    scale = machine.total_mass * machine.g * (machine.l1 + machine.l2) + np.abs(wrench).sum()
    moment = fa.distance_norms * fa.force_norms
    np.testing.assert_allclose(moment, np.abs(tm.itom), rtol=1e-9, atol=1e-10 * scale)
    np.testing.assert_allclose(moment, np.abs(from_loads), rtol=1e-9, atol=1e-10 * scale)
    clear = np.abs(tm.itom) > 1e-8 * scale
    np.testing.assert_array_equal(fa.sigma[clear], -np.sign(tm.itom[clear]))
    # batch path = single-state path
    batched = ChassisState(**{n: np.full(2, getattr(state, n)) for n in (
        "phi", "theta", "psi", "vx", "vy", "psi_dot", "vx_dot", "vy_dot", "psi_ddot")})
    fb = force_angle_for_machine(machine, batched, wrench)
    np.testing.assert_allclose(fb.beta_axes[1], fa.beta_axes, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(fb.net_moment[0], fa.net_moment, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fb.net_force[0], fa.net_force, rtol=1e-12, atol=1e-9)


def test_machine_nominal_beta_by_hand() -> None:
    # Table 1, level, at rest, no arm: M = 2200 + 4·60 = 2440 kg; the COM of chassis +
    # wheels is at z = 4·60·(0.35 - 0.45)/2440 = -0.0098361 m, i.e. h = 0.4401639 m
    # above the ground, x = 0 (l1 = l2). Critical axes are the sides (w = 0.875 <
    # l = 1.15): β_nom = atan(0.875/h) · 0.875 · M g.
    machine = Machine.table1()
    h = 0.45 - 4 * 60 * 0.1 / 2440
    expected = math.atan(0.875 / h) * 0.875 * 2440 * 9.8066
    assert nominal_beta_for_machine(machine) == pytest.approx(expected, rel=1e-12)
    fa = force_angle_for_machine(machine, ChassisState(), None)
    assert float(fa.beta) == pytest.approx(expected, rel=1e-12)
    assert float(fa.beta_hat) == pytest.approx(1.0, rel=1e-12)
    assert int(fa.critical_axis) in (1, 3)
    np.testing.assert_allclose(fa.net_force, [0.0, 0.0, -2440 * 9.8066], rtol=1e-12)
    np.testing.assert_allclose(fa.net_moment, 0.0, atol=1e-9)
    # a user-given reference replaces the nominal
    ref = force_angle_for_machine(machine, ChassisState(), None, beta_nom=2.0 * expected)
    assert float(ref.beta_hat) == pytest.approx(0.5, rel=1e-12)


def test_machine_net_wrench_by_hand() -> None:
    # Static arm of 500 kg hanging 1 m ahead of the mount (level): f = (0, 0, -m g),
    # m_arm = r × f = (0, m g, 0). f_r = -(M + m) g ẑ; n_r about the system COM
    # p_c = (2·60·(l2 - l1)/M, 0, 4·60·(R_w - z_c)/M) is m_arm + (r_M - p_c) × f_arm.
    machine = _machine()
    mg = 500.0 * machine.g
    wrench = np.array([0.0, 0.0, -mg, 0.0, mg, 0.0])
    com, force, moment = machine_net_wrench(machine, ChassisState(), wrench)
    m_tot = machine.total_mass
    np.testing.assert_allclose(com, [120.0 * (1.15 - 1.3) / m_tot, 0.0, 240.0 * -0.1 / m_tot])
    np.testing.assert_allclose(force, [0.0, 0.0, -(m_tot * machine.g + mg)])
    r = np.array([0.5, 0.1, 0.25]) - com
    np.testing.assert_allclose(moment, [r[1] * -mg, mg - r[0] * -mg, 0.0], rtol=1e-12)


def test_machine_force_angle_is_height_sensitive_where_moments_are_not() -> None:
    # On level ground at rest every force is vertical, so the moments about the edges
    # (TOM = ITOM) do not depend on the COM height z_c, while β falls as z_c rises
    # (the top-heaviness argument of the paper's Fig. 3).
    low, high = Machine.table1(z_c=0.45), Machine.table1(z_c=0.9)
    wrench = [0.0, 0.0, -5000.0, 1000.0, 2000.0, 0.0]
    np.testing.assert_allclose(tipover_moments(high, ChassisState(), wrench).itom,
                               tipover_moments(low, ChassisState(), wrench).itom, rtol=1e-12)
    b_low = force_angle_for_machine(low, ChassisState(), wrench, beta_nom=1.0)
    b_high = force_angle_for_machine(high, ChassisState(), wrench, beta_nom=1.0)
    assert np.all(b_high.beta_axes < b_low.beta_axes)


@pytest.mark.parametrize(
    ("wrench", "kwargs", "field"),
    [
        (np.zeros(5), {}, "wrench"),
        ([0.0, 0.0, np.nan, 0.0, 0.0, 0.0], {}, "wrench"),
        (np.full((2, 6), np.inf), {}, "wrench"),
        (np.zeros(6), {"beta_nom": -1.0}, "beta_nom"),
    ],
)
def test_machine_invalid_inputs_raise(wrench: object, kwargs: dict, field: str) -> None:
    with pytest.raises(ValidationError) as info:
        force_angle_for_machine(Machine.table1(), ChassisState(), wrench, **kwargs)
    assert info.value.field == field


def test_machine_wrong_types_raise() -> None:
    with pytest.raises(ValidationError) as info:
        force_angle_for_machine("table1", ChassisState(), None)  # type: ignore[arg-type]
    assert info.value.field == "machine"
    with pytest.raises(ValidationError) as info:
        force_angle_for_machine(Machine.table1(), (0.0, 0.0), None)  # type: ignore[arg-type]
    assert info.value.field == "state"
    with pytest.raises(ValidationError) as info:
        force_angle_for_machine(Machine.table1(), ChassisState(phi=np.zeros(3)), np.zeros((2, 6)))
    assert info.value.field == "wrench"


def test_result_type_is_frozen() -> None:
    fa = force_angle(RECT, [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    assert isinstance(fa, ForceAngle)
    with pytest.raises(AttributeError):
        fa.beta = np.array(0.0)  # type: ignore[misc]
