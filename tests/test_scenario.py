"""Scenario schema: strict validation, timeline semantics, variants."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ConfigError
from tipguard.experiments.scenario import randomise
from tipguard.experiments.scenario_file import (
    available_scenarios,
    find_scenario,
    load_scenario,
    parse_scenario,
)

REQUIRED_SCENARIOS = {
    "side_slope_slew", "diagonal_reach_turn", "overreach_pickup", "downhill_brake",
    "turn_at_speed", "kerb_strike", "tool_snag",
}

MINIMAL = """
[scenario]
name = "mini"
description = "d"
stands_for = "s"
duration = 4.0

[[timeline]]
t = 1.0
twist = [1.0, 0.0, 0.0]
arm_qd = [0.0, 0.0, 0.0, 0.0]

[[timeline]]
t = 3.0
twist = [0.0, 0.0, 0.5]
arm_qd = [0.2, 0.0, 0.0, 0.1]
ramp = true
"""


def doc(text: str = MINIMAL) -> dict:
    return tomllib.loads(text)


def test_all_required_scenarios_ship_and_validate() -> None:
    names = set(available_scenarios())
    assert REQUIRED_SCENARIOS <= names
    for name in names:
        s = load_scenario(name)
        assert s.name == name
        assert s.stands_for and s.description
        assert s.timeline, name
        assert len(s.arm_q0) == len(s.arm_joints)
        # something must move, or the scenario tests nothing
        assert any(any(e.twist) or any(e.arm_qd) for e in s.timeline), name


def test_minimal_defaults() -> None:
    s = parse_scenario(doc())
    assert s.default_controller == "tof_mpc"
    assert s.terrain.scene == "flat"
    assert s.n_steps == 400
    assert s.criteria.lift_threshold_n == 1.0 and s.criteria.lift_min_steps == 2


@pytest.mark.parametrize(
    ("table", "key", "value", "field"),
    [
        ("scenario", "colour", '"red"', "scenario.colour"),
        ("scenario", "duration", "-1.0", "scenario.duration"),
        ("scenario", "duration", '"long"', "scenario.duration"),
        ("scenario", "seed", "1.5", "scenario.seed"),
        ("scenario", "name", '"bad name!"', "scenario.name"),
        ("terrain", "scene", '"moon"', "terrain.scene"),
        ("terrain", "friction", "0.0", "terrain.friction"),
        ("terrain", "slope_phi_deg", "5.0", "terrain.slope_phi_deg"),  # flat scene
        ("machine", "payload_mass", "-3", "machine.payload_mass"),
        ("machine", "chassis_mass_scale", "true", "machine.chassis_mass_scale"),
        ("machine", "model", '"no/such/file.xml"', "machine.model"),
        ("arm", "lift_deg", "120", "arm.lift_deg"),
        ("arm", "elbow_deg", "1", "arm.elbow_deg"),
        ("task", "path_weight", "-1", "task.path_weight"),
        ("criteria", "lift_min_steps", "0", "criteria.lift_min_steps"),
    ],
)
def test_bad_values_name_file_field_value(table: str, key: str, value: str, field: str) -> None:
    d = doc()
    d.setdefault(table, {})[key] = tomllib.loads(f"x = {value}")["x"]
    with pytest.raises(ConfigError) as info:
        parse_scenario(d, "my/file.toml")
    err = info.value
    assert err.path == "my/file.toml"
    assert err.field == f"my/file.toml: {field}"
    assert "my/file.toml" in str(err) and field in str(err) and "expected" in str(err)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["timeline"][1].__setitem__("t", 0.5), "timeline[1].t"),
        (lambda d: d["timeline"][0].__setitem__("twist", [1.0, 0.0]), "timeline[0].twist"),
        (lambda d: d["timeline"][0].__setitem__("twist", [9.0, 0.0, 0.0]), "timeline[0].twist"),
        (lambda d: d["timeline"][0].__setitem__("twist", [0.0, 0.0, 3.0]), "timeline[0].twist"),
        (lambda d: d["timeline"][0].__setitem__("arm_qd", [0, 0, 0]), "timeline[0].arm_qd"),
        (lambda d: d["timeline"][0].__setitem__("ramp", True), "timeline[0].ramp"),
        (lambda d: d["timeline"][0].__setitem__("speed", 1), "timeline[0].speed"),
        (lambda d: d["timeline"][0].__setitem__("t", 99.0), "timeline[0].t"),
        (lambda d: d.__setitem__("events", [{"t": 1.0, "kind": "meteor"}]), "events[0].kind"),
        (lambda d: d.__setitem__("events", [{"t": 1.0, "kind": "payload"}]), "events[0].mass"),
        (lambda d: d.__setitem__("events", [{"t": 1.0, "kind": "friction", "mu": 0.5,
                                             "mass": 3}]), "events[0].mass"),
        (lambda d: d.__setitem__("events", [{"t": 2.0, "kind": "friction", "mu": 0.5},
                                            {"t": 1.0, "kind": "friction", "mu": 0.4}]),
         "events[1].t"),
        (lambda d: d.__setitem__("events", [{"t": 1.0, "kind": "payload", "mass": 500.0,
                                             "announced": 1.5}]), "events[0].announced"),
        (lambda d: d.__setitem__("events", [{"t": 1.0, "kind": "friction", "mu": 0.5,
                                             "announced": 0.5}]), "events[0].announced"),
        (lambda d: d.__setitem__("extras", {}), "extras"),
        (lambda d: d.__setitem__("terrain", 3), "terrain"),
    ],
)
def test_bad_timeline_and_events(mutate, field: str) -> None:
    d = doc()
    mutate(d)
    with pytest.raises(ConfigError) as info:
        parse_scenario(d, "f.toml")
    assert info.value.field == f"f.toml: {field}"


def test_missing_scenario_table_and_name() -> None:
    with pytest.raises(ConfigError, match=r"\[scenario\]"):
        parse_scenario({}, "f.toml")
    d = doc()
    del d["scenario"]["name"]
    with pytest.raises(ConfigError, match=r"scenario\.name"):
        parse_scenario(d, "f.toml")


def test_bad_toml_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("[scenario\nname = 1\n")
    with pytest.raises(ConfigError, match="valid TOML") as info:
        load_scenario(p)
    assert str(p) in str(info.value)
    with pytest.raises(ConfigError, match="not found"):
        load_scenario("no_such_scenario_name")


def test_timeline_piecewise_constant_and_ramp() -> None:
    s = parse_scenario(doc())
    tw, qd = s.command_at(0.5)
    assert np.all(tw == 0) and np.all(qd == 0)
    tw, _ = s.command_at(1.0)
    np.testing.assert_allclose(tw, [1.0, 0.0, 0.0])
    tw, qd = s.command_at(2.0)  # half-way along the ramp to entry 1
    np.testing.assert_allclose(tw, [0.5, 0.0, 0.25])
    np.testing.assert_allclose(qd, [0.1, 0.0, 0.0, 0.05])
    tw, qd = s.command_at(3.5)
    np.testing.assert_allclose(tw, [0.0, 0.0, 0.5])
    np.testing.assert_allclose(qd, [0.2, 0.0, 0.0, 0.1])


def test_omitted_fields_keep_previous_value() -> None:
    d = doc()
    del d["timeline"][1]["arm_qd"]
    d["timeline"][1]["ramp"] = False
    s = parse_scenario(d)
    assert s.timeline[1].arm_qd == s.timeline[0].arm_qd


@settings(max_examples=25, deadline=None)
@given(
    times=st.lists(st.floats(0.0, 9.0), min_size=1, max_size=6, unique=True),
    values=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    ramps=st.lists(st.booleans(), min_size=6, max_size=6),
)
def test_timeline_integral_two_ways(times, values, ramps) -> None:
    """∫ v_x dt by fine sampling of command_at equals the exact piecewise
    constant/trapezoid sum over the breakpoints."""
    times = sorted(times)
    entries = [{"t": t, "twist": [values[i], 0.0, 0.0], "arm_qd": [0.0] * 4,
                "ramp": bool(ramps[i]) and i > 0} for i, t in enumerate(times)]
    d = doc()
    d["scenario"]["duration"] = 10.0
    d["timeline"] = entries
    s = parse_scenario(d)
    exact = 0.0
    for i, e in enumerate(entries):
        t_end = entries[i + 1]["t"] if i + 1 < len(entries) else 10.0
        v0 = e["twist"][0]
        if i + 1 < len(entries) and entries[i + 1]["ramp"]:
            exact += 0.5 * (v0 + entries[i + 1]["twist"][0]) * (t_end - e["t"])
        else:
            exact += v0 * (t_end - e["t"])
    n = 10000
    ts = (np.arange(n) + 0.5) * (10.0 / n)
    numeric = sum(s.command_at(t)[0][0] for t in ts) * (10.0 / n)
    assert numeric == pytest.approx(exact, abs=1e-2)  # midpoint rule, <= 6 jumps


def test_tool_force_ramp() -> None:
    d = doc()
    d["events"] = [{"t": 1.0, "kind": "tool_force", "force": [0.0, 1000.0, -2000.0],
                    "ramp": 0.5},
                   {"t": 3.0, "kind": "tool_force", "force": [0.0, 0.0, 0.0]}]
    s = parse_scenario(d)
    np.testing.assert_allclose(s.tool_force_at(0.9), 0.0)
    np.testing.assert_allclose(s.tool_force_at(1.25), [0.0, 500.0, -1000.0])
    np.testing.assert_allclose(s.tool_force_at(2.0), [0.0, 1000.0, -2000.0])
    np.testing.assert_allclose(s.tool_force_at(3.0), 0.0)


def test_payload_ramp() -> None:
    d = doc()
    d["machine"] = {"payload_mass": 100.0}
    d["events"] = [{"t": 1.0, "kind": "payload", "mass": 500.0, "ramp": 1.0},
                   {"t": 3.0, "kind": "payload", "mass": 0.0}]
    s = parse_scenario(d)
    assert s.payload_at(0.5) == 100.0
    assert s.payload_at(1.5) == pytest.approx(300.0)
    assert s.payload_at(2.5) == 500.0
    assert s.payload_at(3.0) == 0.0


def test_planned_payload_window() -> None:
    """A payload announced 2 s ahead is planned from t − 2 s until its ramp ends; the
    declaration (``declared_mass``) is what is announced; unannounced events are not."""
    d = doc()
    d["events"] = [{"t": 3.0, "kind": "payload", "mass": 500.0, "ramp": 0.5,
                    "announced": 2.0, "declared_mass": 450.0},
                   {"t": 4.0, "kind": "payload", "mass": 800.0}]
    s = parse_scenario(d)
    assert s.planned_payload_at(0.9) == 0.0
    assert s.planned_payload_at(1.0) == 450.0
    assert s.planned_payload_at(3.2) == 450.0
    assert s.planned_payload_at(3.5) == 0.0
    assert s.planned_payload_at(4.0) == 0.0


def test_arm_angles_in_degrees_become_radians() -> None:
    d = doc()
    d["arm"] = {"slew_deg": 90.0, "lift_deg": 30.0, "tilt_deg": -45.0, "extend_m": 0.5}
    s = parse_scenario(d)
    np.testing.assert_allclose(s.arm_q0, [math.pi / 2, math.pi / 6, -math.pi / 4, 0.5])


def test_external_scenario_with_relative_model(tmp_path: Path) -> None:
    from tipguard.models.mjcf import default_model_path

    model = tmp_path / "models" / "big.xml"
    model.parent.mkdir()
    model.write_text("<mujoco/>")
    p = tmp_path / "mine.toml"
    p.write_text(MINIMAL + '\n[machine]\nmodel = "models/big.xml"\n')
    with pytest.raises(ConfigError, match="missing: chassis"):
        load_scenario(p)
    model.write_text("<mujoco><worldbody>")
    with pytest.raises(ConfigError, match="well-formed"):
        load_scenario(p)
    model.write_text(default_model_path().read_text())
    p = tmp_path / "mine.toml"
    p.write_text(MINIMAL + '\n[machine]\nmodel = "models/big.xml"\nchassis_mass_scale = 1.2\n'
                 '[machine.body_mass_scale]\nboom = 1.1\n')
    s = load_scenario(p)
    assert s.machine.model == model.resolve()
    assert s.machine.chassis_mass_scale == 1.2
    assert s.machine.body_mass_scale == (("boom", 1.1),)
    assert s.is_variant
    assert find_scenario(p) == p
    p.write_text(MINIMAL + '\n[machine]\nmodel = "models/big.xml"\n'
                 '[machine.body_mass_scale]\nbogie = 1.1\n')
    with pytest.raises(ConfigError, match=r"machine\.body_mass_scale\.bogie"):
        load_scenario(p)


def test_randomise_is_deterministic_and_bounded() -> None:
    base = load_scenario("side_slope_slew")
    assert randomise(base, 0) is base
    a, b = randomise(base, 3), randomise(base, 3)
    assert a == b
    c = randomise(base, 4)
    assert c != a
    for v in (a, c):
        if base.terrain.friction is not None:
            assert abs(v.terrain.friction / base.terrain.friction - 1) <= 0.15 + 1e-12
        assert abs(v.terrain.slope_phi_deg - base.terrain.slope_phi_deg) <= 1.5 + 1e-12
        if base.machine.payload_mass:
            assert abs(v.machine.payload_mass / base.machine.payload_mass - 1) <= 0.15 + 1e-12
        assert v.timeline == base.timeline
