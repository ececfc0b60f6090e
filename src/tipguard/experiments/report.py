"""Reports of closed-loop runs: JSON summary, npz + CSV log, plots, video, tables.

The plots are drawn by :mod:`tipguard.experiments.plots` (``loads.png``, ``terms.png``,
``support.png``, ``commands.png``); the video, rendered offscreen through MuJoCo during
the run, gets each wheel's load drawn on it by :mod:`tipguard.experiments.video`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.experiments.metrics import RunResult
from tipguard.experiments.plots import (
    ARM_JOINT_LABELS,
    margin_of,
    plot_commands,
    plot_loads,
    plot_support,
    plot_terms,
)
from tipguard.experiments.video import annotated_frames, write_video
from tipguard.physics.loads import WHEEL_NAMES


def jsonable(x: Any) -> Any:
    """``x`` with mappings, sequences, numpy arrays and scalars made JSON types, NaN/inf
    as None and paths as strings."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(data: Any, path: str | Path) -> Path:
    """Write JSON (NaN/inf -> null, numpy -> lists), creating the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n",
                    encoding="utf-8")
    return path


def write_log_npz(log: Mapping[str, np.ndarray], path: str | Path) -> Path:
    """All log arrays, uncompressed npz (no pickles: strings are unicode arrays)."""
    path = Path(path)
    np.savez(path, **{k: np.asarray(v) for k, v in log.items()})
    return path


def write_log_csv(result: RunResult, path: str | Path) -> Path:
    """A flat CSV: one row per step, one column per scalar channel (units in headers)."""
    log = result.log
    names = list(result.meta.get("term_names", []))
    joints = tuple(result.meta.get("arm_joints", ARM_JOINT_LABELS))
    header: list[str] = ["time_s"]
    columns: list[np.ndarray] = [log["time"]]
    spec: Sequence[tuple[str, Sequence[str], str]] = (
        ("nominal_twist", ("vx", "vy", "psidot"), "nominal"),
        ("command_twist", ("vx", "vy", "psidot"), "command"),
        ("nominal_arm_qd", joints, "nominal_qd"),
        ("command_arm_qd", joints, "command_qd"),
        ("loads", WHEEL_NAMES, "load_n"),
        ("predicted_loads", WHEEL_NAMES, "predicted_n"),
        ("cop", ("x", "y"), "cop_m"),
        ("terms", tuple(names), "term_n"),
    )
    for key, subs, prefix in spec:
        arr = np.asarray(log[key])
        for i, s in enumerate(subs[: arr.shape[1] if arr.ndim == 2 else 0]):
            header.append(f"{prefix}_{s}")
            columns.append(arr[:, i])
    for key in ("tilt_deg", "step_ms", "changed", "level"):
        header.append(key)
        columns.append(np.asarray(log[key]))
    header.append("limiting_wheel")  # by name (FL, FR, RR, RL), not by index
    columns.append(np.asarray(WHEEL_NAMES)[np.asarray(log["limiting_wheel"], dtype=int)])
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(log["time"].size):
            w.writerow([_cell(c[k]) for c in columns])
    return path


def _cell(v: Any) -> str:
    if isinstance(v, np.bool_ | bool):
        return str(int(bool(v)))
    if isinstance(v, np.floating | float):
        return f"{float(v):.6g}"
    return str(v)


def write_report(
    result: RunResult, out_dir: str | Path, frames: Sequence[np.ndarray] | None = None,
) -> dict[str, Path]:
    """Write summary.json, log.npz, log.csv, the four PNG plots (and video.mp4)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    files["summary"] = write_json(result.summary, out / "summary.json")
    files["log_npz"] = write_log_npz(result.log, out / "log.npz")
    files["log_csv"] = write_log_csv(result, out / "log.csv")
    files["loads_png"] = plot_loads(result, out / "loads.png")
    files["terms_png"] = plot_terms(result, out / "terms.png")
    files["support_png"] = plot_support(result, out / "support.png")
    files["commands_png"] = plot_commands(result, out / "commands.png")
    if frames:
        frame_dt = _frame_dt(result)
        every = max(1, round(frame_dt / float(result.meta.get("dt", 0.01))))
        margin = margin_of(result.log)
        shown = annotated_frames(frames, result.log, 0.0 if margin is None else margin, every)
        files["video"] = write_video(shown, out / "video.mp4",
                                     fps=max(1, round(1.0 / max(frame_dt, 1e-3))))
    return files


def _frame_dt(result: RunResult) -> float:
    dt = float(result.meta.get("dt", 0.01))
    return max(1, round((1.0 / 25.0) / dt)) * dt


# --------------------------------------------------------------------------- tables


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        if abs(v) >= 100.0 or v.is_integer():
            return f"{v:.0f}"
        return f"{v:.3g}"
    return str(v)


def plural(n: int, word: str) -> str:
    """``1 scenario``, ``2 scenarios``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                   headers: Sequence[str] | None = None) -> str:
    """A GitHub-markdown table of dict rows (columns default to the first row's keys)."""
    if not rows:
        return "(no rows)"
    columns = list(columns or rows[0].keys())
    headers = list(headers or columns)
    cells = [[_fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(headers)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"
              for row in cells]
    return "\n".join(lines)


def summary_table(summary: Mapping[str, Any]) -> str:
    """The ``tipguard run`` summary: per-wheel table, run figures, and what they mean."""
    per_wheel = summary.get("min_load_per_wheel_n", {})
    lift = summary.get("lift_off_time_per_wheel_s", {})
    rows = [{"wheel": w, "min load [N]": per_wheel.get(w), "lift-off [s]": lift.get(w)}
            for w in WHEEL_NAMES]
    facts = [
        {"quantity": "limiting wheel (lowest load)", "value": _limiting_text(summary)},
        {"quantity": "its dominant load term there", "value": _dominant_text(summary)},
        {"quantity": "tipped", "value": summary.get("tipped")},
        {"quantity": "tip time [s]", "value": summary.get("tip_time_s")},
        {"quantity": "first lift-off [s]", "value": summary.get("lift_off_time_s")},
        {"quantity": "time with a wheel lifted [s]", "value": summary.get("lifted_time_s")},
        {"quantity": "steps read \"ok\" with a wheel lifted",
         "value": summary.get("ok_while_lifted_steps")},
        {"quantity": "max tilt [deg]", "value": summary.get("max_tilt_deg")},
        {"quantity": "task completion [%]", "value": 100.0 * summary.get("completion", 0.0)},
        {"quantity": "intervention share [%] (1)",
         "value": 100.0 * summary.get("intervention_share", 0.0)},
        {"quantity": "route deviation mean / max [deg] (3)",
         "value": f"{_fmt(summary.get('route_deviation_deg'))} / "
                  f"{_fmt(summary.get('route_deviation_max_deg'))}"},
        {"quantity": "step time mean / p99 / max [ms]",
         "value": f"{_fmt(summary.get('step_ms_mean'))} / {_fmt(summary.get('p99_step_ms'))}"
                  f" / {_fmt(summary.get('step_ms_max'))}"},
        {"quantity": "max |predicted − true| load [N] (2)",
         "value": summary.get("max_prediction_error_n")},
    ]
    if summary.get("lifted") and summary.get("completion_to_lift") is not None:
        facts.insert(8, {"quantity": "task completion before the first lift-off [%]",
                         "value": 100.0 * summary["completion_to_lift"]})
    for key, label in (("plant_error", "plant error"), ("supervisor_error", "supervisor error"),
                       ("first_fault", "first supervisor fault")):
        if summary.get(key):
            facts.append({"quantity": label, "value": summary[key]})
    notes = ("(1) the share of control steps whose command the supervisor changed from "
             "the nominal.\n"
             "(2) the model's largest error against the plant's ground truth, over every "
             "wheel and step;\n    a large one points at what the model cannot see (a "
             "kerb, a pull on the tool, the chassis' swing).\n"
             "(3) the angle between the commanded and the nominal chassis twist "
             "(v_x, v_y, 1 m × ψ̇),\n    its mean weighted by the commanded speed: 0 "
             "for a twist only scaled along the nominal path.")
    return markdown_table(rows) + "\n\n" + markdown_table(facts) + "\n" + notes


def _limiting_text(summary: Mapping[str, Any]) -> str:
    wheel = summary.get("limiting_wheel")
    if wheel is None:
        return "—"
    load = summary.get("min_load_per_wheel_n", {}).get(wheel)
    return f"{wheel}: {_fmt(load)} N at {summary.get('limiting_time_s', 0.0):.2f} s"


def _dominant_text(summary: Mapping[str, Any]) -> str:
    term = summary.get("dominant_term")
    if term is None:
        return "— (the supervisor reported no breakdown of this wheel there)"
    return f"{term} ({summary['dominant_term_n'] / 1e3:+.2f} kN)"


def stop_only_reference(records: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Per scenario: passthrough's completion before its first lift-off
    (``completion_to_lift``), the share of the task a supervisor that stops every motion
    at the instant of the lift-off would keep (``metrics``); scenarios without a
    passthrough record (the preset named ``passthrough`` or a file ``passthrough.toml``)
    are left out."""
    return {str(r["scenario"]): float(r["completion_to_lift"]) for r in records
            if Path(str(r["controller"])).stem == "passthrough"
            and r.get("completion_to_lift") is not None}


def compare_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Scenarios × controllers markdown table of compare records, each run's completion
    next to its scenario's stop-only reference (``stop_only_reference``)."""
    reference = stop_only_reference(records)
    rows = []
    for r in records:
        ref = reference.get(str(r["scenario"]))
        rows.append({
            "scenario": r["scenario"], "controller": r["controller"],
            "lifted": r["lifted"], "tipped": r["tipped"],
            "min load [N]": r["min_load_n"],
            "completion [%]": None if r.get("completion") is None
            else 100.0 * float(r["completion"]),
            "stop-only ref. [%]": None if ref is None else 100.0 * ref,
            "p99 step [ms]": r["p99_step_ms"],
            **({"error": r["error"]} if r.get("error") else {}),
        })
    cols = ["scenario", "controller", "lifted", "tipped", "min load [N]", "completion [%]",
            "stop-only ref. [%]", "p99 step [ms]"]
    if any("error" in r for r in rows):
        cols.append("error")
    return markdown_table(rows, cols)


def completion_against_reference(records: Sequence[Mapping[str, Any]]) -> str:
    """One line per controller: its mean completion over the scenarios that have a
    stop-only reference, against the mean reference of the same scenarios ("" when
    passthrough did not run)."""
    reference = stop_only_reference(records)
    if not reference:
        return ""
    lines = []
    for controller in dict.fromkeys(str(r["controller"]) for r in records):
        done = [(float(r["completion"]), reference[str(r["scenario"])]) for r in records
                if r["controller"] == controller and r.get("completion") is not None
                and str(r["scenario"]) in reference]
        if done:
            ours, ref = np.mean(done, axis=0)
            lines.append(f"{controller}: completion {100 * ours:.1f} % against the stop-only "
                         f"reference {100 * ref:.1f} % ({plural(len(done), 'scenario')})")
    return "\n".join(lines)
