"""The reliability campaign: statistics, bookkeeping, the command, and real runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.experiments.campaign import (
    IDLE_SLIDE_M,
    STANDING_MIN_LOAD_N,
    build_variant_plant,
    campaign_jobs,
    idle_drift,
    idle_lifts,
    idle_run,
    idle_scenario,
    intensify,
    margin_consumed,
    rest_min_load,
    run_campaign,
    run_variant,
    standing_variant,
    write_json,
)
from tipguard.experiments.campaign_config import (
    HAZARDOUS_SCENARIOS,
    QUICK_DURATIONS,
    REACH_AND_DRIVE_SCENARIOS,
    CampaignConfig,
)
from tipguard.experiments.campaign_summary import (
    clopper_pearson_upper,
    format_table,
    summarise_campaign,
)
from tipguard.experiments.perturbation import scripted_variant
from tipguard.experiments.scenario_file import load_scenario


# --------------------------------------------------------------------------- statistics
@pytest.mark.parametrize("n", [1, 2, 10, 30, 100, 300, 1000])
def test_zero_failures_bound_is_the_closed_form(n: int) -> None:
    assert clopper_pearson_upper(0, n) == pytest.approx(1.0 - 0.05 ** (1.0 / n), rel=1e-12)
    if n >= 100:
        assert clopper_pearson_upper(0, n) == pytest.approx(3.0 / n, rel=0.02)  # rule of 3


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n - 1), st.just(n))),
       st.sampled_from([0.9, 0.95, 0.99]))
def test_bound_equals_the_beta_quantile(kn: tuple[int, int], confidence: float) -> None:
    """Two independent ways: bisection on the binomial CDF vs the Beta(k+1, n−k) quantile."""
    from scipy.stats import beta, binom

    k, n = kn
    ub = clopper_pearson_upper(k, n, confidence)
    assert ub == pytest.approx(beta.ppf(confidence, k + 1, n - k), rel=1e-9, abs=1e-12)
    assert binom.cdf(k, n, ub) == pytest.approx(1.0 - confidence, rel=1e-6)
    assert k / n < ub <= 1.0
    if k + 1 < n:
        assert clopper_pearson_upper(k + 1, n, confidence) > ub


def test_bound_coverage_by_simulation() -> None:
    """The bound covers the true rate in >= 95 % of simulated campaigns (p = 2 %, n = 300)."""
    rng = np.random.default_rng(0)
    p, n = 0.02, 300
    ks = rng.binomial(n, p, 2000)
    ubs = {k: clopper_pearson_upper(int(k), n) for k in set(ks.tolist())}
    covered = np.mean([ubs[k] >= p for k in ks])
    assert covered >= 0.95


@pytest.mark.parametrize("k,n,conf", [(-1, 10, 0.95), (11, 10, 0.95), (0, 0, 0.95),
                                      (0, 10, 1.0), (1.5, 10, 0.95)])
def test_bound_rejects_bad_input(k, n, conf) -> None:
    with pytest.raises(ValidationError):
        clopper_pearson_upper(k, n, conf)
    assert clopper_pearson_upper(10, 10) == 1.0


def test_margin_consumed() -> None:
    assert margin_consumed(2000.0, 2000.0) == 0.0
    assert margin_consumed(0.0, 2000.0) == 1.0
    assert margin_consumed(3000.0, 2000.0) == -0.5
    assert math.isnan(margin_consumed(float("nan"), 2000.0))


# --------------------------------------------------------------------------- bookkeeping
def test_variants_are_reproducible_and_cycle_the_scenarios() -> None:
    cfg = CampaignConfig(variants=9, seed=4)
    again = CampaignConfig(variants=9, seed=4)
    assert [cfg.variant(v) for v in range(9)] == [again.variant(v) for v in range(9)]
    assert [cfg.variant(v)[0] for v in range(9)] == \
        [HAZARDOUS_SCENARIOS[v % len(HAZARDOUS_SCENARIOS)] for v in range(9)]
    assert cfg.variant(0)[1] != CampaignConfig(seed=5).variant(0)[1]
    chunk = CampaignConfig(variants=4, seed=4, first_variant=5)
    assert [chunk.variant(v) for v in chunk.indices] == [cfg.variant(v) for v in range(5, 9)]


def test_jobs_and_labels() -> None:
    cfg = CampaignConfig(scenarios=("kerb_strike",), controllers=("tof_mpc", "passthrough"),
                         variants=3, estimator="both", quick=True, sized_margins=True)
    assert cfg.run_labels() == ("passthrough", "tof_mpc", "tof_mpc+est")
    jobs = campaign_jobs(cfg)
    assert len(jobs) == 9
    assert all(j.duration == QUICK_DURATIONS["kerb_strike"] for j in jobs)
    assert [j.estimator for j in jobs[:3]] == [False, False, True]
    assert [j.sized_margins for j in jobs[:3]] == [False, False, True]
    assert len({j.perturbation for j in jobs}) == 3
    # the jobs carry the preset texts; repeatable ones have the solver's iteration budget
    assert all(j.preset_text for j in jobs)
    assert "deadline_fraction = 0.8" in jobs[1].preset_text
    again = campaign_jobs(CampaignConfig(scenarios=("kerb_strike",), variants=1,
                                         repeatable=True))
    assert "deadline_fraction = 0.0" in again[1].preset_text
    assert "time_limit_ms = 10000.0" in again[1].preset_text


@pytest.mark.parametrize("kwargs,field", [
    ({"variants": 0}, "CampaignConfig.variants"),
    ({"estimator": "maybe"}, "CampaignConfig.estimator"),
    ({"scenarios": ()}, "CampaignConfig.scenarios"),
    ({"seed": -1}, "CampaignConfig.seed"),
    ({"first_variant": -2}, "CampaignConfig.first_variant"),
    ({"repeatable": "yes"}, "CampaignConfig.repeatable"),
    ({"quick": 1}, "CampaignConfig.quick"),
])
def test_config_validation(kwargs, field) -> None:
    with pytest.raises(ValidationError) as exc:
        CampaignConfig(**kwargs)
    assert exc.value.field == field


def test_intensify_scales_payloads_and_tool_forces() -> None:
    snag = load_scenario("tool_snag")
    hard = intensify(snag, 1.4)
    assert hard.machine.payload_mass == pytest.approx(1.4 * snag.machine.payload_mass)
    np.testing.assert_allclose(hard.tool_force_at(5.0), 1.4 * snag.tool_force_at(5.0))
    pick = intensify(load_scenario("overreach_pickup"), 1.4)
    assert [ev.mass for ev in pick.events if ev.kind == "payload"] == [1000.0]  # clipped
    assert intensify(snag, 1.0) is snag


def _rec(v: int, controller: str, lifted: bool = False, tipped: bool = False,
         completion: float = 1.0, min_load: float = 1500.0, error: str = "") -> dict:
    return {"variant": v, "controller": controller, "scenario": "s", "lifted": lifted,
            "tipped": tipped, "completion": completion, "min_load_n": min_load,
            "margin_consumed": margin_consumed(min_load, 2000.0), "error": error,
            "first_fault": ""}


def test_summary_counts_and_json_schema(tmp_path) -> None:
    cfg = CampaignConfig(controllers=("tof_mpc",), variants=10)
    recs = [_rec(v, "passthrough", lifted=v != 3, min_load=0.0) for v in range(10)]
    recs += [_rec(v, "tof_mpc", lifted=v == 1, tipped=v == 1, completion=0.5 + 0.05 * v,
                  min_load=0.0 if v == 1 else 1000.0 + v) for v in range(9)]  # one missing
    recs[5] = {"variant": 5, "controller": "passthrough", "error": "ConfigError: bad file",
               "traceback": "..."}  # a job that could not be set up: excluded
    recs[12] = {**recs[12], "error": "PlantDivergence: boom"}  # a run error: a failure
    recs[0] = {**recs[0], "lift_off_time_s": 0.0}  # lifted before any command: static
    recs[14] = {**recs[14], "ok_while_lifted_steps": 3}  # read "ok" against the plant
    s = summarise_campaign(recs, cfg)
    valid = [0, 1, 2, 3, 4, 6, 7, 8]  # 5: setup error, 9: tof_mpc result missing
    assert s["variants"] == 8 and s["excluded_variants"] == [5, 9]
    assert s["hazardous_share"] == pytest.approx(7 / 8)
    r = s["results"]["tof_mpc"]
    assert (r["lifted"], r["tipped"], r["errors"], r["failures"]) == (1, 1, 1, 2)
    assert r["failure_rate_ub95"] == pytest.approx(clopper_pearson_upper(2, 8))
    assert r["completion_mean"] == pytest.approx(np.mean([0.5 + 0.05 * v for v in valid]))
    assert r["margin_consumed_max"] == 1.0
    assert r["ok_while_lifted_runs"] == 1
    assert "tof_mpc: 1 runs read level \"ok\"" in format_table(s)
    assert r["hazardous_variants"] == 7 and r["hazardous_failures"] == 2
    assert r["static_variants"] == 1 and r["failures_excluding_static"] == 2
    assert r["failure_rate_ub95_excluding_static"] == pytest.approx(
        clopper_pearson_upper(2, 7))
    p = s["results"]["passthrough"]
    assert p["lifted"] == 7 and p["failure_rate_ub95"] == pytest.approx(
        clopper_pearson_upper(7, 8))
    path = write_json({**s, "runs": recs}, tmp_path / "c.json", include_runs=False)
    data = json.loads(path.read_text())
    assert set(data) >= {"variants", "hazardous_share", "results"} and "runs" not in data
    for values in data["results"].values():
        assert set(values) >= {"lifted", "tipped", "failure_rate_ub95", "completion_mean"}


def test_completion_before_the_first_lift_off_and_the_reference() -> None:
    """The passthrough's mean completion before its first lift-off is the campaign's
    reference completion; per scenario too. A record without the field counts with its
    completion when it did not lift, and leaves the mean unknown when it did (a chunk
    written before the field existed)."""

    cfg = CampaignConfig(controllers=("tof_mpc",), variants=4)
    recs = []
    for v in range(4):
        scenario = "a" if v < 2 else "b"
        recs.append({**_rec(v, "passthrough", lifted=True, min_load=0.0, completion=1.0),
                     "scenario": scenario, "completion_to_lift": 0.2 * (v + 1),
                     "completion_to_margin": 0.1 * (v + 1)})
        recs.append({**_rec(v, "tof_mpc", completion=0.3 + 0.1 * v), "scenario": scenario})
    s = summarise_campaign(recs, cfg)
    assert s["reference_completion"] == pytest.approx(np.mean([0.2, 0.4, 0.6, 0.8]))
    assert s["margin_reference_completion"] == pytest.approx(0.25)
    pt, mpc = s["results"]["passthrough"], s["results"]["tof_mpc"]
    assert pt["completion_mean"] == 1.0
    assert pt["per_scenario"]["a"]["completion_to_lift_mean"] == pytest.approx(0.3)
    assert pt["per_scenario"]["b"]["completion_to_lift_mean"] == pytest.approx(0.7)
    assert mpc["completion_to_lift_mean"] == pytest.approx(mpc["completion_mean"])
    assert mpc["per_scenario"]["b"] == {"runs": 2, "lifted": 0, "tipped": 0,
                                        "completion_mean": pytest.approx(0.55),
                                        "completion_to_lift_mean": pytest.approx(0.55),
                                        "completion_to_margin_mean": None}
    table = format_table(s)
    assert "to lift" in table and "completes 50.0 % of the task before its first" in table
    assert "completes 25.0 % of the task before a wheel's true load" in table
    rows = {line.split()[0]: line.split()[1:] for line in table.splitlines()[-2:]}
    assert rows == {"a": ["2", "30.0", "15.0", "35.0"],
                    "b": ["2", "70.0", "35.0", "55.0"]}
    recs[0] = {k: x for k, x in recs[0].items() if k != "completion_to_lift"}
    old = summarise_campaign(recs, cfg)
    assert old["reference_completion"] is None
    assert old["results"]["passthrough"]["per_scenario"]["a"]["completion_to_lift_mean"] \
        is None
    assert old["results"]["passthrough"]["per_scenario"]["b"]["completion_to_lift_mean"] \
        == pytest.approx(0.7)
    assert "before its first" not in format_table(old)


def test_the_passthrough_reference_margin_is_the_supervised_presets_lowest(tmp_path) -> None:
    """The passthrough job measures its completion_to_margin against the lowest TOF_min
    of the supervised presets (their snapshot), the supervised jobs against their own;
    a margin no load reaches keeps the whole run, one above every load keeps nothing."""
    import dataclasses

    from tipguard.experiments.campaign import campaign_jobs, preset_snapshot, run_variant

    low = tmp_path / "low.toml"
    low.write_text('controller = "tof_mpc"\nbase = "tof_mpc"\n'
                   'tof_min = [900.0, 1000.0, 1000.0, 1000.0]\n')
    cfg = CampaignConfig(scenarios=("side_slope_slew",), controllers=("tof_mpc", str(low)),
                         variants=1, quick=True)
    jobs = campaign_jobs(cfg, preset_snapshot(cfg.controllers))
    assert [j.margin_n for j in jobs] == [900.0, None, None]
    only = campaign_jobs(CampaignConfig(controllers=("passthrough",), variants=1))
    assert [j.margin_n for j in only] == [None]
    ref = dataclasses.replace(jobs[0], redraw_key=None)
    none_below = run_variant(dataclasses.replace(ref, margin_n=-1.0))
    all_below = run_variant(dataclasses.replace(ref, margin_n=1e9))
    assert none_below["completion_to_margin"] == none_below["completion"] > 0.1
    assert all_below["completion_to_margin"] == 0.0


def test_the_passthrough_reference_margin_is_resolved_for_each_machine() -> None:
    """With relative margins the passthrough job of each scenario is measured against the
    margin the supervised preset keeps on that scenario's machine: max(floor, s W̄) with
    W̄ = g (machine + arm) / 4 of the machine's own model."""
    from tipguard.control.presets import load_preset
    from tipguard.experiments.campaign import campaign_jobs, preset_snapshot
    from tipguard.models import load_machine
    from tipguard.models.machine_file import describe, models_dir

    cfg = CampaignConfig(scenarios=("side_slope_slew", "compact_turn_at_speed"),
                         controllers=("tof_mpc",), variants=2, quick=True)
    jobs = campaign_jobs(cfg, preset_snapshot(cfg.controllers))
    _, config = load_preset("tof_mpc")
    for job in jobs:
        if job.controller != "passthrough":
            assert job.margin_n is None
            continue
        if job.scenario.machine.model is None:
            machine, arm = load_machine()
        else:
            machine, arm = load_machine(models_dir() / "tipguard_compact.xml",
                                        description=describe("tipguard_compact"))
        wheel_load = machine.g * (machine.total_mass + arm.total_mass - arm.payload_mass) / 4
        assert job.margin_n == pytest.approx(
            max(config.margin_floor_n, config.margin_share * wheel_load), rel=1e-6)
    assert {round(j.margin_n) for j in jobs if j.margin_n is not None} == {1500, 249}


# --------------------------------------------------------------------------- real runs
def test_a_repeatable_run_does_not_depend_on_the_clock(monkeypatch) -> None:
    """A CPU clock that runs 6 ms per reading makes every solve of the shipped preset a
    time-out (10 ms), so its run ends in the fault stop; the repeatable preset
    (``CampaignConfig.repeatable``: no deadline, no time-out that a solve can reach) gives
    the record of an ordinary clock to the last digit."""
    import dataclasses
    import time

    def record(cfg: CampaignConfig) -> dict:
        rec = run_variant(dataclasses.replace(campaign_jobs(cfg)[1], redraw_key=None))
        return {k: v for k, v in rec.items() if k not in ("p99_step_ms", "wall_s")}

    shipped = CampaignConfig(scenarios=("side_slope_slew",), variants=1, quick=True)
    repeatable = dataclasses.replace(shipped, repeatable=True)
    plain = record(repeatable)
    assert not plain["first_fault"] and plain["completion"] > 0.3, plain
    clock = iter(range(10**9))
    monkeypatch.setattr(time, "thread_time", lambda: 0.006 * next(clock))
    assert record(repeatable) == plain
    slow = record(shipped)
    assert "time-out" in slow["first_fault"], slow
    assert slow["completion"] < plain["completion"]


def test_small_campaign_end_to_end(tmp_path) -> None:
    """Two quick variants in this process: every run has a record, passthrough lifts a
    wheel in them (the hazard survives the perturbation), the summary is consistent."""
    cfg = CampaignConfig(scenarios=("kerb_strike", "side_slope_slew"),
                         controllers=("tof_gradient",), variants=2, seed=1, quick=True)
    summary = run_campaign(cfg, workers=1, records_path=tmp_path / "runs.jsonl")
    runs = summary["runs"]
    assert len(runs) == 4 and not any(r.get("error") for r in runs)
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line)["controller"] for line in lines] == \
        ["passthrough", "tof_gradient"] * 2
    ref = [r for r in runs if r["controller"] == "passthrough"]
    assert summary["hazardous_share"] == sum(r["lifted"] for r in ref) / 2
    from tipguard.control.presets import load_preset
    from tipguard.models import load_machine

    machine, arm = load_machine()
    wheel_load = machine.g * (machine.total_mass + arm.total_mass - arm.payload_mass) / 4.0
    for r in runs:  # against the margin the controller keeps on this machine
        assert r["duration_s"] <= QUICK_DURATIONS[r["scenario"]] + 1e-9
        tof_min = min(load_preset(r["controller"])[1].for_machine(wheel_load).tof_min)
        assert r["margin_consumed"] == pytest.approx((tof_min - r["min_load_n"]) / tof_min)
    assert summary["results"]["tof_gradient"]["lifted"] == sum(
        r["lifted"] for r in runs if r["controller"] == "tof_gradient")
    for r in runs:  # progress before the first lift-off: all of it when none lifted
        if r["lifted"]:
            assert r["completion_to_lift"] <= r["completion"] + 1e-12
        else:
            assert r["completion_to_lift"] == r["completion"]
        # a wheel's load passes below the margin before it reaches 0 N
        assert r["completion_to_margin"] <= r["completion_to_lift"] + 1e-12
        if r["min_load_n"] >= min(load_preset(r["controller"])[1].tof_min):
            assert r["completion_to_margin"] == r["completion"]


def test_command_help_documents_the_distribution(capsys) -> None:
    from tipguard.cli import main

    with pytest.raises(SystemExit):
        main(["campaign", "--help"])
    out = capsys.readouterr().out
    for text in ("0.3", "0.1)", "deg RMS", "delay", "slope", "friction", "--variants 300",
                 "Clopper-Pearson", "--repeatable"):
        assert text in out


@pytest.mark.parametrize("argv", [
    ["campaign", "no_such_scenario", "--variants", "1"],
    ["campaign", "--controllers", "no_such_controller", "--variants", "1"],
    ["campaign", "--variants", "0"],
    ["campaign", "--sized-margins", "--variants", "1"],
])
def test_command_rejects_bad_arguments(argv, capsys) -> None:
    from tipguard.cli import main

    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.campaign
def test_ci_sized_campaign(tmp_path) -> None:
    """CI-sized: 30 full-length variants, passthrough + tof_mpc, 2 local workers (about
    2.5 min on 2 idle cores). The campaign counts (>= 90 % hazardous: 29/30 measured; the
    --quick slices cut 3 of those lifts off) and the JSON has the specified shape; the
    figures are printed (the goal, zero lift-off, is reported, not asserted)."""

    cfg = CampaignConfig(controllers=("tof_mpc",), variants=30)
    summary = run_campaign(cfg, workers=2)
    print(format_table(summary))
    assert summary["hazardous_share"] >= 0.9
    r = summary["results"]["tof_mpc"]
    assert r["failures"] <= summary["results"]["passthrough"]["failures"]
    data = json.loads(write_json(summary, tmp_path / "ci.json").read_text())
    assert data["variants"] == 30 and len(data["runs"]) == 60


@pytest.mark.slow
def test_campaign_through_dask(tmp_path) -> None:
    """The same jobs through the Dask engine (LocalCluster, 2 workers) give the same
    passthrough outcomes as in-process (the passthrough runs are deterministic)."""
    cfg = CampaignConfig(scenarios=("side_slope_slew",), controllers=("tof_gradient",),
                         variants=2, quick=True)
    dask = run_campaign(cfg, engine="dask", workers=2)
    local = run_campaign(cfg, workers=1)
    key = [(r["variant"], r["controller"], r["lifted"], round(r["min_load_n"], 6))
           for r in dask["runs"]]
    assert key == [(r["variant"], r["controller"], r["lifted"], round(r["min_load_n"], 6))
                   for r in local["runs"]]


def test_merge_chunks_from_the_command_line(tmp_path) -> None:
    """Chunks written as runs.jsonl are summarised as one campaign (``--merge``)."""
    from tipguard.cli import main

    for k in range(2):
        recs = []
        for v in (2 * k, 2 * k + 1):
            recs += [_rec(v, "passthrough", lifted=True, min_load=0.0),
                     _rec(v, "tof_mpc", lifted=v == 3, completion=0.9)]
        folder = tmp_path / f"chunk{k}"
        folder.mkdir()
        (folder / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    out = tmp_path / "merged.json"
    assert main(["campaign", "--merge", str(tmp_path / "chunk0"),
                 str(tmp_path / "chunk1" / "runs.jsonl"), "--variants", "4",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["variants"] == 4 and data["hazardous_share"] == 1.0
    assert data["results"]["tof_mpc"]["lifted"] == 1
    assert data["results"]["tof_mpc"]["failure_rate_ub95"] == pytest.approx(
        clopper_pearson_upper(1, 4))


# --------------------------------------------------------------------------- standing at rest
def test_variants_that_cannot_stand_are_redrawn() -> None:
    """The draw with index 22 (downhill_brake) of seed 0 is drawn with a wheel off the ground at
    rest (measured: 0 N at t = 0); the conditioned draw stands, and is reproducible."""

    cfg = CampaignConfig(scenarios=REACH_AND_DRIVE_SCENARIOS)
    name, drawn = cfg.variant(22)
    scenario = intensify(load_scenario(name), cfg.severity)
    assert rest_min_load(build_variant_plant(scenario, drawn)) < STANDING_MIN_LOAD_N
    p, redraws, plant, reasons = standing_variant(scenario, drawn, (cfg.seed, 22),
                                                  cfg.ranges)
    assert redraws >= 1 and p != drawn and reasons == ("static",) * redraws
    assert rest_min_load(plant) >= STANDING_MIN_LOAD_N
    again, n_again, _, _ = standing_variant(scenario, drawn, (cfg.seed, 22), cfg.ranges)
    assert (again, n_again) == (p, redraws)
    # a draw that stands is kept as it is
    name, ok = cfg.variant(21)
    kept, n_kept, _, why = standing_variant(intensify(load_scenario(name), cfg.severity),
                                            ok, (cfg.seed, 21), cfg.ranges, idle=True)
    assert (kept, n_kept, why) == (ok, 0, ())


def test_variants_lifted_by_their_disturbance_alone_are_redrawn() -> None:
    """The draw with index 33 (tool_snag, 10.7° extra slope, 2.1 kN pull) of seed 0 stands at rest,
    but the pull alone lifts a wheel of the idle machine (measured: at 2.67 s, every
    command zero): with ``idle`` it is redrawn, and the kept draw survives idle."""

    cfg = CampaignConfig(scenarios=REACH_AND_DRIVE_SCENARIOS)
    name, drawn = cfg.variant(33)
    assert name == "tool_snag"
    scenario = intensify(load_scenario(name), cfg.severity)
    assert rest_min_load(build_variant_plant(scenario, drawn)) >= STANDING_MIN_LOAD_N
    assert idle_lifts(scenario, drawn)
    idle = idle_scenario(scenario)
    assert idle.events == scenario.events
    assert all(not any(e.twist) and not any(e.arm_qd) for e in idle.timeline)
    p, redraws, _, reasons = standing_variant(scenario, drawn, (cfg.seed, 33), cfg.ranges,
                                              idle=True)
    assert redraws >= 1 and reasons[0] == "idle" and not idle_lifts(scenario, p)
    # without the idle condition the draw is kept; a scenario without payload or tool
    # events is checked idle for a second only
    assert standing_variant(scenario, drawn, (cfg.seed, 33), cfg.ranges)[1] == 0
    assert idle.duration == scenario.duration
    assert idle_scenario(load_scenario("turn_at_speed")).duration == 1.0


def test_a_draw_that_slides_at_rest_is_redrawn() -> None:
    """The draw with index 11 of seed 2027 (slope_crossing_slew, 12.8° of extra slope on
    its 10° side slope at μ 0.39) stands on its wheels but slides: left idle, its chassis
    moves 0.44 m in a second (measured), a standing draw (index 2) a fraction of a
    millimetre. The first is redrawn ("slides"), and the draw kept holds still."""
    cfg = CampaignConfig(seed=2027)
    name, drawn = cfg.variant(11)
    assert name == "slope_crossing_slew"
    scenario = scripted_variant(intensify(load_scenario(name), cfg.severity), drawn)
    assert idle_drift(idle_run(scenario, drawn), scenario) > IDLE_SLIDE_M
    p, _, plant, reasons = standing_variant(scenario, drawn, (cfg.seed, 11),
                                            cfg.ranges, idle=True)
    plant.close()
    assert reasons[0] == "slides"
    kept = scripted_variant(intensify(load_scenario(name), cfg.severity), p)
    assert idle_drift(idle_run(kept, p), kept) < IDLE_SLIDE_M
    name, drawn = cfg.variant(2)
    scenario = scripted_variant(intensify(load_scenario(name), cfg.severity), drawn)
    assert idle_drift(idle_run(scenario, drawn), scenario) < 0.01


def test_a_draw_that_barely_stands_is_redrawn() -> None:
    """The draw with index 148 (downhill_brake, 9.9° extra slope) of seed 0 settles with every wheel
    above 1 N but lifts one within 0.15 s of standing idle (measured): redrawn."""

    cfg = CampaignConfig(scenarios=REACH_AND_DRIVE_SCENARIOS)
    name, drawn = cfg.variant(148)
    scenario = intensify(load_scenario(name), cfg.severity)
    assert rest_min_load(build_variant_plant(scenario, drawn)) >= STANDING_MIN_LOAD_N
    assert idle_lifts(scenario, drawn)


def test_conditioning_once_per_variant_gives_the_per_job_draws() -> None:
    """``conditioned_variants`` (one pass per variant, parallel) gives the draws each job
    would condition for itself (index 22 static, 33 idle, 34 kept), and its jobs carry
    them with no redraw key."""
    from tipguard.experiments.campaign import conditioned_variants

    cfg = CampaignConfig(variants=13, first_variant=22, scenarios=REACH_AND_DRIVE_SCENARIOS)
    done = conditioned_variants(cfg, workers=2)
    assert set(done) == set(cfg.indices)
    for v in (22, 33, 34):
        name, drawn = cfg.variant(v)
        scenario = intensify(load_scenario(name), cfg.severity)
        p, n, plant, why = standing_variant(scenario, drawn, (cfg.seed, v), cfg.ranges,
                                            idle=True)
        plant.close()
        assert done[v] == (p, n, why)
    assert done[22][2][0] == "static" and done[33][2][0] == "idle" and done[34][1] == 0
    jobs = campaign_jobs(cfg, conditioned=done)
    assert all(j.redraw_key is None for j in jobs)
    assert [(j.perturbation, j.redraws, j.redraw_reasons) for j in jobs if j.index == 33] \
        == [done[33]] * len(cfg.run_labels())
    assert conditioned_variants(CampaignConfig(variants=1, redraw_static=False)) == {}


def test_jobs_carry_the_redraw_key_unless_static_draws_are_kept() -> None:
    jobs = campaign_jobs(CampaignConfig(variants=2, first_variant=3))
    assert [j.redraw_key for j in jobs] == [(0, 3), (0, 3), (0, 4), (0, 4)]
    assert all(j.redraw_idle for j in jobs)
    assert not any(j.redraw_idle for j in campaign_jobs(
        CampaignConfig(variants=1, redraw_idle=False)))
    kept = campaign_jobs(CampaignConfig(variants=1, redraw_static=False))
    assert all(j.redraw_key is None for j in kept)


def test_held_before_a_lift_off() -> None:
    """``held_at_lift``: every command of the 0.5 s before the lift-off was zero."""
    from tipguard.experiments.campaign import held_before

    t = np.round(np.arange(300) * 0.01, 9)
    twist = np.zeros((300, 3))
    arm = np.zeros((300, 4))
    twist[:150, 0] = 0.5  # drives until 1.5 s, then holds
    log = {"time": t, "command_twist": twist, "command_arm_qd": arm}
    assert held_before(log, 2.0) is True  # held since 1.5 s
    assert held_before(log, 1.9) is False  # 1.4-1.5 s still driving
    arm[180, 3] = 0.01  # a small arm motion at 1.8 s
    assert held_before(log, 2.0) is False
    assert held_before(log, None) is None
    assert held_before(log, 0.0) is False
