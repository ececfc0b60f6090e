"""Faults injected in the closed loop: each gets the behaviour docs/CAMPAIGN.md states.

Closed-loop cases use ``tof_gradient`` (no solver time-outs, so the runs are
deterministic) unless the fault is the QP's; ``turn_at_speed`` accelerates to 1.5 m/s
over 0.3-2.0 s (≈ 1.05 m/s when the faults start at 1.5 s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tipguard.control.testing import make_observation
from tipguard.experiments.campaign import build_variant_loop
from tipguard.experiments.perturbation import (
    Fault,
    Perturbation,
    PerturbedPlant,
    inject_solver_failure,
)
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_machine
from tipguard.observation import Command

DT = 0.01
T_FAULT = 1.5
K_FAULT = round(T_FAULT / DT)


def _run(faults: tuple[Fault, ...], duration: float = 3.5, controller: str = "tof_gradient",
         scenario: str = "turn_at_speed", solver_fail: tuple[int, int | None] | None = None):
    sc = load_scenario(scenario)
    plant, sup = build_variant_loop(sc, Perturbation(), controller, faults=faults)
    counter = None
    if solver_fail is not None:
        counter = inject_solver_failure(sup, *solver_fail)
    result = run_scenario(sc, controller, progress=False, duration=duration,
                          plant_factory=lambda _s: plant, supervisor=sup)
    return result, counter


def _assert_latched_stop_from(result, k: int, reason: str) -> None:
    log = result.log
    levels = log["level"]
    assert not np.any(levels[:k] == "fault"), "fault before the injection"
    assert np.all(levels[k:] == "fault"), "the stop is not latched"
    assert reason in result.summary["first_fault"]
    assert result.summary["first_fault"].startswith(f"t = {k * DT:.2f} s")
    # controlled stop: arm held, twist ramps down monotonically, never the nominal
    np.testing.assert_array_equal(log["command_arm_qd"][k:], 0.0)
    speed = np.abs(log["command_twist"][k - 1:, 0])
    assert np.all(np.diff(speed) <= 1e-12)
    assert speed[-1] < speed[0] or speed[0] == 0.0


# --------------------------------------------------------------------------- non-finite
@pytest.mark.parametrize("field,index", [("accel_body", 0), ("rotation", 4),
                                         ("arm_q", 2), ("payload_mass", 0)])
def test_nan_observation_latches_the_controlled_stop(field: str, index: int) -> None:
    result, _ = _run((Fault("nan", t_start=T_FAULT, field=field, index=index),), 2.0)
    _assert_latched_stop_from(result, K_FAULT, "not finite")


def test_inf_observation_latches_and_stops_the_machine() -> None:
    """inf in ω_x from 1.5 s for 0.1 s only: latched anyway. While the observation is not
    finite the stop decelerates at the fixed stop_decel (0.5 m/s² on v_x); once it is
    finite again at λ a_max with the largest λ in [0.1, 1] that keeps the predicted loads
    above TOF_min (here the floor, 0.1 m/s²: the loaded arm is out to the side, measured)
    — the stop is slow, never the nominal, and no wheel lifts."""
    result, _ = _run((Fault("inf", t_start=T_FAULT, duration=0.1,
                            field="angular_velocity"),), 2.5)
    _assert_latched_stop_from(result, K_FAULT, "not finite")
    v = result.log["command_twist"][:, 0]
    np.testing.assert_allclose(-np.diff(v[K_FAULT - 1:K_FAULT + 10]), 0.5 * DT, atol=1e-12)
    decel = -np.diff(v[K_FAULT + 11:]) / DT
    assert np.all(decel >= 0.1 - 1e-9) and np.all(decel <= 1.0 + 1e-9)
    assert not result.summary["lifted"]


# --------------------------------------------------------------------------- stale / stuck
def test_stale_observation_latches_on_the_first_repeat() -> None:
    result, _ = _run((Fault("stale", t_start=T_FAULT, duration=0.02),), 2.0)
    _assert_latched_stop_from(result, K_FAULT, "does not advance")


def test_stuck_sensor_with_advancing_time_latches_the_stop() -> None:
    """Values frozen, time advancing, the machine moving (≈ 1.05 m/s): after
    ``TrackingLimits.stuck_samples`` identical samples the stuck-observation check of
    ``tipguard.supervision.tracking`` latches the controlled stop."""
    from tipguard.supervision.tracking import TrackingLimits

    n = TrackingLimits().stuck_samples
    result, _ = _run((Fault("stuck", t_start=T_FAULT),), 2.5)
    levels = result.log["level"]
    first = int(np.flatnonzero(levels == "fault")[0])
    assert K_FAULT < first <= K_FAULT + n + 1
    _assert_latched_stop_from(result, first, "stuck observation")
    travelled = np.linalg.norm(result.log["chassis_position"][-1]
                               - result.log["chassis_position"][first])
    assert travelled < 1.5  # [m]: braking from ≈ 1 m/s at the stop's deceleration


def test_stuck_sensor_of_a_machine_at_rest_is_not_a_fault() -> None:
    """A machine standing still may repeat its (noise-free) values: not a fault."""
    from tipguard.supervision.tracking import TrackingMonitor

    mon = TrackingMonitor()
    obs = make_observation(0.0)
    for k in range(10):
        assert mon.update(dataclasses.replace(obs, time=0.01 * k), Command.stop(4)) is None


# --------------------------------------------------------------------------- spikes
def test_time_spike_is_caught_one_sample_later() -> None:
    """A one-sample jump of the time stamp by +1 s: the next (correct) sample is older
    than the last one -> "does not advance" -> latched stop from the step after."""
    result, _ = _run((Fault("spike", t_start=T_FAULT, field="time", value=1.0),), 2.0)
    _assert_latched_stop_from(result, K_FAULT + 1, "does not advance")


def test_angular_velocity_spike_is_rejected_as_implausible() -> None:
    """ω_x + 1000 rad/s for one sample: outside ``PlausibilityLimits`` (|ω| ≤ 5 rad/s) ->
    "implausible observation", latched stop from that sample. (Without the plausibility
    check it would pass unnoticed, with predicted loads of −4e8 N.)"""
    result, _ = _run((Fault("spike", t_start=T_FAULT, field="angular_velocity",
                            value=1000.0),), 2.0)
    _assert_latched_stop_from(result, K_FAULT, "implausible observation")


@pytest.fixture(scope="module")
def rest_observation():
    from tipguard.experiments.runner import make_plant

    sc = load_scenario("diagonal_reach_turn")
    plant = make_plant(sc)
    obs0 = plant.reset()
    obs1 = plant.step(Command.stop(4))
    plant.close()
    return obs0, obs1


@pytest.mark.parametrize("controller", ["tof_mpc", "tof_gradient"])
def test_payload_spike_is_rejected_as_implausible(rest_observation, controller: str) -> None:
    """Declared payload + 1e6 kg for one sample (beyond ``PlausibilityLimits``' 20 t):
    "implausible observation: payload_mass", controlled stop (arm held)."""
    import dataclasses

    from tipguard.supervision.supervisor import Supervisor

    obs0, obs1 = rest_observation
    sup = Supervisor.from_preset(controller, *load_machine())
    nominal = Command([1.0, 0.0, 0.0], [0.0, 0.0, 0.1, 0.1])
    assert sup.step(obs0, nominal).level != "fault"
    d = sup.step(dataclasses.replace(obs1, payload_mass=obs1.payload_mass + 1e6), nominal)
    assert d.level == "fault" and "implausible observation: payload_mass" in d.fault
    np.testing.assert_array_equal(d.command.arm_qd, 0.0)
    assert np.all(np.isfinite(d.command.twist))


# --------------------------------------------------------------------------- solver
def _slow_solver_preset(tmp_path, **overrides):
    """tof_mpc with a 1 s solver time-out (a loaded test machine cannot time out first)."""
    from tipguard.experiments.engine import write_preset_with_overrides

    return write_preset_with_overrides(
        "tof_mpc", {"time_limit_ms": 1000.0, "cold_time_limit_ms": 1000.0, **overrides},
        tmp_path)


def test_single_qp_failure_is_bridged_by_the_last_plan(tmp_path) -> None:
    """One injected QP failure at the 4th solve: the last plan, shifted and re-checked on
    the current state, stands in for that cycle (level "limit", no fault); the loop goes
    on solving."""
    result, counter = _run((), 0.6, controller=str(_slow_solver_preset(tmp_path)),
                           scenario="turn_at_speed", solver_fail=(3, 1))
    assert counter["failed"] == 1 and counter["calls"] == 60
    levels = result.log["level"]
    assert levels[3] == "limit"
    assert not np.any(levels == "fault") and not result.summary["first_fault"]
    assert np.all(np.isfinite(result.log["command_twist"]))


def test_persistent_qp_failure_latches_the_stop_after_the_fallback_cycles(tmp_path) -> None:
    """Failures from the 4th solve on: 3 cycles on the last plan (``fallback_cycles``),
    then the controlled stop latches with the QP's reason."""
    result, counter = _run((), 0.6, controller=str(_slow_solver_preset(tmp_path)),
                           scenario="turn_at_speed", solver_fail=(3, None))
    assert np.all(result.log["level"][3:6] == "limit")
    _assert_latched_stop_from(result, 6, "QP not solved: injected failure")
    assert counter["failed"] == 4  # no solve is attempted while the stop is latched


def test_without_fallback_a_single_qp_failure_latches_the_stop(tmp_path) -> None:
    """``fallback_cycles = 0``: the strict reading, the first failed solve latches."""
    preset = _slow_solver_preset(tmp_path, fallback_cycles=0)
    result, counter = _run((), 0.6, controller=str(preset), scenario="turn_at_speed",
                           solver_fail=(3, 1))
    assert counter["failed"] == 1
    _assert_latched_stop_from(result, 3, "QP not solved: injected failure")


def test_controller_failure_latches_the_stop_for_gradient_controllers() -> None:
    result, counter = _run((), 2.0, solver_fail=(K_FAULT, 1))
    assert counter["failed"] == 1
    _assert_latched_stop_from(result, K_FAULT, "controller error: RuntimeError")


# --------------------------------------------------------------------------- wheel
def _wheel_run(fault: Fault | None) -> dict[str, float]:
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig
    from tipguard.supervision.supervisor import Supervisor

    inner = Plant(PlantConfig(payload_mass=300.0, arm_q0=(0.8, 0.6, -1.2, 0.2)))
    # the drives' limit given: a stop that follows a motion beyond it draws the load in
    sup = Supervisor.from_preset("tof_gradient", *load_machine(),
                                 drive_limit=inner.twist_limit)
    plant = PerturbedPlant(inner, Perturbation(), faults=() if fault is None else (fault,))
    obs = plant.reset()
    faults, err, vx, min_load = 0, 0.0, [], math.inf
    reason, first_t, stop_arm = "", math.nan, 0.0
    for k in range(300):
        d = sup.step(obs, Command([1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]))
        if d.level == "fault" and not faults:
            reason, first_t = d.fault, float(obs.time)
        faults += d.level == "fault"
        if d.level == "fault":
            stop_arm = max(stop_arm, float(np.max(np.abs(d.command.arm_qd))))
        obs = plant.step(d.command)
        gt = plant.ground_truth()
        if k >= 100:
            err = max(err, float(np.max(np.abs(d.predicted_loads - gt.wheel_loads))))
            vx.append(obs.twist[0])
            min_load = min(min_load, float(gt.wheel_loads.min()))
    plant.close()
    return {"faults": faults, "err": err, "vx": float(np.mean(vx)), "min_load": min_load,
            "reason": reason, "first_fault_t": first_t, "stop_arm": stop_arm}


def test_locked_wheel_is_detected_by_the_tracking_check() -> None:
    """FL drive servo ignoring its command from t = 1 s (holds the wheel still) while
    driving straight at 1 m/s with 300 kg on the arm: the machine is dragged below its
    steady command (measured ≈ 0.77 m/s without the check) and the command-tracking
    check of ``tipguard.supervision.tracking`` latches the controlled stop within 1.5 s; the healthy
    machine gets no fault; the loads stay above zero. A locked wheel only holds the
    machine back, never beyond what its drives roll (eq. S7): the stop holds the arm."""
    healthy = _wheel_run(None)
    locked = _wheel_run(Fault("wheel", t_start=1.0, wheel="FL", actuator="drive"))
    assert healthy["faults"] == 0 and healthy["vx"] > 0.98
    assert locked["faults"] > 0
    assert "does not follow its command" in locked["reason"]
    assert 1.0 < locked["first_fault_t"] < 2.5  # 2.17 s measured
    assert locked["min_load"] > 0.0
    assert locked["stop_arm"] == 0.0
