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
