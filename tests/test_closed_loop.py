"""The product claim, measured in the plant: where passthrough lifts a wheel, tof_mpc does not.

Lift-off is read from the MuJoCo contact forces (the runner's criteria: ground-truth load
< 1 N for ≥ 2 control steps), never from the load model the controller uses. The
scenarios here are those where tof_mpc keeps a clear physical reserve (≥ 500 N at its
worst); kerb_strike and tool_snag, where the reserve is tens of newtons because the
disturbance is outside the flat-ground model, are reported in docs/RESULTS.md rather than
asserted.
"""

from __future__ import annotations

import pytest

from tipguard.runner import run_scenario


@pytest.mark.slow
@pytest.mark.parametrize("name", ["diagonal_reach_turn", "overreach_pickup", "downhill_brake",
                                  "side_slope_slew"])
def test_tof_mpc_prevents_the_lift_off_that_passthrough_suffers(name: str) -> None:
    bare = run_scenario(name, "passthrough", progress=False).summary
    guarded = run_scenario(name, "tof_mpc", progress=False).summary
    assert bare["lifted"], bare
    assert not guarded["lifted"] and not guarded["tipped"], guarded
    assert not guarded["plant_error"]
    # it keeps a physical reserve on every wheel, from the contact forces
    assert guarded["min_load_n"] > 300.0, guarded
    # and does not buy safety by refusing the task
    assert guarded["completion"] >= 0.8, guarded


@pytest.mark.slow
def test_load_feedback_prevents_the_lift_off_of_an_unmodelled_tool_pull(tmp_path) -> None:
    """tool_snag with its pull and payload × 1.4 (the campaign's severity), nominal
    machine: the pull is outside the model. Without the strut-load feedback tof_mpc lets
    the far wheel lift; with it (the shipped preset) the wheel keeps a reserve — both
    read from the plant's contact forces."""
    from tipguard.campaign import build_variant_loop, intensify
    from tipguard.control.presets import find_preset
    from tipguard.perturbation import Perturbation
    from tipguard.scenario import load_scenario

    scenario = intensify(load_scenario("tool_snag"), 1.4)
    without = tmp_path / "tof_mpc.toml"
    text = find_preset("tof_mpc").read_text()
    assert "load_feedback = true" in text
    without.write_text(text.replace("load_feedback = true", "load_feedback = false"))
    summaries = {}
    for preset in ("passthrough", str(without), "tof_mpc"):
        plant, sup = build_variant_loop(scenario, Perturbation(), preset)
        summaries[preset] = run_scenario(scenario, preset, progress=False,
                                         plant_factory=lambda _s, p=plant: p,
                                         supervisor=sup).summary
    assert summaries["passthrough"]["lifted"]
    assert summaries[str(without)]["lifted"], summaries[str(without)]
    guarded = summaries["tof_mpc"]
    assert not guarded["lifted"] and not guarded["tipped"], guarded
    assert guarded["min_load_n"] > 300.0, guarded
