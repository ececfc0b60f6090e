"""The row families of ``tof_mpc``'s QP, one function each (package docstring, M1-M5).

Each family returns its rows as data: the bounds (and, for the load-dependent rows,
the coefficients on the plan's block of variables, in the accelerations u); the QP
(``tipguard.control.mpc.qp``) puts them in place. Loads in the QP are in units of the
machine's margin, u = TOF_min / ``MARGIN_IN_UNITS`` (:func:`load_unit`: 1 kN at the
reference machine's 1.5 kN margin, where the weights w_σ, ρ, μ were set), so the QP and
its weights mean the same on a 0.5 t robot and a 6 t forwarder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipguard.control.base import CycleMargins
from tipguard.control.load_model import N_WHEELS
from tipguard.control.mpc.horizon import Horizon, mv, tiled
from tipguard.control.mpc.linear_model import AffineLoads
from tipguard.control.route import ROUTE_LENGTH_M, route_angle, route_metric
from tipguard.observation import Command

#: TOF_min in QP load units: u = TOF_min / 1.5 (module docstring)
MARGIN_IN_UNITS = 1.5
INF = 1e30  # OSQP's infinity
#: start inhibit (eq. M4): a wheel short of the start floor is released only this far
#: above it, in QP load units (0.2 u = 200 N at the reference margin)
START_HYSTERESIS_UNITS = 0.2
#: ... and only once its check has passed for this long without a break [s]
START_RELEASE_S = 0.1
#: a chassis component slower than this is at rest [m/s, rad/s]
AT_REST = 1e-3


def load_unit(tof_min: np.ndarray) -> float:
    """u = mean TOF_min,i / ``MARGIN_IN_UNITS`` [N]: the QP's load unit for a machine."""
    return float(np.mean(np.asarray(tof_min, dtype=float))) / MARGIN_IN_UNITS
#: a joint the nominal moves slower than this is free with ``arm_free`` [rad/s, m/s]
ARM_AT_REST = 1e-3
#: eq. A1: a joint the nominal has moved this far keeps that progress [rad, m]
ARM_PROGRESS = 1e-3


def free_arm_box(qd0: np.ndarray, qd_max: np.ndarray, progress: np.ndarray,
                 offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. A1: the box (lo, hi) of a joint the nominal does not move: ±q̇_max, except
    against the progress P_j the nominal has made with it (|P_j| > ``ARM_PROGRESS``),
    which is closed down to the hull {0, q̇_0} while the joint is not past the nominal's
    posture on P_j's side (offset d_j): the free arm does not undo the task."""
    keeps_up = (progress > ARM_PROGRESS) & (offset <= ARM_PROGRESS)
    keeps_down = (progress < -ARM_PROGRESS) & (offset >= -ARM_PROGRESS)
    lo = np.where(keeps_up, np.minimum(0.0, qd0), -qd_max)
    hi = np.where(keeps_down, np.maximum(0.0, qd0), qd_max)
    return lo, hi
#: path preservation (eq. P1): a node's rate-limited nominal this close to the nominal's
#: direction is on its line [rad]; a nominal twist below this has no path [m/s]
PATH_TOLERANCE = 1e-3
NO_PATH = 1e-3


@dataclass(frozen=True)
class Rows:
    """Bounds of one row family, and its coefficients on the plan block (N·nu columns,
    in u) where they change every cycle (None: constant, set up once)."""

    lower: np.ndarray | float
    upper: np.ndarray | float
    coefficients: np.ndarray | None = None


def floor(margins: CycleMargins, preset_tof_min: np.ndarray, fraction: float) -> np.ndarray:
    """TOF_min,i − (1 − fraction) TOF_min,i^preset [N] (4,): a floor that moves with the
    load feedback's correction and the sized margins like TOF_min does."""
    return np.asarray(margins.tof_min, dtype=float) - (1.0 - fraction) * preset_tof_min


@dataclass(frozen=True)
class SigmaTarget:
    """The load rows TOF_k + s_k (+ s'_k) + t_k ≥ τ_k and the bound 0 ≤ t_k ≤ τ_k − b_k.

    Attributes:
        load: the load rows (coefficients L in kN).
        shortfall: upper bounds of t (τ − b) [kN].
    """

    load: Rows
    shortfall: np.ndarray


def sigma_target(model: AffineLoads, u_nom: np.ndarray, margins: CycleMargins,
                 deadband: float, relax_to: np.ndarray | None, unit: float) -> SigmaTarget:
    """τ_k = min(TOF_opt, max(TOF_k^nom − δ, TOF_min)) and b_k = TOF_min, or
    min(TOF_min, TOF_1^ref) with ``relax_to`` (the reference plan's node-1 loads [N]):
    s = max(0, b − TOF) at the optimum, ½ w_σ Σ t² is σ of eq. 114 restricted to the
    loads below TOF_opt and to the shortfall the plan causes beyond the nominal's own.
    ``deadband`` δ and ``unit`` u [N]; the rows are in u."""
    n = model.c.size // N_WHEELS
    scale = 1.0 / unit
    lk = model.l_mat * scale
    ck = model.c * scale
    tof_min = tiled(margins.tof_min, n).reshape(-1) * scale
    bound = (tof_min if relax_to is None
             else np.minimum(tof_min, tiled(relax_to * scale, n).reshape(-1)))
    nominal_loads = ck + mv(lk, u_nom.reshape(-1))
    tof_opt = np.minimum(tiled(margins.tof_opt, n).reshape(-1) * scale,
                         np.maximum(nominal_loads - deadband * scale, tof_min))
    return SigmaTarget(Rows(tof_opt - ck, INF, lk), tof_opt - bound)


def stopping_reserve(l_stop: np.ndarray, c_stop: np.ndarray, u_ref: np.ndarray,
                     reserve_floor: np.ndarray, unit: float) -> Rows:
    """Eq. M2: TOF^stop + s_s ≥ min(floor, TOF^stop(u_ref)) — no worse than the
    reference plan where it is already below the floor (rows in the load unit u [N])."""
    n = c_stop.size // N_WHEELS
    bound = np.minimum(tiled(reserve_floor, n).reshape(-1),
                       c_stop + mv(l_stop, u_ref.reshape(-1)))
    return Rows((bound - c_stop) / unit, INF, l_stop / unit)


def velocity_hull(xi0: np.ndarray, qd0: np.ndarray, nominal: Command, v_max: np.ndarray,
                  qd_max: np.ndarray, selective: bool, held: np.ndarray | None,
                  free_arm: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ξ_lo, ξ_hi, q̇_lo, q̇_hi): the drive limits, with ``selective`` the hull of
    {0, reference, nominal} per component (a motion is slowed or held, never sped up or
    reversed), and the chassis components ``held`` by the start check at their speed
    (at rest: at 0) on the side they would gain it. With
    ``free_arm`` (lo, hi) (nq,) (eq. A1), each joint the nominal does not move has that
    box instead."""
    if selective:
        xi_lo = np.minimum(0.0, np.minimum(xi0, nominal.twist))
        xi_hi = np.maximum(0.0, np.maximum(xi0, nominal.twist))
        qd_lo = np.minimum(0.0, np.minimum(qd0, nominal.arm_qd))
        qd_hi = np.maximum(0.0, np.maximum(qd0, nominal.arm_qd))
        if free_arm is not None:
            still = np.abs(nominal.arm_qd) <= ARM_AT_REST
            qd_lo = np.where(still, free_arm[0], qd_lo)
            qd_hi = np.where(still, free_arm[1], qd_hi)
    else:
        xi_lo, xi_hi = -v_max, v_max
        qd_lo, qd_hi = -qd_max, qd_max
    if held is not None and held.any():
        xi_hi = np.where(held, np.minimum(xi_hi, np.maximum(xi0, 0.0)), xi_hi)
        xi_lo = np.where(held, np.maximum(xi_lo, np.minimum(xi0, 0.0)), xi_lo)
    return (np.maximum(xi_lo, -v_max), np.minimum(xi_hi, v_max),
            np.maximum(qd_lo, -qd_max), np.minimum(qd_hi, qd_max))


def stop_priority(horizon: Horizon, xi0: np.ndarray, nominal_twist: np.ndarray,
                  hold_decel: np.ndarray, xi_lo: np.ndarray, xi_hi: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. M3: where the nominal slows chassis component c, its velocity at node k is
    boxed to |ξ_k,c| ≤ max(min(|ξ^nom_c|⁺, r_1), r_k), r_k = max(0, |ξ_0,c| − a_h,c t_k).

    Returns the per-node boxes (ξ_lo,k, ξ_hi,k) (N, 3) and the node-1 cap |ξ_1,c| where
    it applies (NaN elsewhere), (3,)."""
    n = horizon.n
    lo_k, hi_k = tiled(xi_lo, n), tiled(xi_hi, n)
    cap1 = np.full(3, np.nan)
    if not hold_decel.any():
        return lo_k, hi_k, cap1
    side = np.sign(xi0)
    mag0 = np.abs(xi0)
    nom = side * np.asarray(nominal_twist, dtype=float)  # ξ^nom on ξ_0's side
    slows = (mag0 > 0.0) & (nom < mag0 - AT_REST)
    ramp = np.maximum(mag0[None, :] - horizon.times[1:, None] * hold_decel, 0.0)
    cap = np.maximum(np.minimum(np.maximum(nom, 0.0), ramp[0])[None, :], ramp)
    for c in np.flatnonzero(slows & (hold_decel > 0.0)):
        if side[c] > 0.0:
            hi_k[:, c] = np.minimum(hi_k[:, c], cap[:, c])
        else:
            lo_k[:, c] = np.maximum(lo_k[:, c], -cap[:, c])
        cap1[c] = cap[0, c]
    return lo_k, hi_k, cap1


def velocity_boxes(xi_lo_k: np.ndarray, xi_hi_k: np.ndarray, qd_lo: np.ndarray,
                   qd_hi: np.ndarray, xi0: np.ndarray, qd0: np.ndarray, n: int
                   ) -> tuple[Rows, Rows]:
    """The ξ_k and q̇_k boxes (rows S_v u ∈ box − v_0), (chassis, arm)."""
    return (Rows((xi_lo_k - xi0[None, :]).reshape(-1), (xi_hi_k - xi0[None, :]).reshape(-1)),
            Rows(tiled(qd_lo - qd0, n).reshape(-1), tiled(qd_hi - qd0, n).reshape(-1)))


def joint_limits(horizon: Horizon, q0: np.ndarray, qd0: np.ndarray, q_min: np.ndarray,
                 q_max: np.ndarray) -> tuple[Rows, Rows]:
    """q_min − s_q ≤ q_k ≤ q_max + s_q (rows S_q u ∓ s_q), (lower rows, upper rows)."""
    q_free = q0[None, :] + horizon.times[1:, None] * qd0[None, :]  # (n, nq)
    qmin = np.where(np.isfinite(q_min), q_min, -INF)
    qmax = np.where(np.isfinite(q_max), q_max, INF)
    return (Rows((qmin[None, :] - q_free).reshape(-1), INF),
            Rows(-INF, (qmax[None, :] - q_free).reshape(-1)))


def acceleration_boxes(a_max: np.ndarray, qdd_max: np.ndarray, n: int) -> Rows:
    """|ξ̇_j| ≤ a_max, |q̈_j| ≤ q̈_max."""
    a_lim = np.tile(np.concatenate([a_max, qdd_max]), n)
    return Rows(-a_lim, a_lim)


def deep_tier_width(tof_min_preset: np.ndarray, fraction: float, n: int,
                    unit: float) -> np.ndarray:
    """Eq. M5: s ≤ (1 − f_d) TOF_min^preset per load row [u]; the rest is s'."""
    return np.tile((1.0 - fraction) * tof_min_preset, n) / unit


@dataclass(frozen=True)
class StartCheck:
    """Eq. M4's verdict of one cycle and the state it carries to the next.

    Attributes:
        held: the chassis components kept at rest (3,) bool.
        capped: the moving chassis components kept from gaining speed (3,) bool: their
            honoured stop takes a short wheel below the floor.
        short: the wheels short of the start floor (4,) bool.
        clear: per short wheel, the consecutive cycles its check has passed (4,) int;
            it is released after ``release_cycles`` of them.
    """

    held: np.ndarray
    capped: np.ndarray
    short: np.ndarray
    clear: np.ndarray


def start_inhibit(model: AffineLoads, loads_1: np.ndarray, u_ref_0: np.ndarray,
                  xi0: np.ndarray, sign: np.ndarray, stop_decel: np.ndarray,
                  start_floor: np.ndarray, margins: CycleMargins, short: np.ndarray,
                  unit: float, clear: np.ndarray | None = None,
                  release_cycles: int = 1) -> StartCheck:
    """Eq. M4: the start and continue check (``StartCheck``).

    The loads of the machine at its reference speed and of its honoured stop at a_s
    (``stop_decel`` [m/s², m/s², rad/s²]): the reference plan's node-1 loads
    ``loads_1`` [N] with its first accelerations replaced by −s_c a_s,c (``sign`` s_c:
    the sign of the nominal's ξ_c, else of ξ_0,c), one-sided (only the terms that unload
    a wheel count), from the rigid model, plus the margins' start-load offset (a planned
    lift: the payload on the tool), against ``start_floor`` [N]. A wheel becomes short
    the first cycle it is below the floor; once short (``short``) it is released only
    after its check has passed ``release_cycles`` consecutive cycles (``clear``, the
    count so far), each ``START_HYSTERESIS_UNITS`` load units ``unit`` [N] above the
    floor: one optimistic cycle of a noisy prediction does not release a start. While a
    wheel is short, every resting component the nominal would start is held, and every
    moving component whose stop unloads a short wheel is capped (``capped``)."""
    h = model.direct[0, :, :3]  # (4, 3): ∂TOF_1/∂ξ̇
    unloading = np.minimum(-h * (sign * stop_decel)[None, :], 0.0)
    loads = (np.asarray(loads_1, dtype=float) - h @ np.asarray(u_ref_0[:3], dtype=float)
             + unloading.sum(axis=1) + np.asarray(margins.start_load_offset, dtype=float))
    was_short = np.asarray(short, dtype=bool)
    passes = loads >= start_floor + START_HYSTERESIS_UNITS * unit * was_short
    count = np.zeros(4, dtype=int) if clear is None else np.asarray(clear, dtype=int)
    count = np.where(was_short & passes, count + 1, 0)
    now_short = np.where(was_short, count < release_cycles, ~passes)
    count = np.where(now_short, count, 0)
    none = np.zeros(3, dtype=bool)
    if not now_short.any():
        return StartCheck(none, none.copy(), now_short, count)
    resting = np.abs(xi0) < AT_REST
    held = (sign != 0.0) & resting
    capped = (sign != 0.0) & ~resting & (np.sign(xi0) == sign) & np.any(
        unloading[now_short] < 0.0, axis=0)
    return StartCheck(held, capped, now_short, count)


def on_path(twist: np.ndarray, nominal_twist: np.ndarray) -> bool:
    """The twist lies on the nominal's line (within ``PATH_TOLERANCE``), or is at rest."""
    return bool(np.linalg.norm(route_metric(twist)) < NO_PATH
                or route_angle(twist, nominal_twist) <= PATH_TOLERANCE)


def path_rows(horizon: Horizon, xi0: np.ndarray, xi_nom: np.ndarray, nominal_twist: np.ndarray,
              active: bool) -> tuple[Rows, bool]:
    """Eq. P1: the twist of node k on the line of the nominal twist d (``nominal_twist``),
    ξ_k = λ_k d: two rows e_k,1ᵀ ξ_k = e_k,2ᵀ ξ_k = 0, e_k,1, e_k,2 an orthonormal basis of
    d's orthogonal complement in the metric of ``route.route_angle``, ξ_k = ξ_0 + S_v,k u
    (coefficients on the chassis columns). At every node when ξ_0 is on the line (or at
    rest: λ_k = λ_0 then satisfies them with the velocity, acceleration and stop-priority
    boxes), else at the nodes where the rate-limited nominal ξ_k^nom (``xi_nom``, (N, 3))
    has reached it (the nominal plan satisfies them). ``active`` False (the start
    inhibit holds a component) or d ≈ 0: free rows. Returns the rows and whether node 1
    is on the line."""
    n, nu = horizon.n, horizon.nu
    coefficients = np.zeros((2 * n, n * nu))
    lower, upper = np.full(2 * n, -INF), np.full(2 * n, INF)
    d = route_metric(nominal_twist)
    if not active or np.linalg.norm(d) < NO_PATH:
        return Rows(lower, upper, coefficients), False
    anchored = on_path(xi0, nominal_twist)
    d = d / np.linalg.norm(d)
    basis = np.linalg.svd(d[None, :])[2][1:]  # (2, 3): orthonormal, ⊥ d
    scale = np.array([1.0, 1.0, ROUTE_LENGTH_M])
    e = basis * scale[None, :]  # rows on ξ itself: e·ξ = basis·(metric of ξ)
    first = False
    for k in range(n):
        if not anchored and (np.linalg.norm(route_metric(xi_nom[k])) < NO_PATH
                             or route_angle(xi_nom[k], nominal_twist) > PATH_TOLERANCE):
            continue
        first = first or k == 0
        rows = slice(2 * k, 2 * k + 2)
        for j in range(k + 1):
            coefficients[rows, j * nu: j * nu + 3] = e * horizon.sv[k, j]
        lower[rows] = upper[rows] = -(e @ xi0)
    return Rows(lower, upper, coefficients), first


def along_path(twist: np.ndarray, nominal_twist: np.ndarray) -> np.ndarray:
    """Eq. P2: λ d with λ ≥ 0 the smallest share ξ_c / d_c of the components d moves
    (|d_c| > ``NO_PATH``): the twist scaled along the nominal's line, no component faster
    than in ``twist`` (on its side of 0)."""
    d = np.asarray(nominal_twist, dtype=float)
    moving = np.abs(d) > NO_PATH
    if not moving.any():
        return np.asarray(twist, dtype=float)
    lam = max(0.0, float(np.min(np.asarray(twist, dtype=float)[moving] / d[moving])))
    return lam * d
