"""``Plan``: what one cycle of ``tof_mpc`` decided, and the command it sends.

The command sent one control period Δt_c ahead keeps the share w of the nominal's own
step that the plan keeps of the nominal's first-interval acceleration, per component::

    w = clip(u_0 / u_0^nom, 0, 1)   (w = 1 where |u_0^nom| is negligible)
    v_c = v_0 + w (v^nom(Δt_c) − v_0) + Δt_c (u_0 − w u_0^nom)

(clipped to ±Δt_c a_max around v_0 and to the velocity boxes), with v^nom(Δt_c) the
nominal rate-limited over one control period: exactly the nominal when the plan is the
nominal plan (w = 1), v_0 when the plan holds a motion the nominal changes (u_0 = 0,
w = 0), and v_0 + Δt_c u_0 when it departs the other way. Because the plan's first
interval is ``node_dt`` (ten control periods) long, sending v^nom(Δt_c) + Δt_c (u_0 −
u_0^nom) instead would let a nominal that ramps in small steps each cycle (a ramped
brake) through almost unchanged whatever the plan said.

A chassis component held down by the stop priority (eq. M3) slows at the plan's own
rate, and at least at a_h, once the plan's node-1 velocity is at (or, within ADMM's
tolerance, past) its cap: the nominal's step (a ramped stop's next value) is then not
followed at up to a_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: the node-1 velocity counts as at its stop-priority cap this close below it [m/s, rad/s]
AT_CAP = 1e-3


@dataclass(frozen=True)
class Plan:
    """One cycle's plan.

    Attributes:
        u: accelerations u_j (N, 3+nq) — the next cycle's reference, shifted.
        x, y: the solver's primal (velocity variables) and dual iterate: its warm start.
        status, iterations, qp_time_ms: the solve (status, ADMM iterations, wall ms).
        loads: the affine model's loads of the plan at nodes 1..N [N], (N, 4).
        nominal_loads: the same model's loads of the rate-limited nominal [N], (N, 4).
        slack: s (+ s' with the deep tier) per load row [N], (4N,).
        shortfall: t, the σ shortfall per load row [N], (4N,).
        fallback: the reason an unsolved QP was stood in for by the last plan, shifted;
            None for a solved plan. fallback_cycle: consecutive stand-ins so far.
    """

    u: np.ndarray
    x: np.ndarray | None
    y: np.ndarray | None
    status: str
    iterations: int
    qp_time_ms: float
    loads: np.ndarray
    nominal_loads: np.ndarray | None = None
    slack: np.ndarray | None = None
    shortfall: np.ndarray | None = None
    fallback: str | None = None
    fallback_cycle: int = 0

    def diagnostics(self) -> dict[str, Any]:
        """The plan's figures for the supervisor's ``Decision.info``."""
        info: dict[str, Any] = {"status": self.status, "iterations": self.iterations,
                                "qp_time_ms": self.qp_time_ms}
        if self.fallback is not None:
            info.update(fallback=self.fallback, fallback_cycle=self.fallback_cycle)
            return info
        assert self.slack is not None and self.shortfall is not None
        info.update(slack_n=float(self.slack.max()),
                    sigma_shortfall_n=float(self.shortfall.max()),
                    plan_loads=self.loads, nominal_plan_loads=self.nominal_loads)
        return info


def clip_float(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float against ARRAY bounds, to the bit: max then min, a tie
    taking the bound (−0.0 clipped at 0.0 is 0.0), NaN passed through. (Against scalar
    bounds ``np.clip`` keeps x on a tie: ``min(max(x, lo), hi)``.)"""
    if x != x:  # NaN: not clipped to a bound (the caller's finiteness check sees it)
        return x
    m = x if x > lo else lo
    return m if m < hi else hi


def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats: b on a tie, NaN propagated."""
    return a if (a > b or a != a) else b


def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats: b on a tie, NaN propagated."""
    return a if (a < b or a != a) else b


def command_velocity(v0: np.ndarray, v_first: np.ndarray, u0: np.ndarray,
                     u0_nom: np.ndarray, dt_cmd: float) -> np.ndarray:
    """v_c of the module docstring: the plan's share w of the nominal's step."""
    # elementwise in Python floats: the IEEE operations of the array form
    # w = clip(u_0/u_0^nom, 0, 1) (1 where |u_0^nom| <= 1e-9), v_0 + w (v^nom − v_0) +
    # Δt_c (u_0 − w u_0^nom), without the calls of a dozen array operations
    out = []
    for v, f, a, n in zip(np.asarray(v0, dtype=float).tolist(),
                          np.asarray(v_first, dtype=float).tolist(),
                          np.asarray(u0, dtype=float).tolist(),
                          np.asarray(u0_nom, dtype=float).tolist(), strict=True):
        # np.clip against scalar bounds: a tie keeps the value
        w = min(max(a / n, 0.0), 1.0) if abs(n) > 1e-9 else 1.0
        out.append(v + w * (f - v) + dt_cmd * (a - w * n))
    return np.array(out)


def held_down(v_cmd: np.ndarray, v0: np.ndarray, u0: np.ndarray, v1: np.ndarray,
              cap1: np.ndarray, hold_decel: np.ndarray, dt_cmd: float) -> np.ndarray:
    """``v_cmd`` with each chassis component at its stop-priority cap (``cap1``, NaN:
    none; ``v1`` the plan's node-1 velocities) slowed at the plan's own rate u_0, and at
    least at a_h (module docstring)."""
    out = np.array(v_cmd, dtype=float)
    for c in range(3):
        cap = float(cap1[c])
        if not (math.isfinite(cap) and abs(float(v1[c])) > cap - AT_CAP):
            continue
        v = float(v0[c])
        own = v + dt_cmd * float(u0[c])
        # sign(v0) (|v0| − Δt_c a_h)⁺: at least the hold deceleration towards 0
        slower = float((v > 0.0) - (v < 0.0)) * _maximum(
            abs(v) - dt_cmd * float(hold_decel[c]), 0.0)
        out[c] = _minimum(own, slower) if v > 0.0 else _maximum(own, slower)
    return out
