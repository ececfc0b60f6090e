"""A machine that is not in the repository: a forwarder-like variant of the reference machine.

Heavier (chassis 1.7×, springs alike), longer (wheelbase 3.0 m instead of 2.3 m), with a
narrower front track (half-track 0.70 m against 0.875 m at the rear), other names for
its chassis, corners and boom, rated for 1500 kg — all given through a machine file
in a temporary folder, as a user bringing their own machine would. With the shipped
presets it must build, stand still after the default settling with its rated payload,
and run a short supervised task without error.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from tipguard.control.rest_margins import MarginWarning
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import default_model_path
from tipguard.observation import Command
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

#: front and rear half-tracks, half-wheelbase of the variant [m]
W_FRONT, W_REAR, HALF_BASE = 0.70, 0.875, 1.5
MASS_SCALE = 1.7
RATED_KG = 1500.0
CORNERS = {"fl": "vl", "fr": "vr", "rr": "hr", "rl": "hl"}


def forwarder(folder: Path) -> Path:
    """The variant's MJCF and machine file in ``folder``; returns the machine file."""
    text = default_model_path().read_text(encoding="utf-8")
    chassis = '<inertial pos="0 0 0" mass="2200" fullinertia="900 2000 2300 30 -120 40"/>'
    assert chassis in text
    k = MASS_SCALE
    text = text.replace(chassis, f'<inertial pos="0 0 0" mass="{2200 * k!r}" fullinertia='
                        f'"{900 * k!r} {2000 * k!r} {2300 * k!r} {30 * k!r} {-120 * k!r} '
                        f'{40 * k!r}"/>')
    for c, (x, y) in {"fl": (1.15, 0.875), "fr": (1.15, -0.875), "rr": (-1.15, -0.875),
                      "rl": (-1.15, 0.875)}.items():
        old = f'<body name="susp_{c}" pos="{x!r} {y!r} -0.1">'
        assert old in text, old
        w = W_FRONT if c in ("fl", "fr") else W_REAR
        text = text.replace(old, f'<body name="susp_{c}" pos="{math.copysign(HALF_BASE, x)!r} '
                            f'{math.copysign(w, y)!r} -0.1">')
    n_springs = text.count('stiffness="1e6" springref="-0.00769"')
    assert n_springs == 4
    text = text.replace('stiffness="1e6" springref="-0.00769"',
                        f'stiffness="{1e6 * k!r}" springref="-0.00769"')
    for c, n in CORNERS.items():
        for old, new in (("susp", "strut"), ("steer", "knuckle"), ("wheel", "rad"),
                         ("drive", "spin"), ("tyre", "reifen"), ("touch", "t")):
            text = text.replace(f'"{old}_{c}"', f'"{new}_{n}"')
    text = text.replace('name="chassis"', 'name="frame"').replace('name="boom"',
                                                                   'name="main_boom"')
    (folder / "forwarder.xml").write_text(text, encoding="utf-8")
    wheels = ", ".join(f'"rad_{n}"' for n in CORNERS.values())
    struts = ", ".join(f'"strut_{n}"' for n in CORNERS.values())
    machine = folder / "forwarder.toml"
    machine.write_text(f'model = "forwarder.xml"\n[names]\nchassis = "frame"\n'
                       f'wheels = [{wheels}]\nsuspension = [{struts}]\n'
                       f'[rating]\npayload_kg = {RATED_KG}\n', encoding="utf-8")
    return machine


@pytest.fixture(scope="module")
def machine_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return forwarder(tmp_path_factory.mktemp("forwarder"))


def test_the_variant_reads_as_a_narrow_front_heavy_machine(machine_file: Path) -> None:
    from tipguard.experiments.machine_report import machine_report

    report = machine_report(machine_file)
    assert report.chassis["w_front"] == pytest.approx(W_FRONT)
    assert report.chassis["w"] == pytest.approx(W_REAR)
    assert report.chassis["l1"] + report.chassis["l2"] == pytest.approx(2 * HALF_BASE)
    assert report.rated_payload_kg == RATED_KG
    assert report.mass_kg > 4500.0
    assert sum(report.static_loads_n) == pytest.approx(report.mass_kg * 9.81, rel=1e-3)
    assert report.margin_held_at_rest


def test_reset_with_the_rated_payload_and_default_settling_lifts_nothing(
        machine_file: Path) -> None:
    """The loaded machine after the plant's default settling: every wheel carries load
    through its first second with a zero command, and the chassis stands still."""
    plant = Plant(PlantConfig(machine=str(machine_file), payload_mass=RATED_KG))
    plant.reset()
    z0 = float(plant.ground_truth().chassis_position[2])
    lowest, moved = np.inf, 0.0
    for _ in range(round(1.0 / plant.config.control_dt)):
        plant.step(Command.stop(plant.n_arm))
        truth = plant.ground_truth()
        lowest = min(lowest, float(truth.wheel_loads.min()))
        moved = max(moved, abs(float(truth.chassis_position[2]) - z0))
    plant.close()
    assert lowest > 0.1 * float(np.mean(truth.wheel_loads))
    assert moved < 2e-3


def test_tof_mpc_runs_the_variant_with_its_rated_payload(machine_file: Path,
                                                         tmp_path: Path) -> None:
    """A slew and extension with 1500 kg on a 6° side slope for 3 s: the supervised run
    completes without error, no wheel lifts, and the margin it keeps is the one resolved
    for this machine (not the reference machine's 1500 N)."""
    scenario = tmp_path / "forwarder_slew.toml"
    scenario.write_text(
        '[scenario]\nname = "forwarder_slew"\ndescription = "d"\nstands_for = "s"\n'
        f'duration = 3.0\n[machine]\nmodel = "{machine_file.as_posix()}"\n'
        f'payload_mass = {RATED_KG}\n[terrain]\nscene = "slope"\nslope_phi_deg = 6.0\n'
        '[[timeline]]\nt = 0.2\narm_qd = { slew = 0.3, extend = 0.2 }\n'
        '[[timeline]]\nt = 0.5\ntwist = [0.5, 0.0, 0.0]\n', encoding="utf-8")
    loaded = load_scenario(scenario)
    assert describe(loaded.machine.model).rated_payload_kg == RATED_KG
    with warnings.catch_warnings():
        warnings.simplefilter("error", MarginWarning)
        result = run_scenario(loaded, "tof_mpc", progress=False)
    s = result.summary
    assert not s.get("plant_error") and not s.get("supervisor_error"), s
    assert not s["lifted"] and s["duration_s"] == pytest.approx(3.0, abs=0.02)
    assert s["completion"] > 0.5
    margin = float(np.median(result.log["predicted_loads"] - result.log["margins"]))
    assert margin > 1.2 * 1500.0  # a heavier machine: a larger margin than the reference's
