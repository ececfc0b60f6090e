"""The gradient schemes and the baselines: Jacobians against finite differences, a safe
situation left alone, direction selectivity, the smooth switch, the Force-Angle slow-down,
and the point of the comparison (ITOM does not see one wheel lifting)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.control.base import ControllerContext, Cycle, angles_from_rotation
from tipguard.control.fa_scaling import FaScaling, FaScalingConfig
from tipguard.control.itom_gradient import ItomGradient, ItomGradientConfig
from tipguard.control.load_model import LoadModel
from tipguard.control.passthrough import Passthrough, PassthroughConfig
from tipguard.control.testing import make_observation
from tipguard.control.tof_gradient import TofGradient, TofGradientConfig, smoothstep
from tipguard.models import load_arm
from tipguard.observation import Command

SAFE_Q = np.array([0.0, 0.3, -0.5, 0.0])
#: slewed to the front-left, 200 kg, telescope 0.6 m: RR ≈ 1430 N
CRITICAL_Q = np.array([0.785, 0.26, -0.44, 0.6])
MARGINS = {"tof_min": (1000.0,) * 4, "tof_opt": (2000.0,) * 4}


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def context(models) -> ControllerContext:
    machine, arm = models
    return ControllerContext(machine, arm, 0.01, LoadModel(machine))


def cycle(q, nominal: Command, previous: Command, payload: float) -> Cycle:
    obs = make_observation(0.0, twist=previous.twist, arm_q=q, arm_qd=previous.arm_qd,
                           payload_mass=payload)
    return Cycle(obs, nominal, previous, angles_from_rotation(obs.rotation))


@pytest.mark.parametrize("cls,cfg", [(TofGradient, TofGradientConfig(**MARGINS)),
                                     (ItomGradient, ItomGradientConfig())])
def test_gradient_matches_finite_differences(models, cls, cfg):
    models[1].set_payload(200.0)
    ctl = cls(cfg, context(models))
    prev = Command([0.3, 0.05, 0.1], [0.05, 0.02, -0.03, 0.05])
    cyc = cycle(CRITICAL_Q, Command([0.35, 0.04, 0.12], [0.07, 0.03, -0.02, 0.06]), prev, 200.0)
    u = np.concatenate([cyc.nominal.twist, cyc.nominal.arm_qd])
    value, grad = ctl.linearise(cyc, u)
    assert np.allclose(value, ctl.predict(cyc, u))
    h = 1e-6
    fd = np.column_stack([(ctl.predict(cyc, u + h * e) - ctl.predict(cyc, u - h * e)) / (2 * h)
                          for e in np.eye(u.size)])
    assert np.allclose(grad, fd, rtol=1e-4, atol=1e-3 * np.abs(fd).max())


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3),
       st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4))
def test_safe_situation_passes_unchanged(models, twist, arm_qd):
    """Light arm folded forward: every wheel > 5 kN > TOF_opt; any moderate command of
    every controller is the nominal itself."""
    models[1].set_payload(0.0)
    nominal = Command(twist, arm_qd)
    ctx = context(models)
    for ctl in (TofGradient(TofGradientConfig(**MARGINS), ctx),
                ItomGradient(ItomGradientConfig(), ctx),
                FaScaling(FaScalingConfig(), ctx),
                Passthrough(PassthroughConfig(), ctx)):
        out = ctl.compute(cycle(SAFE_Q, nominal, nominal, 0.0))
        assert not out.limited, type(ctl).__name__
        assert np.allclose(out.command.twist, nominal.twist)
        assert np.allclose(out.command.arm_qd, nominal.arm_qd)


def test_tof_gradient_direction_selective(models):
    """Retracting (raises RR) passes; extending (lowers RR) is cut back, and the corrected
    command's predicted RR load is higher than the nominal's."""
    models[1].set_payload(200.0)
    ctl = TofGradient(TofGradientConfig(**MARGINS), context(models))
    retract = Command([0, 0, 0], [0, 0, 0, -0.2])
    out = ctl.compute(cycle(CRITICAL_Q, retract, retract, 200.0))
    assert not out.limited and np.allclose(out.command.arm_qd, retract.arm_qd)
    extend = Command([0, 0, 0], [0, 0, 0, 0.2])
    cyc = cycle(CRITICAL_Q, extend, extend, 200.0)
    out = ctl.compute(cyc)
    assert out.limited
    assert 0.0 <= out.command.arm_qd[3] < 0.2
    u_nom = np.concatenate([extend.twist, extend.arm_qd])
    u_cmd = np.concatenate([out.command.twist, out.command.arm_qd])
    assert ctl.predict(cyc, u_cmd)[2] > ctl.predict(cyc, u_nom)[2] + 10.0


def test_tof_gradient_switches_on_smoothly(models):
    """The correction of the same extension grows as the lightest load falls from
    TOF_opt towards TOF_min (payload raises the danger); nothing above TOF_opt."""
    ctx = context(models)
    ctl = TofGradient(TofGradientConfig(tof_min=(500.0,) * 4, tof_opt=(3000.0,) * 4), ctx)
    extend = Command([0, 0, 0], [0, 0, 0, 0.2])
    cuts, loads = [], []
    for payload in (0.0, 100.0, 150.0, 200.0, 250.0):
        models[1].set_payload(payload)
        cyc = cycle(CRITICAL_Q, extend, extend, payload)
        out = ctl.compute(cyc)
        loads.append(ctl.predict(cyc, np.concatenate([extend.twist, extend.arm_qd]))[2])
        cuts.append(0.2 - out.command.arm_qd[3])
    assert np.all(np.diff(loads) < 0)
    assert np.all(np.diff(cuts) >= -1e-12)
    assert cuts[0] == pytest.approx(0.0, abs=1e-12) if loads[0] >= 3000.0 else cuts[0] >= 0.0
    assert cuts[-1] > 0.05


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.0, 2.0), st.floats(-1.0, 2.0))
def test_smoothstep_is_a_monotone_c1_switch(a, b):
    lo, hi = min(a, b), max(a, b)
    assert smoothstep(lo) <= smoothstep(hi) + 1e-15
    assert 0.0 <= smoothstep(a) <= 1.0
    h = 1e-6
    for x in (0.0, 1.0):  # flat at both ends (C¹)
        assert abs(smoothstep(x + h) - smoothstep(x - h)) / (2 * h) < 1e-5


def test_itom_is_blind_to_the_single_wheel(models):
    """Petrović & Mattila Fig. 11: with the arm to the front-left, RR goes light while the
    edge moments stay far from tipping. tof_gradient cuts the extension, itom_gradient
    (same scheme, ITOM measure) lets it through."""
    models[1].set_payload(250.0)
    ctx = context(models)
    extend = Command([0, 0, 0], [0, 0, 0, 0.2])
    cyc = cycle(CRITICAL_Q, extend, extend, 250.0)
    tof = TofGradient(TofGradientConfig(**MARGINS), ctx).compute(cyc)
    itom_ctl = ItomGradient(ItomGradientConfig(), ctx)
    itom = itom_ctl.compute(cyc)
    assert tof.limited and tof.command.arm_qd[3] < 0.2
    assert not itom.limited and np.isclose(itom.command.arm_qd[3], 0.2)
    assert np.min(itom.info["measure"]) > ItomGradientConfig().itom_opt


def test_fa_scaling_slows_a_destabilising_motion(models):
    ctx = context(models)
    models[1].set_payload(250.0)
    cfg = FaScalingConfig(beta_hat_warn=0.9, beta_hat_stop=0.1)
    ctl = FaScaling(cfg, ctx)
    extend = Command([0.2, 0, 0], [0, 0, 0, 0.2])
    out = ctl.compute(cycle(CRITICAL_Q, extend, extend, 250.0))
    s = out.info["scale"]
    assert out.limited and 0.0 <= s < 1.0
    assert np.allclose(out.command.arm_qd, s * extend.arm_qd)
    assert np.allclose(out.command.twist, s * extend.twist)
    assert out.info["beta_hat_preview"] < out.info["beta_hat"]
    retract = Command([0, 0, 0], [0, 0, 0, -0.2])
    out = ctl.compute(cycle(CRITICAL_Q, retract, retract, 250.0))
    assert not out.limited and np.allclose(out.command.arm_qd, retract.arm_qd)


def test_passthrough_clips_to_limits(models):
    ctx = context(models)
    ctl = Passthrough(PassthroughConfig(), ctx)
    nominal = Command([5.0, -5.0, 5.0], [5.0, -5.0, 0.0, 0.1])
    out = ctl.compute(cycle(SAFE_Q, nominal, Command.stop(4), 0.0))
    assert np.allclose(out.command.twist, [1.5, -0.5, 0.6])
    assert np.allclose(np.abs(out.command.arm_qd[:2]), models[1].qd_max[:2])
    assert out.command.arm_qd[3] == pytest.approx(0.1)
