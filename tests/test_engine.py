"""Parallel execution: local process pool and a local Dask cluster give the same runs."""

from __future__ import annotations

import functools
import math
import tomllib
from pathlib import Path

import pytest

from snippets import tiny_scenario
from tipguard.errors import ConfigError, ValidationError
from tipguard.experiments.engine import (
    RunJob,
    broadcast_overrides,
    run_many,
    write_preset_with_overrides,
)

SCENARIO = tiny_scenario(0.4, arm_motion=False)


def power(x: float, p: float) -> float:
    return x**p


def fail(x: float) -> float:
    raise RuntimeError(f"boom {x}")


@pytest.fixture
def files(tmp_path: Path) -> tuple[str, str]:
    sc = tmp_path / "tiny.toml"
    sc.write_text(SCENARIO)
    pre = tmp_path / "pt.toml"
    pre.write_text('controller = "passthrough"\n')
    return str(sc), str(pre)


def test_local_pool_keeps_job_order_and_reports_errors() -> None:
    jobs = [functools.partial(power, float(x), 2.0) for x in range(6)]
    jobs.insert(3, functools.partial(fail, 1.0))
    out = run_many(jobs, engine="local", workers=2)
    assert [o for i, o in enumerate(out) if i != 3] == [float(x * x) for x in range(6)]
    assert "RuntimeError: boom 1.0" in out[3]["error"]
    assert run_many(jobs[:2], workers=1) == [0.0, 1.0]
    assert run_many([], workers=2) == []


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"engine": "spark"}, "engine"), ({"workers": 0}, "workers"),
     ({"workers": True}, "workers"), ({"address": "tcp://x:1"}, "address")],
)
def test_bad_engine_arguments(kwargs, field) -> None:
    with pytest.raises(ValidationError) as info:
        run_many([functools.partial(power, 1.0, 1.0)], **kwargs)
    assert info.value.field == field


def test_dask_local_cluster_matches_local_runs(files) -> None:
    """Two closed-loop jobs on a 2-worker Dask LocalCluster return the same summaries as
    the same jobs run in this process (the runs are deterministic)."""
    pytest.importorskip("distributed")
    sc, pre = files
    jobs = [RunJob(sc, pre, tag={"k": 0}), RunJob(sc, pre, variant=1, tag={"k": 1})]
    remote = run_many(jobs, engine="dask", workers=2)
    local = run_many(jobs, engine="local", workers=1)
    for r, lo in zip(remote, local, strict=True):
        assert "error" not in r, r
        assert r["min_load_n"] == pytest.approx(lo["min_load_n"], rel=1e-9)
        assert r["steps"] == 40
    assert [r["k"] for r in remote] == [0, 1]
    assert remote[0]["min_load_n"] != remote[1]["min_load_n"]  # the variant differs


def test_preset_overrides_are_validated(tmp_path: Path, files) -> None:
    _, pre = files
    out = write_preset_with_overrides(pre, {"tof_min": 3000.0}, tmp_path / "o")
    data = tomllib.loads(out.read_text())
    assert data["controller"] == "passthrough"
    assert data["tof_min"] == [3000.0] * 4
    with pytest.raises(ConfigError) as info:
        write_preset_with_overrides(pre, {"no_such_key": 1.0}, tmp_path / "o")
    assert "no_such_key" in str(info.value)
    with pytest.raises(ConfigError):
        write_preset_with_overrides(pre, {"tof_min": -5.0}, tmp_path / "o")


def test_broadcast_keeps_tof_opt_above_tof_min() -> None:
    preset = {"tof_min": [2500.0] * 4, "tof_opt": [4500.0] * 4, "w_sigma": 2.0}
    out = broadcast_overrides(preset, {"tof_min": 6000.0})
    assert out["tof_min"] == [6000.0] * 4
    assert out["tof_opt"] == [8000.0] * 4
    assert broadcast_overrides(preset, {"w_sigma": 3.0}) == {"w_sigma": 3.0}
    assert math.isclose(broadcast_overrides(preset, {"tof_min": 1000.0})["tof_opt"][0], 4500.0)
