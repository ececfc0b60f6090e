"""The force on the tool the struts reveal (eqs. X1-X2) and the release floor (L6).

The response G against the numpy load formula with the wrench of a force at the tool
built by hand, the fit recovering a force from its own load pattern while a chassis warp
(no force at the tool can make it) is left out, and in the plant: a log resting on a
pile that gives way at once lifts a wheel unsupervised and none under tof_mpc, which
still does part of the reach; a snag pulling the tool lifts nothing under tof_mpc.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.load_model import LoadModel
from tipguard.control.presets import repeatable_text
from tipguard.experiments.runner import run_scenario
from tipguard.models import load_machine
from tipguard.physics.loads import wheel_loads
from tipguard.physics.state import ChassisState
from tipguard.supervision.external_force import force_response, tool_force_share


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
    estimated support over its horizon, runs the telescope out only as far as the loads
    without it stay above its deep floor, and no wheel lifts (contact forces). A snag
    that pulls the tool down and out while the operator extends lifts nothing either."""
    bare = run_scenario("support_released", "passthrough", progress=False).summary
    assert bare["lifted"], bare
    preset = tmp_path / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"))
    s = run_scenario("support_released", str(preset), progress=False).summary
    assert not s["lifted"] and not s["tipped"], s
    assert s["min_load_n"] > 150.0, s
    assert s["completion"] >= 0.04, s  # the reach the release leaves room for
    snag = run_scenario("tool_snag", str(preset), progress=False).summary
    assert not snag["lifted"] and not snag["tipped"], snag
    assert snag["completion"] >= 0.4, snag
