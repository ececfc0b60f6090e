"""The stop the start must afford (eq. M4): a machine at rest is not set moving while the
slowest stop it will make, a_s = max(a_h, a_min), would take a wheel below the start
floor.

Invariants of the inhibit's rows on random load sensitivities (hypothesis), the stop
deceleration the controller assumes, and a closed loop in the MuJoCo plant: a
downhill-brake machine resting light on a rear wheel, where the operator's stop lifts it.
"""

from __future__ import annotations

import functools
import math
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import ControllerContext, Cycle, angles_from_rotation
from tipguard.control.load_model import LoadModel
from tipguard.control.mpc import TofMpc, TofMpcConfig
from tipguard.control.mpc.rows import start_inhibit
from tipguard.control.presets import repeatable_text
from tipguard.control.testing import make_observation
from tipguard.experiments.campaign import build_variant_loop, intensify
from tipguard.experiments.campaign_config import DEFAULT_SEVERITY
from tipguard.experiments.perturbation import Perturbation
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command
from tipguard.physics.orientation import rotation_ground_from_chassis

SETTINGS = settings(max_examples=60, deadline=None)
#: ∂TOF/∂ξ̇ of a machine [N s²/m, N s²/m, N s²/rad]
SENSITIVITY = st.floats(-3000.0, 3000.0, allow_nan=False)
LOAD = st.floats(0.0, 5000.0, allow_nan=False)
DECEL = st.floats(0.0, 1.0, allow_nan=False)
SIGN = st.sampled_from([-1.0, 0.0, 1.0])


def _inhibit(h: np.ndarray, loads: np.ndarray, sign: np.ndarray, decel: np.ndarray,
             floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``start_inhibit`` from rest, without a reference acceleration or hysteresis."""
    direct = np.zeros((1, 4, 7))
    direct[0, :, :3] = h
    model = types.SimpleNamespace(direct=direct)
    margins = types.SimpleNamespace(start_load_offset=np.zeros(4))
    check = start_inhibit(model, loads, np.zeros(7), np.zeros(3), sign, decel, floor,
                          margins, np.zeros(4, dtype=bool), 1000.0)
    return check.held, check.short


@SETTINGS
@given(h=st.lists(SENSITIVITY, min_size=12, max_size=12),
       loads=st.lists(LOAD, min_size=4, max_size=4),
       sign=st.lists(SIGN, min_size=3, max_size=3),
       a_h=st.lists(DECEL, min_size=3, max_size=3),
       extra=st.lists(DECEL, min_size=3, max_size=3),
       floor=st.floats(0.0, 2000.0))
def test_a_wheel_is_short_exactly_when_the_stop_takes_it_below_the_floor(
        h, loads, sign, a_h, extra, floor) -> None:
    """A wheel is short iff its load after the stop's one-sided transfer (only the
    components whose stop unloads it) is below the floor, summed wheel by wheel; a
    faster stop (a' ≥ a per component) never releases a start a slower one holds."""
    h_m = np.reshape(h, (4, 3))
    loads_v, sign_v = np.asarray(loads), np.asarray(sign)
    slow, fast = np.asarray(a_h), np.asarray(a_h) + np.asarray(extra)
    floors = np.full(4, floor)
    held, short = _inhibit(h_m, loads_v, sign_v, slow, floors)
    for i in range(4):
        after = loads_v[i]
        for c in range(3):
            after += min(0.0, -h_m[i, c] * sign_v[c] * slow[c])
        assert bool(short[i]) == (after < floor)
    assert held.tolist() == [bool(short.any()) and s != 0.0 for s in sign_v]
    held_fast, short_fast = _inhibit(h_m, loads_v, sign_v, fast, floors)
    assert np.all(short_fast >= short) and np.all(held_fast >= held)


@settings(max_examples=10, deadline=None)
@given(a_h=st.lists(st.floats(0.0, 0.5), min_size=3, max_size=3),
       a_min=st.lists(st.floats(0.05, 0.5), min_size=3, max_size=3))
def test_the_inhibit_assumes_no_stop_gentler_than_the_honoured_floor(a_h, a_min) -> None:
    """a_s = max(a_h, a_min) wherever the stop priority is on (a_h > 0): the supervisor
    honours every stop of the operator at no less than a_min = ``stop_decel_min``."""
    if not any(a_h):
        a_h = [0.25, 0.0, 0.0]
    cfg = TofMpcConfig(tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4, hold_decel=tuple(a_h),
                       stop_decel_min=tuple(a_min), start_floor_fraction=0.3)
    machine, arm = _shipped_models()
    mpc = TofMpc(cfg, ControllerContext(machine, arm, 0.01, LoadModel(machine)))
    expected = np.where(np.asarray(a_h) > 0.0, np.maximum(a_h, a_min), 0.0)
    np.testing.assert_allclose(mpc.start_decel, expected)
    assert np.all(mpc.start_decel[np.asarray(a_h) > 0.0] >= np.asarray(a_min)[
        np.asarray(a_h) > 0.0])


@functools.cache
def _shipped_models() -> tuple[object, object]:
    return machine_from_model(), load_arm()

#: 8° nose down plus 7.8° falling to the machine's right, the machine 3 % heavier with
#: its centre of mass 3.5 % higher, attitude biases of 0.8°, noise 0.5° and 100 N on the
#: struts; the campaign's severity on the payload (980 kg declared raised in front)
LIGHT_REAR = Perturbation(
    payload_mass_error=0.17, payload_com_error=(0.067, 0.017, -0.015),
    chassis_mass_scale=1.034, com_height_scale=1.035, roll_bias=math.radians(-0.79),
    pitch_bias=math.radians(-0.81), attitude_noise=math.radians(0.5), delay_periods=1,
    slope=math.radians(7.8), slope_direction=math.radians(268.0), friction=0.7, seed=1,
    strut_noise=100.0)


def _run(controller: str, tmp_path) -> object:
    scenario = intensify(load_scenario("downhill_brake"), DEFAULT_SEVERITY)
    preset: str = controller
    if controller == "tof_mpc":
        path = tmp_path / "tof_mpc.toml"
        path.write_text(repeatable_text("tof_mpc"))
        preset = str(path)
    plant, sup = build_variant_loop(scenario, LIGHT_REAR, preset)
    return run_scenario(scenario, preset, progress=False, plant_factory=lambda _s: plant,
                        supervisor=sup)


@pytest.mark.slow
def test_a_machine_that_cannot_afford_its_stop_is_not_set_moving(tmp_path) -> None:
    """The rear-left wheel rests at ≈ 580 N; the honoured stop at 0.5 m/s² takes ≈ 505 N
    off it in the model (in the plant the load fell to 0 N within 0.1 s). Assuming the
    stop priority's 0.25 m/s² alone, the inhibit's margin (≈ 250 N) lay within the noise
    of the predicted load: the machine set off and the operator's stop lifted that wheel.
    The operator alone lifts it (and tips); tof_mpc keeps the machine at rest with every
    wheel loaded, and at rest when the stop comes."""
    bare = _run("passthrough", tmp_path)
    assert bare.summary["lifted"], bare.summary
    assert float(np.min(bare.log["loads"])) < 1.0
    sup = _run("tof_mpc", tmp_path)
    loads = np.asarray(sup.log["loads"])
    assert not sup.summary["lifted"] and not sup.summary["tipped"], sup.summary
    assert loads.min() > 300.0, loads.min(axis=0)
    travel = np.linalg.norm(np.diff(np.asarray(sup.log["chassis_position"])[:, :2], axis=0),
                            axis=1).sum()
    assert travel < 0.05, travel  # it never set off: nothing to stop


@SETTINGS
@given(passes=st.lists(st.booleans(), min_size=1, max_size=40), n=st.integers(1, 12))
def test_a_short_wheel_is_released_only_after_a_run_of_passing_cycles(passes, n) -> None:
    """One wheel starts short; a cycle passes when its load is 300 N above the floor
    (beyond the hysteresis), fails when 100 N below. The wheel is released exactly at the
    end of the first run of n consecutive passes; a failing cycle makes it short again at
    once, and while it is short every component the nominal starts is held."""
    model = types.SimpleNamespace(direct=np.zeros((1, 4, 7)))
    margins = types.SimpleNamespace(start_load_offset=np.zeros(4))
    short, clear = np.array([True, False, False, False]), np.zeros(4, dtype=int)
    expected, run = True, 0
    for ok in passes:
        loads = np.array([1300.0 if ok else 900.0, 5000.0, 5000.0, 5000.0])
        check = start_inhibit(model, loads, np.zeros(7), np.zeros(3), np.ones(3),
                              np.zeros(3), np.full(4, 1000.0), margins, short, 1000.0, clear,
                              n)
        if expected:
            run = run + 1 if ok else 0
            expected = run < n
        else:
            run, expected = 0, not ok
        assert bool(check.short[0]) == expected and check.held.all() == expected
        assert not check.short[1:].any() and not check.capped.any()
        short, clear = check.short, check.clear


#: nose down a 12° slope, arm forward and out with 600 kg: the rear wheels ≈ 965 N at
#: rest, a stop unloads them by ≈ 476 N per m/s²
DOWNHILL_Q = np.array([0.0, 0.26, -0.44, 0.6])
DOWNHILL_PITCH = 0.21


def _downhill_mpc(**overrides) -> TofMpc:
    machine, arm = _shipped_models()
    arm.set_payload(600.0)
    cfg = TofMpcConfig(**{"tof_min": (1500.0,) * 4, "tof_opt": (3000.0,) * 4,
                          "time_limit_ms": 1e3, "cold_time_limit_ms": 1e3,
                          "hold_decel": (0.25, 0.15, 0.2), "stop_time": 2.0, **overrides})
    return TofMpc(cfg, ControllerContext(machine, arm, 0.01, LoadModel(machine)))


def _downhill_cycle(previous: Command, pitch: float, v_nominal: float = 0.8) -> Cycle:
    obs = make_observation(0.0, rotation=rotation_ground_from_chassis(0.0, pitch, 0.0),
                           twist=tuple(previous.twist), arm_q=DOWNHILL_Q, payload_mass=600.0)
    return Cycle(obs, Command([v_nominal, 0.0, 0.0], [0.0] * 4), previous,
                 angles_from_rotation(obs.rotation))


def _drive(pitch_at, steps: int) -> np.ndarray:
    """v_x commanded cycle by cycle from rest towards a nominal 0.8 m/s downhill, the
    measured pitch ``pitch_at(k)`` [rad] (attitude noise), f_c = 0.5 (floor 750 N)."""
    mpc = _downhill_mpc(start_floor_fraction=0.5)
    previous = Command([0.0, 0.0, 0.0], [0.0] * 4)
    out = []
    for k in range(steps):
        result = mpc.compute(_downhill_cycle(previous, pitch_at(k)))
        assert result.fault is None, result.fault
        previous = result.command
        out.append(float(previous.twist[0]))
    return np.array(out)


def test_one_optimistic_cycle_does_not_set_off_a_machine_that_cannot_afford_its_stop():
    """The rear wheels' stop leaves ≈ 727 N < 750 N: held. One cycle whose measured pitch
    reads 2° instead of 12° (the rear ≈ 1.9 kN in the model) passes the check; it releases
    nothing (the release needs 0.1 s of passing cycles), where a single passing cycle
    used to set the machine off for good (a moving machine was not checked again). A
    longer optimistic spell (0.2 s) does release it, and once the pitch reads 12° again
    the continue check lets it gain no more speed."""
    steep = _drive(lambda k: DOWNHILL_PITCH, 40)
    np.testing.assert_allclose(steep, 0.0, atol=1e-9)
    blip = _drive(lambda k: 0.035 if k == 10 else DOWNHILL_PITCH, 40)
    np.testing.assert_allclose(blip, 0.0, atol=1e-9)
    spell = _drive(lambda k: 0.035 if 10 <= k < 30 else DOWNHILL_PITCH, 60)
    assert spell[:19].max() < 1e-9 and spell[29] > 0.05, spell  # released after 0.1 s
    assert spell[30:].max() <= spell[30] + 1e-9 and spell[30] <= spell[29] + 0.011
