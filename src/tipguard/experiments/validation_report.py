"""What ``tipguard validate`` found: lift-off events, per-check results, the report and
its table."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.experiments.validation_cases import (
    LIFT_PERSIST_S,
    LIFT_RUN_PAYLOAD,
    ManoeuvreConfig,
    StaticCase,
    TiltCase,
)
from tipguard.physics.loads import WHEEL_NAMES

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LiftEvent:
    """The first single-wheel lift-off seen in the plant.

    Attributes:
        source: "manoeuvre" or "tilt[i]".
        wheel: The wheel that lost contact first.
        time: Plant time of the first contact loss [s].
        itom: ITOM overall at that instant [N·m] (< 0 reads "stable").
        tof_at_lift: Analytic TOF of that wheel at that instant [N].
        tof_margin: Its margin TOF_min [N].
        tof_first_below_margin: Time the analytic TOF first went ≤ the margin [s]
            (NaN if never).
    """

    source: str
    wheel: str
    time: float
    itom: float
    tof_at_lift: float
    tof_margin: float
    tof_first_below_margin: float

    @property
    def itom_stable(self) -> bool:
        return self.itom < 0.0

    @property
    def tof_detects(self) -> bool:
        return bool(np.isfinite(self.tof_first_below_margin)
                    and self.tof_first_below_margin <= self.time + 1e-9)


@dataclass
class ManoeuvreResult:
    """Time series of the manoeuvre, one row per control step (t ≥ 0).

    Attributes:
        time [s] (n,); plant, analytic, analytic_mj_wrench, analytic_extended (with
        :func:`out_of_plane_correction`): loads [N] (n, 4), as ``PlantConfig.measurement``
        (period means by default: ``GroundTruth.wheel_loads`` and the observation's
        accelerations are both means over the control period);
        itom [N·m] (n,); in_contact (n, 4); wrench_arm, wrench_mj [N, N·m] (n, 6);
        twist (n, 3); other_contacts (n,); window: rows where all four tyres touch.
    """

    time: FloatArray
    plant: FloatArray
    analytic: FloatArray
    analytic_mj_wrench: FloatArray
    analytic_extended: FloatArray
    itom: FloatArray
    in_contact: NDArray[np.bool_]
    wrench_arm: FloatArray
    wrench_mj: FloatArray
    twist: FloatArray
    other_contacts: NDArray[np.int_]
    lift: LiftEvent | None = None

    @property
    def window(self) -> NDArray[np.bool_]:
        """Rows before the first lift-off (:func:`first_lift`) with all four tyres in
        contact (isolated contact dropouts of the plant are left out)."""
        ok = np.all(self.in_contact, axis=1)
        found = first_lift(self.time, self.in_contact)
        if found is not None:
            ok[found[0]:] = False
        return ok

    @property
    def dropouts(self) -> int:
        """Samples before the first lift-off where a tyre had no contact (dropouts)."""
        found = first_lift(self.time, self.in_contact)
        end = len(self.time) if found is None else found[0]
        return int(np.sum(~np.all(self.in_contact[:end], axis=1)))

    def errors(self, which: str = "arm") -> tuple[FloatArray, FloatArray]:
        """(max |error|, RMS error) per wheel [N] over :attr:`window`."""
        pred = {"arm": self.analytic, "mujoco": self.analytic_mj_wrench,
                "extended": self.analytic_extended}[which]
        err = (pred - self.plant)[self.window]
        if err.size == 0:
            return np.full(4, np.nan), np.full(4, np.nan)
        return np.max(np.abs(err), axis=0), np.sqrt(np.mean(err**2, axis=0))


@dataclass
class TiltResult:
    """One tilt-table run: table angle α [rad] per sample, loads, lift angles [rad]."""

    case: TiltCase
    alpha: FloatArray
    plant: FloatArray
    analytic: FloatArray
    plant_lift: float
    analytic_lift: float
    rigid_lift: float
    lift: LiftEvent | None

    @property
    def error_deg(self) -> float:
        return math.degrees(self.analytic_lift - self.plant_lift)

    @property
    def rigid_error_deg(self) -> float:
        return math.degrees(self.rigid_lift - self.plant_lift)


@dataclass
class StaticResult:
    """Static check: per case the plant and analytic loads [N] and the wheel share [N]."""

    cases: tuple[StaticCase, ...]
    plant: FloatArray
    analytic: FloatArray
    share: FloatArray

    @property
    def error_pct(self) -> FloatArray:
        """|analytic − plant| / share × 100, (n_cases, 4) [%]."""
        return np.abs(self.analytic - self.plant) / self.share[:, None] * 100.0


@dataclass
class ValidationReport:
    """Everything ``tipguard validate`` measured.

    Attributes:
        manoeuvre: The accuracy run (Section VIII manoeuvre, :class:`ManoeuvreConfig`).
        static: The static check.
        tilt: The tilt-table runs.
        config: The manoeuvre's configuration.
        quick: Whether the short version ran.
        lift_run: The same manoeuvre with a heavier payload (``LIFT_RUN_PAYLOAD``), run
            until RR lifts: the dynamic single-wheel lift-off of Figs. 10-11.
    """

    manoeuvre: ManoeuvreResult
    static: StaticResult
    tilt: list[TiltResult]
    config: ManoeuvreConfig
    quick: bool
    lift_run: ManoeuvreResult | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def lift_events(self) -> list[LiftEvent]:
        runs = [self.manoeuvre] + ([self.lift_run] if self.lift_run is not None else [])
        events = [r.lift for r in runs if r.lift is not None]
        return events + [t.lift for t in self.tilt if t.lift is not None]

    def summary(self) -> dict[str, Any]:
        """The ``--json`` content (required keys first, then extras)."""
        max_e, rms_e = self.manoeuvre.errors("arm")
        max_m, rms_m = self.manoeuvre.errors("mujoco")
        max_x, rms_x = self.manoeuvre.errors("extended")
        events = self.lift_events()
        tilt_err = [abs(t.error_deg) for t in self.tilt if np.isfinite(t.error_deg)]
        rigid_err = [abs(t.rigid_error_deg) for t in self.tilt
                     if np.isfinite(t.rigid_error_deg)]
        win = self.manoeuvre.window
        arm_err = np.abs(self.manoeuvre.wrench_arm - self.manoeuvre.wrench_mj)[win]
        out: dict[str, Any] = {
            "max_abs_error_n": dict(zip(WHEEL_NAMES, map(float, max_e), strict=True)),
            "rms_error_n": dict(zip(WHEEL_NAMES, map(float, rms_e), strict=True)),
            "static_error_pct": float(np.max(self.static.error_pct)),
            "tilt_lift_angle_error_deg": float(max(tilt_err)) if tilt_err else float("nan"),
            "itom_stable_at_single_lift": bool(events) and all(e.itom_stable for e in events),
            "tof_detects_single_lift": bool(events) and all(e.tof_detects for e in events),
            # extras
            "max_abs_error_mj_wrench_n": dict(zip(WHEEL_NAMES, map(float, max_m), strict=True)),
            "rms_error_mj_wrench_n": dict(zip(WHEEL_NAMES, map(float, rms_m), strict=True)),
            "max_abs_error_out_of_plane_n": dict(zip(WHEEL_NAMES, map(float, max_x), strict=True)),
            "rms_error_out_of_plane_n": dict(zip(WHEEL_NAMES, map(float, rms_x), strict=True)),
            "arm_wrench_vs_mujoco_max_abs": {
                "force_n": float(np.max(arm_err[:, :3])) if arm_err.size else float("nan"),
                "moment_nm": float(np.max(arm_err[:, 3:])) if arm_err.size else float("nan"),
            },
            "manoeuvre_duration_s": float(self.manoeuvre.time[-1]),
            "manoeuvre_window_s": float(self.manoeuvre.time[win][-1]) if np.any(win) else 0.0,
            "manoeuvre_min_plant_load_n": float(np.min(self.manoeuvre.plant[win])),
            "manoeuvre_other_contacts": int(np.max(self.manoeuvre.other_contacts)),
            "manoeuvre_contact_dropout_samples": self.manoeuvre.dropouts,
            "manoeuvre_samples": len(self.manoeuvre.time),
            "payload_mass_kg": self.config.payload_mass,
            "lift_run": None if self.lift_run is None else {
                "payload_mass_kg": LIFT_RUN_PAYLOAD,
                "max_abs_error_n": dict(zip(WHEEL_NAMES, map(float, self.lift_run.errors()[0]),
                                            strict=True)),
                "duration_s": float(self.lift_run.time[-1]),
            },
            "static_error_pct_per_case": [float(x) for x in np.max(self.static.error_pct, 1)],
            "tilt_lift_angle_error_rigid_deg": float(max(rigid_err)) if rigid_err else
            float("nan"),
            "tilt_cases": [
                {"heading_rad": t.case.heading, "arm_q": list(t.case.arm_q),
                 "payload_kg": t.case.payload_mass,
                 "plant_lift_deg": math.degrees(t.plant_lift),
                 "analytic_lift_deg": math.degrees(t.analytic_lift),
                 "rigid_lift_deg": math.degrees(t.rigid_lift),
                 "first_wheel": None if t.lift is None else t.lift.wheel}
                for t in self.tilt
            ],
            "lift_events": [
                {**dataclasses.asdict(e), "itom_stable": e.itom_stable,
                 "tof_detects": e.tof_detects,
                 "tof_warning_lead_s": e.time - e.tof_first_below_margin}
                for e in events
            ],
            "quick": self.quick,
        }
        out.update(self.extras)
        return out


def first_lift(times: FloatArray, in_contact: NDArray[np.bool_],
               persist: float = LIFT_PERSIST_S) -> tuple[int, int] | None:
    """(sample, wheel) of the first contact loss that lasts ≥ ``persist`` [s] (or runs to
    the end of the record); shorter losses are contact dropouts, not lift-off."""
    times = np.asarray(times, dtype=float)
    best: tuple[int, int] | None = None
    for k in range(in_contact.shape[1]):
        lost = ~in_contact[:, k]
        i = 0
        n = lost.size
        while i < n:
            if not lost[i]:
                i += 1
                continue
            j = i
            while j + 1 < n and lost[j + 1]:
                j += 1
            if j == n - 1 or times[j + 1] - times[i] >= persist - 1e-12:
                if best is None or i < best[0]:
                    best = (i, k)
                break
            i = j + 1
    return best


def format_table(report: ValidationReport) -> str:
    """Plain-text table of the figures (what ``tipguard validate`` prints)."""
    s = report.summary()
    lines = [
        f"Dynamic manoeuvre (flat, payload {s['payload_mass_kg']:.0f} kg, "
        f"{s['manoeuvre_duration_s']:.1f} s, all tyres in contact for "
        f"{s['manoeuvre_window_s']:.2f} s)",
        "  wheel   max|err| [N]   RMS [N]   | with MuJoCo's mount wrench: max [N]   RMS [N]",
    ]
    for w in WHEEL_NAMES:
        lines.append(
            f"  {w:5s} {s['max_abs_error_n'][w]:12.1f} {s['rms_error_n'][w]:10.1f}   |"
            f"{s['max_abs_error_mj_wrench_n'][w]:36.1f} {s['rms_error_mj_wrench_n'][w]:9.1f}")
    aw = s["arm_wrench_vs_mujoco_max_abs"]
    lines.append(f"  arm wrench vs MuJoCo cfrc_int: max |Δf| {aw['force_n']:.3g} N, "
                 f"max |Δm| {aw['moment_nm']:.3g} N·m")
    lines.append(f"  lightest plant load in the window: {s['manoeuvre_min_plant_load_n']:.0f} N")
    lines.append(f"Static: max error {s['static_error_pct']:.3f} % of the wheel share "
                 f"(per case: {', '.join(f'{x:.3f}' for x in s['static_error_pct_per_case'])})")
    lines.append("Tilt table: first lift-off angle [deg]  plant / analytic / rigid model")
    for t in s["tilt_cases"]:
        lines.append(f"  heading {math.degrees(t['heading_rad']):7.1f}°  payload "
                     f"{t['payload_kg']:5.0f} kg  {t['plant_lift_deg']:7.2f} / "
                     f"{t['analytic_lift_deg']:7.2f} / {t['rigid_lift_deg']:7.2f}  "
                     f"first wheel {t['first_wheel']}")
    lines.append(f"  max |analytic − plant| = {s['tilt_lift_angle_error_deg']:.3f}°, "
                 f"rigid model {s['tilt_lift_angle_error_rigid_deg']:.3f}°")
    for e in s["lift_events"]:
        lines.append(f"Single-wheel lift ({e['source']}): {e['wheel']} at t = {e['time']:.2f} s,"
                     f" ITOM = {e['itom']:.0f} N·m ({'stable' if e['itom_stable'] else 'tip'}),"
                     f" TOF ≤ {e['tof_margin']:.0f} N from t = {e['tof_first_below_margin']:.2f}"
                     f" s ({'detected' if e['tof_detects'] else 'MISSED'})")
    lines.append(f"itom_stable_at_single_lift = {s['itom_stable_at_single_lift']}, "
                 f"tof_detects_single_lift = {s['tof_detects_single_lift']}")
    return "\n".join(lines)
