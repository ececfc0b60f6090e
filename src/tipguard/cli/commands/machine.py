"""``tipguard machine``: a machine's mass, chassis, arm, static loads, margins, tilt table.

See :mod:`tipguard.experiments.machine_report` for what is computed and how.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tipguard.experiments.machine_report import format_report, machine_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", nargs="?", type=Path, default=None, metavar="MODEL",
                        help="machine file (.toml) or robot model (MJCF/URDF); "
                             "default: the shipped machine")
    parser.add_argument("--json", type=Path, default=None, metavar="F",
                        help="also write the report as JSON to F")
    parser.add_argument("--preset", default="tof_mpc",
                        help="preset whose margins are derived (default tof_mpc)")


def execute(args: argparse.Namespace) -> int:

    report = machine_report(args.model, args.preset)
    print(format_report(report))
    if args.json is not None:
        args.json.write_text(report.to_json() + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0
