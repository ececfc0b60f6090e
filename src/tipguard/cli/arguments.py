"""Command-line arguments shared by several ``tipguard`` commands, with their checks."""

from __future__ import annotations

import argparse

from tipguard.control.presets import iteration_budget
from tipguard.errors import ValidationError


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """--engine / --address / --workers (compare, tune, campaign)."""
    parser.add_argument("--engine", choices=("local", "dask"), default="local",
                        help="local process pool (default) or a Dask distributed cluster")
    parser.add_argument("--address", default=None, metavar="ADDR",
                        help="Dask scheduler address (default: start a LocalCluster)")
    parser.add_argument("--workers", type=int, default=2, metavar="N",
                        help="local processes / LocalCluster workers (default 2)")


def add_repeatable_argument(parser: argparse.ArgumentParser) -> None:
    """--repeatable (run, compare, tune, campaign)."""
    parser.add_argument("--repeatable", action="store_true",
                        help="run tof_mpc on its solver's iteration budget alone (no CPU "
                        "deadline or time-out): the same runs on any machine and load; "
                        "the real-time budget is not enforced")


def repeatable_overrides(controller: str, repeatable: bool) -> dict[str, float]:
    """The preset overrides of ``--repeatable`` for one controller (none without it)."""
    if not repeatable:
        return {}
    return iteration_budget(controller)


def add_run_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """--duration / --no-progress (run, compare, tune); ``what``: "the scenario" or
    "each scenario", for the help text."""
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help=f"run only the first S seconds of {what}")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_duration(duration: float | None) -> None:
    """``--duration``: None (the whole scenario) or > 0 s; a ValidationError otherwise."""
    if duration is not None and not duration > 0:
        raise ValidationError("--duration", duration, "> 0 s")
