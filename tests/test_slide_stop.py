"""The stop of a machine that slides: the load drawn in only when the slide outruns the
drives (eqs. S7, S8 of
``tipguard.supervision.slide_stop``), and the a-priori bound of a draw (eqs. S9, S10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.experiments.perturbation import Perturbation
from tipguard.experiments.scenario_file import load_scenario
from tipguard.experiments.slide_bound import slide_bound
from tipguard.models import load_machine
from tipguard.observation import Command
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig
from tipguard.supervision.slide_stop import SlideStop, draw_in_command, outruns_drives
from tipguard.supervision.supervisor import Supervisor
from tipguard.supervision.tool_clearance import ToolClearanceConfig, tool_height

DRIVES = np.array([2.0, 1.0, 0.8])  # [m/s, m/s, rad/s]
POSTURE = np.array([0.0, 0.7, -1.05, 0.5])  # boom up, telescope half out [rad, m]


@pytest.fixture(scope="module")
def models():
    machine, arm = load_machine()
    arm.set_payload(400.0)
    return machine, arm


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.tuples(*(st.floats(-1.0, 1.0),) * 3),
                          st.tuples(*(st.floats(0.0, 1.0),) * 3)),
                min_size=1, max_size=40))
def test_a_wheel_that_holds_the_machine_back_never_draws_the_load_in(models, samples):
    """A locked or lagging wheel drags the machine below its command: measured
    ξ_j = (1 − s_j) u_j, s ∈ [0, 1], for any command within the drives. (S7) never holds
    and the stop's arm stays held, cycle after cycle."""
    machine, arm = models
    stop = SlideStop(arm, machine, ToolClearanceConfig(), 0.01, DRIVES)
    held = Command(np.zeros(3), np.zeros(4))
    for fraction, held_back in samples:
        u = np.asarray(fraction) * DRIVES
        measured = (1.0 - np.asarray(held_back)) * u
        assert not outruns_drives(measured, DRIVES)
        obs = type("Obs", (), {"twist": measured, "arm_q": POSTURE})()
        assert stop.command(held, obs) is held
    assert not stop.outrun


def test_the_draw_in_moves_the_telescope_in_and_holds_the_rest(models):
    """At a raised boom the telescope moves the arm COM mostly horizontally: it runs in at
    its speed limit, slew, boom and jib held (eq. S8); at its lower limit it stops."""
    machine, arm = models
    clearance = ToolClearanceConfig()
    qd = draw_in_command(arm, POSTURE, machine.z_c, clearance, 0.01)
    assert qd[:3].tolist() == [0.0, 0.0, 0.0]
    assert qd[3] == pytest.approx(-arm.qd_max[3])
    com = arm.com_in_chassis(POSTURE)
    moved = arm.com_in_chassis(POSTURE + 0.01 * qd)
    assert math.hypot(*moved[:2]) < math.hypot(*com[:2])  # the reach falls
    at_limit = POSTURE.copy()
    at_limit[3] = arm.q_min[3]
    assert not draw_in_command(arm, at_limit, machine.z_c, clearance, 0.01).any()
    near = POSTURE.copy()
    near[3] = arm.q_min[3] + 0.001  # 1 mm from the limit: no step past it
    step = draw_in_command(arm, near, machine.z_c, clearance, 0.01)[3] * 0.01
    assert near[3] + step >= arm.q_min[3] - 1e-12


def test_the_draw_in_keeps_the_tool_above_its_clearance(models):
    """Wherever the draw-in lowers the tool, the clearance factor of (C1) scales it so
    the tool approaches h_c no faster than with T_a: one step never crosses h_c."""
    machine, arm = models
    clearance = ToolClearanceConfig()
    for lift in np.linspace(-0.35, 1.4, 8):
        for tilt in np.linspace(-2.7, 0.4, 8):
            q = np.array([0.0, lift, tilt, 0.6])
            h = tool_height(arm, q, machine.z_c)
            qd = draw_in_command(arm, q, machine.z_c, clearance, 0.01)
            after = tool_height(arm, q + 0.01 * qd, machine.z_c)
            assert after >= min(h, clearance.clearance) - 1e-3, (q, h, after)
            assert np.all(q + 0.01 * qd >= arm.q_min - 1e-12)
            assert np.all(q + 0.01 * qd <= arm.q_max + 1e-12)


@pytest.mark.slow
def test_a_slide_beyond_the_drives_draws_the_telescope_in():
    """14° downhill, μ 0.08 from rest with 400 kg on a raised boom, the operator asking for
    nothing: the machine slides (eq. S5), the slide check latches the stop, the stop
    follows, and once the measured v_x exceeds the drives' 2 m/s by more than the
    tolerance (eq. S7) the telescope runs in at its speed limit (eq. S8), never before,
    the tool above its clearance and the telescope within its range."""
    machine, arm = load_machine()
    config = PlantConfig(scene="slope", slope_theta=math.radians(14.0), payload_mass=400.0,
                         arm_q0=tuple(POSTURE))
    with Plant(config) as plant:
        sup = Supervisor.from_preset("tof_gradient", machine, arm,
                                     drive_limit=plant.twist_limit)
        obs = plant.reset()
        plant.set_friction(0.08)
        first_draw, outrun_seen = None, None
        heights = []
        for _ in range(300):
            d = sup.step(obs, Command(np.zeros(3), np.zeros(4)))
            if outrun_seen is None and outruns_drives(obs.twist, plant.twist_limit):
                outrun_seen = float(obs.time)
            if first_draw is None and d.level == "fault" and np.any(d.command.arm_qd != 0.0):
                first_draw = float(obs.time)
                assert "slides" in d.fault
                assert d.command.arm_qd[3] == pytest.approx(-arm.qd_max[3])
            obs = plant.step(d.command)
            heights.append(tool_height(arm, obs.arm_q, machine.z_c))
        assert outrun_seen is not None and first_draw == outrun_seen
        assert obs.arm_q[3] < POSTURE[3] - 0.1  # drawn in
        assert obs.arm_q[3] >= arm.q_min[3] - 0.01
        assert min(heights) >= 0.0


def test_the_a_priori_bound_marks_a_steep_icy_draw_and_not_the_shipped_one():
    """(S9, S10) on the shipped ice then grip (8°, μ 0.08 for 1.4 s: v_fall 0.82 m/s, not
    beyond the drives' 2.24 m/s plus the nominal 1.2 m/s) and on a draw with 14° more
    slope towards the scenario's fall line (θ ≈ 22°) and the ice at 0.85 of its μ."""
    sc = load_scenario("ice_then_grip")
    shipped = slide_bound(sc, Perturbation())
    g = 9.8066
    theta = math.radians(8.0)
    assert shipped.v_fall == pytest.approx(g * (math.sin(theta) - 0.08 * math.cos(theta))
                                           * 1.4, rel=1e-3)
    assert shipped.v_drive == pytest.approx(math.hypot(2.0, 1.0))
    assert shipped.v_nominal == pytest.approx(1.2)
    assert not shipped.beyond_drives
    # the scenario's ground falls towards −y of its frame (Φ > 0): β = −90°
    steep = slide_bound(sc, Perturbation(slope=math.radians(14.0),
                                         slope_direction=-math.pi / 2,
                                         friction_event_scale=0.85))
    assert steep.slope_deg == pytest.approx(22.0, abs=0.05)
    assert steep.mu_ice == pytest.approx(0.068)
    assert steep.beyond_drives
    assert steep.to_dict()["beyond_drives"] is True
    flat = slide_bound(load_scenario("turn_at_speed"), Perturbation())
    assert flat.mu_ice is None and not flat.beyond_drives
