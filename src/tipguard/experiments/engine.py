"""Parallel execution of closed-loop runs for compare, tune and campaign.

``run_many(jobs, engine="local" | "dask", address=None, workers=2)`` maps jobs onto

- ``"local"``: a ``concurrent.futures.ProcessPoolExecutor`` (spawned processes, so MuJoCo
  and solver state never cross a fork); ``workers=1`` runs in this process;
- ``"dask"``: ``dask.distributed.Client(address)``, or a ``LocalCluster`` with ``workers``
  single-threaded worker processes when ``address`` is None.

A job is a ``RunJob`` (scenario + controller preset + optional preset overrides and a
randomised variant index) or any picklable zero-argument callable. Results come back in
job order. A job that raises is returned as a record with an ``"error"`` field, so one
bad run cannot hide the others.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import tempfile
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tipguard.control.presets import absolute_margins_over, load_preset, preset_mapping, preset_toml
from tipguard.errors import ConfigError, ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario import randomise
from tipguard.experiments.scenario_file import load_scenario
from tipguard.toml_writer import toml_value

ENGINES: tuple[str, ...] = ("local", "dask")


@dataclass(frozen=True)
class RunJob:
    """One closed-loop run to execute somewhere.

    Attributes:
        scenario: Scenario name or path (loaded and validated in the worker).
        controller: Controller preset name or path.
        overrides: Preset field overrides, e.g. ``{"margin_n": 2000.0}``.
        variant: Randomised variant index (0 = the scenario as written,
            ``scenario.randomise``).
        duration: Run only the first ``duration`` [s] (None = whole scenario).
        out_dir: Write the full report there (None = summary only).
        tag: Free label copied into the result (e.g. the swept value).
    """

    scenario: str
    controller: str
    overrides: tuple[tuple[str, Any], ...] = ()
    variant: int = 0
    duration: float | None = None
    out_dir: str | None = None
    tag: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self) -> dict[str, Any]:
        return execute_job(self)


def write_preset_with_overrides(
    controller: str | Path, overrides: Mapping[str, Any], folder: str | Path,
) -> Path:
    """Copy a controller preset with some fields replaced into ``folder``; validated.

    Raises:
        ConfigError: unknown field or bad value (the preset loader's checks).
    """
    src, data = preset_mapping(controller)  # a base chain resolved: the copy stands alone
    _, config = load_preset(src)
    effective = {k: list(v) if isinstance(v, tuple) else v
                 for k, v in config.preset_values().items()}
    data.update(broadcast_overrides(effective, overrides))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    suffix = "-".join(f"{k}={toml_value(v)}" for k, v in overrides.items()) or "copy"
    safe = "".join(c if c.isalnum() or c in "._=-" else "_" for c in suffix)
    dst = folder / f"{src.stem}-{safe}.toml"
    dst.write_text(preset_toml(data), encoding="utf-8")
    try:
        load_preset(dst)
    except ConfigError as exc:
        raise ConfigError(src, exc.field.split(": ", 1)[-1], exc.value, exc.allowed) from exc
    return dst


def broadcast_overrides(preset: Mapping[str, Any], overrides: Mapping[str, Any]
                        ) -> dict[str, Any]:
    """Overrides made to fit a preset: a scalar given for a per-wheel/per-axis list field
    (e.g. ``tof_min``) is repeated to that field's length; sweeping ``tof_min`` above
    ``tof_opt`` raises ``tof_opt`` so that ``tof_opt − tof_min`` stays as in the preset;
    margins in newtons swept over a preset with relative margins replace them
    (``margin_share`` = 0, ``presets.absolute_margins_over``).
    """
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        current = preset.get(key)
        if isinstance(current, list) and not isinstance(value, list | tuple):
            value = [value] * len(current)
        out[key] = value

    share = {"margin_share": preset.get("margin_share", 0.0)}
    absolute_margins_over(out, share, "overrides")
    if share["margin_share"] != preset.get("margin_share", 0.0):
        out["margin_share"] = share["margin_share"]
    if "tof_min" in out and "tof_opt" not in overrides:
        old_min = preset.get("tof_min", out["tof_min"])
        old_opt = preset.get("tof_opt")
        if isinstance(old_opt, list) and isinstance(old_min, list) \
                and len(old_opt) == len(old_min) == len(out["tof_min"]):
            out["tof_opt"] = [max(o, n + (o - m)) for o, m, n in
                              zip(old_opt, old_min, out["tof_min"], strict=True)]
    return out


def execute_job(job: RunJob) -> dict[str, Any]:
    """Run one job in this process; returns its summary (+ ``tag``, ``variant``)."""
    scenario = randomise(load_scenario(job.scenario), job.variant)
    controller: str | Path = job.controller
    with tempfile.TemporaryDirectory(prefix="tipguard-preset-") as tmp:
        if job.overrides:
            controller = write_preset_with_overrides(job.controller, dict(job.overrides), tmp)
        result = run_scenario(scenario, controller, out_dir=job.out_dir, progress=False,
                              duration=job.duration)
    summary = dict(result.summary)
    summary["controller"] = job.controller
    summary["scenario"] = scenario.name.split("~")[0]
    summary["variant"] = job.variant
    summary["overrides"] = dict(job.overrides)
    summary.update(dict(job.tag))
    return summary


def _call(job: Callable[[], Any]) -> Any:
    try:
        return job()
    except Exception as exc:
        record: dict[str, Any] = {"error": f"{type(exc).__name__}: {exc}",
                                  "traceback": traceback.format_exc(limit=6)}
        if isinstance(job, RunJob):
            record.update({"scenario": job.scenario, "controller": job.controller,
                           "variant": job.variant, "overrides": dict(job.overrides),
                           **dict(job.tag)})
        return record


def run_many(
    jobs: Iterable[Callable[[], Any]],
    engine: str = "local",
    address: str | None = None,
    workers: int = 2,
    progress: bool = False,
) -> list[Any]:
    """Run jobs in parallel; results in job order (failed jobs -> ``{"error": ...}``).

    Args:
        jobs: ``RunJob``s or picklable zero-argument callables.
        engine: ``"local"`` (process pool) or ``"dask"`` (distributed).
        address: Dask scheduler address (``"tcp://host:8786"``); None = a LocalCluster.
        workers: Local processes / LocalCluster workers (>= 1).
        progress: Show a tqdm bar over finished jobs (on a terminal only).

    Raises:
        ValidationError: unknown engine, workers < 1, address without dask.
    """
    jobs = list(jobs)
    if engine not in ENGINES:
        raise ValidationError("engine", engine, " or ".join(repr(e) for e in ENGINES))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError("workers", workers, "an integer >= 1")
    if address is not None and engine != "dask":
        raise ValidationError("address", address, "only with engine='dask'")
    if not jobs:
        return []
    bar = _bar(len(jobs), progress)
    try:
        if engine == "dask":
            return _run_dask(jobs, address, workers, bar)
        return _run_local(jobs, workers, bar)
    finally:
        if bar is not None:
            bar.close()


def _bar(n: int, progress: bool) -> Any:
    if not progress:
        return None

    return tqdm(total=n, unit="run", desc="runs", disable=None)  # None: off unless a terminal


def _run_local(jobs: Sequence[Callable[[], Any]], workers: int, bar: Any) -> list[Any]:
    if workers == 1 or len(jobs) == 1:
        out = []
        for job in jobs:
            out.append(_call(job))
            if bar is not None:
                bar.update(1)
        return out

    results: list[Any] = [None] * len(jobs)
    env_threads = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    saved = {k: os.environ.get(k) for k in env_threads}
    os.environ.update(env_threads)
    try:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                 mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(_call, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if bar is not None:
                    bar.update(1)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return results


def _run_dask(jobs: Sequence[Callable[[], Any]], address: str | None, workers: int,
              bar: Any) -> list[Any]:
    try:  # deferred: dask is the optional extra ``tipguard[dask]``
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a declared extra
        raise ValidationError("engine", "dask", "an installed 'tipguard[dask]' extra",
                              str(exc)) from exc
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="10s")
        except OSError as exc:
            raise ValidationError("address", address, "a reachable Dask scheduler",
                                  str(exc)) from exc
    try:
        futures = [client.submit(_call, job, pure=False) for job in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(jobs)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            if bar is not None:
                bar.update(1)
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
