"""Plots of closed-loop runs and margin sweeps (PNG, matplotlib's Agg backend).

- ``loads.png``: ground-truth normal load of each wheel FL, FR, RR, RL [kN] over time
  [s], with the supervisor's predicted loads (dashed), the margin TOF_min (dotted) and
  the lift-off spans shaded (load below the lift threshold, ``lift_mask``);
- ``terms.png``: the 11 terms ζ_k of eqs. 64-111 [kN] of the limiting wheel over time,
  one colour per term, with their sum (the wheel's load);
- ``support.png``: top view of the support polygon (contact points in {B_C}) and the
  centre-of-pressure path Σ N_i p_i / Σ N_i [m], coloured by time;
- ``commands.png``: nominal against supervised command, one panel per channel the
  nominal or the supervisor uses (v_x, v_y [m/s], ψ̇ [rad/s], arm joint rates);
- ``tradeoff.png``: a margin sweep's safety against productivity;
- ``validate_*.png``: the analytic loads against the plant's contact forces (the
  validation manoeuvre, the lift run and the tilt table).

Legends sit outside the data; channels that stay at zero get no panel of their own but
are named in the figure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.control.presets import ITERATION_BUDGET
from tipguard.experiments.metrics import RunResult, lift_mask
from tipguard.experiments.validation_cases import LIFT_RUN_PAYLOAD
from tipguard.experiments.validation_report import ValidationReport
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES

#: One colour per wheel, the same in every plot and in the video.
WHEEL_COLOURS: tuple[str, ...] = ("tab:blue", "tab:orange", "tab:red", "tab:green")
#: One distinct colour per load term (TERM_NAMES order); the sum is black.
TERM_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#000080",
)
#: Line style per term group: static and arm terms solid, dynamic terms dashed.
_TERM_STYLES: tuple[str, ...] = ("-",) * 6 + ("--",) * 5
#: A term whose magnitude never exceeds this is left out of the plot [N].
TERM_PLOT_FLOOR_N = 10.0
#: A command channel whose nominal and supervised values stay below this is left out.
IDLE_CHANNEL = 1e-3
#: The chassis channels of a command, with their units.
_TWIST_CHANNELS: tuple[tuple[str, str], ...] = (("v_x", "m/s"), ("v_y", "m/s"),
                                                ("yaw rate", "rad/s"))
#: The reference arm's joints (a run whose log does not name its arm) and their rate units.
ARM_JOINT_LABELS: tuple[str, ...] = ("slew", "lift", "tilt", "extend")
_RATE_UNITS: Mapping[str, str] = {"slew": "rad/s", "lift": "rad/s", "tilt": "rad/s",
                                  "extend": "m/s"}


def _plt() -> Any:
    """pyplot on the Agg backend (imported here: only reports need matplotlib)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def run_label(result: RunResult) -> str:
    """``scenario — controller`` with the preset's name, not a temporary file's path."""
    return f"{result.scenario} — {preset_label(result.controller)}"


def preset_label(controller: Any) -> str:
    """The preset name of a controller given by name or path.

    A preset written with overrides (``<name>-<key>=<value>-….toml``) is labelled by its
    base name and "repeatable" when the overrides are the iteration budget of
    ``--repeatable``, else "with overrides".
    """
    stem = Path(str(controller)).stem
    name, sep, rest = stem.partition("-")
    if not (sep and "=" in rest):
        return stem
    keys = {part.partition("=")[0] for part in rest.split("-") if "=" in part}
    return f"{name} ({'repeatable' if keys <= set(ITERATION_BUDGET) else 'with overrides'})"


def _spans(mask: np.ndarray, t: np.ndarray, dt: float) -> list[tuple[float, float]]:
    spans: list[tuple[float, float]] = []
    k, n = 0, mask.size
    while k < n:
        if mask[k]:
            s = k
            while k < n and mask[k]:
                k += 1
            spans.append((float(t[s]), float(t[k - 1] + dt)))
        else:
            k += 1
    return spans


def margin_of(log: Mapping[str, np.ndarray]) -> float | None:
    """The margin TOF_min [N] the run used: the median of predicted − margin."""
    pred, marg = log.get("predicted_loads"), log.get("margins")
    if pred is None or marg is None:
        return None
    diff = (pred - marg)[np.isfinite(pred - marg)]
    return float(np.median(diff)) if diff.size else None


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
    margin_n = margin_of(log) if margin_n is None else margin_n
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, log["loads"][:, j] / 1e3, color=WHEEL_COLOURS[j], lw=1.4,
                label="plant (ground truth)")
        pred = log["predicted_loads"][:, j]
        if np.isfinite(pred).any():
            ax.plot(t, pred / 1e3, "--", color="k", lw=0.8, label="predicted by the model")
        if margin_n is not None and math.isfinite(margin_n):
            ax.axhline(margin_n / 1e3, color="tab:purple", lw=1.0, ls=":",
                       label=f"margin TOF_min = {margin_n:.0f} N")
        ax.axhline(0.0, color="grey", lw=0.5)
        for a, b in _spans(lifted[:, j], t, dt):
            ax.axvspan(a, b, color="red", alpha=0.25, lw=0, label="lifted")
        ax.set_ylabel(f"{WHEEL_NAMES[j]} [kN]")
        ax.set_ylim(bottom=min(-0.05 * ax.get_ylim()[1], ax.get_ylim()[0]))
        ax.grid(alpha=0.3)
    handles, labels = _unique_legend(axes)
    tip = result.summary.get("tip_time_s")
    title = f"{run_label(result)}: wheel normal loads"
    if tip is not None:
        title += f" (tipped at {tip:.2f} s)"
        for ax in axes:
            ax.axvline(tip, color="red", lw=1.2)
    fig.suptitle(title)
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=8,
               bbox_to_anchor=(0.5, 0.955), frameon=False)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _unique_legend(axes: Any) -> tuple[list[Any], list[str]]:
    seen: dict[str, Any] = {}
    for ax in np.atleast_1d(axes):
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    return list(seen.values()), list(seen)


def plot_terms(result: RunResult, path: Path) -> Path:
    """The 11 load terms (eqs. 64-111) of the limiting wheel over time [kN]."""
    plt = _plt()
    log = result.log
    t = log["time"]
    terms = log["terms"]
    wheels = np.asarray(log["limiting_wheel"], dtype=int) if t.size else np.zeros(0, int)
    changes = t.size and np.any(wheels != wheels[0])
    if changes:
        fig, (ax, ax1) = plt.subplots(2, 1, figsize=(11, 7), sharex=True,
                                      gridspec_kw={"height_ratios": [4, 1]})
    else:
        fig, ax = plt.subplots(figsize=(11, 6))
    left_out: list[str] = []
    if terms.size and np.isfinite(terms).any():
        data = np.nan_to_num(terms)
        for i, name in enumerate(TERM_NAMES[: data.shape[1]]):
            if np.max(np.abs(data[:, i])) < TERM_PLOT_FLOOR_N:
                left_out.append(name)
                continue
            ax.plot(t, data[:, i] / 1e3, color=TERM_COLOURS[i], ls=_TERM_STYLES[i],
                    lw=1.2, label=f"{i + 1} {name}")
        ax.plot(t, data.sum(axis=1) / 1e3, color="k", lw=2.0, label="sum = wheel load")
        ax.axhline(0.0, color="grey", lw=0.5)
        if left_out:
            ax.plot([], [], " ", label=f"|ζ| < {TERM_PLOT_FLOOR_N:.0f} N: "
                    + ", ".join(left_out))
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    else:
        ax.text(0.5, 0.5, "no term breakdown reported by this controller",
                transform=ax.transAxes, ha="center")
    ax.set_ylabel("term ζ [kN]")
    ax.grid(alpha=0.3)
    which = ("the limiting wheel" if changes or not t.size
             else f"the limiting wheel, {WHEEL_NAMES[wheels[0]]} throughout")
    ax.set_title(f"{run_label(result)}: load terms of {which}")
    bottom = ax
    if changes:
        ax1.step(t, wheels, where="post", color="k")
        ax1.set_yticks(range(4), WHEEL_NAMES)
        ax1.set_ylim(-0.5, 3.5)
        ax1.set_ylabel("limiting wheel")
        ax1.grid(alpha=0.3)
        bottom = ax1
    bottom.set_xlabel("time [s]")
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
    fig, ax = plt.subplots(figsize=(7.5, 6))
    poly = np.vstack([contacts, contacts[:1]])
    ax.plot(poly[:, 0], poly[:, 1], "k-", lw=1.5, label="support polygon")
    for j, (x, y) in enumerate(contacts):
        ax.plot(x, y, "o", color=WHEEL_COLOURS[j], ms=10)
        ax.annotate(WHEEL_NAMES[j], (x, y), textcoords="offset points", xytext=(8, 8))
    ok = np.isfinite(cop).all(axis=1) if cop.size else np.zeros(0, bool)
    if ok.any():
        sc = ax.scatter(cop[ok, 0], cop[ok, 1], c=t[ok], s=4, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="time [s]", shrink=0.8)
        ax.plot(cop[ok][0, 0], cop[ok][0, 1], "g^", ms=9, label="start")
        ax.plot(cop[ok][-1, 0], cop[ok][-1, 1], "rs", ms=8, label="end")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, fontsize=8,
              frameon=False)
    ax.set_aspect("equal")
    ax.margins(0.15)
    ax.set_xlabel("x [m] (forward)")
    ax.set_ylabel("y [m] (left)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{run_label(result)}:\ncentre of pressure in the chassis frame",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def channels_in_use(nominal: np.ndarray, supervised: np.ndarray) -> list[int]:
    """Indices of the command channels whose nominal or supervised value reaches
    ``IDLE_CHANNEL`` in magnitude at some step (channel 0 when none does)."""
    if nominal.shape[0] == 0:
        return [0]
    peak = np.max(np.abs(np.vstack([nominal, supervised])), axis=0)
    return [i for i in range(peak.size) if peak[i] >= IDLE_CHANNEL] or [0]


def plot_commands(result: RunResult, path: Path) -> Path:
    """Nominal against supervised command, one panel per channel in use."""
    plt = _plt()
    log = result.log
    t = log["time"]
    joints = tuple(result.meta.get("arm_joints", ARM_JOINT_LABELS))
    channels = [*_TWIST_CHANNELS, *((j, _RATE_UNITS.get(j, "rad/s or m/s")) for j in joints)]
    if t.size:
        nom = np.hstack([log["nominal_twist"], log["nominal_arm_qd"]])
        sup = np.hstack([log["command_twist"], log["command_arm_qd"]])
    else:
        nom = sup = np.zeros((0, len(channels)))
    used = channels_in_use(nom, sup)
    idle = [channels[i][0] for i in range(nom.shape[1]) if i not in used]
    fig, axes = plt.subplots(len(used), 1, figsize=(10, 1.5 * len(used) + 1.4),
                             sharex=True, squeeze=False)
    for ax, i in zip(axes[:, 0], used, strict=True):
        if t.size:
            ax.plot(t, nom[:, i], color="grey", lw=2.2, label="nominal (operator)")
            ax.plot(t, sup[:, i], color="tab:blue", lw=1.1, label="supervised (sent)")
        name, unit = channels[i]
        ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    title = f"{run_label(result)}: nominal against supervised command"
    if idle:
        title += f"\n(zero throughout: {', '.join(idle)})"
    fig.suptitle(title, fontsize=10)
    handles, labels = _unique_legend(axes[:, 0])
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_tradeoff(rows: Sequence[Mapping[str, Any]], param: str, unit: str, path: Path,
                  best: Mapping[str, Any] | None) -> Path:
    """Safety (runs with lift-off [%], lowest load [kN]) against mean completion [%]."""
    plt = _plt()
    x = np.array([float(r[param]) for r in rows])
    fig, ax = plt.subplots(figsize=(9, 5.5))
    width = 0.6 * float(np.min(np.diff(x))) if x.size > 1 else 0.5
    ax.bar(x, [100.0 * r["lifted"] / max(r["runs"], 1) for r in rows], width=width,
           color="tab:red", alpha=0.4, label="runs with a lifted wheel [%]")
    ax.plot(x, [100.0 * r["completion"] for r in rows], "o-", color="tab:blue",
            clip_on=False, label="mean task completion [%]")
    ax.set_ylim(0.0, 110.0)
    ax.set_ylabel("runs with lift-off, completion [%]")
    ax.set_xlabel(f"{param} [{unit}]" if unit else param)
    ax2 = ax.twinx()
    loads = [r["min_load_n"] / 1e3 for r in rows]
    ax2.plot(x, loads, "s--", color="k", clip_on=False, label="lowest wheel load [kN]")
    top = max([v for v in loads if math.isfinite(v)], default=1.0)
    ax2.set_ylim(0.0, 1.1 * top if top > 0 else 1.0)
    ax2.set_ylabel("lowest wheel load [kN]")
    if best is not None:
        ax.axvline(float(best[param]), color="tab:green", lw=2,
                   label=f"recommended {param} = {float(best[param]):g}")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
              fontsize=8, frameon=False)
    ax.set_title(f"tune {param}: safety against productivity")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_validation(report: ValidationReport, out_dir: Path) -> list[Path]:
    """The validation's PNGs: analytic against MuJoCo wheel loads [kN] and ITOM [kN·m]
    over time (manoeuvre, lift run); tilt-table loads [kN] against the table angle [deg]."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [(report.manoeuvre, "validate_manoeuvre.png",
             f"Section VIII manoeuvre (payload {report.config.payload_mass:.0f} kg): "
             "wheel loads and ITOM")]
    if report.lift_run is not None:
        runs.append((report.lift_run, "validate_lift_run.png",
                     f"Lift run (payload {LIFT_RUN_PAYLOAD:.0f} kg) up to the RR lift-off"))
    paths = [_plot_manoeuvre(plt, man, title, out_dir / name) for man, name, title in runs]
    fig, axes = plt.subplots(len(report.tilt), 1, figsize=(9, 2.6 * len(report.tilt) + 0.8),
                             squeeze=False, sharex=False)
    for ax, t in zip(axes[:, 0], report.tilt, strict=True):
        deg = np.degrees(t.alpha)
        for k, w in enumerate(WHEEL_NAMES):
            ax.plot(deg, t.plant[:, k] / 1e3, "-", color=WHEEL_COLOURS[k], lw=1.4,
                    label=f"{w}, MuJoCo")
            ax.plot(deg, t.analytic[:, k] / 1e3, "--", color="k", lw=0.8,
                    label="analytic" if k == 0 else None)
        ax.axvline(math.degrees(t.plant_lift), color="tab:purple", lw=1.0,
                   label="first lift-off in the plant")
        ax.set_ylabel("load [kN]")
        ax.set_title(f"heading {math.degrees(t.case.heading):.0f}°, payload "
                     f"{t.case.payload_mass:.0f} kg", fontsize=9)
        ax.grid(alpha=0.3)
    handles, labels = _unique_legend(axes[:, 0])
    fig.legend(handles, labels, loc="upper center", ncol=6, fontsize=8, frameon=False)
    axes[-1, 0].set_xlabel("table angle α [deg]")
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.5 / (2.6 * len(report.tilt) + 0.8)))
    path = out_dir / "validate_tilt_table.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [*paths, path]


def _plot_manoeuvre(plt: Any, man: Any, title: str, path: Path) -> Path:
    fig, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    for k, w in enumerate(WHEEL_NAMES):
        ax = axes[k]
        ax.plot(man.time, man.plant[:, k] / 1e3, "-", color=WHEEL_COLOURS[k], lw=1.6,
                label="MuJoCo (contact forces)")
        ax.plot(man.time, man.analytic[:, k] / 1e3, "--", color="k", lw=1.0,
                label="analytic, pinocchio arm wrench")
        ax.plot(man.time, man.analytic_mj_wrench[:, k] / 1e3, ":", color="tab:grey", lw=1.2,
                label="analytic, MuJoCo mount wrench")
        ax.set_ylabel(f"TOF {w} [kN]")
        ax.grid(alpha=0.3)
    axes[4].plot(man.time, man.itom / 1e3, "-", color="tab:purple", label="ITOM (overall)")
    axes[4].axhline(0.0, color="k", lw=0.8)
    axes[4].set_ylabel("ITOM [kN·m]\n(< 0: stable)")
    axes[4].set_xlabel("time [s]")
    axes[4].grid(alpha=0.3)
    if man.lift is not None:
        for ax in axes:
            ax.axvline(man.lift.time, color="tab:green", lw=1.0, label="first lift-off")
    handles, labels = _unique_legend(axes)
    fig.suptitle(title)
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.965), ncol=3,
               fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
