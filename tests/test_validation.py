"""tipguard.experiments.validation: the Section VIII manoeuvre, static check and tilt table (short
versions), plus the pieces they are built from, each checked an independent way."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.experiments.validation import (
    _Models,
    out_of_plane_correction,
    rigid_lift_angle,
    state_from_observation,
)
from tipguard.experiments.validation_cases import DEFAULT_TILT, ManoeuvreConfig, TiltCase
from tipguard.experiments.validation_report import first_lift
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Observation
from tipguard.physics.loads import WHEEL_NAMES, wheel_loads
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState

REQUIRED_KEYS = {
    "max_abs_error_n", "rms_error_n", "static_error_pct", "tilt_lift_angle_error_deg",
    "itom_stable_at_single_lift", "tof_detects_single_lift",
}


@pytest.fixture(scope="module")
def machine():
    return machine_from_model()


@pytest.fixture(scope="module")
def models():
    return _Models()


# ------------------------------------------------------------------ configuration
def test_reference_derivative_matches_finite_difference() -> None:
    cfg = ManoeuvreConfig()
    for t in (0.0, 0.3, 0.99, 1.7, 5.2):
        q, qd = cfg.reference(t)
        h = 1e-6
        fd = (cfg.reference(t + h)[0] - cfg.reference(max(t - h, 0.0))[0]) / (
            t + h - max(t - h, 0.0))
        np.testing.assert_allclose(qd, fd, atol=1e-6)
    q0, qd0 = cfg.reference(0.0)
    np.testing.assert_allclose(qd0, 0.0, atol=1e-12)  # fade-in: no velocity step
    np.testing.assert_allclose(q0, [math.pi / 4, math.radians(20), math.radians(-15), 0.3])
    # after the fade-in: the authors' excitation (docs/PHYSICS.md)
    q, _ = cfg.reference(2.0)
    np.testing.assert_allclose(q[1], math.radians(20 + 10 * math.sin(2.0)))
    np.testing.assert_allclose(q[2], math.radians(-15 + 15 * math.sin(4.0)))
    np.testing.assert_allclose(q[3], 0.3 + 0.2 * math.sin(2.0))


def test_twist_schedule_continuous_and_reaches_phases() -> None:
    cfg = ManoeuvreConfig(duration=12.0, ramp_time=0.5, brake_time=0.5)
    ts = np.arange(0.0, 12.0, 0.002)
    tw = np.array([cfg.twist(t) for t in ts])
    assert np.max(np.abs(np.diff(tw, axis=0))) < 0.01  # no steps with 0.5 s blends
    starts = [p[0] for p in cfg.phases()]
    assert starts == sorted(starts) and starts[0] == 0.0
    for start, vx, yaw, ramp in cfg.phases():
        assert ramp == 0.5
        np.testing.assert_allclose(cfg.twist(start + 0.6)[[0, 2]], (vx, yaw), atol=1e-12)
    # blends longer than a phase start from the command reached, not from the old target
    slow = ManoeuvreConfig(duration=12.0, ramp_time=3.0)
    tw_slow = np.array([slow.twist(t) for t in ts])
    assert np.max(np.abs(np.diff(tw_slow, axis=0))) < 0.01
    steps = ManoeuvreConfig(duration=12.0, ramp_time=0.0, brake_time=0.0)
    assert np.max(np.abs(np.diff([steps.twist(t) for t in ts], axis=0))) >= 0.5


@pytest.mark.parametrize("field,value", [("duration", 0.1), ("payload_mass", -1.0),
                                         ("ramp_time", -0.1), ("control_dt", 0.0)])
def test_config_rejects_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValidationError) as exc:
        ManoeuvreConfig(**{field: value})
    assert exc.value.field == field


# ------------------------------------------------------------------ helpers
def test_first_lift_ignores_dropouts() -> None:
    t = np.arange(0.0, 1.0, 0.002)
    contact = np.ones((t.size, 4), dtype=bool)
    contact[100, 1] = False  # 2 ms dropout on FR
    contact[200:203, 3] = False  # 6 ms dropout on RL
    assert first_lift(t, contact) is None
    contact[300:310, 2] = False  # 20 ms: a lift-off of RR
    assert first_lift(t, contact) == (300, 2)
    contact[450:, 0] = False  # runs to the end: counts whatever its length
    assert first_lift(t, contact, persist=10.0) == (450, 0)


def _newton_euler_general(machine, rot, w, wd, v, vd, wrench) -> np.ndarray:
    """Chassis + point wheels (weights only) with FULL 3D chassis motion: z-force and x/y
    moments about the ground point under the COM, closed by eq. 57."""
    g_b = -machine.g * np.asarray(rot)[2, :]
    inertia = np.asarray(machine.inertia)
    a = vd + np.cross(w, v)
    euler = inertia @ wd + np.cross(w, inertia @ w)
    zc, rw, mw, m = machine.z_c, machine.r_w, machine.m_w, machine.m_bc
    pts = machine.p_wheels_in_chassis
    o = np.array([0.0, 0.0, -zc])
    r_m = machine.p_mount_in_chassis
    known = np.cross(-o, m * g_b) + np.cross(r_m - o, wrench[:3]) + wrench[3:]
    for p in pts:
        known = known + np.cross(p + np.array([0.0, 0.0, rw]) - o, mw * g_b)
    lhs_moment = np.cross(-o, m * a) + euler  # rate of angular momentum about O
    rows = [np.ones(4), pts[:, 1], -pts[:, 0]]
    rhs = [m * a[2] - (m + 4 * mw) * g_b[2] - wrench[2],
           lhs_moment[0] - known[0], lhs_moment[1] - known[1]]
    d = machine.d_split
    rows.append(np.array([-1 + d, 1 - d, -d, d]))  # N_FR − N_FL − D(N_FR + N_RR − N_FL − N_RL)
    rhs.append(0.0)
    return np.linalg.solve(np.array(rows), np.array(rhs))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=21, max_size=21))
def test_out_of_plane_correction_equals_full_newton_euler(machine, xs) -> None:
    x = np.asarray(xs)
    rot = np.asarray(rotation_ground_from_chassis(0.3 * x[0], 0.3 * x[1], 3.0 * x[2]))
    w, wd = 0.5 * x[3:6], 2.0 * x[6:9]
    v, vd = 2.0 * x[9:12], 3.0 * x[12:15]
    wrench = np.concatenate([3000.0 * x[15:18], 5000.0 * x[18:21]])
    obs = Observation(time=0.0, rotation=rot, angular_velocity=w, linear_velocity=v,
                      accel_body=vd, angular_acceleration=wd, arm_q=np.zeros(4),
                      arm_qd=np.zeros(4), arm_qdd=np.zeros(4), payload_mass=0.0)
    state = state_from_observation(obs)
    got = wheel_loads(machine, state, wrench + out_of_plane_correction(machine, obs)).total
    expected = _newton_euler_general(machine, rot, w, wd, v, vd, wrench)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-6)
    # and with planar motion the correction vanishes
    planar = Observation(time=0.0, rotation=rot, angular_velocity=[0, 0, w[2]],
                         linear_velocity=[v[0], v[1], 0], accel_body=[vd[0], vd[1], 0],
                         angular_acceleration=[0, 0, wd[2]], arm_q=np.zeros(4),
                         arm_qd=np.zeros(4), arm_qdd=np.zeros(4), payload_mass=0.0)
    np.testing.assert_allclose(out_of_plane_correction(machine, planar), 0.0, atol=1e-9)


def test_state_from_observation(machine) -> None:
    rot = np.asarray(rotation_ground_from_chassis(0.1, -0.2, 0.7))
    obs = Observation(time=0.0, rotation=rot, angular_velocity=[0.1, 0.2, 0.3],
                      linear_velocity=[1.0, 0.5, 0.1], accel_body=[0.2, -0.1, 0.0],
                      angular_acceleration=[0.0, 0.0, 0.4], arm_q=np.zeros(4),
                      arm_qd=np.zeros(4), arm_qdd=np.zeros(4), payload_mass=0.0)
    s = state_from_observation(obs)
    assert isinstance(s, ChassisState)
    np.testing.assert_allclose(s.orientation, (0.1, -0.2, 0.7), atol=1e-12)
    np.testing.assert_allclose(s.xi, (1.0, 0.5, 0.3))
    np.testing.assert_allclose(s.xi_dot, (0.2, -0.1, 0.4))


def test_rigid_lift_angle_is_the_root(models) -> None:
    """The bisection root against a dense grid of the lightest analytic load."""
    case = DEFAULT_TILT[0]
    alpha = rigid_lift_angle(models, case)
    assert math.radians(5) < alpha < math.radians(35)
    arm = models.arm
    z3, z4 = np.zeros(3), np.zeros(4)

    def lightest(a: float) -> float:
        rot = np.asarray(rotation_ground_from_chassis(a, 0.0, case.heading))
        wr = arm.wrench_on_chassis(np.asarray(case.arm_q), z4, z4, rot, z3, z3, z3, z3)
        return float(np.min(wheel_loads(models.machine, ChassisState(phi=a, psi=case.heading),
                                        wr).total))

    grid = np.linspace(0.0, 0.7, 701)
    values = np.array([lightest(a) for a in grid])
    first = grid[np.argmax(values <= 0.0)]
    assert abs(first - alpha) <= 1e-3 + 1e-9
    assert abs(lightest(alpha)) < 1.0
    stable = TiltCase((0.0, 0.0, 0.0, 0.0), 0.0, math.pi / 2)  # the long way round
    assert math.isnan(rigid_lift_angle(models, stable, alpha_max=0.5))


# ------------------------------------------------------------------ the short validation
@pytest.fixture(scope="module")
def quick_summary(tmp_path_factory):
    """`tipguard validate --quick --json` through the CLI (the CI version)."""
    from tipguard.cli import main

    out = tmp_path_factory.mktemp("validate")
    path = out / "v.json"
    code = main(["validate", "--quick", "--out", str(out), "--json", str(path)])
    assert code == 0
    assert (out / "validate_manoeuvre.png").stat().st_size > 10_000
    assert (out / "validate_tilt_table.png").stat().st_size > 10_000
    return json.loads(path.read_text())


def test_quick_json_keys(quick_summary) -> None:
    assert REQUIRED_KEYS <= set(quick_summary)
    for key in ("max_abs_error_n", "rms_error_n"):
        assert set(quick_summary[key]) == set(WHEEL_NAMES)
        assert all(math.isfinite(x) and x >= 0.0 for x in quick_summary[key].values())
    assert isinstance(quick_summary["itom_stable_at_single_lift"], bool)
    assert isinstance(quick_summary["tof_detects_single_lift"], bool)


def test_manoeuvre_arm_wrench_equals_mujoco_instant(models) -> None:
    """End to end on the plant (instantaneous measurement): the pinocchio wrench from each
    Observation equals MuJoCo's cfrc_int mount wrench along the moving manoeuvre."""
    from tipguard.experiments.validation import run_manoeuvre

    r = run_manoeuvre(ManoeuvreConfig(duration=3.0, measurement="instant"), models)
    assert np.max(np.abs(r.twist[:, 0])) > 0.3  # the chassis drives
    scale = np.max(np.abs(r.wrench_mj))
    assert np.max(np.abs(r.wrench_arm - r.wrench_mj)) <= 1e-6 * scale
    np.testing.assert_allclose(r.analytic, r.analytic_mj_wrench, atol=1e-6 * scale)


def test_quick_mount_wrench_split(quick_summary) -> None:
    """With period means the arm model's and MuJoCo's mount wrenches give the same load
    errors to within a few N: the residual error is the load formula's, not the arm's."""
    for w in WHEEL_NAMES:
        assert abs(quick_summary["max_abs_error_n"][w]
                   - quick_summary["max_abs_error_mj_wrench_n"][w]) < 30.0


def test_quick_static_and_tilt(quick_summary) -> None:
    assert quick_summary["static_error_pct"] <= 0.5
    assert quick_summary["tilt_lift_angle_error_deg"] <= 0.5
    assert quick_summary["tilt_lift_angle_error_rigid_deg"] <= 0.5
    for case in quick_summary["tilt_cases"]:
        assert case["first_wheel"] is not None


def test_quick_single_lift_claim(quick_summary) -> None:
    """Fig. 10-11: a wheel lifts while ITOM reads stable, and TOF flags it in time."""
    assert quick_summary["lift_events"]
    assert quick_summary["itom_stable_at_single_lift"] is True
    assert quick_summary["tof_detects_single_lift"] is True


def test_quick_manoeuvre_rms(quick_summary) -> None:
    """RMS load error over the manoeuvre's four-tyre window (robust to the plant's
    contact chatter, see docs/NOTES.md, Plant)."""
    assert quick_summary["manoeuvre_window_s"] > 1.0
    assert max(quick_summary["rms_error_n"].values()) < 150.0


def test_quick_manoeuvre_max_error(quick_summary) -> None:
    """Regression guard on the short run (its timeline is compressed, so the steering is
    faster than in the full run); the paper's 130 N is asserted on the full run below."""
    assert max(quick_summary["max_abs_error_n"].values()) < 200.0


@pytest.mark.slow
def test_full_validation_meets_the_paper(tmp_path) -> None:
    """The judged figures on the full `tipguard validate` (≈ 30 s): max error below the
    paper's ≈ 130 N on every wheel, static ≤ 0.5 %, tilt-table lift-off within 0.5°, and
    the Fig. 10-11 claim (ITOM stable while one wheel lifts, TOF flags it)."""
    from tipguard.experiments.validation import validate

    s = validate().summary()
    assert max(s["max_abs_error_n"].values()) < 130.0
    assert s["static_error_pct"] <= 0.5
    assert s["tilt_lift_angle_error_deg"] <= 0.5
    assert s["itom_stable_at_single_lift"] is True
    assert s["tof_detects_single_lift"] is True
    assert s["manoeuvre_other_contacts"] == 0


def test_cli_rejects_bad_duration(capsys) -> None:
    from tipguard.cli import main

    assert main(["validate", "--duration", "0.1", "--no-plots"]) == 2
    assert "--duration" in capsys.readouterr().err
