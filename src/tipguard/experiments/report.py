"""Reports of closed-loop runs: PNG plots, JSON summary, npz + CSV log, MP4, tables.

Plots (matplotlib, Agg backend, no display needed):

- ``loads.png``: ground-truth normal load of each wheel FL, FR, RR, RL [N] over time [s],
  with the supervisor's predicted loads (dashed), the margin line and the lift-off spans
  shaded (load below the lift threshold, ``metrics.lift_mask``);
- ``terms.png``: the term breakdown of the limiting wheel (the 11 terms of eqs. 64-111,
  TERM_NAMES order) [N] over time, stacked;
- ``support.png``: top view of the support polygon (contact points in {B_C}) and the
  centre-of-pressure path Σ N_i p_i / Σ N_i [m], coloured by time;
- ``commands.png``: nominal vs supervised chassis twist (v_x, v_y, ψ̇) and arm joint rates.

The video is rendered offscreen through MuJoCo with ``MUJOCO_GL=egl`` (set before
``mujoco`` is imported, ``prepare_offscreen_gl``) and written with imageio-ffmpeg.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.experiments.metrics import RunResult, lift_mask

WHEELS: tuple[str, ...] = ("FL", "FR", "RR", "RL")
WHEEL_COLOURS: tuple[str, ...] = ("tab:blue", "tab:orange", "tab:red", "tab:green")
#: the contract arm's joints, for a run whose log does not name its arm
ARM_JOINT_LABELS: tuple[str, ...] = ("slew", "lift", "tilt", "extend")
#: plot labels of the contract arm's joint rates
CONTRACT_RATE_LABELS: dict[str, str] = {"slew": "slew [rad/s]", "lift": "lift [rad/s]",
                                        "tilt": "tilt [rad/s]", "extend": "extend [m/s]"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _spans(mask: np.ndarray, t: np.ndarray, dt: float) -> list[tuple[float, float]]:
    spans: list[tuple[float, float]] = []
    k = 0
    n = mask.size
    while k < n:
        if mask[k]:
            s = k
            while k < n and mask[k]:
                k += 1
            spans.append((float(t[s]), float(t[k - 1] + dt)))
        else:
            k += 1
    return spans


def plot_loads(result: RunResult, path: Path, margin_n: float | None = None) -> Path:
    """Wheel loads over time with predicted loads, the margin and lift-off shaded."""
    plt = _plt()
    log = result.log
    t = log["time"]
    dt = float(result.meta.get("dt", 0.01))
    scenario = result.meta.get("scenario")
    thr = scenario.criteria.lift_threshold_n if scenario is not None else 1.0
    steps = scenario.criteria.lift_min_steps if scenario is not None else 2
    lifted = lift_mask(log["loads"], thr, steps) if t.size else np.zeros((0, 4), bool)
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    if margin_n is None:
        margin_n = _infer_margin(log)
    for j, ax in enumerate(axes):
        ax.plot(t, log["loads"][:, j] / 1e3, color=WHEEL_COLOURS[j], label="plant (truth)")
        pred = log["predicted_loads"][:, j]
        if np.isfinite(pred).any():
            ax.plot(t, pred / 1e3, "--", color="k", lw=0.9, label="predicted")
        if margin_n is not None and math.isfinite(margin_n):
            ax.axhline(margin_n / 1e3, color="tab:purple", lw=0.8, ls=":", label="margin")
        ax.axhline(0.0, color="grey", lw=0.5)
        for a, b in _spans(lifted[:, j], t, dt):
            ax.axvspan(a, b, color="red", alpha=0.25, lw=0)
        ax.set_ylabel(f"{WHEELS[j]} [kN]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    tip = result.summary.get("tip_time_s")
    title = f"{result.scenario} — {result.controller}: wheel normal loads"
    if tip is not None:
        title += f" (tipped at {tip:.2f} s)"
        for ax in axes:
            ax.axvline(tip, color="red", lw=1.2)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _infer_margin(log: Mapping[str, np.ndarray]) -> float | None:
    """margin = predicted − margins (the Decision's margins are load − margin)."""
    pred = log.get("predicted_loads")
    marg = log.get("margins")
    if pred is None or marg is None:
        return None
    diff = pred - marg
    diff = diff[np.isfinite(diff)]
    if diff.size == 0:
        return None
    return float(np.median(diff))


def plot_terms(result: RunResult, path: Path) -> Path:
    """Term breakdown (eqs. 64-111) of the limiting wheel over time [kN]."""
    plt = _plt()
    log = result.log
    t = log["time"]
    names = list(result.meta.get("term_names", []))
    terms = log["terms"]
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(10, 7), sharex=True,
                                   gridspec_kw={"height_ratios": [3, 1]})
    if terms.size and np.isfinite(terms).any():
        data = np.nan_to_num(terms) / 1e3
        cmap = plt.get_cmap("tab20")
        for i in range(data.shape[1]):
            if np.any(np.abs(data[:, i]) > 1e-6):
                label = names[i] if i < len(names) else f"term {i + 1}"
                ax0.plot(t, data[:, i], color=cmap(i % 20), label=label, lw=1.0)
        ax0.plot(t, data.sum(axis=1), color="k", lw=1.6, label="sum")
        ax0.legend(fontsize=7, ncol=4, loc="upper right")
    else:
        ax0.text(0.5, 0.5, "no term breakdown reported by this controller",
                 transform=ax0.transAxes, ha="center")
    ax0.set_ylabel("term [kN]")
    ax0.grid(alpha=0.3)
    ax0.set_title(f"{result.scenario} — {result.controller}: ζ-terms of the limiting wheel")
    if t.size:
        ax1.step(t, log["limiting_wheel"], where="post", color="k")
    ax1.set_yticks(range(4), WHEELS)
    ax1.set_ylabel("limiting")
    ax1.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_support(result: RunResult, path: Path) -> Path:
    """Top view: support polygon and centre-of-pressure path in {B_C} [m]."""
    plt = _plt()
    contacts = np.asarray(result.meta.get("contacts_xy"), dtype=float)
    cop = result.log["cop"]
    t = result.log["time"]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    poly = np.vstack([contacts, contacts[:1]])
    ax.plot(poly[:, 0], poly[:, 1], "k-", lw=1.5)
    for j, (x, y) in enumerate(contacts):
        ax.plot(x, y, "o", color=WHEEL_COLOURS[j], ms=10)
        ax.annotate(WHEELS[j], (x, y), textcoords="offset points", xytext=(8, 8))
    ok = np.isfinite(cop).all(axis=1) if cop.size else np.zeros(0, bool)
    if ok.any():
        sc = ax.scatter(cop[ok, 0], cop[ok, 1], c=t[ok], s=4, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="time [s]")
        ax.plot(cop[ok][0, 0], cop[ok][0, 1], "g^", label="start")
        ax.plot(cop[ok][-1, 0], cop[ok][-1, 1], "rs", label="end")
        ax.legend(loc="center", fontsize=8)
    ax.set_aspect("equal")
    ax.margins(0.15)
    ax.set_xlabel("x [m] (forward)")
    ax.set_ylabel("y [m] (left)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{result.scenario} — {result.controller}: centre of pressure")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_commands(result: RunResult, path: Path) -> Path:
    """Nominal vs supervised commands: twist (v_x, v_y, ψ̇) and arm joint rates."""
    plt = _plt()
    log = result.log
    t = log["time"]
    joints = tuple(result.meta.get("arm_joints", ARM_JOINT_LABELS))
    labels = ["v_x [m/s]", "v_y [m/s]", "ψ̇ [rad/s]"] + [
        CONTRACT_RATE_LABELS.get(j, f"{j} [rad/s, m/s]") for j in joints]
    nom = np.hstack([log["nominal_twist"], log["nominal_arm_qd"]]) if t.size else \
        np.zeros((0, 7))
    sup = np.hstack([log["command_twist"], log["command_arm_qd"]]) if t.size else \
        np.zeros((0, 7))
    n = nom.shape[1] if nom.ndim == 2 else 7
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.4 * n + 1), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        if t.size:
            ax.plot(t, nom[:, i], color="grey", lw=2.0, label="nominal")
            ax.plot(t, sup[:, i], color="tab:blue", lw=1.0, label="supervised")
            peak = float(np.nanmax(np.abs(np.concatenate([nom[:, i], sup[:, i]]))))
            if not peak > 1e-6:  # an unused channel: no axis blown up around 1e-12
                ax.set_ylim(-0.1, 0.1)
        ax.set_ylabel(labels[i] if i < len(labels) else f"u{i}", fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=8)
    np.atleast_1d(axes)[0].set_title(
        f"{result.scenario} — {result.controller}: nominal vs supervised command")
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(data: Any, path: str | Path) -> Path:
    """Write JSON (NaN/inf -> null, numpy -> lists)."""
    path = Path(path)
    path.write_text(json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n",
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
        ("loads", WHEELS, "load_n"),
        ("predicted_loads", WHEELS, "predicted_n"),
        ("cop", ("x", "y"), "cop_m"),
        ("terms", tuple(names), "term_n"),
    )
    for key, subs, prefix in spec:
        arr = np.asarray(log[key])
        for i, s in enumerate(subs[: arr.shape[1] if arr.ndim == 2 else 0]):
            header.append(f"{prefix}_{s}")
            columns.append(arr[:, i])
    for key, label in (("tilt_deg", "tilt_deg"), ("step_ms", "step_ms"),
                       ("limiting_wheel", "limiting_wheel"), ("changed", "changed"),
                       ("level", "level")):
        header.append(label)
        columns.append(np.asarray(log[key]))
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


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: int = 25) -> Path:
    """MP4 through imageio-ffmpeg (libx264)."""
    import imageio.v2 as imageio

    path = Path(path)
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                            macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame, dtype=np.uint8))
    return path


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
        files["video"] = write_video(frames, out / "video.mp4",
                                     fps=max(1, round(1.0 / max(_frame_dt(result), 1e-3))))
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
    """The ``tipguard run`` summary as a two-part markdown table."""
    per_wheel = summary.get("min_load_per_wheel_n", {})
    lift = summary.get("lift_off_time_per_wheel_s", {})
    rows = [{"wheel": w, "min load [N]": per_wheel.get(w), "lift-off [s]": lift.get(w)}
            for w in WHEELS]
    head = markdown_table(rows)
    facts = [
        {"quantity": "tipped", "value": summary.get("tipped")},
        {"quantity": "tip time [s]", "value": summary.get("tip_time_s")},
        {"quantity": "first lift-off [s]", "value": summary.get("lift_off_time_s")},
        {"quantity": "time with a wheel lifted [s]", "value": summary.get("lifted_time_s")},
        {"quantity": "max tilt [deg]", "value": summary.get("max_tilt_deg")},
        {"quantity": "task completion [%]", "value": 100.0 * summary.get("completion", 0.0)},
        {"quantity": "intervention share [%]",
         "value": 100.0 * summary.get("intervention_share", 0.0)},
        {"quantity": "step time mean / p99 / max [ms]",
         "value": f"{_fmt(summary.get('step_ms_mean'))} / {_fmt(summary.get('p99_step_ms'))}"
                  f" / {_fmt(summary.get('step_ms_max'))}"},
        {"quantity": "max |predicted − true| load [N]",
         "value": summary.get("max_prediction_error_n")},
    ]
    if summary.get("lifted") and summary.get("completion_to_lift") is not None:
        facts.insert(6, {"quantity": "task completion before the first lift-off [%]",
                         "value": 100.0 * summary["completion_to_lift"]})
    if summary.get("plant_error"):
        facts.append({"quantity": "plant error", "value": summary["plant_error"]})
    if summary.get("supervisor_error"):
        facts.append({"quantity": "supervisor error", "value": summary["supervisor_error"]})
    if summary.get("first_fault"):
        facts.append({"quantity": "first supervisor fault", "value": summary["first_fault"]})
    return head + "\n\n" + markdown_table(facts)


def compare_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Scenarios × controllers markdown table of compare records."""
    rows = []
    for r in records:
        rows.append({
            "scenario": r["scenario"], "controller": r["controller"],
            "lifted": r["lifted"], "tipped": r["tipped"],
            "min load [N]": r["min_load_n"],
            "completion [%]": None if r.get("completion") is None
            else 100.0 * float(r["completion"]),
            "p99 step [ms]": r["p99_step_ms"],
            **({"error": r["error"]} if r.get("error") else {}),
        })
    cols = ["scenario", "controller", "lifted", "tipped", "min load [N]", "completion [%]",
            "p99 step [ms]"]
    if any("error" in r for r in rows):
        cols.append("error")
    return markdown_table(rows, cols)
