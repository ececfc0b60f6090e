"""The tool stays above the ground (eq. C1): no posture in which the machine lifts itself
on its tool, and no supervised run worse than the operator's.

The tool point against MuJoCo's own kinematics, the approach law integrated along a
lowering command, and in the plant: the boom lowered with the jib folded (tool into the
ground), and the downhill unfold where holding some joints and letting others run puts
the folded jib into the ground — a posture nobody commanded.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.presets import repeatable_text
from tipguard.errors import ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.models import load_machine
from tipguard.models.mjcf import default_model_path
from tipguard.supervision.tool_clearance import ToolClearanceConfig, clearance_scale, tool_height

DT = 0.01


@pytest.fixture(scope="module")
def models():
    return load_machine()


@settings(max_examples=25, deadline=None)
@given(st.floats(-2.5, 2.5), st.floats(-0.3, 1.3), st.floats(-2.6, 0.3), st.floats(0.0, 1.2))
def test_the_tool_point_is_mujocos_tool_tip_site(models, slew, lift, tilt, extend):
    """The pinocchio tool point (``tool_tip`` in {B_C}) equals MuJoCo's site position of
    the same MJCF, expressed in the chassis frame at its COM."""
    _, arm = models
    m = mujoco.MjModel.from_xml_path(str(default_model_path()))
    d = mujoco.MjData(m)
    q = np.array([slew, lift, tilt, extend])
    for name, value in zip(("slew", "lift", "tilt", "extend"), q, strict=True):
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = value
    mujoco.mj_kinematics(m, d)
    chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool_tip")
    rot = d.xmat[chassis].reshape(3, 3)
    com = d.xipos[chassis]
    expected = rot.T @ (d.site_xpos[site] - com)
    np.testing.assert_allclose(arm.tool_tip_position(q), expected, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4))
def test_the_tool_point_is_the_tool_origin_plus_its_axes_times_the_tip(models, q):
    """``tool_tip_position`` = ``tool_position`` + R_tool · tool_tip, byte for byte (one
    forward-kinematics pass instead of two placements)."""
    _, arm = models
    tip = arm.tool_tip_position(q)
    origin = arm.tool_position(q)
    expected = origin + arm.data.oMf[arm._tool_frame].rotation @ arm.tool_tip
    assert tip.tobytes() == expected.tobytes()


@pytest.mark.parametrize("qd", [[0.0, -0.15, 0.0, 0.0], [0.0, -0.1, -0.2, 0.3],
                                [0.3, -0.05, -0.1, 0.2]])
def test_a_lowering_command_stops_the_tool_at_the_clearance(models, qd):
    """Integrated along the scaled command the tool point approaches h_c and never goes
    below it (first order: h − h_c decays no faster than exp(−t/T_a) when the command
    is scaled), while an unscaled command would have crossed the ground."""
    machine, arm = models
    cfg = ToolClearanceConfig()
    q = np.array([0.0, 0.35, -0.79, 0.2])
    qd = np.asarray(qd)
    free = q.copy()
    heights = []
    for _ in range(800):
        lam = clearance_scale(arm, q, qd, machine.z_c, cfg)
        q = np.clip(q + DT * lam * qd, arm.q_min, arm.q_max)
        free = np.clip(free + DT * qd, arm.q_min, arm.q_max)
        heights.append(tool_height(arm, q, machine.z_c))
    assert min(heights) >= cfg.clearance - 1e-3
    assert heights[-1] < cfg.clearance + 0.05  # it did approach: not frozen far above
    assert tool_height(arm, free, machine.z_c) < 0.0  # the nominal would dig in


def test_raising_the_tool_is_never_scaled(models):
    machine, arm = models
    q = np.array([0.0, 0.2, -0.79, 0.2])
    assert tool_height(arm, q, machine.z_c) < ToolClearanceConfig().clearance + 0.5
    assert clearance_scale(arm, q, [0.0, 0.1, 0.0, 0.0], machine.z_c,
                           ToolClearanceConfig()) == 1.0


@pytest.mark.parametrize("field,value", [("clearance", -0.1), ("approach_time", 0.0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValidationError, match=field):
        ToolClearanceConfig(**{field: value})


def _repeatable(controller: str, tmp_path, clearance: float | None = None) -> str:
    """The preset on its solver's iteration budget alone (``repeatable_text``), with
    ``tool_clearance`` replaced when given."""
    text = repeatable_text(controller)
    if clearance is not None:
        text = re.sub(r"(?m)^tool_clearance = .*$", f"tool_clearance = {clearance}", text)
    path = tmp_path / f"{controller}-{clearance}.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
def test_no_supervised_controller_drives_the_tool_into_the_ground(tmp_path):
    """Passthrough presses the tool into the ground and tips on it (two wheels lifted);
    every supervised controller stops the boom with the tool above it, no wheel lifts
    (MuJoCo contact forces)."""
    bare = run_scenario("tool_into_ground", "passthrough", progress=False).summary
    assert bare["tipped"], bare
    for controller in ("tof_mpc", "tof_gradient", "itom_gradient", "fa_scaling"):
        s = run_scenario("tool_into_ground", _repeatable(controller, tmp_path),
                         progress=False).summary
        assert not s["lifted"] and not s["tipped"], (controller, s)


@pytest.mark.slow
def test_holding_some_joints_never_makes_a_posture_worse_than_the_operators(tmp_path):
    """Facing 8° downhill with 500 kg, the operator lowers the boom, unfolds the jib,
    slews and runs the telescope out: unsupervised only the rear-left wheel lifts. A
    controller that holds the jib and lets the boom go down puts the folded jib into the
    ground — without the clearance check tof_gradient tips on it. With it, tof_mpc and
    tof_gradient lift nothing."""
    bare = run_scenario("downhill_unfold", "passthrough", progress=False).summary
    assert bare["lifted"] and not bare["tipped"], bare
    lifted = {w for w, t in bare["lift_off_time_per_wheel_s"].items() if t is not None}
    assert lifted == {"RL"}, bare
    blind = run_scenario("downhill_unfold", _repeatable("tof_gradient", tmp_path, 0.0),
                         progress=False).summary
    assert blind["tipped"], blind
    for controller in ("tof_mpc", "tof_gradient"):
        s = run_scenario("downhill_unfold", _repeatable(controller, tmp_path),
                         progress=False).summary
        assert not s["lifted"] and not s["tipped"], (controller, s)
