"""Margins relative to the machine: a share of the static wheel load with a floor (eq. S1)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.cli import main
from tipguard.control.base import ControllerConfig, ControllerContext, Cycle, static_wheel_load
from tipguard.control.itom_gradient import ItomGradient, restoring_moment
from tipguard.control.presets import load_preset
from tipguard.control.rest_margins import MarginWarning, rest_margins, warn_if_not_held
from tipguard.control.testing import make_observation
from tipguard.errors import ConfigError
from tipguard.models.arm import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command
from tipguard.physics.machine import Machine
from tipguard.supervision.supervisor import Supervisor


class _PointArm:
    """A point mass m_a at the mount (no payload): the wrench is −m_a g r_3 at B_M."""

    nq = 1
    joint_names = ("j",)
    q_min = np.array([-1.0])
    q_max = np.array([1.0])
    qd_max = np.array([1.0])
    qdd_max = np.array([1.0])

    def __init__(self, mass: float, g: float) -> None:
        self.total_mass, self.payload_mass, self.g = mass, 0.0, g

    def set_payload(self, mass: float) -> None:
        self.total_mass += mass - self.payload_mass
        self.payload_mass = mass

    def wrench_on_chassis(self, q, qd, qdd, rotation, *_):
        r3 = np.asarray(rotation)[2]
        return np.concatenate([-self.total_mass * self.g * r3, np.zeros(3)])

    def linearise(self, *args):  # pragma: no cover - not used here
        raise NotImplementedError


def _context(scale: float = 1.0) -> ControllerContext:
    machine = Machine.table1(m_bc=2200.0 * scale, m_w=60.0 * scale)
    return ControllerContext(machine, _PointArm(900.0 * scale, machine.g))


def test_static_wheel_load_is_the_quarter_weight() -> None:
    ctx = _context()
    m = ctx.machine
    assert static_wheel_load(ctx) == pytest.approx(m.g * (2200.0 + 240.0 + 900.0) / 4.0)
    # the analytic loads of the level machine at rest sum to 4 W̄ (eq. 61)
    rest = rest_margins(ctx, (0.0,) * 4, (0.0,))
    assert rest.loads.sum() == pytest.approx(4.0 * static_wheel_load(ctx), rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(scale=st.floats(0.1, 3.0), share=st.floats(0.01, 0.5), floor=st.floats(0.0, 2000.0))
def test_relative_margins_scale_with_the_machine(scale: float, share: float,
                                                 floor: float) -> None:
    cfg = ControllerConfig(margin_share=share, margin_floor_n=floor, tof_opt_ratio=2.5,
                           warn_ratio=0.5)
    w = static_wheel_load(_context(scale))
    out = cfg.for_machine(w)
    expected = max(floor, share * w)
    assert out.tof_min == pytest.approx((expected,) * 4)
    assert out.tof_opt == pytest.approx((2.5 * expected,) * 4)
    assert out.warn_margin == pytest.approx(0.5 * expected)
    assert out.margin_share == 0.0 and out.for_machine(w) is out
    if share * w > floor:  # above the floor the margin is the same share on any machine
        w2 = static_wheel_load(_context(2.0 * scale))
        ratio = cfg.for_machine(w2).tof_min[0] / out.tof_min[0]
        assert ratio == pytest.approx(w2 / w) and ratio == pytest.approx(2.0, rel=1e-9)


def test_the_shipped_presets_keep_1500_n_on_the_shipped_machine() -> None:

    machine, arm = machine_from_model(), load_arm()
    for name in ("tof_mpc", "tof_gradient", "passthrough", "fa_scaling", "itom_gradient"):
        sup = Supervisor(machine, arm, name)
        np.testing.assert_allclose(sup.tof_min, 1500.0, atol=0.5)
        np.testing.assert_allclose(sup.controller.tof_opt, 3000.0, atol=1.0)
        assert sup.config.warn_margin == pytest.approx(1500.0, abs=0.5)
    lf = Supervisor(machine, arm, "tof_mpc").load_feedback.config
    assert lf.oscillation_deadband == pytest.approx(150.0, abs=0.1)
    assert not hasattr(lf, "max_correction")  # the measured correction is never bounded
    assert Supervisor(machine, arm, "tof_mpc").measured_truth.config.floor == \
        pytest.approx(750.0, abs=0.5)


def test_a_light_machine_gets_a_margin_it_can_hold() -> None:
    """A 0.5 t machine: 1500 N would exceed its rest loads; the share keeps ~18 %."""
    small = _context(0.15)
    _, cfg = load_preset("tof_mpc")
    tof_min = cfg.for_machine(static_wheel_load(small)).tof_min
    rest = rest_margins(small, tof_min, (0.0,))
    assert not rest.short and np.all(rest.loads > np.asarray(tof_min))
    assert not rest_margins(small, (1500.0,) * 4, (0.0,)).loads.min() > 1500.0


def test_a_margin_above_the_rest_load_warns_naming_the_wheels() -> None:
    ctx = _context()
    rest = rest_margins(ctx, (7500.0,) * 4, (0.0,))
    assert rest.short == ("RR", "RL")  # the mount is ahead of the COM: the rear is light
    with pytest.warns(MarginWarning, match=r"RR \d+ N < TOF_min 7500 N"):
        assert warn_if_not_held(rest, "test")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_if_not_held(rest_margins(ctx, (100.0,) * 4, (0.0,)))


def test_newtons_over_a_relative_base_replace_it_and_both_in_one_file_is_an_error(
        tmp_path) -> None:
    leaf = tmp_path / "leaf.toml"
    leaf.write_text('base = "tof_mpc"\ntof_min = [900.0, 900.0, 900.0, 900.0]\n')
    _, cfg = load_preset(leaf)
    assert cfg.margin_share == 0.0 and cfg.tof_min == (900.0,) * 4
    both = tmp_path / "both.toml"
    both.write_text('base = "tof_mpc"\nmargin_share = 0.2\ntof_min = [900.0, 900.0, 900.0, '
                    '900.0]\n')
    with pytest.raises(ConfigError, match=r"tof_min.*margin_share"):
        load_preset(both)


def test_itom_margins_scale_with_the_restoring_moment() -> None:
    """itom_gradient's shipped margins: 3000 / 8000 N·m on the reference machine, the same
    shares of 4 W̄ min(w_f, w_r, l1, l2) (eq. S2) on a machine a sixth of its size."""


    def at_rest(nq: int) -> Cycle:
        obs = make_observation(0.0, arm_q=np.zeros(nq), arm_qd=np.zeros(nq),
                               arm_qdd=np.zeros(nq))
        return Cycle(obs, Command.stop(nq), Command.stop(nq), np.zeros(3))

    _, cfg = load_preset("itom_gradient")
    ref = ControllerContext(machine_from_model(), load_arm())
    lo, hi = ItomGradient(cfg, ref).targets(at_rest(4))
    np.testing.assert_allclose(lo, 3000.0, atol=2.0)
    np.testing.assert_allclose(hi, 8000.0, atol=2.0)
    small = _context(0.15)
    lo_s, _ = ItomGradient(cfg, small).targets(at_rest(1))
    expected = cfg.itom_min_share * 4.0 * static_wheel_load(small) * 0.875
    np.testing.assert_allclose(lo_s, expected, rtol=1e-12)
    assert restoring_moment(small) < 0.2 * restoring_moment(ref)


def test_the_command_line_warns_before_a_run_whose_margin_is_not_held(tmp_path,
                                                                      capsys) -> None:
    """1500 N in newtons on the 0.56 t compact machine (rest loads ≈ 0.8-1.4 kN)."""

    preset = tmp_path / "newtons.toml"
    preset.write_text('base = "tof_mpc"\ntof_min = [1500.0, 1500.0, 1500.0, 1500.0]\n'
                      'tof_opt = [3000.0, 3000.0, 3000.0, 3000.0]\n')
    code = main(["run", "compact_side_slope_slew", "--controller", str(preset),
                 "--duration", "0.05", "--no-progress", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0
    assert "tipguard: warning:" in err and "cannot be held at rest" in err
    assert "TOF_min 1500 N" in err
