"""``tipguard campaign [SCENARIO ...] --variants N --controllers a,b [--json PATH]``.

Randomised reliability campaign (``tipguard.experiments.campaign``): N variants of
the hazardous scenarios, each a draw from the declared distribution of model mismatch,
sensing and actuation errors (docs/CAMPAIGN.md), run without supervision (passthrough:
is the variant hazardous?) and with each controller. Prints lifted / tipped counts, the
one-sided 95 % Clopper-Pearson upper bound on the failure rate, the margin consumed and
the task completion per controller, and the hazardous share.

CI-sized:      tipguard campaign --variants 30 --quick --controllers tof_mpc --json ci.json
Release-sized: tipguard campaign --variants 300 --controllers tof_mpc,tof_gradient \\
                   --estimator both --json release.json
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from tipguard.cli.arguments import add_engine_arguments, add_repeatable_argument
from tipguard.control.presets import find_preset
from tipguard.errors import ValidationError
from tipguard.experiments.campaign import load_records, run_campaign, write_json
from tipguard.experiments.campaign_config import (
    DEFAULT_SEVERITY,
    HAZARDOUS_SCENARIOS,
    CampaignConfig,
)
from tipguard.experiments.campaign_summary import format_table, summarise_campaign
from tipguard.experiments.perturbation import PerturbationRanges
from tipguard.experiments.scenario_file import load_scenario


def _epilog() -> str:
    text = PerturbationRanges().describe()
    return ("Declared distribution (independent draws per variant): "
            + text + ". A variant = (scenario in turn, perturbation drawn from [seed, v]). "
            "The supervisor keeps the declared machine; the plant is the perturbed one. "
            "Failure = lifted or tipped or a run error; ub95 = one-sided Clopper-Pearson "
            "(0 failures in N: 1 - 0.05^(1/N)). Release-sized run (>= 300 variants): "
            "tipguard campaign --variants 300 --controllers tof_mpc --estimator both "
            "--json release.json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tipguard campaign``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "\n".join(textwrap.wrap(_epilog(), 88))
    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="scenario names or paths (default: every shipped hazardous scenario)")
    parser.add_argument("--variants", type=int, default=30, metavar="N",
                        help="number of randomised variants (default 30)")
    parser.add_argument("--controllers", default="tof_mpc", metavar="A,B",
                        help="comma-separated supervised presets (passthrough always runs)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed")
    parser.add_argument("--first-variant", type=int, default=0, metavar="V",
                        help="index of the first variant (run a long campaign in chunks)")
    parser.add_argument("--estimator", choices=("on", "off", "both"), default="off",
                        help="run the controllers through the payload estimator "
                        "(both: with and without, reported as <controller>+est)")
    parser.add_argument("--sized-margins", action="store_true",
                        help="with the estimator: size TOF_min for the declared uncertainty")
    parser.add_argument("--severity", type=float, default=None, metavar="S",
                        help="factor on the scripted payloads and tool forces (default "
                        "1.4: >= 90 %% of the variants hazardous; 1.0 = as scripted)")
    parser.add_argument("--keep-static", action="store_true",
                        help="keep draws whose machine cannot stand at rest (a wheel "
                        "lifted at t = 0); default: redraw them")
    parser.add_argument("--keep-idle-lifts", action="store_true",
                        help="keep draws whose scripted payload or tool pull lifts a wheel "
                        "of the idle machine (every command zero); default: redraw them")
    parser.add_argument("--quick", action="store_true",
                        help="run the short slice of each scenario around its hazard")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the summary here")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write campaign.json and runs.jsonl into DIR")
    parser.add_argument("--merge", nargs="+", default=None, metavar="RUNS",
                        help="do not run: summarise runs.jsonl files (or their folders) of "
                        "chunks; --variants/--first-variant give the range")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_repeatable_argument(parser)
    add_engine_arguments(parser)


def execute(args: argparse.Namespace) -> int:
    """Run the campaign; exit code 0 (the figures are the result, not a pass/fail)."""
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if not controllers:
        raise ValidationError("--controllers", args.controllers, "at least one preset")
    scenarios = tuple(args.scenarios) or HAZARDOUS_SCENARIOS
    for s in scenarios:
        load_scenario(s)  # fail before anything runs

    for c in controllers:
        find_preset(c)
    if args.sized_margins and args.estimator == "off":
        raise ValidationError("--sized-margins", True, "with --estimator on or both")
    config = CampaignConfig(scenarios=scenarios, controllers=controllers,
                            variants=args.variants, seed=args.seed, estimator=args.estimator,
                            sized_margins=args.sized_margins, quick=args.quick,
                            first_variant=args.first_variant,
                            severity=DEFAULT_SEVERITY if args.severity is None
                            else args.severity, redraw_static=not args.keep_static,
                            redraw_idle=not args.keep_idle_lifts,
                            repeatable=args.repeatable)
    records = Path(args.out) / "runs.jsonl" if args.out else None
    if args.merge:
        runs = load_records(args.merge)
        summary = summarise_campaign(runs, config)
        summary["runs"] = runs
        print(format_table(summary))
    else:
        summary = run_campaign(config, engine=args.engine, address=args.address,
                               workers=args.workers, progress=not args.no_progress,
                               records_path=records)
        print(format_table(summary))
        print(f"wall time {summary['wall_time_s']:.0f} s ({args.engine}, "
              f"{args.workers} workers)")
    if args.json:
        write_json(summary, args.json, include_runs=False)
        print(f"wrote {args.json}")
    if args.out:
        path = write_json(summary, Path(args.out) / "campaign.json")
        print(f"wrote {path}")
    return 0
