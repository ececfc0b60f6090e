"""``tipguard run [SCENARIO] [--controller PRESET] [--out DIR] [--video]``.

Runs one scenario closed loop (default: the default scenario with ``tof_mpc``), shows a
progress bar, prints the summary table and writes ``summary.json``, ``log.npz``,
``log.csv`` and the PNG plots (and ``video.mp4`` with ``--video``) into
``./tipguard-out/<scenario>-<controller>/`` unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tipguard.cli.arguments import (
    add_repeatable_argument,
    add_run_arguments,
    check_duration,
    repeatable_overrides,
)
from tipguard.control.presets import available_presets, load_preset
from tipguard.experiments.engine import write_preset_with_overrides
from tipguard.experiments.report import summary_table
from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario import DEFAULT_SCENARIO
from tipguard.experiments.scenario_file import available_scenarios, load_scenario
from tipguard.simulation.rendering import prepare_offscreen_gl


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tipguard run``."""
    parser.add_argument("scenario", nargs="?", default=None,
                        help="scenario name (scenarios/<name>.toml) or path to a scenario "
                             "file; default: the default scenario")
    parser.add_argument("--controller", "-c", default=None, metavar="PRESET",
                        help="controller preset name or path (default: tof_mpc, or the "
                             "scenario's default_controller when a scenario is given)")
    parser.add_argument("--out", "-o", default=None, metavar="DIR",
                        help="output folder (default ./tipguard-out/<scenario>-<controller>)")
    parser.add_argument("--video", action="store_true",
                        help="render an MP4 offscreen (MUJOCO_GL=egl)")
    add_run_arguments(parser, "the scenario")
    add_repeatable_argument(parser)
    parser.add_argument("--list", action="store_true",
                        help="list the shipped scenarios and controller presets, then exit")


def execute(args: argparse.Namespace) -> int:
    """Validate the inputs, run, print the summary; returns the exit code."""
    if args.video:
        prepare_offscreen_gl()

    if args.list:
        print("scenarios:   " + ", ".join(available_scenarios()))
        print("controllers: " + ", ".join(available_presets()))
        return 0
    check_duration(args.duration)
    scenario = load_scenario(args.scenario or DEFAULT_SCENARIO)
    controller = args.controller or ("tof_mpc" if args.scenario is None
                                     else scenario.default_controller)
    load_preset(controller)
    label = Path(str(controller)).stem
    out = Path(args.out) if args.out else Path("tipguard-out") / f"{scenario.name}-{label}"
    length = (f"the first {args.duration:g} s of {scenario.duration:g} s"
              if args.duration is not None and args.duration < scenario.duration
              else f"{scenario.duration:g} s")
    print(f"tipguard run: scenario {scenario.name!r} ({length}) with controller {label!r}")
    print(f"  the hazard it scripts, for an operator alone: {scenario.stands_for}")
    budget = repeatable_overrides(controller, args.repeatable)
    if args.repeatable:
        print("  repeatable: " + (", ".join(f"{k} = {v:g}" for k, v in budget.items())
                                  or "nothing to change for this controller"))
    if budget:  # the preset run goes with the report (its summary names it)
        controller = write_preset_with_overrides(controller, budget, out)
    result = run_scenario(scenario, controller, out_dir=out, video=args.video,
                          progress=not args.no_progress, duration=args.duration)
    s = result.summary
    verdict = ("TIPPED" if s["tipped"] else "wheel lifted" if s["lifted"]
               else "no lift-off")
    print(f"\n{scenario.name} supervised by {label}: {verdict}; lowest wheel load "
          f"{s['min_load_n']:.0f} N; task completion {100 * s['completion']:.0f} %")
    print(summary_table(s))
    if s.get("video"):
        print(s["video"])
    print(f"\nwrote {len(result.files)} files to {out}/:")
    for key, path in result.files.items():
        print(f"  {key:13s} {path}")
    return 0
