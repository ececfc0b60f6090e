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
import dataclasses
import difflib
import math
import re
import tempfile
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tipguard.cli.arguments import (
    add_engine_arguments,
    add_repeatable_argument,
    add_run_arguments,
    check_duration,
    repeatable_overrides,
)
from tipguard.cli.commands.compare import validate_inputs
from tipguard.control.presets import find_preset, load_preset
from tipguard.errors import ValidationError
from tipguard.experiments.engine import RunJob, run_many, write_preset_with_overrides
from tipguard.experiments.plots import plot_tradeoff
from tipguard.experiments.report import markdown_table, plural, write_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tipguard tune``."""
    parser.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                        help="scenario names or paths")
    parser.add_argument("--param", required=True, metavar="NAME=START:STOP:STEP",
                        help="preset field and its sweep, e.g. tof_min=500:3000:500 (the "
                             "per-wheel margin [N])")
    parser.add_argument("--controller", "-c", default="tof_mpc", metavar="PRESET",
                        help="controller preset to tune (default tof_mpc)")
    parser.add_argument("--variants", type=int, default=0, metavar="N",
                        help="randomised variants per scenario besides the original")
    parser.add_argument("--out", default="tipguard-out/tune", metavar="DIR",
                        help="folder for tune.json and tradeoff.png")
    add_run_arguments(parser, "each scenario")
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


def check_param(controller: str, param: str, text: str) -> None:
    """A sweepable field: a number or a list of numbers of the preset's config.

    Raises:
        ValidationError: naming ``--param``, the name given, and the close matches among
            the preset's numeric fields (not the whole list of its keys).
    """
    _, config = load_preset(controller)
    numeric = [f.name for f in dataclasses.fields(config) if _is_numeric(getattr(config, f.name))]
    if param in numeric:
        return
    close = difflib.get_close_matches(param, numeric, n=3, cutoff=0.5)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    raise ValidationError("--param", text,
                          f"a numeric field of the {Path(str(controller)).stem} preset; {hint}"
                          f"each field is described in {find_preset(controller)}")


def _is_numeric(value: Any) -> bool:
    items = value if isinstance(value, tuple) else (value,)
    return bool(items) and all(isinstance(v, int | float) and not isinstance(v, bool)
                               for v in items)


def field_unit(controller: str | Path, param: str) -> str:
    """The unit of a preset field [as written in brackets]: from the comment on its line
    in the preset file (or its base preset), else from the field's entry in its config
    class's docstring; "" if none is given.
    """
    path = find_preset(controller)
    text = path.read_text(encoding="utf-8")
    for line in text.splitlines():
        if re.match(rf"\s*{re.escape(param)}\s*=", line) and "#" in line:
            return _bracket(line.partition("#")[2], last=True)
    base = tomllib.loads(text).get("base")
    if isinstance(base, str) and not re.search(rf"^\s*{re.escape(param)}\s*=", text, re.M):
        local = path.parent / base
        return field_unit(local if local.is_file() else base, param)
    _, config = load_preset(path)
    for cls in type(config).__mro__:
        entry = re.search(rf"^\s+{re.escape(param)}: (.*)$", cls.__doc__ or "", re.M)
        if entry:
            return _bracket(entry.group(1), last=False)
    return ""


def _bracket(text: str, *, last: bool) -> str:
    """The first (or last) [unit] of a comment; "" for none or "[-]"."""
    units = re.findall(r"\[([^\]]+)\]", text)
    unit = (units[-1] if last else units[0]).strip() if units else ""
    return "" if unit == "-" else unit


def recommendation_text(rows: Sequence[dict[str, Any]], best: dict[str, Any] | None,
                        param: str, unit: str) -> str:
    """The recommendation, and whether it lies on an edge of the sweep."""
    u = f" {unit}" if unit else ""
    if best is None:
        return (f"no value of {param} in the sweep avoided lift-off on every run: "
                f"extend the sweep above {rows[-1][param]:g}{u}")
    text = (f"recommended {param} = {best[param]:g}{u} (the smallest swept value with no "
            f"lift-off; mean completion {100 * best['completion']:.0f} %)")
    if best is rows[0] and len(rows) > 1:
        text += (f"\n  this is the lowest value swept: a smaller {param} may be safe too; "
                 f"extend the sweep below {best[param]:g}{u}")
    elif best is rows[-1] and len(rows) > 1:
        text += (f"\n  this is the highest value swept and the only safe one: the margin "
                 f"may be barely enough; extend the sweep above {best[param]:g}{u}")
    return text


def display_rows(rows: Sequence[dict[str, Any]], param: str, unit: str
                 ) -> list[dict[str, Any]]:
    """The sweep table as printed: completion in per cent, units in the headers."""
    head = f"{param} [{unit}]" if unit else param
    return [{head: r[param], "runs": r["runs"], "lifted": r["lifted"], "tipped": r["tipped"],
             "errors": r["errors"], "min load [N]": r["min_load_n"],
             "completion [%]": 100.0 * r["completion"], "p99 step [ms]": r["p99_step_ms"]}
            for r in rows]


def execute(args: argparse.Namespace) -> int:
    """Validate, run the sweep, print table and recommendation; returns the exit code."""
    param, values = parse_sweep(args.param)
    check_param(args.controller, param, args.param)
    if args.variants < 0 or args.variants > 1000:
        raise ValidationError("--variants", args.variants, "an integer in [0, 1000]")
    check_duration(args.duration)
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
    print(f"tipguard tune: {param} over {plural(len(values), 'value')} × "
          f"{plural(len(paths), 'scenario')} × {plural(args.variants + 1, 'variant')} = "
          f"{plural(len(jobs), 'run')} on engine {args.engine!r}"
          + (" (repeatable)" if args.repeatable else ""))
    records = run_many(jobs, engine=args.engine, address=args.address, workers=args.workers,
                       progress=not args.no_progress)
    rows = aggregate(values, records, param)
    best = recommend(rows, param)
    unit = field_unit(args.controller, param)
    print(markdown_table(display_rows(rows, param, unit)))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = plot_tradeoff(rows, param, unit, out / "tradeoff.png", best)
    write_json({"param": param, "controller": args.controller,
                "repeatable": args.repeatable, "rows": rows,
                "recommended": best, "runs": [
                    {k: r.get(k) for k in ("scenario", "variant", param, "lifted", "tipped",
                                           "min_load_n", "completion", "p99_step_ms",
                                           "error")} for r in records]},
               out / "tune.json")
    print(recommendation_text(rows, best, param, unit))
    print(f"wrote {out / 'tune.json'} and {png}")
    errors = [r for r in records if "error" in r or r.get("supervisor_error")
              or r.get("plant_error")]
    for r in errors[:3]:
        why = r.get("error") or r.get("supervisor_error") or r.get("plant_error")
        print(f"  run failed: {r.get('scenario')} variant {r.get('variant')}: {why}")
    return 1 if best is None or errors else 0
