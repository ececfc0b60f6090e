"""``tipguard validate``: the paper's Section VIII experiment on the MuJoCo plant.

Runs the dynamic manoeuvre (analytic vs MuJoCo wheel loads and ITOM), the static check and
the virtual tilt table of :mod:`tipguard.experiments.validation`, prints the error table, writes the
PNGs to ``--out`` and the figures to ``--json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tipguard.errors import ValidationError
from tipguard.experiments.plots import plot_validation
from tipguard.experiments.report import write_json
from tipguard.experiments.validation import validate
from tipguard.experiments.validation_report import format_table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("tipguard-out") / "validate",
                        help="folder for the PNG plots (default: ./tipguard-out/validate, "
                             "next to the other commands' output)")
    parser.add_argument("--json", type=Path, default=None, metavar="PATH",
                        help="write the figures as JSON to PATH")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="length of the dynamic manoeuvre [s] (default 12, quick 10)")
    parser.add_argument("--quick", action="store_true",
                        help="short version: 10 s manoeuvre, 2 static and 2 tilt cases")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNGs")


def execute(args: argparse.Namespace) -> int:
    if args.duration is not None and not (0.5 <= args.duration <= 600.0):
        raise ValidationError("--duration", args.duration, "0.5 to 600 s")
    report = validate(quick=args.quick, duration=args.duration, progress=True)
    print(format_table(report))
    if not args.no_plots:
        for path in plot_validation(report, args.out):
            print(f"wrote {path}")
    if args.json is not None:
        write_json(report.summary(), args.json)
        print(f"wrote {args.json}")
    return 0
