"""Measured truth first: a wheel the struts measure light is never "ok" (eqs. W1-W3).

The risk test and the learned sensitivity against independent computations (the
rate of a ramp, a batch least-squares fit), the supervisor's level, limiting wheel and
stop against a model that over-predicts a wheel, and — in the plant — a tool driven into
the ground: every control step whose true load (MuJoCo contact forces) is below the lift
threshold reads "limit" or "fault", never "ok" or "warn".
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.testing import make_observation
from tipguard.control.tof_gradient import TofGradientConfig
from tipguard.errors import ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.models import load_machine
from tipguard.observation import Command, Observation
from tipguard.supervision.measured_truth import MeasuredTruth, MeasuredTruthConfig
from tipguard.supervision.supervisor import Supervisor

DT = 0.01
Q = np.array([0.0, 0.3, -0.5, 0.2])


@pytest.fixture(scope="module")
def models():
    return load_machine()


def test_a_steady_wheel_above_the_floor_is_not_at_risk():
    mt = MeasuredTruth(7, control_dt=DT)
    for k in range(100):
        risk = mt.update(np.full(4, 5000.0), np.full(4, 5000.0), np.zeros(7) + 1e-4 * k)
    assert not risk.any
    np.testing.assert_allclose(risk.filtered, 5000.0)
    np.testing.assert_allclose(risk.rate, 0.0, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(st.floats(-40000.0, -500.0), st.floats(2000.0, 20000.0))
def test_a_falling_wheel_is_at_risk_before_it_crosses_the_floor(rate, start):
    """A ramp N = N_0 + ṅ t: (W1) recovers ṅ exactly once the window is full, and the
    wheel is at risk as soon as N + T_L ṅ < N_f — before N itself reaches the floor."""
    cfg = MeasuredTruthConfig()
    mt = MeasuredTruth(7, cfg, DT)
    first = None
    for k in range(int(start / -rate / DT) + 1):
        n = start + rate * k * DT
        risk = mt.update(np.full(4, n), np.full(4, start), np.zeros(7))
        if k > mt.m + 30:  # the light filter has settled on the ramp
            np.testing.assert_allclose(risk.rate, rate, rtol=1e-3)
        if risk.any and first is None:
            first = n
    assert first is not None
    assert first > cfg.floor  # at risk before the measured load reached the floor
    assert first <= cfg.floor - cfg.lead_time * rate + abs(rate) * 0.05 + 1.0


def test_the_learned_sensitivity_matches_a_batch_least_squares_fit():
    """Residual ρ = Θ x (+ noise) along a random posture path: the recursive estimate
    (W3) converges to Θ, as the batch least-squares fit of the same increments does."""
    rng = np.random.default_rng(4)
    theta = rng.normal(0.0, 20000.0, (4, 7))
    mt = MeasuredTruth(7, MeasuredTruthConfig(forgetting_time=100.0), DT)
    x = np.zeros(7)
    rates = rng.normal(0.0, 0.2, 7)
    xs, rs = [], []
    for k in range(1500):
        if k % 50 == 0:
            rates = rng.normal(0.0, 0.2, 7)
        x = x + DT * rates
        rho = theta @ x + rng.normal(0.0, 5.0, 4)
        mt.update(np.full(4, 1e6) + rho, np.full(4, 1e6), x)  # never at risk
        xs.append(x.copy())
        rs.append(rho)
    m = mt.m
    dx = np.array(xs[m:]) - np.array(xs[:-m])
    dr = np.array(rs[m:]) - np.array(rs[:-m])
    batch = np.linalg.lstsq(dx, dr, rcond=None)[0].T
    scale = float(np.abs(theta).max())  # the light filter (W1) lags the jumps of the path
    np.testing.assert_allclose(batch, theta, atol=0.01 * scale)
    np.testing.assert_allclose(mt.theta, theta, atol=0.04 * scale)
    np.testing.assert_allclose(mt.theta, batch, atol=0.04 * scale)


def test_lowering_components_follow_the_learned_gradient():
    mt = MeasuredTruth(7, control_dt=DT)
    risk = mt.update(np.array([100.0, 5000.0, 5000.0, 5000.0]), np.full(4, 5000.0),
                     np.zeros(7))
    assert risk.at_risk.tolist() == [True, False, False, False] and risk.worst == 0
    jac = np.zeros((4, 7))
    jac[0, 4] = 20000.0   # raising the boom (q_lift ↑) raises FL in the model
    jac[1, 5] = -50000.0  # a wheel that is not at risk does not count
    mt.theta[0, 6] = -30000.0  # measured: extending lowers FL
    u = np.array([0.0, 0.0, 0.0, 0.0, -0.1, 0.2, 0.1])
    assert mt.lowering(jac, u, risk).tolist() == [False] * 4 + [True, False, True]
    assert not mt.lowering(jac, -u, risk)[[4, 6]].any()


@pytest.mark.parametrize("field,value", [("floor", -1.0), ("lead_time", 3.0),
                                         ("window", 0.0), ("min_effect", -5.0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValidationError, match=field):
        MeasuredTruthConfig(**{field: value})


def _with_struts(obs: Observation, struts) -> Observation:
    return dataclasses.replace(obs, strut_force=np.asarray(struts, dtype=float))


def test_a_wheel_the_struts_measure_in_the_air_is_never_ok(models):
    """The model at the measured state vouches for ≈ 10 kN on every wheel; the struts say
    FL carries nothing (an unmodelled support under the tool). Level "limit", FL the
    limiting wheel, its reported load the measured one — not the model's."""
    machine, arm = models
    sup = Supervisor(machine, arm, TofGradientConfig())
    model = sup._load_sensor.model_loads(make_observation(0.0, arm_q=Q),
                                         [0.0, 0.0, 0.0])
    weight = machine.m_w * machine.g
    nominal = Command.stop(4)
    struts = model - weight
    for k in range(40):
        d = sup.step(_with_struts(make_observation(DT * k, arm_q=Q), struts), nominal)
    assert d.level == "ok"
    struts = struts.copy()
    struts[0] = -weight  # FL: N_meas = F + m_w g = 0
    for k in range(40, 80):
        d = sup.step(_with_struts(make_observation(DT * k, arm_q=Q), struts), nominal)
        if k > 45:
            assert d.level == "limit" and d.limiting_wheel == "FL", (k, d.level)
    assert d.predicted_loads[0] < 200.0
    assert model[0] > 5000.0


def test_the_motion_that_lowers_a_measured_light_wheel_is_stopped(models):
    """FL's measured load falls with the boom (20 kN/rad that the model does not know) and
    reaches 0 N: lowering the boom is brought to 0 (at q̈_max) and stays held while FL
    is in the air, however little its load still changes; raising the boom is allowed."""
    machine, arm = models
    sup = Supervisor(machine, arm, TofGradientConfig())
    weight = machine.m_w * machine.g
    q = Q.copy()
    qd = np.zeros(4)
    lift_commands = []
    for k in range(160):
        obs = make_observation(DT * k, arm_q=q, arm_qd=qd)
        model = sup._load_sensor.model_loads(obs, [0.0, 0.0, 0.0])
        struts = model - weight
        struts[0] = max(0.0, 6000.0 + 200000.0 * (q[1] - Q[1])) - weight
        rate = -0.1 if k < 120 else 0.1
        d = sup.step(_with_struts(obs, struts), Command(np.zeros(3),
                                                      np.array([0.0, rate, 0.0, 0.0])))
        q = q + DT * d.command.arm_qd
        qd = d.command.arm_qd
        lift_commands.append(float(qd[1]))
        if 70 <= k < 120:
            assert d.level == "limit" and d.limiting_wheel == "FL"
            assert qd[1] == 0.0, (k, qd)  # held
    assert q[1] > Q[1] - 0.05  # stopped within a few hundredths of a radian
    assert lift_commands[-1] > 0.05  # raising the boom (it lowers nothing) is allowed

@pytest.mark.slow
def test_the_level_is_never_ok_while_a_wheel_is_in_the_air(tmp_path):
    """In the plant: tof_gradient without the tool-clearance check lowers the boom until
    the tool bears on the ground and jacks the front axle up (a self-lift the load model
    cannot predict: it has no ground under the tool). Every step whose true load (MuJoCo
    contact forces) is below the lift threshold reads "limit" or "fault"."""
    preset = tmp_path / "grad.toml"
    preset.write_text('base = "tof_gradient"\ntool_clearance = 0.0\n')
    res = run_scenario("tool_into_ground", str(preset), progress=False)
    loads, levels = res.log["loads"], np.asarray(res.log["level"])
    air = loads.min(axis=1) < res.meta["scenario"].criteria.lift_threshold_n
    assert air.sum() > 20  # the tool did lift the machine
    assert set(levels[air]) <= {"limit", "fault"}, sorted(set(levels[air]))
