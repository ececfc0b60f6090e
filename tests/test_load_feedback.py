"""Measured-load feedback (``tipguard.supervision.load_feedback``, eqs. L1-L5).

The strut-force loads are checked against MuJoCo's contact forces (two independent
measurements of the same quantity), the correction against unmodelled loads the plant
really applies (a tool pull, a wrong payload declaration), the filter against its closed
form, and the supervisor integration against its stated fault behaviour.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import angles_from_rotation
from tipguard.control.load_model import LoadModel
from tipguard.control.testing import make_observation
from tipguard.errors import ConfigError, ValidationError
from tipguard.models import load_arm
from tipguard.observation import Command
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig
from tipguard.supervision.load_feedback import LoadFeedback, LoadFeedbackConfig
from tipguard.supervision.supervisor import Supervisor

SIDE_REACH = (-1.57, 0.5, -0.6, 0.4)  # slewed to the right, telescope half out
UNSPRUNG = 60.0 * 9.8066  # m_w g of the reference machine (Machine.g) [N]


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def _feedback(models, payload: float, **cfg) -> LoadFeedback:
    machine, arm = models
    arm.set_payload(payload)
    return LoadFeedback(machine, arm, LoadModel(machine), LoadFeedbackConfig(**cfg))


def _update(fb: LoadFeedback, obs):
    return fb.update(obs, angles_from_rotation(obs.rotation).tolist())


# --------------------------------------------------------------------------- L1 vs MuJoCo
def test_strut_loads_match_the_contact_forces_at_rest_and_driving(models):
    """N_meas (L1, from the strut forces) against the normal contact forces."""
    fb = _feedback(models, 300.0)
    with Plant(PlantConfig(payload_mass=300.0, arm_q0=SIDE_REACH)) as plant:
        obs = plant.reset()
        rest = fb.measured_loads(obs) - plant.ground_truth().wheel_loads
        assert np.max(np.abs(rest)) < 5.0, rest
        errors = []
        for k in range(400):  # accelerate, ramp into a turn, brake (ramped commands)
            v = min(1.0, 0.01 * k) if k < 250 else max(0.0, 1.0 - 0.01 * (k - 250))
            yaw = 0.3 * min(1.0, max(0.0, (k - 100) / 100.0)) if k < 250 else 0.0
            obs = plant.step(Command([v, 0.0, yaw], [0.0, 0.0, 0.0, 0.0]))
            errors.append(fb.measured_loads(obs) - plant.ground_truth().wheel_loads)
    errors = np.abs(np.array(errors))
    # the contact forces carry the tyres' short hops (single samples) that the struts
    # smooth out: the bulk agrees to tens of N
    assert np.all(np.percentile(errors, 90, axis=0) < 30.0), np.percentile(errors, 90, 0)
    assert np.mean(errors > 200.0) < 0.03


def test_residual_of_the_nominal_machine_is_small(models):
    """No mismatch: the filtered residual d stays near zero (the model is right)."""
    fb = _feedback(models, 300.0)
    with Plant(PlantConfig(payload_mass=300.0, arm_q0=SIDE_REACH)) as plant:
        obs = plant.reset()
        d = []
        for k in range(200):
            obs = plant.step(Command([min(0.8, 0.01 * k), 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]))
            d.append(_update(fb, obs).filtered)
    assert np.max(np.abs(np.array(d))) < 200.0


# --------------------------------------------------------------------------- what it corrects
def _settled(plant: Plant, n: int = 150):
    obs = None
    for _ in range(n):
        obs = plant.step(Command.stop(4))
    return obs


def test_correction_recovers_an_unmodelled_tool_pull(models):
    """A 2 kN pull on the tool is not in the model; model + c matches the truth."""
    fb = _feedback(models, 200.0)
    with Plant(PlantConfig(payload_mass=200.0, arm_q0=SIDE_REACH)) as plant:
        plant.reset()
        plant.set_tool_force([0.0, -300.0, -2000.0])
        obs = _settled(plant)
        for _ in range(100):
            obs = plant.step(Command.stop(4))
            res = _update(fb, obs)
        truth = plant.ground_truth().wheel_loads
    model_error = np.abs(res.model - truth)
    corrected_error = np.abs(res.model + res.correction - truth)
    assert model_error.max() > 500.0, model_error  # the pull matters
    assert corrected_error.max() < 60.0, corrected_error


def test_correction_recovers_a_wrong_payload_declaration(models):
    """Declared 0 kg, actually 400 kg: the corrected prediction follows the truth."""
    fb = _feedback(models, 0.0)  # the supervisor's belief
    with Plant(PlantConfig(payload_mass=400.0, arm_q0=SIDE_REACH)) as plant:
        obs = plant.reset()
        for _ in range(100):
            obs = plant.step(Command.stop(4))
            res = _update(fb, obs)
        truth = plant.ground_truth().wheel_loads
    assert np.abs(res.model - truth).max() > 1000.0
    assert np.abs(res.model + res.correction - truth).max() < 60.0


# --------------------------------------------------------------------------- filter, L3, L4
class _ConstantModel(LoadFeedback):
    """The model part replaced by a given value (the filter and L3/L4 alone); the posture
    trend of L5 is that value too (an arm at rest)."""

    model_value = np.zeros(4)

    def model_loads(self, obs, orientation):
        return self.model_value.copy()

    def posture_loads(self, obs, orientation):
        return self.model_value.copy()


def _strut_obs(t: float, loads) -> object:
    """An observation whose strut forces give N_meas = ``loads`` on level ground."""
    obs = make_observation(t)
    return dataclasses.replace(obs, strut_force=np.asarray(loads, dtype=float) - UNSPRUNG)


def _constant_feedback(models, **cfg) -> _ConstantModel:
    machine, arm = models
    return _ConstantModel(machine, arm, None, LoadFeedbackConfig(**cfg), 0.01)


def test_filter_is_the_exact_first_order_discretisation(models):
    fb = _constant_feedback(models, time_constant=0.2)
    fb.model_value = np.full(4, 5000.0)
    _update(fb, _strut_obs(0.0, np.full(4, 5000.0)))  # initialises d = 0
    step = np.array([-800.0, 300.0, 0.0, -50.0])
    alpha = 1.0 - math.exp(-0.01 / 0.2)
    for k in range(1, 41):
        res = _update(fb, _strut_obs(0.01 * k, 5000.0 + step))
        np.testing.assert_allclose(res.filtered, step * (1.0 - (1.0 - alpha) ** k),
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(res.correction, res.filtered, atol=1e-9)  # γ = 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(-5000.0, 5000.0), min_size=4, max_size=4),
                min_size=1, max_size=30),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.sampled_from([0.0, 0.3, 1.0]))
def test_correction_invariants(models, residuals, gain, lead, hold):
    """c ≤ γ max(d, 0) + 0 (a rise is never credited beyond γ, nor in advance),
    c = d where d ≤ 0 without lead (however large: no bound hides a measured loss), and
    the lead and the oscillation allowance (L5, never negative) only lower c."""
    fb = _constant_feedback(models, positive_gain=gain, lead_time=lead,
                            oscillation_hold=hold)
    plain = _constant_feedback(models, positive_gain=gain)
    for k, r in enumerate(residuals):
        res = _update(fb, _strut_obs(0.01 * k, r))
        ref = _update(plain, _strut_obs(0.01 * k, r))
        d = res.filtered
        assert np.all(res.correction <= gain * np.maximum(d, 0.0) + 1e-9)
        assert np.all(res.correction <= ref.correction + 1e-9)
        assert np.all(res.allowance >= 0.0) and (hold > 0.0 or not res.allowance.any())
        low = d <= 0.0
        np.testing.assert_allclose(ref.correction[low], d[low], atol=1e-9)


def _swing(models, amplitude: float, seconds: float, noise: float = 0.0, **cfg):
    """Feed N_meas = 5 kN + a 3 Hz swing of ``amplitude`` on FR (the chassis' roll mode,
    measured ≈ 3 Hz) and white noise on all four, the model matching the mean; returns
    the feedback and the allowance per sample (n, 4)."""
    fb = _constant_feedback(models, **cfg)
    fb.model_value = np.full(4, 5000.0)
    rng = np.random.default_rng(3)
    rows = []
    for k in range(round(seconds / 0.01)):
        t = 0.01 * k
        loads = np.full(4, 5000.0) + noise * rng.standard_normal(4)
        loads[1] += amplitude * math.sin(2.0 * math.pi * 3.0 * t)
        rows.append(_update(fb, _strut_obs(t, loads)).allowance)
    return fb, np.array(rows)


def test_oscillation_allowance_holds_the_swing_amplitude(models):
    """(L5): a 1.2 kN swing at 3 Hz becomes a margin of 0.45-0.85 of its amplitude on that
    wheel only (the fast filter and the mean's own swing take the rest; measured 563-811
    N with T_H = 1 s); it decays with T_H once the swing stops; noise alone (100 N RMS, the
    campaign's strut noise) stays inside the deadband; T_H = 0 turns it off."""
    fb, allowance = _swing(models, 1200.0, 2.0, oscillation_hold=1.0)
    held = allowance[100:, 1]  # after the first second
    assert 0.45 * 1200.0 < held.min() and held.max() < 0.85 * 1200.0
    np.testing.assert_array_equal(allowance[:, [0, 2, 3]], 0.0)
    peak = fb._envelope[1]
    for k in range(300):  # the swing stops: E decays as exp(-t / T_H)
        res = _update(fb, _strut_obs(2.0 + 0.01 * k, np.full(4, 5000.0)))
    assert res.allowance[1] == 0.0 and fb._envelope[1] < peak * math.exp(-2.5)
    _, quiet = _swing(models, 0.0, 5.0, noise=100.0, oscillation_hold=1.0)
    assert quiet.max() < 50.0, quiet.max()
    _, off = _swing(models, 1200.0, 2.0)
    np.testing.assert_array_equal(off, 0.0)


def test_a_load_the_arm_moves_is_no_oscillation(models):
    """(L5) A wheel's load falling at 500 N/s because the arm swings (the posture trend
    falls with it) opens no allowance; the same fall the posture does not explain opens
    τ × 500 N/s, the first-order filter's lag (τ ṁ = ñ − m), less the deadband."""

    class Swinging(_ConstantModel):
        explained = True

        def posture_loads(self, obs, orientation):
            trend = self.model_value.copy()
            if self.explained:
                trend[2] -= 500.0 * float(obs.time)
            return trend

    allowances = {}
    for explained in (True, False):
        machine, arm = models
        fb = Swinging(machine, arm, None, LoadFeedbackConfig(
            oscillation_hold=1.0, oscillation_deadband=10.0), 0.01)
        fb.explained = explained
        fb.model_value = np.full(4, 2000.0)
        for k in range(150):
            t = 0.01 * k
            res = _update(fb, _strut_obs(t, np.array([2000.0, 2000.0, 2000.0 - 500.0 * t,
                                                      2000.0])))
        allowances[explained] = res.allowance
    np.testing.assert_allclose(allowances[True], 0.0, atol=1e-6)
    lag = 500.0 * fb.config.time_constant - 10.0
    assert allowances[False][2] == pytest.approx(lag, rel=0.05)
    np.testing.assert_allclose(allowances[False][[0, 1, 3]], 0.0)


def test_without_strut_sensors_the_feedback_is_inactive(models):
    fb = _feedback(models, 0.0)
    assert fb.update(make_observation(0.0), [0.0, 0.0, 0.0]) is None
    np.testing.assert_array_equal(fb.correction, 0.0)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("field,value", [("time_constant", 0.0), ("positive_gain", 1.5),
                                         ("lead_time", 5.0),
                                         ("time_constant", math.nan), ("positive_gain", True),
                                         ("oscillation_hold", 6.0),
                                         ("oscillation_deadband", -1.0),
                                         ("measurement_tau", 0.0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValidationError) as err:
        LoadFeedbackConfig(**{field: value})
    assert field in str(err.value)


def test_bad_preset_value_names_the_key(tmp_path):
    from tipguard.control.presets import find_preset, load_preset

    text = find_preset("tof_mpc").read_text().replace("load_feedback_gain = 1.0",
                                                       "load_feedback_gain = 2.0")
    path = tmp_path / "tof_mpc.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_preset(path)
    assert "load_feedback_gain" in str(err.value)


# --------------------------------------------------------------------------- supervisor
def _sup_pair(models):
    machine, arm = models
    on = Supervisor(machine, arm, "tof_gradient", load_feedback=True)
    off = Supervisor(machine, arm, "tof_gradient", load_feedback=False)
    return on, off


def test_supervisor_without_struts_decides_exactly_as_without_feedback(models):
    on, off = _sup_pair(models)
    nominal = Command([0.3, 0.0, 0.0], [0.1, 0.0, 0.0, 0.05])
    for k in range(5):
        obs = make_observation(0.01 * k, arm_q=SIDE_REACH, payload_mass=300.0)
        a, b = on.step(obs, nominal), off.step(obs, nominal)
        np.testing.assert_array_equal(a.command.twist, b.command.twist)
        np.testing.assert_array_equal(a.command.arm_qd, b.command.arm_qd)
        np.testing.assert_array_equal(a.predicted_loads, b.predicted_loads)


def test_supervisor_reports_and_constrains_the_corrected_loads(models):
    """A wheel measured 2 kN lighter than modelled: the decision's loads include c and
    the margins the controller is handed are shifted by it."""
    on, off = _sup_pair(models)
    nominal = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    obs = make_observation(0.0, arm_q=SIDE_REACH, payload_mass=300.0)
    base = off.step(obs, nominal).predicted_loads
    strut = base - UNSPRUNG + np.array([0.0, 0.0, 0.0, -2000.0])
    d = on.step(dataclasses.replace(obs, strut_force=strut), nominal)
    np.testing.assert_allclose(d.predicted_loads - base, [0.0, 0.0, 0.0, -2000.0], atol=1.0)
    np.testing.assert_allclose(d.info["load_correction"], [0.0, 0.0, 0.0, -2000.0], atol=1.0)
    np.testing.assert_allclose(on.last_margins.tof_min - on.tof_min, [0, 0, 0, 2000.0],
                               atol=1.0)


@pytest.mark.parametrize("strut,reason", [
    (np.array([1e3, math.nan, 1e3, 1e3]), "not finite"),
    (np.array([1e3, 1e3, 1e3, 5e7]), "strut_force"),
    (np.array([1e3, 1e3, 1e3]), "wrong shapes"),
])
def test_bad_strut_forces_latch_the_controlled_stop(models, strut, reason):
    on, _ = _sup_pair(models)
    obs = make_observation(0.0, arm_q=SIDE_REACH)
    d = on.step(dataclasses.replace(obs, strut_force=strut), Command([0.5, 0, 0], [0, 0, 0, 0]))
    assert d.level == "fault"
    assert reason in d.fault
    assert on.faulted


def test_struts_dropping_out_restore_the_model_margins(models):
    on, _ = _sup_pair(models)
    nominal = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    obs = make_observation(0.0, arm_q=SIDE_REACH, payload_mass=300.0)
    base = on.step(obs, nominal).predicted_loads
    on.reset()
    strut = base - UNSPRUNG - 1000.0
    on.step(dataclasses.replace(obs, strut_force=strut), nominal)
    assert np.all(on.last_margins.tof_min > on.tof_min + 900.0)
    d = on.step(dataclasses.replace(obs, time=0.01), nominal)  # no struts any more
    np.testing.assert_array_equal(on.last_margins.tof_min, on.tof_min)
    assert "load_correction" not in d.info


def test_the_margins_reach_the_controller_as_data_never_written_into_it(models):
    """A stream with a measured load deficit (the margins handed to the controller move
    every cycle): the controller's own margins and config are the same objects with the
    same values after the run, and the same stream after a reset, and through a second
    supervisor built fresh, gives the same commands bit for bit (no state carried in
    the controller from one run to the next)."""
    machine, arm = models
    nominal = Command([0.3, 0.0, 0.1], [0.1, 0.0, 0.0, 0.05])
    base = Supervisor(machine, arm, "tof_gradient", load_feedback=False)
    stream = []
    for k in range(12):
        obs = make_observation(0.01 * k, arm_q=SIDE_REACH, payload_mass=300.0)
        loads = base.step(obs, nominal).predicted_loads
        deficit = np.array([0.0, 150.0 * k, 0.0, 2500.0 - 100.0 * k])
        stream.append(dataclasses.replace(obs, strut_force=loads - UNSPRUNG - deficit))

    def run(sup):
        out = []
        for obs in stream:
            d = sup.step(obs, nominal)
            assert d.fault is None, d.fault
            out.append(np.concatenate([d.command.twist, d.command.arm_qd]))
        return np.array(out)

    sup = Supervisor(machine, arm, "tof_gradient", load_feedback=True)
    ctrl = sup.controller
    config, tof_min, tof_opt = ctrl.config, ctrl.tof_min.copy(), ctrl.tof_opt.copy()
    first = run(sup)
    assert np.abs(sup.last_margins.tof_min - sup.tof_min).max() > 500.0  # they moved
    assert ctrl.config is config and ctrl.config == type(config)(**config.preset_values())
    np.testing.assert_array_equal(ctrl.tof_min, tof_min)
    np.testing.assert_array_equal(ctrl.tof_opt, tof_opt)
    sup.reset()
    np.testing.assert_array_equal(run(sup), first)
    fresh = Supervisor(machine, arm, "tof_gradient", load_feedback=True)
    np.testing.assert_array_equal(run(fresh), first)
