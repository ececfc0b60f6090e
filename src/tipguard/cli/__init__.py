"""The ``tipguard`` command line.

Each sub-command lives in ``tipguard.cli.commands.<name>`` with ``add_arguments(parser)``
and ``execute(args) -> int``.

MuJoCo picks its OpenGL backend once, when it is first imported (``MUJOCO_GL``), and the
command modules import the simulator: so a ``--video`` on the command line selects the
off-screen backend before any command module is imported.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from typing import Any

from tipguard.control.rest_margins import MarginWarning
from tipguard.errors import TipguardError
from tipguard.simulation.rendering import prepare_offscreen_gl

COMMANDS: dict[str, str] = {
    "run": "Run one closed-loop scenario (default: the default scenario with tof_mpc).",
    "compare": "Run scenarios × controllers and print a comparison table.",
    "tune": "Sweep safety margins over scenarios and variants; recommend a margin.",
    "validate": "Reproduce the paper's validation: analytic loads vs the MuJoCo plant.",
    "campaign": "Randomised reliability campaign with model mismatch, noise and faults.",
    "machine": "Show a machine: mass, chassis, arm, static loads, margins, tilt table.",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tipguard",
        description="Tip-over avoidance supervisor for wheeled mobile manipulators.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        try:
            module = importlib.import_module(f"tipguard.cli.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"tipguard.cli.commands.{name}":
                raise
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def _show_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A ``MarginWarning`` as one line ``tipguard: warning: ...`` on stderr; any other
    warning as Python shows it."""
    if issubclass(category, MarginWarning):
        print(f"tipguard: warning: {message}", file=sys.stderr if file is None else file)
        return
    _PYTHON_SHOWWARNING(message, category, filename, lineno, file, line)


_PYTHON_SHOWWARNING = warnings.showwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    warnings.showwarning = _show_warning
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--video" in argv:
        prepare_offscreen_gl()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run", *argv])
    try:
        code = int(args._module.execute(args) or 0)
        sys.stdout.flush()  # a closed pipe (``| head``) shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except TipguardError as exc:
        print(f"tipguard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
