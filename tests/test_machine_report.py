"""``tipguard machine``: the report's figures against independent computations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tipguard.cli import main
from tipguard.experiments.machine_report import _min_load, machine_report
from tipguard.models.arm import load_arm
from tipguard.models.mjcf import machine_from_model


def test_the_json_report_has_the_keys_and_its_figures_add_up(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    assert main(["machine", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["arm_joints"] == ["slew", "lift", "tilt", "extend"]
    assert data["mass_kg"] == pytest.approx(2200.0 + 4 * 60.0 + 937.0, abs=0.01)
    loads = np.array(data["static_loads_n"])
    # at rest on level ground the loads carry the weight (eq. 61)
    assert loads.sum() == pytest.approx(data["mass_kg"] * data["chassis"]["g"], rel=1e-9)
    assert data["tof_min_n"] == pytest.approx([1500.0] * 4, abs=0.5)
    assert data["margin_held_at_rest"] is True
    assert set(data["tilt_lift_off_deg"]) == {"0", "45", "90", "135", "180", "225", "270",
                                              "315"}


def test_tilt_lift_off_is_where_the_lightest_load_vanishes() -> None:
    """At α* the lightest analytic load is zero; 1° before it every wheel carries load."""

    report = machine_report(None)
    machine, arm = machine_from_model(), load_arm()
    q = np.array(report.default_posture)
    for heading, angle in report.tilt_lift_off_deg.items():
        if angle is None:
            continue
        psi, a = math.radians(float(heading)), math.radians(angle)
        assert abs(_min_load(machine, arm, q, a, psi)[0]) < 5.0
        assert _min_load(machine, arm, q, a - math.radians(1.0), psi)[0] > 0.0
    # the machine is mirror-symmetric about its x-z plane: headings ψ and π − ψ alike
    assert report.tilt_lift_off_deg["45"] == pytest.approx(report.tilt_lift_off_deg["135"],
                                                           abs=0.05)
