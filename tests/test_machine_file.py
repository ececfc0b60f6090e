"""Machine files, models with other names, unequal tracks, a plant built from the machine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tipguard.control.base import angles_from_rotation
from tipguard.errors import ConfigError, ValidationError
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models.arm import load_arm
from tipguard.models.contract_model import contract_model_path
from tipguard.models.machine_file import describe, load_machine_file
from tipguard.models.mjcf import default_model_path, machine_from_model
from tipguard.observation import Command
from tipguard.physics.loads import wheel_loads
from tipguard.physics.state import ChassisState
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig, scene_file
from tipguard.simulation.scenes import scene_with_robot

#: contract name -> the name the renamed test model uses
RENAMES = {"chassis": "frame", "boom": "main_boom", "jib": "knuckle_jib"}
CORNER_NAMES = dict(zip(("fl", "fr", "rr", "rl"), ("vl", "vr", "hr", "hl"), strict=True))


def renamed_model(folder: Path, payload_kg: float = 1500.0) -> Path:
    """The shipped robot with other body/joint/geom names and no ``arm_mount`` site, and
    a machine file naming them."""
    text = default_model_path().read_text(encoding="utf-8")
    for c, n in CORNER_NAMES.items():
        for old, new in (("susp", "strut"), ("steer", "knuckle"), ("wheel", "rad"),
                         ("drive", "spin"), ("tyre", "reifen"), ("touch", "t")):
            text = text.replace(f'"{old}_{c}"', f'"{new}_{n}"')
    for old, new in RENAMES.items():
        text = text.replace(f'name="{old}"', f'name="{new}"')
    text = text.replace('<site name="arm_mount" pos="0.5 0 0.25" size="0.05"/>', "")
    (folder / "renamed.xml").write_text(text, encoding="utf-8")
    wheels = ", ".join(f'"rad_{n}"' for n in CORNER_NAMES.values())
    struts = ", ".join(f'"strut_{n}"' for n in CORNER_NAMES.values())
    machine = folder / "renamed.toml"
    machine.write_text(f'model = "renamed.xml"\n[names]\nchassis = "frame"\nwheels = [{wheels}]\n'
                       f'suspension = [{struts}]\n[rating]\npayload_kg = {payload_kg}\n')
    return machine


def narrow_front_model(folder: Path, w_front: float = 0.65) -> Path:
    """The shipped robot with its front wheels at ±w_front (rear at ±0.875 m)."""
    text = default_model_path().read_text(encoding="utf-8")
    for side, y in (("fl", w_front), ("fr", -w_front)):
        old = f'<body name="susp_{side}" pos="1.15 {"" if y > 0 else "-"}0.875 -0.1">'
        assert old in text
        text = text.replace(old, f'<body name="susp_{side}" pos="1.15 {y!r} -0.1">')
    path = folder / "narrow.xml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_shipped_machine_file_describes_the_contract() -> None:
    desc = describe(None)
    assert desc.is_contract and desc.model == default_model_path()
    assert desc == describe(default_model_path())  # the model finds its machine file
    assert desc.rated_payload_kg == 1000.0 and desc.arm_joints[0] == "slew"


def test_a_contract_model_needs_no_machine_file(tmp_path: Path) -> None:
    bare = tmp_path / "copy.xml"
    bare.write_text(default_model_path().read_text(encoding="utf-8"), encoding="utf-8")
    desc = describe(bare)
    assert desc.is_contract and desc.source is None and desc.rated_payload_kg is None
    assert desc.joint_speed == describe(None).joint_speed  # the contract arm's limits
    assert contract_model_path(desc, tmp_path / "out") == bare.resolve()


def test_a_renamed_model_reads_as_the_same_machine(tmp_path: Path) -> None:
    desc = describe(renamed_model(tmp_path))
    assert not desc.is_contract and desc.chassis == "frame"
    contract = contract_model_path(desc, tmp_path / "out")
    a, b = machine_from_model(contract), machine_from_model()
    for name in ("m_bc", "l1", "l2", "w", "w_front", "m_w", "r_w", "z_c", "x_ca", "y_ca",
                 "z_ca", "d_split"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-6), name
    # MuJoCo writes the compiled principal inertia with 6 significant digits
    np.testing.assert_allclose(a.inertia, b.inertia, rtol=0.0, atol=1e-5 * 2300.0)
    arm_a = load_arm(contract, description=desc)
    arm_b = load_arm()
    q, r = np.array([0.7, 0.5, -0.9, 0.6]), np.eye(3)
    z = np.zeros(3)
    wa = arm_a.wrench_on_chassis(q, np.zeros(4), np.zeros(4), r, z, z, z, z)
    wb = arm_b.wrench_on_chassis(q, np.zeros(4), np.zeros(4), r, z, z, z, z)
    np.testing.assert_allclose(wa, wb, rtol=1e-5, atol=1e-3)


def test_a_machine_file_naming_a_missing_part_says_which(tmp_path: Path) -> None:
    path = renamed_model(tmp_path)
    path.write_text(path.read_text().replace('chassis = "frame"', 'chassis = "body"'))
    with pytest.raises(ConfigError, match=r"names\.chassis = 'body'"):
        contract_model_path(describe(path), tmp_path)
    path.write_text('model = "renamed.xml"\n[names]\nwheels = ["a", "b"]\n')
    with pytest.raises(ConfigError, match=r"names.wheels .*4 names"):
        load_machine_file(path)
    path.write_text('model = "renamed.xml"\n[limits]\nspeed = 1.0\n')
    with pytest.raises(ConfigError, match="unknown key"):
        load_machine_file(path)


def test_a_rated_payload_runs_and_one_over_the_rating_errors_before_running(
        tmp_path: Path) -> None:
    machine = renamed_model(tmp_path, payload_kg=1500.0)
    text = ('[scenario]\nname = "heavy"\ndescription = "d"\nstands_for = "s"\nduration = 1.0\n'
            '[machine]\nmodel = "{model}"\npayload_mass = 1500.0\n'
            '[[timeline]]\nt = 0.0\ntwist = [0.0, 0.0, 0.0]\n')
    ok = tmp_path / "ok.toml"
    ok.write_text(text.format(model=machine.name))
    scenario = load_scenario(ok)
    assert scenario.machine.payload_mass == 1500.0
    shipped = tmp_path / "shipped.toml"
    shipped.write_text(text.replace('model = "{model}"\n', ""))
    with pytest.raises(ConfigError, match=r"machine.payload_mass = 1500.0 .*0 to 1000 kg"):
        load_scenario(shipped)
    with pytest.raises(ValidationError, match="rated payload"):
        Plant(PlantConfig(payload_mass=1500.0))
    plant = Plant(PlantConfig(machine=str(machine), payload_mass=1500.0, settle_time=0.0))
    assert plant.payload_limit == 1500.0
    plant.close()


def test_reset_at_the_machine_ride_height_is_at_rest(tmp_path: Path) -> None:
    """A machine whose chassis rides 0.2 m higher, with 1000 kg: placed at its own ride
    height the tyres touch at t = 0 and no wheel lifts in the first second, with no
    settling at all; after the default settling it stands still."""
    text = default_model_path().read_text(encoding="utf-8")
    text = text.replace('<body name="chassis" pos="0 0 0.45">',
                        '<body name="chassis" pos="0 0 0.65">')
    for c in ("fl", "fr", "rr", "rl"):
        text = text.replace(f'<body name="wheel_{c}" pos="0 0 0">',
                            f'<body name="wheel_{c}" pos="0 0 -0.2">')
    robot = tmp_path / "tall.xml"
    robot.write_text(text, encoding="utf-8")
    scene = scene_with_robot(scene_file("flat"), robot, tmp_path)
    for settle in (0.0, PlantConfig().settle_time):
        plant = Plant(PlantConfig(scene=str(scene), machine=str(robot), payload_mass=1000.0,
                                  settle_time=settle))
        plant.reset()
        z0 = plant.ground_truth().chassis_position[2]
        assert z0 == pytest.approx(0.65, abs=0.01)
        lowest, moved = np.inf, 0.0
        for _ in range(100):  # the first second
            plant.step(Command.stop(4))
            truth = plant.ground_truth()
            lowest = min(lowest, float(truth.wheel_loads.min()))
            moved = max(moved, abs(float(truth.chassis_position[2]) - z0))
        assert lowest > 1000.0
        if settle > 0.0:
            assert moved < 1e-3
        plant.close()


def test_a_narrower_front_track_splits_as_equal_springs_in_the_plant(tmp_path: Path) -> None:
    """Front half-track 0.65 m, rear 0.875 m: the default D = w_f²/(w_f² + w_r²) (eq. T2)
    gives the plant's settled loads with the boom slewed to the side; D = 0.5 does not."""
    robot = narrow_front_model(tmp_path)
    machine = machine_from_model(robot)
    assert machine.w_front == pytest.approx(0.65) and machine.w == pytest.approx(0.875)
    assert machine.d_split == pytest.approx(0.65**2 / (0.65**2 + 0.875**2))
    arm = load_arm(robot)
    scene = scene_with_robot(scene_file("flat"), robot, tmp_path)
    plant = Plant(PlantConfig(scene=str(scene), machine=str(robot), payload_mass=300.0,
                              arm_q0=(1.57, 0.6, -0.8, 0.6), settle_time=3.0))
    obs = plant.reset()
    measured = plant.ground_truth().wheel_loads
    arm.set_payload(300.0)
    state = ChassisState(*angles_from_rotation(obs.rotation), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    wrench = arm.wrench_from_observation(obs)
    springs = wheel_loads(machine, state, wrench).total
    half = wheel_loads(machine.replace(d_split=0.5), state, wrench).total
    assert np.max(np.abs(springs - measured)) < 100.0
    assert np.max(np.abs(half - measured)) > 1000.0
    plant.close()
