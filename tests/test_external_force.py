"""The force on the tool the struts reveal (eqs. X1-X2) and the release floor (L6, L7).

The response G against the numpy load formula with the wrench of a force at the tool
built by hand, the fit recovering a force from its own load pattern while a chassis warp
(no force at the tool can make it) is left out, and in the plant: a log resting on a
pile that gives way at once lifts a wheel unsupervised and none under tof_mpc, which
still does part of the reach; a snag pulling the tool lifts nothing under tof_mpc.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.load_model import LoadModel
from tipguard.control.presets import repeatable_text
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_machine
from tipguard.physics.loads import wheel_loads
from tipguard.physics.state import ChassisState
from tipguard.supervision.external_force import (
    force_response,
    release_floor,
    release_shift,
    support_share,
    tool_force_estimate,
    tool_force_share,
)
from tipguard.supervision.load_feedback import LoadResidual


@pytest.fixture(scope="module")
def models():
    return load_machine()


def _d_wrench(machine):
    return LoadModel(machine).evaluate_tof(np.zeros(3), np.zeros(3), np.zeros(3),
                                           np.zeros(6))[4]


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-2e4, 2e4), min_size=3, max_size=3),
       st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_the_response_is_the_load_change_of_the_force_wrench(models, force, point):
    """G f equals the change of the numpy loads (eqs. 59-61) when the wrench
    (f, (p − r_M) × f) is added at the mount — the two computed independently."""
    machine, arm = models
    f, p = np.array(force), np.array(point)
    mount = arm.mount_in_chassis
    state = ChassisState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    base = np.array([100.0, -50.0, -9000.0, 300.0, 2000.0, -100.0])
    added = base + np.concatenate([f, np.cross(p - mount, f)])
    delta = (np.asarray(wheel_loads(machine, state, added.tolist()).total)
             - np.asarray(wheel_loads(machine, state, base.tolist()).total))
    g = force_response(_d_wrench(machine), p, mount)
    np.testing.assert_allclose(g @ f, delta, atol=1e-6 * (1.0 + np.abs(delta).max()))


def test_the_fit_recovers_a_tool_force_and_leaves_a_warp_out(models):
    machine, arm = models
    g = force_response(_d_wrench(machine), np.array([0.4, -3.2, 0.6]),
                       arm.mount_in_chassis)
    f = np.array([-300.0, 800.0, 5000.0])
    warp = 900.0 * np.array([1.0, -1.0, 1.0, -1.0])  # FL, FR, RR, RL: one diagonal gains
    est, share = tool_force_share(g @ f + warp, g)
    np.testing.assert_allclose(share, g @ f, atol=0.35 * 900.0)
    assert abs(est[2] - f[2]) < 0.05 * abs(f[2])
    _, warp_share = tool_force_share(warp, g)
    assert np.abs(warp_share).max() < 0.35 * 900.0


@pytest.mark.slow
def test_a_support_that_gives_way_lifts_nothing_under_tof_mpc(tmp_path):
    """The log rests partly on a pile while the operator runs the telescope out; the
    pile gives way at once. Unsupervised the far wheel lifts; tof_mpc carries the
    estimated support over its horizon, holds the telescope where the loads without it
    (for a payload up to 30 % heavier than declared, eq. L7) would fall below its deep
    floor, and no wheel lifts (contact forces). A snag
    that pulls the tool down and out while the operator extends lifts nothing either."""
    bare = run_scenario("support_released", "passthrough", progress=False).summary
    assert bare["lifted"], bare
    preset = tmp_path / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"))
    s = run_scenario("support_released", str(preset), progress=False).summary
    assert not s["lifted"] and not s["tipped"], s
    assert s["min_load_n"] > 150.0, s
    snag = run_scenario("tool_snag", str(preset), progress=False).summary
    assert not snag["lifted"] and not snag["tipped"], snag
    assert snag["completion"] >= 0.4, snag


def test_a_force_is_carried_from_the_filtered_residual_beyond_the_deadband(models):
    """tof_mpc's fit is to the filtered residual d (its correction c also holds margins:
    the lead of a falling load); a force whose share of every wheel is within the noise
    deadband, or larger than the machine's weight, is not carried, and a controller that
    does not carry forces gets the fit to c."""
    machine, arm = models
    g = force_response(_d_wrench(machine), np.array([0.4, -3.2, 0.6]), arm.mount_in_chassis)
    f = np.array([0.0, 0.0, 5000.0])
    lead = np.array([0.0, -3000.0, -2000.0, 0.0])  # margins of (L4)-(L5), not a force
    res = LoadResidual(np.zeros(4), np.zeros(4), g @ f, g @ f + lead, np.zeros(4))
    force, share, carried = tool_force_estimate(res, g, True, 150.0, 6e4)
    assert carried
    np.testing.assert_allclose(force, f, atol=1e-6 * 5000.0)
    np.testing.assert_allclose(share, g @ f, atol=1e-6 * 5000.0)
    small = LoadResidual(np.zeros(4), np.zeros(4), g @ (f * 1e-3), g @ f + lead, np.zeros(4))
    assert not tool_force_estimate(small, g, True, 150.0, 6e4)[2]
    assert not tool_force_estimate(res, g, True, 150.0, 4000.0)[2]  # beyond the weight
    _, share_c, carried_c = tool_force_estimate(res, g, False, 150.0, 6e4)
    assert not carried_c
    np.testing.assert_allclose(share_c, tool_force_share(g @ f + lead, g)[1])


def test_the_release_floor_counts_the_swing(models):
    """(L6): with κ_r the wheel that carries e⁺ keeps r_r TOF_min + (1 + κ_r) e⁺ in the
    model's loads plus c; a wheel the force unloads keeps TOF_min − c."""
    c = np.array([2500.0, -5000.0, -4000.0, 2000.0])
    share = np.array([2400.0, -4800.0, -4100.0, 2600.0])
    tof_min = np.full(4, 1500.0)
    shift = release_shift(c, share, tof_min, 0.3, 0.65)
    carried = np.minimum(np.maximum(share, 0.0), np.maximum(c, 0.0))
    floor = tof_min + shift + c  # on TOF_i, the model's load
    np.testing.assert_allclose(floor[[0, 3]], 450.0 + 1.65 * carried[[0, 3]])
    np.testing.assert_allclose(floor[[1, 2]], tof_min[[1, 2]])
    assert np.all(release_shift(c, share, tof_min, 0.5, 1.0)
                  == np.maximum(-c, 0.5 * tof_min + 2.0 * carried - c - tof_min))


def _loads_with_force(machine, arm, force, point):
    """The numpy loads (eqs. 59-61) with the wrench of ``force`` at ``point`` added by
    hand, less those without it [N] (4,)."""
    state = ChassisState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    base = np.array([0.0, 0.0, -6000.0, 1500.0, 0.0, 0.0])
    lever = np.asarray(point) - arm.mount_in_chassis
    added = base + np.concatenate([force, np.cross(lever, force)])
    return (np.asarray(wheel_loads(machine, state, added.tolist()).total)
            - np.asarray(wheel_loads(machine, state, base.tolist()).total))


@settings(max_examples=30, deadline=None)
@given(st.floats(4000.0, 9000.0), st.floats(100.0, 600.0), st.floats(-1.0, 1.0),
       st.floats(-0.25, 0.25), st.floats(-0.25, 0.25), st.floats(-3.5, 3.5))
def test_the_support_share_covers_a_support_hidden_by_the_payload_mass(
        models, support, payload, error, roll, pitch, reach_y):
    """(L7): a vertical support s under a payload whose mass is off the declared one by
    up to e_s (relative) measures as the net s − Δm g₀; with e_s the share e^s covers the
    load the whole support carries on every wheel it loads by more than the deadband δ_n
    (the test of δ_n is on e^s, not on the net fit). The residual is built from the numpy
    load formula with the force's wrench added by hand (independent of G)."""
    machine, arm = models
    e_s = 0.3
    up = np.array([np.sin(pitch), -np.sin(roll) * np.cos(pitch),
                   np.cos(roll) * np.cos(pitch)])  # upward vertical in {B_C}, tilted
    point = np.array([0.4, reach_y, 0.5])
    net = support - error * e_s * payload * machine.g
    residual = _loads_with_force(machine, arm, net * up, point)
    released = _loads_with_force(machine, arm, support * up, point)
    g = force_response(_d_wrench(machine), point, arm.mount_in_chassis)
    deadband = 150.0
    share = support_share(residual, g, up, payload, e_s, deadband, machine.g)
    loaded = released > deadband  # a load within the noise deadband is not counted
    assert np.all(share[loaded] >= released[loaded] - 1e-6 * support)
    assert np.all(share[released <= 0.0] == 0.0)


def test_the_support_share_of_a_known_support_and_of_none(models):
    """Without a mass error the share is the support's own (the two computations of
    the force's loads agree); a downward net force, or one within the deadband, is no
    support and adds nothing."""
    machine, arm = models
    up = np.array([0.0, 0.0, 1.0])
    point = np.array([0.4, -3.2, 0.6])
    g = force_response(_d_wrench(machine), point, arm.mount_in_chassis)
    loads = _loads_with_force(machine, arm, 5000.0 * up, point)
    np.testing.assert_allclose(support_share(loads, g, up, 450.0, 0.0, 150.0, machine.g),
                               np.maximum(loads, 0.0), atol=1e-6 * 5000.0)
    down = _loads_with_force(machine, arm, -5000.0 * up, point)
    assert not support_share(down, g, up, 450.0, 0.3, 150.0, machine.g).any()
    small = _loads_with_force(machine, arm, 100.0 * up, point)
    assert not support_share(small, g, up, 450.0, 0.3, 150.0, machine.g).any()
    # no larger than a 30 % error of a 450 kg payload's weight (1.32 kN) could make alone
    hidden = _loads_with_force(machine, arm, 1300.0 * up, point)
    assert not support_share(hidden, g, up, 450.0, 0.3, 150.0, machine.g).any()
    assert support_share(hidden, g, up, 450.0, 0.0, 150.0, machine.g).any()


def test_the_release_floor_takes_the_larger_share_and_marks_where_it_binds():
    """With a support share the floor keeps max(e⁺, e^s), not capped at c_i; ``binds``
    marks the wheels whose shift is the release floor's."""
    c = np.array([2500.0, -5000.0, -4000.0, 1000.0])
    share = np.array([2400.0, -4800.0, -4100.0, 2600.0])
    support = np.array([3000.0, 0.0, 0.0, 3500.0])
    tof_min = np.full(4, 1500.0)
    shift, binds = release_floor(c, share, tof_min, 0.3, 0.65, support)
    floor = tof_min + shift + c
    np.testing.assert_allclose(floor[[0, 3]], 450.0 + 1.65 * support[[0, 3]])
    np.testing.assert_array_equal(binds, [True, False, False, True])
    plain, plain_binds = release_floor(c, share, tof_min, 0.3, 0.65)
    np.testing.assert_array_equal(plain, release_shift(c, share, tof_min, 0.3, 0.65))
    assert np.all(shift >= plain) and shift[3] > plain[3] + 1000.0
    assert not plain_binds[1] and not plain_binds[2]


#: the shipped scenario of a support that gives way
SUPPORT_SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "support_released.toml"


@pytest.mark.slow
def test_a_support_under_a_heavier_log_than_declared_lifts_nothing_under_tof_mpc(tmp_path):
    """The log is 20 % heavier than declared, so the struts show a support 0.9 kN smaller
    than the pile's. Unsupervised the far wheel lifts at the release; tof_mpc with only
    the fit of eq. X2 runs the telescope out 0.15 m and lifts it too; with the support
    share of eq. L7 it holds and no wheel lifts (the plant's contact forces)."""
    text = SUPPORT_SCENARIO.read_text(encoding="utf-8").replace(
        'name = "support_released"', 'name = "support_released_heavier"').replace(
        "[[events]]            # the pile carries part of the log",
        '[[events]]\nt = 0.0\nkind = "payload"\nmass = 540.0\ndeclared_mass = 450.0\n\n'
        "[[events]]")
    scenario = tmp_path / "heavier.toml"
    scenario.write_text(text, encoding="utf-8")
    assert any(ev.kind == "payload" for ev in load_scenario(scenario).events)
    preset = tmp_path / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"), encoding="utf-8")
    assert "release_support = true" in preset.read_text(encoding="utf-8")
    fit_only = tmp_path / "tof_mpc_fit_only.toml"
    fit_only.write_text(preset.read_text(encoding="utf-8").replace(
        "release_support = true", "release_support = false"), encoding="utf-8")
    bare = run_scenario(scenario, "passthrough", progress=False).summary
    assert bare["lifted"], bare
    s = run_scenario(scenario, str(preset), progress=False).summary
    assert not s["lifted"] and not s["tipped"] and s["min_load_n"] > 100.0, s
    off = run_scenario(scenario, str(fit_only), progress=False).summary
    assert off["lifted"], off


LOADS = st.floats(-5e3, 5e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=12, max_size=12),
       st.lists(LOADS, min_size=8, max_size=8), st.sampled_from([0.0, 1e9]))
def test_the_joint_fit_of_a_carried_force_is_each_fit_alone(entries, loads, deadband):
    """With ``carries``, f̂ is fitted to d and to c in one least-squares call: each
    result's bytes are those of its own fit (``tool_force_share``), carried (d's) or not
    (c's, when d's share is within the deadband)."""
    g = np.array(entries).reshape(4, 3)
    res = LoadResidual(np.zeros(4), np.zeros(4), np.array(loads[:4]), np.array(loads[4:]),
                       np.zeros(4))
    force, share, carried = tool_force_estimate(res, g, True, deadband, 1e12)
    fit_d = tool_force_share(res.filtered, g)
    assert carried == (float(np.abs(fit_d[1]).max()) > deadband
                       and float(np.linalg.norm(fit_d[0])) <= 1e12)
    alone = fit_d if carried else tool_force_share(res.correction, g)
    assert force.tobytes() == alone[0].tobytes() and share.tobytes() == alone[1].tobytes()
