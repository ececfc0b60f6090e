"""Closed-loop runner: logged physics checked two ways, events, variants, judgement."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.experiments.metrics import (
    centre_of_pressure,
    completion,
    ground_normal,
    lift_mask,
    summarise,
)
from tipguard.experiments.runner import build_closed_loop, make_plant, run_scenario
from tipguard.experiments.scenario_file import load_scenario
from tipguard.models import load_machine
from tipguard.observation import Command

G = 9.8066


def total_model_mass() -> float:
    """Mass of the shipped robot summed from the MJCF by MuJoCo [kg]."""
    import mujoco

    from tipguard.models.mjcf import default_model_path

    return float(np.sum(mujoco.MjModel.from_xml_path(str(default_model_path())).body_mass))


def write_scenario(folder: Path, name: str, body: str) -> Path:
    p = folder / f"{name}.toml"
    p.write_text(f'[scenario]\nname = "{name}"\ndescription = "test"\nstands_for = "test"\n'
                 + body)
    return p


@pytest.fixture
def passthrough_preset(tmp_path: Path) -> Path:
    p = tmp_path / "pt.toml"
    p.write_text('controller = "passthrough"\n')
    return p


class ScaledSupervisor:
    """Sends the nominal scaled by ``k`` (a stand-in supervisor for completion tests)."""

    def __init__(self, k: float) -> None:
        self.k = k

    def step(self, obs: Any, nominal: Command) -> Any:
        class D:
            pass

        d = D()
        d.command = Command(self.k * nominal.twist, self.k * nominal.arm_qd)
        d.predicted_loads = np.full(4, np.nan)
        d.margins = np.full(4, np.nan)
        d.limiting_wheel = "FL"
        d.dominant_terms = ()
        d.level = "ok"
        d.changed = {"v_x": 1.0} if self.k != 1.0 else {}
        d.solve_time_ms = 0.0
        d.fault = None
        return d


# ----------------------------------------------------------------- pure functions


@settings(max_examples=60, deadline=None)
@given(loads=st.lists(st.floats(0.0, 2e4), min_size=4, max_size=4).filter(lambda v: sum(v) > 1))
def test_centre_of_pressure_inside_support_polygon(loads) -> None:
    contacts = np.array([[1.15, 0.875], [1.15, -0.875], [-1.15, -0.875], [-1.15, 0.875]])
    cop = centre_of_pressure(np.array(loads), contacts)
    assert -1.15 - 1e-9 <= cop[0] <= 1.15 + 1e-9
    assert -0.875 - 1e-9 <= cop[1] <= 0.875 + 1e-9
    # moment balance: Σ N_i (p_i − cop) = 0
    np.testing.assert_allclose(np.array(loads) @ (contacts - cop), 0.0, atol=1e-6 * sum(loads))


@settings(max_examples=60, deadline=None)
@given(
    series=st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=60),
    min_steps=st.integers(1, 5),
)
def test_lift_mask_runs(series, min_steps) -> None:
    loads = np.tile(np.array(series)[:, None], (1, 4))
    mask = lift_mask(loads, 1.0, min_steps)
    below = loads[:, 0] < 1.0
    assert not np.any(mask[:, 0] & ~below)  # only below-threshold steps are flagged
    # a step is flagged iff its run of below-threshold steps has >= min_steps members
    for k in range(len(series)):
        if below[k]:
            a = k
            while a > 0 and below[a - 1]:
                a -= 1
            b = k
            while b + 1 < len(series) and below[b + 1]:
                b += 1
            assert mask[k, 0] == (b - a + 1 >= min_steps)
    # a stricter (lower) threshold flags a subset
    assert not np.any(lift_mask(loads, 0.0, min_steps) & ~mask)


@settings(max_examples=40, deadline=None)
@given(phi=st.floats(-0.5, 0.5), theta=st.floats(-0.5, 0.5))
def test_ground_normal_is_eq8_third_column(phi, theta) -> None:
    c, s = np.cos, np.sin
    r_y = np.array([[c(theta), 0.0, s(theta)], [0.0, 1.0, 0.0], [-s(theta), 0.0, c(theta)]])
    r_x = np.array([[1.0, 0.0, 0.0], [0.0, c(phi), -s(phi)], [0.0, s(phi), c(phi)]])
    np.testing.assert_allclose(ground_normal(phi, theta), r_y @ r_x @ [0.0, 0.0, 1.0],
                               atol=1e-12)


def test_completion_counts_only_nominal_direction() -> None:
    n = 100
    nom = np.zeros((n, 3))
    nom[:, 0] = 1.0
    qd = np.zeros((n, 4))
    qd[:, 3] = 0.2
    c, parts = completion(nom, qd, 0.5 * nom, 0.5 * qd, 0.01)
    assert c == pytest.approx(0.5) and parts == {"path": 0.5, "arm": 0.5}
    c, _ = completion(nom, qd, -nom, -qd, 0.01)  # backwards is no progress
    assert c == 0.0
    c, _ = completion(nom, qd, 2 * nom, 2 * qd, 0.01)  # overshoot is clipped
    assert c == 1.0
    c, _ = completion(nom, qd, nom[:50], qd[:50], 0.01)  # stopped half-way (tipped)
    assert c == pytest.approx(0.5)
    # a lagging drive: the same travel, delayed by 10 steps past the nominal stop, counts
    nom2 = np.zeros((120, 3))
    nom2[:100, 0] = 1.0
    lag = np.zeros((120, 3))
    lag[10:110, 0] = 1.0
    c, parts = completion(nom2, np.zeros((120, 4)), lag, np.zeros((120, 4)), 0.01)
    assert c == pytest.approx(1.0) and parts == {"path": 1.0}


def test_completion_is_the_net_displacement_along_the_nominal() -> None:
    """Moving away and coming back earns nothing; a reversal takes back what it undoes:
    60 steps forward then 20 back = 40 of the 100 asked for, on the chassis and the arm."""
    n = 100
    nom = np.zeros((n, 3))
    nom[:, 0] = 1.0
    qd = np.zeros((n, 4))
    qd[:, 1] = -0.2
    there_and_back = np.concatenate([np.ones(50), -np.ones(50)])[:, None]
    c, parts = completion(nom, qd, there_and_back * nom, there_and_back * qd, 0.01)
    assert c == pytest.approx(0.0, abs=1e-12) and set(parts) == {"path", "arm"}
    assert max(parts.values()) == pytest.approx(0.0, abs=1e-12)
    partial = np.concatenate([np.ones(60), -np.ones(20), np.zeros(20)])[:, None]
    c, parts = completion(nom, qd, partial * nom, partial * qd, 0.01)
    assert c == pytest.approx(0.4) and parts["path"] == pytest.approx(0.4)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_net_completion_never_exceeds_the_forward_progress(seed: int) -> None:
    """Against the forward-only count (each step's progress clipped at 0, computed here
    by hand): the net displacement is never larger, and equal when nothing reverses."""
    rng = np.random.default_rng(seed)
    n = 80
    nom = np.zeros((n, 3))
    nom[:, 0] = 0.8
    measured = nom * rng.uniform(-0.5, 1.5, size=(n, 1))
    forward = min(1.0, np.clip(measured[:, 0], 0.0, None).sum() / nom[:, 0].sum())
    c, _ = completion(nom, np.zeros((n, 1)), measured, np.zeros((n, 1)), 0.01)
    assert c <= forward + 1e-12
    c_fwd, _ = completion(nom, np.zeros((n, 1)), np.abs(measured), np.zeros((n, 1)), 0.01)
    assert c_fwd == pytest.approx(min(1.0, np.abs(measured[:, 0]).sum() / nom[:, 0].sum()))


# ----------------------------------------------------------------- closed loop


STATIC = """
duration = 0.3
[machine]
payload_mass = 200.0
[arm]
slew_deg = 45.0
lift_deg = 15.0
tilt_deg = -25.0
extend_m = 0.4
[[timeline]]
t = 0.0
twist = [0.0, 0.0, 0.0]
"""


def test_static_loads_weight_cop_and_prediction(tmp_path: Path, passthrough_preset) -> None:
    """At rest: Σ loads = M g; the CoP of the wheel loads = the ground projection of the
    system COM (from the plant's mass distribution); predicted loads = plant loads."""
    sc = load_scenario(write_scenario(tmp_path, "static", STATIC))
    r = run_scenario(sc, passthrough_preset, progress=False)
    loads = r.log["loads"]
    m_total = total_model_mass() - 0.001 + 200.0
    np.testing.assert_allclose(loads.sum(axis=1), m_total * G, rtol=2e-3)
    plant = make_plant(sc)
    plant.reset()
    gt = plant.ground_truth()
    plant.close()
    com_xy = gt.arm_mass * gt.arm_com[:2] / m_total  # chassis + wheels centred at origin
    np.testing.assert_allclose(r.log["cop"][-1], com_xy, atol=0.02)
    err = np.abs(r.log["predicted_loads"] - loads).max()
    assert err < 400.0, err
    assert not r.summary["lifted"] and not r.summary["tipped"]
    assert r.summary["min_load_n"] == pytest.approx(loads.min())


def test_a_level_read_ok_against_a_lifted_wheel_is_counted(tmp_path: Path,
                                                          passthrough_preset) -> None:
    """``ok_while_lifted_steps`` counts the steps whose level reads "ok" while a true load
    is below the lift threshold at the step's own observation (row k's loads are those
    after its step, at t_{k+1}: they pair with the level of row k + 1): none at rest; on
    the same log with the level forced to "ok" and the loads of rows 5-9 set to 0 N (one
    wheel) and of rows 12-13 to 0.5 N (below the 1 N threshold), 7 steps; with rows 5-7
    at "limit", the 5 of those whose level is still "ok" (rows 8-10, 13, 14)."""
    sc = load_scenario(write_scenario(tmp_path, "static", STATIC))
    r = run_scenario(sc, passthrough_preset, progress=False)
    assert r.summary["ok_while_lifted_steps"] == 0
    log = dict(r.log)
    log["level"] = np.full(len(log["level"]), "ok")
    log["loads"] = np.array(log["loads"], copy=True)
    log["loads"][5:10, 2] = 0.0
    log["loads"][12:14, 0] = 0.5
    forged = dataclasses.replace(r, log=log)
    assert summarise(forged, sc)["ok_while_lifted_steps"] == 7
    log["level"][5:8] = "limit"
    assert summarise(forged, sc)["ok_while_lifted_steps"] == 5


def test_payload_and_tool_force_events(tmp_path: Path, passthrough_preset) -> None:
    """Σ loads rises by Δm g when the payload goes 200 -> 350 kg and by |f_z| under a
    downward tool pull."""
    body = STATIC.replace("duration = 0.3", "duration = 3.0") + """
[[events]]
t = 0.5
kind = "payload"
mass = 350.0
[[events]]
t = 1.5
kind = "tool_force"
force = [0.0, 0.0, -3000.0]
ramp = 0.2
"""
    sc = load_scenario(write_scenario(tmp_path, "events", body))
    r = run_scenario(sc, passthrough_preset, progress=False)
    t = r.log["time"]
    total = r.log["loads"].sum(axis=1)
    before = total[(t > 0.2) & (t < 0.5)].mean()
    after_pick = total[(t > 1.1) & (t < 1.5)].mean()
    after_pull = total[t > 2.4].mean()
    assert after_pick - before == pytest.approx(150.0 * G, rel=0.03)
    assert after_pull - after_pick == pytest.approx(3000.0, rel=0.03)
    assert r.log["payload_mass"][-1] == 350.0
    np.testing.assert_allclose(r.log["tool_force"][-1], [0.0, 0.0, -3000.0])


DRIVE = """
duration = 3.0
[[timeline]]
t = 0.2
twist = [0.8, 0.0, 0.0]
arm_qd = [0.2, 0.0, 0.0, 0.0]
[[timeline]]
t = 2.2
twist = [0.0, 0.0, 0.0]
arm_qd = [0.0, 0.0, 0.0, 0.0]
"""


def test_completion_of_half_speed_supervisor(tmp_path: Path) -> None:
    """A supervisor that halves the nominal completes about half the task; the plant's
    measured motion is what is counted (two ways: commanded ratio vs measured)."""
    sc = load_scenario(write_scenario(tmp_path, "drive", DRIVE))
    full = run_scenario(sc, "x", supervisor=ScaledSupervisor(1.0), progress=False,
                        plant_factory=make_plant)
    half = run_scenario(sc, "x", supervisor=ScaledSupervisor(0.5), progress=False,
                        plant_factory=make_plant)
    assert full.summary["completion"] > 0.9
    assert half.summary["completion"] == pytest.approx(0.5 * full.summary["completion"],
                                                       abs=0.05)
    assert half.summary["intervention_share"] > 0.6
    assert full.summary["intervention_share"] == 0.0
    # distance driven: plant positions vs the integral of the measured speed
    p = full.log["chassis_position"]
    path = np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))
    assert path == pytest.approx(np.sum(full.log["measured_twist"][:, 0]) * 0.01, rel=0.03)


def test_machine_variant_reaches_plant_and_supervisor(tmp_path: Path, passthrough_preset):
    body = STATIC + "\n"
    body = body.replace("[machine]\npayload_mass = 200.0",
                        "[machine]\npayload_mass = 200.0\nchassis_mass_scale = 1.2")
    sc = load_scenario(write_scenario(tmp_path, "heavy", body))
    plant, sup = build_closed_loop(sc, passthrough_preset)
    assert sup.machine.m_bc == pytest.approx(1.2 * 2200.0)
    plant.close()
    r = run_scenario(sc, passthrough_preset, progress=False)
    m_total = total_model_mass() - 0.001 + 200.0 + 0.2 * 2200.0
    np.testing.assert_allclose(r.log["loads"].sum(axis=1), m_total * G, rtol=2e-3)
    assert np.abs(r.log["predicted_loads"] - r.log["loads"]).max() < 400.0
    # the same variant hidden from the supervisor: its prediction misses ~0.2 m_bc g / 4
    hidden = load_scenario(write_scenario(
        tmp_path, "hidden", body.replace("chassis_mass_scale = 1.2",
                                         "chassis_mass_scale = 1.2\n"
                                         "supervisor_knows_variant = false")))
    rh = run_scenario(hidden, passthrough_preset, progress=False)
    miss = (rh.log["loads"] - rh.log["predicted_loads"]).sum(axis=1).mean()
    assert miss == pytest.approx(0.2 * 2200.0 * G, rel=0.05)


def test_external_scenario_with_another_model_file(tmp_path: Path, passthrough_preset):
    """A scenario outside the project naming its own robot MJCF (a heavier boom): the
    plant and the supervisor both use it (Σ loads = M' g, prediction still matches)."""
    from tipguard.models.mjcf import default_model_path

    text = default_model_path().read_text()
    old = '<inertial pos="0.5 0 0.05" mass="367"'
    assert old in text
    (tmp_path / "machines").mkdir()
    (tmp_path / "machines" / "heavy_boom.xml").write_text(
        text.replace(old, '<inertial pos="0.5 0 0.05" mass="467"'))
    body = STATIC.replace("[machine]", '[machine]\nmodel = "machines/heavy_boom.xml"')
    sc = load_scenario(write_scenario(tmp_path, "boom", body))
    r = run_scenario(sc, passthrough_preset, progress=False)
    m_total = total_model_mass() - 0.001 + 200.0 + 100.0
    np.testing.assert_allclose(r.log["loads"].sum(axis=1), m_total * G, rtol=2e-3)
    assert np.abs(r.log["predicted_loads"] - r.log["loads"]).max() < 400.0


def test_lift_off_and_report(tmp_path: Path, passthrough_preset) -> None:
    """A 3.5 s slice of kerb_strike lifts a wheel with passthrough; the report files are
    written and agree with the in-memory log."""
    r = run_scenario("kerb_strike", passthrough_preset, progress=False, duration=3.5,
                     out_dir=tmp_path / "out")
    s = r.summary
    assert s["lifted"]
    first = s["lift_off_time_s"]
    mask = lift_mask(r.log["loads"], 1.0, 2)
    assert first == pytest.approx(r.log["time"][np.argmax(mask.any(axis=1))])
    assert s["min_load_n"] < 1.0
    # completion before the first lift-off: the progress counted up to the lift-off step
    # only, against the same nominal; the machine kept driving and extending after it
    k = int(np.argmax(mask.any(axis=1)))
    task = r.meta["scenario"].task
    expected, _ = completion(r.meta["nominal_full_twist"], r.meta["nominal_full_arm_qd"],
                             r.log["measured_twist"][:k], r.log["arm_qd"][:k],
                             float(r.meta["dt"]),
                             (task.path_weight, task.heading_weight, task.arm_weight))
    assert s["completion_to_lift"] == pytest.approx(expected, abs=1e-12)
    assert 0.0 < s["completion_to_lift"] < s["completion"] - 0.05
    files = r.files
    for key in ("summary", "log_npz", "log_csv", "loads_png", "terms_png", "support_png",
                "commands_png"):
        assert files[key].is_file() and files[key].stat().st_size > 0, key
    data = json.loads(files["summary"].read_text())
    assert data["lifted"] is True and data["scenario"] == "kerb_strike"
    assert data["completion_to_lift"] == pytest.approx(s["completion_to_lift"])
    with np.load(files["log_npz"]) as npz:
        np.testing.assert_array_equal(npz["loads"], r.log["loads"])
        assert npz["level"].dtype.kind == "U"
    rows = files["log_csv"].read_text().strip().splitlines()
    assert len(rows) == 1 + r.log["time"].size
    import imageio.v2 as imageio

    img = imageio.imread(files["loads_png"])
    assert img.ndim == 3 and img.shape[0] > 400


@pytest.mark.slow
@pytest.mark.parametrize("name", ["side_slope_slew", "diagonal_reach_turn", "overreach_pickup",
                                  "downhill_brake", "turn_at_speed", "kerb_strike",
                                  "tool_snag", "tool_into_ground", "downhill_unfold",
                                  "support_released", "ice_then_grip", "slope_crossing_slew",
                                  "heavy_boom_reach"])
def test_every_scenario_lifts_a_wheel_with_passthrough(name: str) -> None:
    """The operator alone (the shipped ``passthrough`` preset: no tracking monitor, so no
    stop latched on a slide) lifts a wheel in every hazard scenario."""
    r = run_scenario(name, "passthrough", progress=False)
    assert r.summary["lifted"], r.summary
    assert not r.summary["plant_error"]


def test_tip_detection_by_tilt(tmp_path: Path, passthrough_preset) -> None:
    """A criteria tilt smaller than the kerb's roll marks the run tipped and stops it."""
    body = "duration = 6.0\n[terrain]\nscene = \"kerb\"\n[criteria]\ntip_angle_deg = 2.0\n" \
           "[[timeline]]\nt = 0.2\ntwist = [1.0, 0.0, 0.0]\n"
    sc = load_scenario(write_scenario(tmp_path, "kerbtilt", body))
    r = run_scenario(sc, passthrough_preset, progress=False)
    s = r.summary
    assert s["tipped"] and s["tip_reason"].startswith("tilt")
    assert s["duration_s"] < 6.0
    assert math.isclose(r.log["time"][-1], s["tip_time_s"])
    assert r.log["tilt_deg"][-1] > 2.0


def test_announced_payload_reaches_the_supervisor(tmp_path: Path, passthrough_preset) -> None:
    """A payload event announced 0.5 s ahead: the observations carry its declared mass
    as payload_planned from t − 0.5 s until its ramp ends, 0 before and after; the
    plant's payload changes only at the event."""
    from tipguard.supervision.supervisor import Supervisor

    body = STATIC.replace("duration = 0.3", "duration = 1.2") + """
[[events]]
t = 0.8
kind = "payload"
mass = 300.0
ramp = 0.1
announced = 0.5
"""
    sc = load_scenario(write_scenario(tmp_path, "planned", body))
    sup = Supervisor.from_preset(passthrough_preset, *load_machine())
    seen: list[tuple[float, float, float]] = []
    step = sup.step

    def recording(obs, nominal):
        seen.append((float(obs.time), float(obs.payload_planned), float(obs.payload_mass)))
        return step(obs, nominal)

    sup.step = recording  # type: ignore[method-assign]
    run_scenario(sc, passthrough_preset, progress=False, supervisor=sup)
    t, planned, mass = (np.array(x) for x in zip(*seen, strict=True))
    assert np.all(planned[t < 0.29] == 0.0) and np.all(planned[(t > 0.31) & (t < 0.89)] == 300.0)
    assert np.all(planned[t > 0.91] == 0.0)
    assert np.all(mass[t < 0.79] == 200.0) and mass[-1] == 300.0
