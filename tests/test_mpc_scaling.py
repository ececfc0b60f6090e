"""tof_mpc on machines of any size: a machine with every mass scaled by k gets the same
commands (its loads, margins and load constants are k times the reference's)."""

from __future__ import annotations

import numpy as np
import pytest

from tipguard.control.base import (
    ControllerContext,
    Cycle,
    LoadModel,
    angles_from_rotation,
    machine_config,
)
from tipguard.control.mpc import TofMpc
from tipguard.control.presets import load_preset, repeatable_text
from tipguard.control.testing import PointMassArm, make_observation
from tipguard.observation import Command
from tipguard.physics.machine import Machine


def _mpc(k: float, tmp_path) -> TofMpc:
    machine = Machine.table1(m_bc=2200.0 * k, m_w=60.0 * k,
                             inertia=np.diag([100.0, 1200.0, 1000.0]) * k)
    arm = PointMassArm(mass=700.0 * k)
    preset = tmp_path / f"repeatable_{k}.toml"
    preset.write_text(repeatable_text("tof_mpc"))
    _, cfg = load_preset(preset)
    context = ControllerContext(machine, arm, 0.01, LoadModel(machine))
    return TofMpc(machine_config(cfg, context), context)


@pytest.mark.parametrize("k", [0.15, 2.0])
def test_a_machine_of_scaled_masses_gets_the_same_commands(k: float, tmp_path) -> None:
    ref, scaled = _mpc(1.0, tmp_path), _mpc(k, tmp_path)
    np.testing.assert_allclose(scaled.tof_min, k * ref.tof_min, rtol=1e-12)
    q = np.array([1.3, 0.25, -0.1, 1.1])  # boom out to the left, telescope out
    nominal = Command(np.array([1.0, 0.0, -0.5]), np.array([0.0, -0.2, 0.0, 0.3]))
    previous = Command(np.array([0.9, 0.0, -0.4]), np.zeros(4))
    out = []
    for mpc in (ref, scaled):
        obs = make_observation(0.0, twist=previous.twist, arm_q=q)
        out.append(mpc.compute(Cycle(obs, nominal, previous,
                                     angles_from_rotation(obs.rotation))))
    assert out[0].fault is None and out[1].fault is None
    assert out[0].limited  # the reference machine is held: the test exercises the loads
    np.testing.assert_allclose(out[1].command.twist, out[0].command.twist, atol=1e-6)
    np.testing.assert_allclose(out[1].command.arm_qd, out[0].command.arm_qd, atol=1e-6)
