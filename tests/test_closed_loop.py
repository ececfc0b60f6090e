"""The product claim, measured in the plant: where passthrough lifts a wheel, tof_mpc does not.

Lift-off is read from the MuJoCo contact forces (the runner's criteria: ground-truth load
< 1 N for ≥ 2 control steps), never from the load model the controller uses. The
scenarios here are those where tof_mpc keeps a clear physical reserve (≥ 500 N at its
worst); kerb_strike and tool_snag, where the reserve is tens of newtons because the
disturbance is outside the flat-ground model, are reported in docs/RESULTS.md rather than
asserted.
"""

from __future__ import annotations

import dataclasses

import pytest

from tipguard.experiments.runner import run_scenario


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
def test_load_feedback_prevents_the_lift_off_of_a_kerb_warp(tmp_path) -> None:
    """The campaign draw with index 16 (seed 0: kerb_strike × 1.4 on a 5.7° extra slope, IMU bias,
    delay, lag, strut sensor bias and noise): the chassis warp over the kerb is outside
    the flat-ground model. Without the strut-load feedback tof_mpc lets the front-left
    wheel lift; with it (the shipped preset) the wheel keeps a reserve (1196 N, real time and
    repeatable alike) —
    both read from the plant's contact forces. Repeatable (the solver on its iteration
    budget alone, ``CampaignConfig.repeatable``): the same runs on any machine."""
    from tipguard.experiments.campaign import campaign_jobs, run_variant
    from tipguard.experiments.campaign_config import REACH_AND_DRIVE_SCENARIOS, CampaignConfig

    cfg = CampaignConfig(variants=1, first_variant=16, controllers=("tof_mpc",),
                         scenarios=REACH_AND_DRIVE_SCENARIOS,
                         repeatable=True)
    jobs = campaign_jobs(cfg)
    text = jobs[1].preset_text
    assert "load_feedback = true" in text and "deadline_fraction = 0.0" in text
    without = text.replace("load_feedback = true", "load_feedback = false")
    assert jobs[0].scenario.name == "kerb_strike"
    runs = {j.label: run_variant(j) for j in jobs}
    runs["without"] = run_variant(dataclasses.replace(jobs[1], preset_text=without,
                                                      label="without"))
    assert runs["passthrough"]["lifted"]
    assert runs["without"]["lifted"], runs["without"]
    guarded = runs["tof_mpc"]
    assert not guarded["lifted"] and not guarded["tipped"], guarded
    assert guarded["min_load_n"] > 300.0, guarded


@pytest.mark.slow
def test_the_robust_preset_holds_a_log_heavier_than_announced():
    """The campaign draw with index 255 (seed 0: overreach_pickup × 1.4, a 1000 kg log announced as
    771 kg, gripped with the machine at rest): tof_mpc plans the reach for the announced
    log, and when the heavier one is on the tool a rear wheel lifts — tof_mpc's one
    lift-off in the 300 release draws. tof_mpc_robust plans the lift for 1.3 × the
    announced mass and keeps a reserve (518 N) — both read from the plant's contact
    forces. Repeatable (``CampaignConfig.repeatable``: the solver on its iteration budget
    alone): with the shipped CPU deadline, 1 of 35 repeats of the robust run latched at
    rest on a deadline-cut iterate, so this is the control law's margin, not
    the machine's speed."""
    from tipguard.experiments.campaign import campaign_jobs, run_variant
    from tipguard.experiments.campaign_config import REACH_AND_DRIVE_SCENARIOS, CampaignConfig

    cfg = CampaignConfig(variants=1, first_variant=255, scenarios=REACH_AND_DRIVE_SCENARIOS,
                         controllers=("tof_mpc", "tof_mpc_robust"), repeatable=True)
    jobs = campaign_jobs(cfg)
    assert jobs[0].scenario.name == "overreach_pickup"
    runs = {j.label: run_variant(j) for j in jobs}
    assert runs["passthrough"]["lifted"]
    assert runs["tof_mpc"]["lifted"], runs["tof_mpc"]
    robust = runs["tof_mpc_robust"]
    assert not robust["lifted"] and not robust["tipped"], robust
    assert robust["min_load_n"] > 300.0, robust
