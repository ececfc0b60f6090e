"""Metrics of a closed-loop run: lift-off, tip-over, task completion and the summary.

Judgement (``scenario.Criteria``): a wheel is lifted when its ground-truth normal load
is below ``lift_threshold_n`` for ``lift_min_steps`` consecutive steps; the machine has
tipped when the chassis z axis leans more than ``tip_angle_deg`` from the ground normal
n_G = R_y(Θ) R_x(Φ) e_z (eq. 8 with Ψ = 0), or when >= 2 wheels are lifted at once for
more than ``tip_two_wheels_s``. The run stops at the tip-over time.

Task completion (``scenario.Task``) compares what the machine achieved with what the
nominal command asked for, as the net displacement along the nominal direction:

    path    = clip(Σ_k (v_xy,k · û_k) dt / Σ_k ‖v_nom,xy,k‖ dt, 0, 1)
    heading = clip(Σ_k (ψ̇_k s_ψ,k) dt / Σ_k |ψ̇_nom,k| dt, 0, 1)
    arm     = mean_j clip(Σ_k (q̇_j,k s_j,k) dt / Σ_k |q̇_nom,j,k| dt, 0, 1)

where û_k, s_ψ,k, s_j,k are the direction (unit vector, sign) of the nominal at step k,
held through pauses of the nominal (so the drives' lag after a stop counts as progress
in the direction last asked for). The sums are signed: motion against the nominal
direction takes back progress, so moving away and coming back earns nothing (a
supervisor that moves the arm off the operator's path and returns it is credited only
with the net progress). Completion is the parts' weighted mean over the components the
nominal task contains (non-zero denominator).

Completion before the first lift-off (``completion_to_lift``) is the same figure with
the progress counted only up to the first step at which a wheel is lifted (the whole
run when none is): for the unsupervised run (passthrough) it is the share of the task an
operator gets done before the machine lifts a wheel — what a supervisor that stopped
every motion at that very instant (no margin, no stopping distance) would keep, the
reference ``tipguard campaign`` reports its controllers' completion against.

Route deviation (``route_deviation``) is the angle θ_k between the commanded and the
nominal chassis twist of each step (``tipguard.control.route``: 0 for a twist scaled
along the nominal, whose route it drives more slowly), as its mean weighted by the
commanded speed, Σ_k θ_k |m(ξ_k)| / Σ_k |m(ξ_k)| (a held machine leaves no route), and
its maximum over the steps; both [deg], 0 for a run that never moves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.control.route import route_angle, route_metric
from tipguard.experiments.scenario import Scenario
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES
from tipguard.physics.orientation import rotation_ground_from_chassis


@dataclass
class RunResult:
    """Outcome of one closed-loop run.

    Attributes:
        scenario: Scenario name.
        controller: Controller preset name (or path) used.
        log: Arrays, one row per control step (see ``LOG_FIELDS``).
        summary: Summary dict (see ``summarise``).
        files: Files written by the report (name -> path), when ``out_dir`` was given.
    """

    scenario: str
    controller: str
    log: dict[str, np.ndarray]
    summary: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


def ground_normal(phi: float, theta: float) -> np.ndarray:
    """Unit ground normal in {G}: n = R_y(Θ) R_x(Φ) e_z (eq. 8 third column with Ψ = 0).

    Args:
        phi: Slope roll Φ [rad]. theta: Slope pitch Θ [rad].
    """
    return rotation_ground_from_chassis(phi, theta, 0.0)[:, 2]


def centre_of_pressure(loads: np.ndarray, contacts_xy: np.ndarray) -> np.ndarray:
    """Centre of pressure of the normal loads in {B_C}: Σ N_i p_i / Σ N_i [m].

    Args:
        loads: (..., 4) normal loads [N]; negative values are clipped to 0.
        contacts_xy: (4, 2) contact points (x, y) in {B_C} [m], order FL, FR, RR, RL.
    Returns:
        (..., 2) [m]; NaN where the total load is zero.
    """
    n = np.clip(np.asarray(loads, dtype=float), 0.0, None)
    total = n.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, (n @ contacts_xy) / np.where(total > 0, total, 1.0), np.nan)


def lift_mask(loads: np.ndarray, threshold_n: float, min_steps: int) -> np.ndarray:
    """Boolean (N, 4): wheel lifted at step k = its load < threshold for the run of
    >= ``min_steps`` consecutive steps that contains k."""
    below = np.asarray(loads) < threshold_n
    out = np.zeros_like(below, dtype=bool)
    n_steps = below.shape[0]
    for j in range(below.shape[1]):
        k = 0
        while k < n_steps:
            if below[k, j]:
                start = k
                while k < n_steps and below[k, j]:
                    k += 1
                if k - start >= min_steps:
                    out[start:k, j] = True
            else:
                k += 1
    return out


def _held(x: np.ndarray, eps: float) -> np.ndarray:
    """Rows of ``x`` with (near-)zero rows replaced by the last non-zero row before them
    (zero before the first) — the direction last asked for."""
    out = np.array(x, dtype=float, copy=True)
    last = np.zeros(out.shape[1:])
    for k in range(out.shape[0]):
        if np.max(np.abs(out[k])) > eps:
            last = out[k]
        else:
            out[k] = last
    return out


def _share(achieved: float, asked: float) -> float:
    """The net progress ``achieved`` as a share of ``asked`` (> 0), clipped to [0, 1]."""
    return float(min(1.0, max(0.0, achieved / asked)))


def completion(
    nominal_twist: np.ndarray,
    nominal_arm_qd: np.ndarray,
    measured_twist: np.ndarray,
    measured_arm_qd: np.ndarray,
    dt: float,
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0),
    eps: float = 1e-6,
) -> tuple[float, dict[str, float]]:
    """Task completion in [0, 1] (module docstring) and its components.

    Arrays are per step: twists (N, 3) [m/s, m/s, rad/s], joint rates (N, n) [rad/s, m/s];
    measured rows may be fewer than nominal rows (a run stopped at tip-over): the missing
    steps count as no progress. Progress is the signed motion along the direction last
    asked for (held through pauses, so the drives' lag after a stop still counts; motion
    against it takes progress back), and each part is clipped to [0, 1].
    """
    m = measured_twist.shape[0]
    v_nom = nominal_twist[:, :2]
    speed_nom = np.linalg.norm(v_nom, axis=1)
    parts: dict[str, float] = {}
    denom = speed_nom.sum() * dt
    if denom > eps:
        unit = np.zeros_like(v_nom)
        moving = speed_nom > eps
        unit[moving] = v_nom[moving] / speed_nom[moving, None]
        unit = _held(unit, 0.5)
        ach = np.sum(measured_twist[:, :2] * unit[:m]) * dt
        parts["path"] = _share(ach, denom)
    yaw_sign = _held(np.sign(nominal_twist[:, 2:3]) * (np.abs(nominal_twist[:, 2:3]) > eps),
                     0.5)[:, 0]
    denom = np.abs(nominal_twist[:, 2]).sum() * dt
    if denom > eps:
        ach = np.sum(measured_twist[:, 2] * yaw_sign[:m]) * dt
        parts["heading"] = _share(ach, denom)
    fractions = []
    for j in range(nominal_arm_qd.shape[1]):
        qd_nom = nominal_arm_qd[:, j:j + 1]
        denom = np.abs(qd_nom).sum() * dt
        if denom > eps:
            sign = _held(np.sign(qd_nom) * (np.abs(qd_nom) > eps), 0.5)[:, 0]
            ach = np.sum(measured_arm_qd[:, j] * sign[:m]) * dt
            fractions.append(_share(ach, denom))
    if fractions:
        parts["arm"] = float(np.mean(fractions))
    w = dict(zip(("path", "heading", "arm"), weights, strict=True))
    total_w = sum(w[k] for k in parts)
    if total_w <= 0.0:
        return 1.0, parts
    return float(sum(w[k] * parts[k] for k in parts) / total_w), parts


def completion_until(result: RunResult, steps: int, scenario: Scenario | None = None
                     ) -> tuple[float, dict[str, float]]:
    """Task completion (``completion``) of the progress a run made in its first ``steps``
    control steps, against the nominal of the whole planned duration: e.g. up to its
    first lift-off (``completion_to_lift``), or up to the first step at which a wheel's
    true load fell below a margin."""
    scenario = scenario or result.meta.get("scenario")
    log, meta = result.log, result.meta
    k = max(0, min(int(steps), log["measured_twist"].shape[0]))
    weights = ((scenario.task.path_weight, scenario.task.heading_weight,
                scenario.task.arm_weight) if scenario is not None else (1.0, 1.0, 1.0))
    return completion(meta.get("nominal_full_twist", log["nominal_twist"]),
                      meta.get("nominal_full_arm_qd", log["nominal_arm_qd"]),
                      log["measured_twist"][:k], log["arm_qd"][:k],
                      float(meta.get("dt", 0.01)), weights)


def limiting_moment(log: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The run's limiting wheel and what pulled it down.

    The limiting wheel is the one with the lowest ground-truth load of the run; at the step
    of that lowest load, its dominant term is its most negative load term ζ_k (eqs. 64-111,
    from the supervisor's breakdown of its limiting wheel: None when the supervisor was
    limited by another wheel at that step or reported no breakdown).

    Returns:
        ``limiting_wheel`` (name), ``limiting_time_s`` [s], ``dominant_term`` (a
        TERM_NAMES entry or None), ``dominant_term_n`` [N] (or None).
    """
    loads = np.asarray(log["loads"], dtype=float)
    if loads.size == 0:
        return {"limiting_wheel": None, "limiting_time_s": None, "dominant_term": None,
                "dominant_term_n": None}
    k, j = np.unravel_index(int(np.argmin(loads)), loads.shape)
    term, value = None, None
    terms = np.asarray(log["terms"], dtype=float)
    if int(log["limiting_wheel"][k]) == j and np.isfinite(terms[k]).all():
        i = int(np.argmin(terms[k]))
        term, value = TERM_NAMES[i], float(terms[k, i])
    return {"limiting_wheel": WHEEL_NAMES[j], "limiting_time_s": round(float(log["time"][k]), 6),
            "dominant_term": term, "dominant_term_n": value}


def route_deviation(command_twist: np.ndarray, nominal_twist: np.ndarray
                    ) -> tuple[float, float]:
    """(speed-weighted mean, max) of the route angle θ_k between the commanded and the
    nominal twists (K, 3) (module docstring) [deg]."""
    if len(command_twist) == 0:
        return 0.0, 0.0
    theta = np.degrees(np.asarray(route_angle(command_twist, nominal_twist), dtype=float))
    speed = np.linalg.norm(route_metric(command_twist), axis=-1)
    total = float(speed.sum())
    return (float((theta * speed).sum() / total) if total > 0.0 else 0.0,
            float(theta.max()))


def ok_while_lifted(log: Mapping[str, np.ndarray], threshold: float) -> int:
    """The steps whose level read "ok" while a wheel's true load was below ``threshold``
    [N] at the observation the level was decided from. Row k of the log holds the level
    decided at t_k and the true loads after the step, at t_{k+1}: the level of row k + 1
    is the one decided while those loads were what the sensors measured."""
    loads = np.asarray(log["loads"], dtype=float)
    n = loads.shape[0]
    if n < 2 or "level" not in log or len(log["level"]) != n:
        return 0
    return int(np.sum((np.asarray(log["level"])[1:] == "ok")
                      & (loads[:-1].min(axis=1) < threshold)))


def summarise(result: RunResult, scenario: Scenario | None = None) -> dict[str, Any]:
    """Summary dict of a run: min load per wheel [N], the limiting wheel and its dominant
    term (:func:`limiting_moment`), lift-off (first time [s], wheels), tipped (time,
    reason), task completion [0-1] (also ``completion_to_lift``: the progress made before
    the first lift-off), intervention share [0-1] (the share of the steps whose command
    differs from the nominal), step times [ms] (mean, p50, p99, max), max tilt [deg], and
    the largest prediction error max_k,i |TOF_i,k − N_i,k| [N] (model against the plant's
    ground truth, over every wheel and step), and ``ok_while_lifted_steps``: the control
    steps whose level read "ok" while a wheel's true load was below the lift threshold
    (a supervisor must never report "ok" against what the plant shows: 0), and the route
    deviation (:func:`route_deviation`: ``route_deviation_deg`` and its max)."""
    scenario = scenario or result.meta.get("scenario")
    log = result.log
    meta = result.meta
    crit = scenario.criteria if scenario is not None else None
    thr = crit.lift_threshold_n if crit else 1.0
    min_steps = crit.lift_min_steps if crit else 2
    loads = log["loads"]
    n = loads.shape[0]
    dt = float(meta.get("dt", 0.01))
    lifted = lift_mask(loads, thr, min_steps) if n else np.zeros((0, 4), bool)
    any_lift = lifted.any(axis=1)
    first_lift = round(float(log["time"][np.argmax(any_lift)]), 6) if any_lift.any() else None
    lift_wheel_time = {
        w: (round(float(log["time"][np.argmax(lifted[:, j])]), 6) if lifted[:, j].any()
            else None)
        for j, w in enumerate(WHEEL_NAMES)
    }
    comp, parts = completion_until(result, n, scenario)
    # the progress made before the first lift-off (module docstring); the whole run if none
    comp_lift, _ = completion_until(result, int(np.argmax(any_lift)) if any_lift.any() else n,
                                    scenario)
    step = log["step_ms"]
    finite_pred = log["predicted_loads"][np.isfinite(log["predicted_loads"]).all(axis=1)] \
        if n else np.zeros((0, 4))
    route_mean, route_max = route_deviation(log["command_twist"], log["nominal_twist"])
    err = None
    if finite_pred.shape[0] == n and n:
        err = float(np.max(np.abs(log["predicted_loads"] - loads)))
    return {
        "scenario": result.scenario,
        "controller": result.controller,
        "duration_s": float(n * dt),
        "planned_duration_s": float(meta.get("n_steps_planned", n) * dt),
        "steps": int(n),
        "min_load_n": float(loads.min()) if n else float("nan"),
        "min_load_per_wheel_n": {w: float(loads[:, j].min()) if n else float("nan")
                                 for j, w in enumerate(WHEEL_NAMES)},
        **limiting_moment(log),
        "lifted": bool(any_lift.any()),
        "lift_off_time_s": first_lift,
        "lift_off_time_per_wheel_s": lift_wheel_time,
        "lifted_time_s": float(any_lift.sum() * dt),
        "tipped": meta.get("tipped_time") is not None,
        "tip_time_s": meta.get("tipped_time"),
        "tip_reason": meta.get("tip_reason", ""),
        "max_tilt_deg": float(np.max(log["tilt_deg"])) if n else float("nan"),
        "completion": comp,
        "completion_parts": parts,
        "completion_to_lift": comp_lift,
        "intervention_share": float(np.mean(log["changed"])) if n else 0.0,
        "route_deviation_deg": route_mean,
        "route_deviation_max_deg": route_max,
        "faults": int(np.sum(log["fault"])) if n else 0,
        "step_ms_mean": float(np.mean(step)) if n else float("nan"),
        "step_ms_p50": float(np.percentile(step, 50)) if n else float("nan"),
        "p99_step_ms": float(np.percentile(step, 99)) if n else float("nan"),
        "step_ms_max": float(np.max(step)) if n else float("nan"),
        "max_prediction_error_n": err,
        "ok_while_lifted_steps": ok_while_lifted(log, thr),
        "plant_error": meta.get("plant_error", ""),
        "first_fault": meta.get("first_fault", ""),
        "supervisor_error": meta.get("supervisor_error", ""),
    }


#: the keys of a ``tipguard compare`` record (besides "error")
COMPARE_KEYS = ("scenario", "controller", "lifted", "tipped", "min_load_n", "completion",
                "completion_to_lift", "ok_while_lifted_steps", "p99_step_ms")


def compare_record(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The compare JSON record (``COMPARE_KEYS``) of a summary, plus "error" when the run
    was cut short by a plant divergence or a supervisor exception (the numbers then cover
    the run so far)."""
    record = {k: summary[k] for k in COMPARE_KEYS}
    error = summary.get("supervisor_error") or summary.get("plant_error")
    if error:
        record["error"] = error
    return record
