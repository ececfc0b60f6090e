"""Hazards of conditions the model does not foresee, closed loop in the MuJoCo plant.

A slope crossed while the load is slewed down- and uphill, a boom heavier than the
supervisor's model, and ice then grip in an uphill turn: the operator alone lifts a wheel
(the plant's contact forces), the supervised machine keeps every true wheel load above a
stated floor. The family's own
parameters drawn by the campaign (``scripted_variant``) are checked without the plant.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tipguard.control.presets import repeatable_text
from tipguard.experiments.perturbation import (
    Perturbation,
    PerturbationRanges,
    draw_perturbation,
    scripted_variant,
)
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario

#: the lowest true wheel load the supervised machine keeps in these scenarios [N]
#: (measured with tof_mpc: 1442 N crossing the slope, 1521 N with the heavy boom; on ice
#: the slide check latches the stop 0.23 s into the slide, the stop follows it and every
#: wheel keeps 1062 N through the grip)
SUPERVISED_FLOOR_N = {"slope_crossing_slew": 1000.0, "heavy_boom_reach": 1000.0,
                      "ice_then_grip": 500.0}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SUPERVISED_FLOOR_N))
def test_the_operator_lifts_a_wheel_and_tof_mpc_keeps_every_wheel_loaded(name, tmp_path):
    bare = run_scenario(name, "passthrough", progress=False)
    assert bare.summary["lifted"], bare.summary
    preset = tmp_path / "tof_mpc.toml"
    preset.write_text(repeatable_text("tof_mpc"))
    sup = run_scenario(name, str(preset), progress=False)
    loads = np.asarray(sup.log["loads"])
    assert not sup.summary["lifted"] and not sup.summary["tipped"], sup.summary
    assert loads.min() > SUPERVISED_FLOOR_N[name], loads.min(axis=0)
    assert float(np.min(bare.log["loads"])) < 1.0


def test_the_hidden_boom_mass_and_the_scripted_friction_are_drawn_per_variant():
    """The excess mass the supervisor is not told of scales by (1 + e_h), the ice and the
    grip by s_f; a scenario without either is unchanged; the draws of the older
    components do not move when the new ones are drawn (they are drawn last)."""
    heavy = load_scenario("heavy_boom_reach")
    ice = load_scenario("ice_then_grip")
    p = Perturbation(hidden_mass_error=0.5, friction_event_scale=0.8)
    scales = dict(scripted_variant(heavy, p).machine.body_mass_scale)
    for body, k in heavy.machine.body_mass_scale:
        assert scales[body] == pytest.approx(1.0 + 1.5 * (k - 1.0))
    mus = [ev.mu for ev in scripted_variant(ice, p).events if ev.kind == "friction"]
    assert mus == pytest.approx([0.8 * ev.mu for ev in ice.events if ev.kind == "friction"])
    plain = load_scenario("side_slope_slew")
    assert scripted_variant(plain, p) is plain
    known = dataclasses.replace(heavy, machine=dataclasses.replace(
        heavy.machine, supervisor_knows_variant=True))
    assert scripted_variant(known, p).machine == known.machine
    without = dataclasses.replace(PerturbationRanges(), hidden_mass_rel=0.0,
                                  friction_event_rel=0.0)
    for v in range(5):
        a, b = draw_perturbation([3, v]), draw_perturbation([3, v], without)
        assert dataclasses.replace(a, hidden_mass_error=0.0, friction_event_scale=1.0) == b
        assert abs(a.hidden_mass_error) <= 0.5 and 0.7 <= a.friction_event_scale <= 1.3
