"""The statistics of a campaign: failure counts, Clopper-Pearson bounds, completion, and
the summary JSON and table of ``tipguard campaign``."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tipguard.errors import ValidationError
from tipguard.experiments.campaign_config import (
    HELD_WINDOW_S,
    MIN_HAZARDOUS_SHARE,
    REFERENCE,
    CampaignConfig,
)


# --------------------------------------------------------------------------- statistics
def _binom_cdf(k: int, n: int, p: float) -> float:
    """P[Bin(n, p) <= k], summed in log space (exact for the n of a campaign)."""
    if p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 1.0 if k >= n else 0.0
    lp, lq = math.log(p), math.log1p(-p)
    terms = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp
             + (n - j) * lq for j in range(k + 1)]
    top = max(terms)
    return min(1.0, math.exp(top) * sum(math.exp(t - top) for t in terms))


def clopper_pearson_upper(failures: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound on a failure probability [-].

    The p_ub with P[Bin(n, p_ub) <= failures] = 1 − confidence (bisection on the exact
    binomial CDF, 60 halvings); k = n gives 1; k = 0 has the closed form
    1 − (1 − confidence)^(1/n).

    Raises:
        ValidationError: n < 1, failures outside 0..n, confidence outside (0, 1).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValidationError("n", n, "an integer >= 1")
    if isinstance(failures, bool) or not isinstance(failures, (int, np.integer)) \
            or not 0 <= failures <= n:
        raise ValidationError("failures", failures, f"an integer 0..{n}")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValidationError("confidence", confidence, "in (0, 1)")
    k, n = int(failures), int(n)
    if k == n:
        return 1.0
    alpha = 1.0 - confidence
    lo, hi = k / n, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _binom_cdf(k, n, mid) > alpha:
            lo = mid
        else:
            hi = mid
    return hi


# --------------------------------------------------------------------------- statistics
def _setup_error(rec: Mapping[str, Any]) -> bool:
    """A job that could not even build its loop (bad scenario file, missing model): not a
    controller outcome; the variant is excluded from every controller's statistics."""
    return "traceback" in rec or str(rec.get("error", "")).startswith("missing")


def _failed(rec: Mapping[str, Any]) -> bool:
    return bool(rec.get("lifted")) or bool(rec.get("tipped")) or bool(rec.get("error"))


def summarise_campaign(records: Sequence[Mapping[str, Any]], config: CampaignConfig
                       ) -> dict[str, Any]:
    """The campaign JSON: {"variants", "hazardous_share", "results": {controller: {...}}}
    plus extras (distribution, counts over the hazardous variants only, per scenario)."""
    by_label: dict[str, dict[int, Mapping[str, Any]]] = {}
    for rec in records:
        label = str(rec.get("controller", "?"))
        by_label.setdefault(label, {})[int(rec.get("variant", -1))] = rec
    excluded = sorted({v for v in config.indices for label in config.run_labels()
                       if _setup_error(by_label.get(label, {}).get(
                           v, {"error": "missing result"}))})
    valid = [v for v in config.indices if v not in set(excluded)]
    n = len(valid)
    ref = by_label.get(REFERENCE, {})
    hazardous = {v for v in valid if ref[v].get("lifted") and not ref[v].get("error")}
    static = {v for v in hazardous if ref[v].get("lift_off_time_s") == 0.0}
    redrawn = sorted(v for v in valid if int(ref[v].get("redraws", 0) or 0) > 0)
    reasons = [str(x) for v in valid for x in ref[v].get("redraw_reasons", ()) or ()]
    share = len(hazardous) / n if n else float("nan")
    results = {label: _controller_results([by_label.get(label, {})[v] for v in valid], n,
                                          hazardous, static)
               for label in config.run_labels()}
    reference = results.get(REFERENCE, {})
    return {
        "variants": n,
        "hazardous_share": share,
        "reference_completion": reference.get("completion_to_lift_mean"),
        "margin_reference_completion": reference.get("completion_to_margin_mean"),
        "variants_requested": config.variants,
        "excluded_variants": excluded,
        "redrawn_variants": len(redrawn),
        "redraws_total": int(sum(int(ref[v].get("redraws", 0) or 0) for v in valid)),
        "redraws_static": reasons.count("static"),
        "redraws_idle": reasons.count("idle"),
        "redraws_slides": reasons.count("slides"),
        "results": results,
        "counts": share >= MIN_HAZARDOUS_SHARE,
        "config": {
            "scenarios": list(config.scenarios), "controllers": list(config.controllers),
            "seed": config.seed, "estimator": config.estimator,
            "sized_margins": config.sized_margins, "quick": config.quick,
            "first_variant": config.first_variant, "severity": config.severity,
            "redraw_static": config.redraw_static, "redraw_idle": config.redraw_idle,
            "repeatable": config.repeatable,
        },
        "distribution": dataclasses.asdict(config.ranges),
        "distribution_text": config.ranges.describe(),
    }


def _per_scenario(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Runs, lift-offs, tip-overs and completion of one controller, scenario by scenario."""
    per_scenario: dict[str, dict[str, Any]] = {}
    for key in sorted({str(r.get("scenario", "?")) for r in rows}):
        sc_rows = [r for r in rows if str(r.get("scenario", "?")) == key]
        sc_comp = np.array([r.get("completion", np.nan) for r in sc_rows], dtype=float)
        per_scenario[key] = {
            "runs": len(sc_rows),
            "lifted": sum(bool(r.get("lifted")) for r in sc_rows),
            "tipped": sum(bool(r.get("tipped")) for r in sc_rows),
            "completion_mean": _nan_stat(np.nanmean, sc_comp),
            "completion_to_lift_mean": _mean_of_all(_completion_to_lift(sc_rows)),
            "completion_to_margin_mean": _mean_of_all(np.array(
                [r.get("completion_to_margin", np.nan) for r in sc_rows], dtype=float)),
        }
    return per_scenario


def _controller_results(rows: Sequence[Mapping[str, Any]], n: int, hazardous: set[int],
                        static: set[int]) -> dict[str, Any]:
    """The figures of one controller over the ``n`` valid variants (``rows``)."""
    lifted = sum(bool(r.get("lifted")) for r in rows)
    tipped = sum(bool(r.get("tipped")) for r in rows)
    errors = sum(bool(r.get("error")) for r in rows)
    failures = sum(_failed(r) for r in rows)
    comp = np.array([r.get("completion", np.nan) for r in rows], dtype=float)
    comp_lift = _completion_to_lift(rows)
    comp_margin = np.array([r.get("completion_to_margin", np.nan) for r in rows], dtype=float)
    cons = np.array([r.get("margin_consumed", np.nan) for r in rows], dtype=float)
    mins = np.array([r.get("min_load_n", np.nan) for r in rows], dtype=float)
    haz_rows = [r for r in rows if int(r.get("variant", -1)) in hazardous]
    haz_fail = sum(_failed(r) for r in haz_rows)
    faulted = sum(bool(r.get("first_fault")) for r in rows)
    held = sum(bool(r.get("held_at_lift")) for r in rows)
    ok_lifted = sum(bool(r.get("ok_while_lifted_steps")) for r in rows)
    dyn_rows = [r for r in rows if int(r.get("variant", -1)) not in static]
    dyn_fail = sum(_failed(r) for r in dyn_rows)
    return {
        "lifted": int(lifted),
        "tipped": int(tipped),
        "failure_rate_ub95": clopper_pearson_upper(int(failures), n) if n else None,
        "completion_mean": float(np.nanmean(comp)) if np.isfinite(comp).any() else None,
        "failures": int(failures),
        "errors": int(errors),
        "failure_rate": failures / n if n else None,
        "completion_min": float(np.nanmin(comp)) if np.isfinite(comp).any() else None,
        "completion_to_lift_mean": _mean_of_all(comp_lift),
        "completion_to_margin_mean": _mean_of_all(comp_margin),
        "margin_consumed_mean": _nan_stat(np.nanmean, cons),
        "margin_consumed_max": _nan_stat(np.nanmax, cons),
        "min_load_n_min": _nan_stat(np.nanmin, mins),
        "min_load_n_p05": _nan_stat(lambda a: np.nanpercentile(a, 5), mins),
        "latched_fault_runs": int(faulted),
        "lifted_while_held": int(held),
        "ok_while_lifted_runs": int(ok_lifted),
        "hazardous_variants": len(haz_rows),
        "hazardous_failures": int(haz_fail),
        "hazardous_failure_rate_ub95": (clopper_pearson_upper(int(haz_fail),
                                                              len(haz_rows))
                                        if haz_rows else None),
        "static_variants": len(static),
        "failures_excluding_static": int(dyn_fail),
        "failure_rate_ub95_excluding_static": (clopper_pearson_upper(
            int(dyn_fail), len(dyn_rows)) if dyn_rows else None),
        "per_scenario": _per_scenario(rows),
        **_drive_split(rows),
    }


def _drive_split(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, int]]:
    """Runs, lift-offs and tip-overs among the draws whose ice slide provably outruns the
    drives (``beyond_drives`` of ``tipguard.experiments.slide_bound``) and the rest."""
    out = {}
    for key, beyond in (("beyond_drives", True), ("within_drives", False)):
        part = [r for r in rows
                if bool((r.get("slide_bound") or {}).get("beyond_drives")) is beyond]
        out[key] = {"runs": len(part), "lifted": sum(bool(r.get("lifted")) for r in part),
                    "tipped": sum(bool(r.get("tipped")) for r in part)}
    return out


def _nan_stat(fn: Any, arr: np.ndarray) -> float | None:
    return float(fn(arr)) if np.isfinite(arr).any() else None


def _mean_of_all(arr: np.ndarray) -> float | None:
    """The mean, or None unless every value is known (finite)."""
    return float(np.mean(arr)) if arr.size and np.isfinite(arr).all() else None


def _completion_to_lift(rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """Completion before the first lift-off of each record (its completion when it did
    not lift; NaN for a record written before the field existed that did lift)."""
    out = []
    for r in rows:
        value = r.get("completion_to_lift")
        if value is None:
            value = r.get("completion", np.nan) if not r.get("lifted") else np.nan
        out.append(value)
    return np.array(out, dtype=float)


#: What the columns of :func:`format_table` mean, printed under it.
COLUMN_NOTES: tuple[str, ...] = (
    "  lifted / tipped / errors: runs with a wheel lifted / tipped over / cut short",
    f"  held: of the lifted runs, those whose command was zero for {HELD_WINDOW_S:g} s "
    "before the lift-off (nothing the supervisor slows could have caused it)",
    "  ub95: one-sided 95 % upper bound on the failure rate (Clopper-Pearson)",
    "  compl. %: mean task completion; to lift %: the same counted up to the first "
    "lift-off",
    "  consumed: mean share of TOF_min used, (TOF_min - lowest load) / TOF_min "
    "(1 = a wheel at 0 N)",
    "  min N: the lowest ground-truth wheel load of all runs [N]",
    "  by scenario: reference = passthrough's completion up to its first lift-off; "
    "at margin = up to a true load's first fall below TOF_min",
)


def format_table(summary: Mapping[str, Any]) -> str:
    """A plain-text table of the per-controller figures."""
    lines = [
        f"variants {summary['variants']}, hazardous share "
        f"{summary['hazardous_share']:.3f} (>= {MIN_HAZARDOUS_SHARE} to count: "
        f"{'yes' if summary.get('counts') else 'NO'}); "
        f"{summary.get('redrawn_variants', 0)} variants redrawn "
        f"({summary.get('redraws_static', 0)} draws that cannot stand at rest, "
        f"{summary.get('redraws_idle', 0)} lifted while idle, "
        f"{summary.get('redraws_slides', 0)} slid while idle); "
        f"{'controller':<22}{'lifted':>7}{'held':>6}{'tipped':>7}{'errors':>7}{'ub95':>8}"
        f"{'compl. %':>9}{'to lift %':>10}{'consumed':>10}{'min N':>9}",
    ]
    for label, r in summary["results"].items():
        comp = r["completion_mean"]
        cons = r["margin_consumed_mean"]
        mn = r["min_load_n_min"]
        ub = r["failure_rate_ub95"]
        lines.append(
            f"{label:<22}{r['lifted']:>7}{r.get('lifted_while_held', 0):>6}"
            f"{r['tipped']:>7}{r['errors']:>7}"
            f"{(ub if ub is not None else math.nan):>8.3f}"
            f"{100 * (comp if comp is not None else math.nan):>9.1f}"
            f"{100 * _or_nan(r.get('completion_to_lift_mean')):>10.1f}"
            f"{(cons if cons is not None else math.nan):>10.3f}"
            f"{(mn if mn is not None else math.nan):>9.0f}")
    lines += COLUMN_NOTES
    for label, r in summary["results"].items():
        b, w = r.get("beyond_drives"), r.get("within_drives")
        if b and b["runs"]:
            lines.append(f"{label}: beyond the drives (eq. S10) {b['runs']} runs, lifted "
                         f"{b['lifted']}, tipped {b['tipped']}; the rest {w['runs']} runs, "
                         f"lifted {w['lifted']}, tipped {w['tipped']}")
    for label, r in summary["results"].items():
        if r.get("ok_while_lifted_runs") and label != REFERENCE:
            lines.append(f"{label}: {r['ok_while_lifted_runs']} runs read level \"ok\" "
                         "while a wheel's true load was below the lift threshold")
    ref = summary.get("reference_completion")
    if ref is not None:
        lines.append(
            f"{REFERENCE} completes {100 * ref:.1f} % of the task before its first "
            "lift-off: what stopping every motion at that very instant would keep")
    at_margin = summary.get("margin_reference_completion")
    if at_margin is not None:
        lines.append(
            f"{REFERENCE} completes {100 * at_margin:.1f} % of the task before a wheel's "
            "true load first falls below its TOF_min: what stopping every motion there "
            "would keep")
    lines += _scenario_completion_lines(summary["results"])
    return "\n".join(lines)


def _scenario_completion_lines(results: Mapping[str, Any]) -> list[str]:
    """Mean completion per scenario and controller, next to the passthrough's completion
    before its first lift-off ("reference") and before a true load first fell below
    TOF_min ("at margin")."""
    scenarios = sorted({name for r in results.values() for name in r.get("per_scenario", {})})
    if len(scenarios) < 2:
        return []
    labels = [label for label in results if label != REFERENCE]
    head = f"{'completion [%] by scenario':<27}{'runs':>2}{'reference':>11}{'at margin':>11}"
    head += "".join(f"{label:>{max(len(label) + 2, 9)}}" for label in labels)
    lines = [head]
    for name in scenarios:
        ref = results.get(REFERENCE, {}).get("per_scenario", {}).get(name, {})
        runs = max(int(r.get("per_scenario", {}).get(name, {}).get("runs", 0))
                   for r in results.values())
        row = (f"{name:<24}{runs:>5}"
               f"{100 * _or_nan(ref.get('completion_to_lift_mean')):>11.1f}"
               f"{100 * _or_nan(ref.get('completion_to_margin_mean')):>11.1f}")
        for label in labels:
            value = results[label].get("per_scenario", {}).get(name, {}).get("completion_mean")
            row += f"{100 * _or_nan(value):>{max(len(label) + 2, 9)}.1f}"
        lines.append(row)
    return lines


def _or_nan(x: float | None) -> float:
    return math.nan if x is None else float(x)
