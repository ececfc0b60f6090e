"""``tipguard compare [SCENARIO ...] --controllers a,b,c [--json PATH]``.

Runs every scenario with every controller (in parallel, ``tipguard.experiments.engine``)
and prints a scenarios × controllers markdown table; ``--json`` writes the records
{"scenario", "controller", "lifted", "tipped", "min_load_n", "completion",
"completion_to_lift", "ok_while_lifted_steps", "p99_step_ms"} (plus "error" for a run
that failed); a run that read "ok" while a wheel was lifted is named after the table. Each run's
completion stands next to the stop-only reference of its scenario: passthrough's
completion before its first lift-off.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tipguard.cli.arguments import (
    add_engine_arguments,
    add_repeatable_argument,
    add_run_arguments,
    check_duration,
    repeatable_overrides,
)
from tipguard.control.presets import load_preset
from tipguard.errors import ValidationError
from tipguard.experiments.engine import RunJob, run_many
from tipguard.experiments.metrics import COMPARE_KEYS, compare_record
from tipguard.experiments.report import (
    compare_table,
    completion_against_reference,
    plural,
    write_json,
)
from tipguard.experiments.scenario_file import available_scenarios, find_scenario, load_scenario

DEFAULT_CONTROLLERS = ("passthrough", "itom_gradient", "fa_scaling", "tof_gradient", "tof_mpc")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tipguard compare``."""
    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="scenario names or paths (default: all shipped scenarios)")
    parser.add_argument("--controllers", default=",".join(DEFAULT_CONTROLLERS),
                        metavar="A,B,C", help="comma-separated controller presets "
                        f"(default {','.join(DEFAULT_CONTROLLERS)})")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the records here")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="also write each run's full report under DIR/<scenario>-<ctrl>/")
    add_run_arguments(parser, "each scenario")
    add_repeatable_argument(parser)
    add_engine_arguments(parser)


def validate_inputs(scenarios: list[str], controllers: list[str]) -> list[str]:
    """Load every scenario and preset once (ConfigError before anything runs); returns
    the scenario paths the workers will load."""
    if not controllers:
        raise ValidationError("--controllers", "", "at least one preset name")
    paths = []
    for s in scenarios:
        load_scenario(s)
        paths.append(str(find_scenario(s).resolve()))
    for c in controllers:
        load_preset(c)
    return paths


def execute(args: argparse.Namespace) -> int:
    """Run the grid, print the table, write the JSON; returns the exit code."""
    check_duration(args.duration)
    names = args.scenarios or available_scenarios()
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    paths = validate_inputs(names, controllers)
    jobs = []
    for path in paths:
        for c in controllers:
            out = None
            if args.out:
                out = str(Path(args.out) / f"{Path(path).stem}-{Path(c).stem}")
            jobs.append(RunJob(path, c, tuple(repeatable_overrides(c, args.repeatable).items()),
                               duration=args.duration, out_dir=out))
    print(f"tipguard compare: {plural(len(paths), 'scenario')} × "
          f"{plural(len(controllers), 'controller')} = {plural(len(jobs), 'run')} on engine "
          f"{args.engine!r}" + (" (repeatable)" if args.repeatable else "")
          + (f", each the first {args.duration:g} s" if args.duration is not None else ""))
    results = run_many(jobs, engine=args.engine, address=args.address, workers=args.workers,
                       progress=not args.no_progress)
    records = []
    for job, res in zip(jobs, results, strict=True):
        if "error" in res:
            records.append({**dict.fromkeys(COMPARE_KEYS), "scenario": Path(job.scenario).stem,
                            "controller": job.controller, "error": res["error"]})
        else:
            rec = compare_record(res)
            rec["controller"] = job.controller
            records.append(rec)
    print(compare_table(records))
    against = completion_against_reference(records)
    if against:
        print(against)
    for r in records:
        if r.get("ok_while_lifted_steps"):
            print(f"{r['scenario']} / {r['controller']}: level \"ok\" in "
                  f"{plural(int(r['ok_while_lifted_steps']), 'step')} with a wheel's true "
                  "load below the lift threshold")
    if args.json:
        write_json(records, args.json)
        print(f"wrote {args.json}")
    return 1 if any("error" in r for r in records) else 0
