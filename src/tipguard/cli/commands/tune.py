"""``tipguard tune SCENARIO ... --param NAME=START:STOP:STEP [--variants N]``.

Sweeps one controller-preset field (e.g. a load margin) over START, START+STEP, ..., STOP
on the given scenarios and N randomised variants of each (``scenario.randomise``), runs
everything in parallel (local processes, or Dask with ``--engine dask``), and reports the
safety/productivity trade-off per value: runs with a lifted wheel, tipped runs, the
smallest ground-truth wheel load [N] and the mean task completion. It recommends the
smallest value for which no run lifts a wheel (and none tips).
"""

from __future__ import annotations

import argparse
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tipguard.cli.commands.compare import (
    add_engine_arguments,
    add_repeatable_argument,
    repeatable_overrides,
    validate_inputs,
)
from tipguard.errors import ValidationError
from tipguard.experiments.engine import RunJob, run_many, write_preset_with_overrides
from tipguard.experiments.report import markdown_table, write_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tipguard tune``."""
    parser.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                        help="scenario names or paths")
    parser.add_argument("--param", required=True, metavar="NAME=START:STOP:STEP",
                        help="preset field and its sweep, e.g. margin_n=0:3000:500")
    parser.add_argument("--controller", "-c", default="tof_mpc", metavar="PRESET",
                        help="controller preset to tune (default tof_mpc)")
    parser.add_argument("--variants", type=int, default=0, metavar="N",
                        help="randomised variants per scenario besides the original")
    parser.add_argument("--out", default="tipguard-out/tune", metavar="DIR",
                        help="folder for tune.json and tradeoff.png")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="run only the first S seconds of each scenario")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_repeatable_argument(parser)
    add_engine_arguments(parser)


def parse_sweep(text: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:STEP`` -> (NAME, [START, START+STEP, ..., <= STOP]).

    Raises:
        ValidationError: malformed text, STEP <= 0, STOP < START or > 1000 values.
    """
    allowed = "NAME=START:STOP:STEP with numbers, STEP > 0, STOP >= START"
    name, sep, rng = text.partition("=")
    parts = rng.split(":")
    if not sep or not name.strip() or len(parts) != 3:
        raise ValidationError("--param", text, allowed)
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError as exc:
        raise ValidationError("--param", text, allowed) from exc
    if not all(math.isfinite(x) for x in (start, stop, step)) or step <= 0 or stop < start:
        raise ValidationError("--param", text, allowed)
    n = math.floor((stop - start) / step + 1e-9) + 1
    if n > 1000:
        raise ValidationError("--param", text, "at most 1000 values")
    return name.strip(), [round(start + i * step, 12) for i in range(n)]


def aggregate(values: Sequence[float], records: Sequence[dict[str, Any]],
              param: str) -> list[dict[str, Any]]:
    """One row per swept value: runs, lifted, tipped, errors, min load [N], mean
    completion [0-1], p99 step [ms]."""
    rows = []
    for v in values:
        recs = [r for r in records if r.get(param) == v]
        ok = [r for r in recs if "error" not in r and not r.get("supervisor_error")
              and not r.get("plant_error")]
        rows.append({
            param: v,
            "runs": len(recs),
            "lifted": sum(bool(r["lifted"]) for r in ok),
            "tipped": sum(bool(r["tipped"]) for r in ok),
            "errors": len(recs) - len(ok),
            "min_load_n": min((r["min_load_n"] for r in ok), default=float("nan")),
            "completion": (sum(r["completion"] for r in ok) / len(ok)) if ok else float("nan"),
            "p99_step_ms": max((r["p99_step_ms"] for r in ok), default=float("nan")),
        })
    return rows


def recommend(rows: Sequence[dict[str, Any]], param: str) -> dict[str, Any] | None:
    """The row with the smallest value whose runs all finished with no lift-off and no
    tip-over (None if there is none)."""
    safe = [r for r in rows if r["runs"] and not r["errors"] and not r["lifted"]
            and not r["tipped"]]
    return min(safe, key=lambda r: r[param]) if safe else None


def plot_tradeoff(rows: Sequence[dict[str, Any]], param: str, path: Path,
                  best: dict[str, Any] | None) -> Path:
    """Safety (lifted share, min load) vs productivity (completion) over the sweep."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    x = [r[param] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(x, [100 * r["completion"] for r in rows], "o-", color="tab:blue",
            label="mean completion [%]")
    ax.bar(x, [100 * r["lifted"] / max(r["runs"], 1) for r in rows],
           width=0.6 * (x[1] - x[0]) if len(x) > 1 else 0.5, color="tab:red", alpha=0.4,
           label="runs with lift-off [%]")
    ax.set_xlabel(param)
    ax.set_ylabel("[%]")
    ax.set_ylim(0.0, 105.0)
    ax2 = ax.twinx()
    ax2.plot(x, [r["min_load_n"] / 1e3 for r in rows], "s--", color="k",
             label="min wheel load [kN]")
    ax2.set_ylabel("min wheel load [kN]")
    ax2.set_ylim(bottom=0.0)
    if best is not None:
        ax.axvline(best[param], color="tab:green", lw=2, label=f"recommended {best[param]:g}")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower right", fontsize=8)
    ax.set_title(f"tune {param}: safety vs productivity")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def execute(args: argparse.Namespace) -> int:
    """Validate, run the sweep, print table and recommendation; returns the exit code."""
    param, values = parse_sweep(args.param)
    if args.variants < 0 or args.variants > 1000:
        raise ValidationError("--variants", args.variants, "an integer in [0, 1000]")
    if args.duration is not None and not args.duration > 0:
        raise ValidationError("--duration", args.duration, "> 0 s")
    paths = validate_inputs(list(args.scenarios), [args.controller])
    budget = repeatable_overrides(args.controller, args.repeatable)
    if param in budget:
        raise ValidationError("--param", args.param,
                              f"a field other than {', '.join(budget)} with --repeatable")
    with tempfile.TemporaryDirectory() as tmp:
        for v in (values[0], values[-1]):
            write_preset_with_overrides(args.controller, {param: v, **budget}, tmp)
    jobs = [RunJob(p, args.controller, overrides=((param, v), *budget.items()), variant=k,
                   duration=args.duration, tag={param: v})
            for v in values for p in paths for k in range(args.variants + 1)]
    print(f"tipguard tune: {param} over {len(values)} values × {len(paths)} scenarios × "
          f"{args.variants + 1} variants = {len(jobs)} runs on engine {args.engine!r}"
          + (" (repeatable)" if args.repeatable else ""))
    records = run_many(jobs, engine=args.engine, address=args.address, workers=args.workers,
                       progress=not args.no_progress)
    rows = aggregate(values, records, param)
    best = recommend(rows, param)
    print(markdown_table(rows))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = plot_tradeoff(rows, param, out / "tradeoff.png", best)
    write_json({"param": param, "controller": args.controller,
                "repeatable": args.repeatable, "rows": rows,
                "recommended": best, "runs": [
                    {k: r.get(k) for k in ("scenario", "variant", param, "lifted", "tipped",
                                           "min_load_n", "completion", "p99_step_ms",
                                           "error")} for r in records]},
               out / "tune.json")
    if best is None:
        print(f"no value of {param} in the sweep avoided lift-off on every run")
    else:
        print(f"recommended {param} = {best[param]:g} (smallest with zero lift-off; "
              f"mean completion {100 * best['completion']:.0f} %)")
    print(f"wrote {out / 'tune.json'} and {png}")
    errors = [r for r in records if "error" in r or r.get("supervisor_error")
              or r.get("plant_error")]
    for r in errors[:3]:
        why = r.get("error") or r.get("supervisor_error") or r.get("plant_error")
        print(f"  run failed: {r.get('scenario')} variant {r.get('variant')}: {why}")
    return 1 if best is None or errors else 0
