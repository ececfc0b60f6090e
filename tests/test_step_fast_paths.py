"""The supervisor's per-step fast paths give exactly what the full paths give.

``Supervisor.step`` decides on plain floats where it can (observation checks, the load
report) and the gradient controllers skip the ζ breakdown they do not use. Each fast
path is compared here, bit for bit, with the general path it shortcuts:

- ``Supervisor._fast_plausible`` + full checks vs the full checks alone (same reason,
  including near every plausibility border and for malformed / non-finite / stale input);
- ``LoadModel.loads_and_terms`` / ``tof`` / ``evaluate_tof`` vs ``LoadModel.evaluate``
  (eqs. 64-112) and vs ``tipguard.physics.loads.wheel_loads``;
- the Decision's loads and dominant ζ terms vs the public ``Supervisor.predict_loads``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tipguard.control.load_model import LoadModel
from tipguard.control.testing import PointMassArm, make_observation
from tipguard.errors import ValidationError
from tipguard.observation import Command, Observation
from tipguard.physics.loads import TERM_NAMES, wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.supervision.plausibility import PlausibilityLimits
from tipguard.supervision.supervisor import Supervisor

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
MACHINE = Machine.table1()


@pytest.fixture(scope="module")
def supervisor() -> Supervisor:
    return Supervisor(MACHINE, PointMassArm(), "tof_gradient")


def _full_check(sup: Supervisor, obs: object) -> str | None:
    """The full observation checks only (fast path switched off)."""
    bounds, sup._plaus_bounds = sup._plaus_bounds, None
    try:
        return sup._check_observation(obs)
    finally:
        sup._plaus_bounds = bounds


LIMITS = PlausibilityLimits()
FIELDS = ("angular_velocity", "linear_velocity", "accel_body", "angular_acceleration",
          "arm_q", "arm_qd", "arm_qdd")


PROBES = ("rotation", "tilt", "payload_mass", *FIELDS)


@st.composite
def observations(draw) -> Observation:
    """A plausible observation with one probed value moved to within ±5 % of its
    plausibility border (either side), so both answers occur about equally often."""
    f = st.floats
    arm = PointMassArm()
    probe = draw(st.sampled_from(PROBES))
    near = 1.0 + draw(f(-0.05, 0.05))  # the probed value relative to its border
    tilt_max = math.radians(LIMITS.max_tilt_deg)
    tilt = near * tilt_max if probe == "tilt" else draw(f(0.0, 0.9 * tilt_max))
    rot = rotation_ground_from_chassis(tilt, 0.0, draw(f(-math.pi, math.pi)))
    if probe == "rotation":  # a scaled rotation: |RᵀR − I| ≈ 2 s on the diagonal
        rot = rot * math.sqrt(1.0 + near * LIMITS.rotation_tol)
    scale = {"angular_velocity": LIMITS.angular_velocity,
             "linear_velocity": LIMITS.linear_velocity, "accel_body": LIMITS.accel_body,
             "angular_acceleration": LIMITS.angular_acceleration, "arm_qdd": LIMITS.arm_qdd}
    values = {}
    for name in FIELDS:
        if name in scale:
            lim = np.full(arm.nq if name == "arm_qdd" else 3, scale[name])
            lo, hi = -lim, lim
        elif name == "arm_q":
            lo, hi = arm.q_min - LIMITS.arm_q_slack, arm.q_max + LIMITS.arm_q_slack
        else:
            hi = LIMITS.arm_qd_factor * arm.qd_max
            lo = -hi
        arr = np.array([draw(f(0.9 * a + 0.1 * b, 0.1 * a + 0.9 * b)) for a, b in zip(
            lo, hi, strict=True)])
        if name == probe:
            j = draw(st.integers(0, arr.size - 1))
            mid, half = 0.5 * (hi[j] + lo[j]), 0.5 * (hi[j] - lo[j])
            arr[j] = mid + draw(st.sampled_from([-1.0, 1.0])) * near * half
        values[name] = arr
    payload = (near * LIMITS.payload_mass if probe == "payload_mass"
               else draw(st.one_of(f(0.0, 600.0), st.integers(0, 600))))
    if probe == "payload_mass" and draw(st.booleans()):
        payload = -draw(f(0.0, 10.0))
    return Observation(time=draw(f(0.0, 1.0)), rotation=rot, payload_mass=payload,
                       arm_effort=np.zeros(draw(st.integers(0, 4))), **values)


@SETTINGS
@given(obs=observations(), last=st.one_of(st.none(), st.floats(0.0, 1.0)),
       lag=st.floats(0.0, 0.1))
def test_fast_observation_check_equals_the_full_checks(supervisor, obs, last, lag) -> None:
    sup = supervisor
    sup._last_time = last
    sup._clock = None if last is None else last + lag
    assert sup._check_observation(obs) == _full_check(sup, obs)


@pytest.mark.parametrize("field", ["angular_velocity", "arm_q", "rotation", "payload_mass",
                                   "time", "arm_effort"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e308])
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_fast_check_non_finite_or_overflowing_values(supervisor, field, bad) -> None:
    sup = supervisor
    sup._last_time = sup._clock = None
    obs = make_observation(0.5, arm_q=(0.0, 0.3, -0.5, 0.2), payload_mass=100.0)
    obs = dataclasses.replace(obs, arm_effort=np.zeros(4))
    if field in ("payload_mass", "time"):
        obs = dataclasses.replace(obs, **{field: bad})
    else:
        arr = np.array(getattr(obs, field), dtype=float)
        arr.reshape(-1)[0] = bad
        obs = dataclasses.replace(obs, **{field: arr})
    expected = _full_check(sup, obs)
    if not math.isfinite(bad):
        assert "not finite" in expected
    assert sup._check_observation(obs) == expected  # 1e308: sums overflow, full path


@pytest.mark.parametrize("obs", [None, "obs", 3.0])
def test_fast_check_non_observations(supervisor, obs) -> None:
    sup = supervisor
    assert sup._check_observation(obs) == _full_check(sup, obs)
    assert "not an Observation" in sup._check_observation(obs)


def test_fast_check_odd_but_valid_types(supervisor) -> None:
    """Lists, float32 arrays and numpy-scalar payloads take the full path, same answer."""
    sup = supervisor
    sup._last_time = sup._clock = None
    base = make_observation(0.2, arm_q=(0.1, 0.2, -0.3, 0.4), payload_mass=50.0)
    variants = [
        dataclasses.replace(base, arm_q=[0.1, 0.2, -0.3, 0.4]),
        dataclasses.replace(base, arm_qd=np.zeros(4, dtype=np.float32)),
        dataclasses.replace(base, payload_mass=np.float64(50.0)),
        dataclasses.replace(base, payload_mass=np.float32(50.0)),
        dataclasses.replace(base, rotation=np.eye(3).tolist()),
        dataclasses.replace(base, arm_q=np.zeros(3)),
    ]
    for obs in variants:
        assert sup._check_observation(obs) == _full_check(sup, obs)
    assert sup._check_observation(variants[-1]) == "observation has wrong shapes"


LOAD_POINTS = st.tuples(
    st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    st.lists(st.floats(-3e4, 3e4), min_size=6, max_size=6),
)


@SETTINGS
@given(point=LOAD_POINTS)
def test_loads_without_jacobians_equal_evaluate(point) -> None:
    model = LoadModel(MACHINE, backend="numpy")
    o, xi, xid, w = (np.array(p) for p in point)
    ev = model.evaluate(o, xi, xid, w)
    tof, terms = model.loads_and_terms(o, xi, xid, w)
    np.testing.assert_array_equal(tof, ev.tof)
    np.testing.assert_array_equal(terms, ev.terms)
    tof_l, terms_l = model.loads_and_terms(*(list(p) for p in point))
    np.testing.assert_array_equal(tof_l, ev.tof)
    np.testing.assert_array_equal(terms_l, ev.terms)
    for args in ((o, xi, xid, w), tuple(list(p) for p in point)):  # arrays, floats
        assert model.tof(*args).tobytes() == np.asarray(ev.tof, dtype=float).tobytes()
    for got, want in zip(model.evaluate_tof(o, xi, xid, w),
                         (ev.tof, ev.d_orientation, ev.d_xi, ev.d_xi_dot, ev.d_wrench),
                         strict=True):
        np.testing.assert_array_equal(got, want)
    # and independently: the batch (numpy) path of wheel_loads, Σ_k ζ_k = TOF (eq. 112)
    ref = wheel_loads(MACHINE, ChassisState.from_vectors(o[None], xi[None], xid[None]),
                      w[None])
    np.testing.assert_allclose(tof, ref.total[0], rtol=1e-12, atol=1e-8)
    np.testing.assert_allclose(terms.sum(axis=1), tof, rtol=1e-12, atol=1e-7)


@pytest.mark.parametrize("as_list", [False, True])
def test_loads_without_jacobians_reject_non_finite(as_list) -> None:
    model = LoadModel(MACHINE, backend="numpy")
    args = [[0.0, 0.1, 0.0], [1.0, 0.0, 0.2], [0.0, 0.0, 0.0],
            [0.0, 0.0, -5000.0, math.nan, 0.0, 0.0]]
    if not as_list:
        args = [np.array(a) for a in args]
    with pytest.raises(ValidationError, match="wrench"):
        model.loads_and_terms(*args)
    with pytest.raises(ValidationError, match="wrench"):
        model.evaluate_tof(*[np.asarray(a) for a in args])
    with pytest.raises(ValidationError, match="wrench"):
        model.evaluate(*[np.asarray(a) for a in args])


def test_decision_loads_equal_predict_loads() -> None:
    """The Decision's loads / dominant terms (fast path) = ``predict_loads`` (Jacobian
    path) for the command actually sent, over a moving, limited run."""
    sup = Supervisor(MACHINE, PointMassArm(), "tof_gradient")
    q = np.array([0.0, 0.6, -0.4, 0.8])
    prev = Command.stop(4)
    n_limited = 0
    for k in range(120):
        t = 0.01 * k
        rot = rotation_ground_from_chassis(math.radians(8.0), 0.02, 0.3 + 0.1 * t)
        obs = make_observation(t, rotation=rot, twist=prev.twist, arm_q=q,
                               arm_qd=prev.arm_qd, payload_mass=400.0)
        nominal = Command([1.2, 0.0, -0.4 * math.sin(t)], [0.3, 0.2, -0.2, 0.3])
        before = sup._previous if sup._previous is not None else \
            sup.controller.clip_command(obs.twist, obs.arm_qd)
        d = sup.step(obs, nominal)
        assert d.level != "fault"
        ref = sup.predict_loads(obs, d.command, before)
        np.testing.assert_array_equal(d.predicted_loads, ref.tof)
        np.testing.assert_array_equal(d.margins, ref.tof - sup.tof_min)
        k_min = int(np.argmin(ref.tof - sup.tof_min))
        assert d.limiting_wheel == ("FL", "FR", "RR", "RL")[k_min]
        order = np.argsort(ref.terms[k_min])[:3]
        assert d.dominant_terms == tuple((TERM_NAMES[j], float(ref.terms[k_min, j]))
                                         for j in order)
        delta = np.concatenate([d.command.twist - nominal.twist,
                                d.command.arm_qd - nominal.arm_qd])
        assert set(d.changed) == {name for name, x in zip(
            ("v_x", "v_y", "psi_dot", "slew", "lift", "tilt", "extend"), delta, strict=True)
            if abs(x) > 1e-6}
        n_limited += d.level == "limit"
        q = np.clip(q + 0.01 * d.command.arm_qd, sup.arm.q_min, sup.arm.q_max)
        prev = d.command
    assert n_limited > 0  # the run exercised the corrected (not only the passed) command


def test_replaced_plausibility_limits_are_honoured() -> None:
    """The fast check's cached bounds belong to the limits object they came from."""
    sup = Supervisor(MACHINE, PointMassArm(), "tof_gradient")
    obs = make_observation(0.0, twist=(2.0, 0.0, 0.0), arm_q=(0.0, 0.3, -0.5, 0.2))
    assert sup._check_observation(obs) is None
    sup.plausibility = PlausibilityLimits(linear_velocity=1.0)
    assert "linear_velocity" in sup._check_observation(obs)


def test_loads_without_jacobians_follow_the_casadi_path_when_asked() -> None:
    """``fast_single = False`` (casadi "tof" Function): same values as ``evaluate``."""
    model = LoadModel(MACHINE, backend="casadi", fast_single=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        o, xi, xid = rng.uniform(-0.3, 0.3, (3, 3))
        w = rng.uniform(-2e4, 2e4, 6)
        ev = model.evaluate(o, xi, xid, w)
        tof, terms = model.loads_and_terms(list(o), list(xi), list(xid), list(w))
        np.testing.assert_array_equal(tof, ev.tof)
        np.testing.assert_array_equal(terms, ev.terms)
        np.testing.assert_array_equal(model.evaluate_tof(o, xi, xid, w)[1], ev.d_orientation)
