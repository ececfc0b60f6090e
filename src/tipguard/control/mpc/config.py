"""``TofMpcConfig``: the preset keys of ``tof_mpc``, grouped by concern.

A preset stays one flat TOML table (``controllers/tof_mpc.toml``); each key belongs to
exactly one section, and ``TofMpcConfig(**keys)`` (what the preset loader calls) routes
it there:

- ``horizon`` (``HorizonSettings``): the prediction grid and the re-linearisation;
- ``cost`` (``CostWeights``): tracking, regularisation, σ and slack penalties;
- ``rows`` (``RowSettings``): the optional row families (selectivity, dynamic factor,
  stopping reserve, stop priority, start inhibit, deep tier);
- ``solving`` (``SolverSettings``): the QP solver and its tolerances;
- ``realtime`` (``RealTimePolicy``): CPU time-outs and the solve's deadline;
- ``faults`` (``FaultPolicy``): which iterates are accepted and the stand-in plan.

Each section validates its own keys (a ``ValidationError`` names the preset key, its
value and the allowed range); checks across sections are in ``TofMpcConfig``.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tipguard.control.base import ControllerConfig
from tipguard.errors import ValidationError, check_range, check_tuple


def _check_int(key: str, value: Any, lo: int, hi: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool):
        raise ValidationError(key, value, f"an integer {lo}..{hi}")
    check_range(key, value, lo, hi)


def _check_bools(section: Any, *keys: str) -> None:
    for key in keys:
        if not isinstance(getattr(section, key), bool):
            raise ValidationError(key, getattr(section, key), "true or false")


def _per_joint(section: Any, key: str) -> None:
    """A per-joint weight: one number (every joint) or one per joint; the joint count
    is the arm's, checked when the controller is built (``base.per_joint``)."""
    value = getattr(section, key)
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(key, value, "numbers, one per arm joint") from exc
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValidationError(key, value, "finite numbers, one per arm joint")
    object.__setattr__(section, key, tuple(float(v) for v in arr))
    check_range(key, getattr(section, key), 0.0, 1e8)


@dataclass(frozen=True)
class HorizonSettings:
    """The prediction grid.

    Attributes:
        horizon_nodes: N, number of intervals [-], 1..60 (horizon = first + (N-1)
            ``node_dt`` ≥ 1 s).
        node_dt: interval length after the first [s], 0.005..1.
        first_interval_control: first interval = the control period (else ``node_dt``).
        arm_linearisation_nodes: number of horizon nodes where the arm wrench is
            re-linearised (the others use the first-order model of the nearest earlier
            one) [-], 1..60.
        sqp_iterations: QP solves per cycle (1 = real-time iteration) [-], 1..10.
    """

    horizon_nodes: int = 10
    node_dt: float = 0.1
    first_interval_control: bool = False
    arm_linearisation_nodes: int = 3
    sqp_iterations: int = 1

    def __post_init__(self) -> None:
        _check_int("horizon_nodes", self.horizon_nodes, 1, 60)
        _check_int("arm_linearisation_nodes", self.arm_linearisation_nodes, 1, 60)
        _check_int("sqp_iterations", self.sqp_iterations, 1, 10)
        check_range("node_dt", self.node_dt, 0.005, 1.0, unit="s")
        _check_bools(self, "first_interval_control")
        intervals = self.horizon_nodes - 1 if self.first_interval_control else self.horizon_nodes
        if self.node_dt * intervals < 0.95:
            raise ValidationError("horizon_nodes", self.horizon_nodes,
                                  f">= {int(np.ceil(0.95 / self.node_dt)) + 1} for a horizon "
                                  f">= 1 s with node_dt = {self.node_dt} s")


@dataclass(frozen=True)
class CostWeights:
    """Weights and penalties of the QP's objective (``tipguard.control.mpc.cost``).

    Attributes:
        w_twist: tracking weights on ξ − ξ^nom [1/((m/s)²·s), 1/((rad/s)²·s)], 3 numbers.
        w_arm: tracking weights on q̇ − q̇^nom, one per arm joint (or equal values).
        w_accel: regularisation of ξ̇ − ξ̇^nom (smoothness), 3 numbers.
        w_arm_accel: regularisation of q̈ − q̈^nom, one per arm joint (or equal values).
        The load weights are per QP load unit u = TOF_min / 1.5 (``rows.load_unit``; u =
        1 kN at the reference machine's 1.5 kN margin): "/kN" below reads "/u" on any
        machine, so the weights keep their effect whatever its size.

        w_sigma: weight of σ (eq. 114) below TOF_opt [1/(kN²·s)].
        sigma_deadband_ratio: δ / TOF_min of the σ target τ = min(TOF_opt, max(TOF^nom − δ,
            TOF_min)) [-], 0 to 10: the nominal's own loads lie strictly inside (no
            degenerate active set). 0.0667 = 100 N at a 1.5 kN margin.
        rho_slack: ρ, L1 penalty on TOF_min violations [1/kN]; with ``slack_quadratic``
            the marginal cost of a violation s is ρ_k + μ s (ρ_k = ρ (2 − (k−1)/(N−1)):
            35-65 /kN at 50 N by default), above the multipliers of the tracking terms
            (≈ 35 /kN).
        rho_joint: exact penalty on joint-limit violations [1/(rad or m)].
        slack_quadratic: μ of ½ μ s² added to the L1 slack penalty [1/kN²]. ADMM
            converges slowly on a saturated pure L1 penalty; the quadratic part keeps
            the QP smooth where a wheel is already below TOF_min. Keep μ moderate: the
            load-row multipliers are ρ_k + μ s, so with a wheel 0.7 kN below TOF_min
            μ = 1000 makes them ≈ 700, the velocity-box multipliers 5-8·10³, and ADMM
            runs to ``max_iter``; μ = 100 with ρ = 30 keeps the marginal cost of a 50 N
            violation (35-65 /kN) and bounds the multipliers ≈ 10× lower.
        rho_deep: ρ', the L1 penalty below the deep floor [1/kN], ≥ ``rho_slack``.
        w_arm_posture: w_p, weight of the posture return (eq. A2) on q_k − q_k^nom, the
            distance from the posture the nominal would have reached, one per arm joint
            (or equal values) [1/(rad²·s), 1/(m²·s)]; 0: off. Used with ``arm_free``.
    """

    w_twist: tuple[float, ...] = (40.0, 40.0, 40.0)
    w_arm: tuple[float, ...] = (40.0,)
    w_accel: tuple[float, ...] = (0.5, 0.5, 0.5)
    w_arm_accel: tuple[float, ...] = (0.5,)
    w_sigma: float = 20.0
    sigma_deadband_ratio: float = 0.0667
    rho_slack: float = 30.0
    rho_joint: float = 100.0
    slack_quadratic: float = 100.0
    rho_deep: float = 300.0
    w_arm_posture: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        for key in ("w_twist", "w_accel"):
            object.__setattr__(self, key, check_tuple(key, getattr(self, key), 3))
            check_range(key, getattr(self, key), 0.0, 1e8)
        _per_joint(self, "w_arm")
        _per_joint(self, "w_arm_accel")
        _per_joint(self, "w_arm_posture")
        check_range("w_sigma", self.w_sigma, 0.0, 1e8)
        check_range("sigma_deadband_ratio", self.sigma_deadband_ratio, 0.0, 10.0)
        check_range("rho_slack", self.rho_slack, 0.0, 1e12, lo_open=True)
        check_range("rho_joint", self.rho_joint, 0.0, 1e12, lo_open=True)
        check_range("slack_quadratic", self.slack_quadratic, 0.0, 1e6)
        check_range("rho_deep", self.rho_deep, self.rho_slack, None, unit="1/kN (rho_slack)")


@dataclass(frozen=True)
class RowSettings:
    """The optional row families of the QP (package docstring, eqs. M1-M5).

    Attributes:
        selective: velocities confined to hull{0, reference, nominal} per component:
            the plan only slows or holds motions, never speeds or reverses them.
        relax_to_reference: where a wheel is already below TOF_min (its load at the
            first node of the reference plan), the exactly-penalised bound at every node
            is that load (no worse than now) and the recovery up to TOF_min is quadratic
            (σ); keeps the QP away from a saturated L1 penalty, where ADMM is slow.
        dynamic_factor: κ [-], 0..2 (eq. M1): the load change a *change* of
            acceleration causes counts (1 + κ) times. 0: the rigid model as it is.
        stop_time: T_s [s], 0 or 0.2..20 (eq. M2): every node also carries the loads of
            a stop from there at u = −v_k / T_s. 0: off (no extra rows).
        stop_floor_fraction: f_s [-], 0..1: the stopping reserve's floor is TOF_min,i −
            (1 − f_s) TOF_min,i^preset.
        hold_decel: a_h per chassis component (v_x, v_y, ψ̇) [m/s², m/s², rad/s²], each
            0..a_max (eq. M3): a chassis motion the nominal slows decays at least at
            a_h. 0: the plan may hold it.
        start_floor_fraction: f_c [-], 0..1 (eq. M4): a chassis component at rest is not
            set moving, and a moving one gains no speed, while
            stopping it at max(``hold_decel``, ``stop_decel_min``) (the slowest stop the
            machine makes) would take a wheel below max(TOF_min,i − (1 − f_c)
            TOF_min,i^preset, f_c TOF_min,i^preset); a wheel found short is released
            after 0.1 s of passing cycles. Needs ``hold_decel`` > 0. 0: off.
        deep_floor_fraction: f_d [-], 0..1 (eq. M5): below TOF_min,i − (1 − f_d)
            TOF_min,i^preset a load row's shortfall costs ``rho_deep``. 0: off (no
            extra variables).
        arm_free: each arm joint the nominal does not move has the box ±q̇_max (eq.
            A1; closed against the displacement the nominal has asked of it), also with
            ``selective`` (the chassis stays selective): the plan may move the arm where
            the nominal does not, to keep the wheels loaded. For machines with no
            operator on the arm.
        free_arm_mass_error: e_m [-], 0..1 (eq. A3): the relative half-width of the
            payload mass for which a free joint's posture effect must raise every wheel
            at risk before the joint moves away from the nominal's posture.
        free_arm_com_error: e_c [m], 0..2 (eq. A3): the same for the payload COM, per
            axis of the payload frame.
        path_preserving: the plan's twists lie on the line of the nominal twist d,
            ξ_k = λ_k d (eqs. P1, P2): the chassis is slowed along its path, not per
            component.
    """

    selective: bool = True
    relax_to_reference: bool = False
    dynamic_factor: float = 0.0
    stop_time: float = 0.0
    stop_floor_fraction: float = 0.5
    hold_decel: tuple[float, ...] = (0.0, 0.0, 0.0)
    start_floor_fraction: float = 0.0
    deep_floor_fraction: float = 0.0
    arm_free: bool = False
    free_arm_mass_error: float = 0.3
    free_arm_com_error: float = 0.1
    path_preserving: bool = False

    def __post_init__(self) -> None:
        _check_bools(self, "selective", "relax_to_reference", "arm_free", "path_preserving")
        check_range("dynamic_factor", self.dynamic_factor, 0.0, 2.0)
        st = self.stop_time
        if isinstance(st, bool) or not isinstance(st, (int, float)) or not (
                st == 0.0 or 0.2 <= st <= 20.0):
            raise ValidationError("stop_time", st, "0 (off) or 0.2..20 s")
        check_range("stop_floor_fraction", self.stop_floor_fraction, 0.0, 1.0)
        object.__setattr__(self, "hold_decel", check_tuple("hold_decel", self.hold_decel, 3))
        check_range("start_floor_fraction", self.start_floor_fraction, 0.0, 1.0)
        if self.start_floor_fraction > 0.0 and not any(self.hold_decel):
            raise ValidationError("start_floor_fraction", self.start_floor_fraction,
                                  "0 unless hold_decel > 0 (the stop it assumes)")
        check_range("deep_floor_fraction", self.deep_floor_fraction, 0.0, 1.0)
        check_range("free_arm_mass_error", self.free_arm_mass_error, 0.0, 1.0)
        check_range("free_arm_com_error", self.free_arm_com_error, 0.0, 2.0, unit="m")


@dataclass(frozen=True)
class SolverSettings:
    """The QP solver (``tipguard.control.mpc.solver``).

    Attributes:
        solver: "osqp" (direct, fixed sparsity, warm start) or "qpsolvers:<name>".
        max_iter: ADMM iteration limit [-], 10..100000.
        eps_abs, eps_rel: OSQP's absolute and relative tolerances [-].
        polish: OSQP's solution polishing (an active-set refinement: exact multipliers
            for the L1 penalty, so ρ cannot swamp the tracking terms' accuracy).
    """

    solver: str = "osqp"
    max_iter: int = 1000
    eps_abs: float = 1e-3
    eps_rel: float = 1e-2
    polish: bool = True

    def __post_init__(self) -> None:
        _check_int("max_iter", self.max_iter, 10, 100000)
        check_range("eps_abs", self.eps_abs, 0.0, 1.0, lo_open=True)
        check_range("eps_rel", self.eps_rel, 0.0, 1.0)
        _check_bools(self, "polish")
        if not isinstance(self.solver, str) or not (
            self.solver == "osqp" or (self.solver.startswith("qpsolvers:")
                                      and len(self.solver) > len("qpsolvers:"))
        ):
            raise ValidationError("solver", self.solver, "'osqp' or 'qpsolvers:<name>'")


@dataclass(frozen=True)
class RealTimePolicy:
    """The solve's CPU-time budget (``OsqpSolver.solve``).

    Attributes:
        time_limit_ms: time-out (CPU time of update + solve) [ms]; a time-out is a
            fault. Default 10 ms = one control period at 100 Hz.
        cold_time_limit_ms: time-out of a cold solve (first cycle, no warm start) and
            of every solve until one has converged (start-up) [ms].
        deadline_fraction: the solve's CPU deadline, as this fraction of the time-out
            left after the update [-], 0..1; 0 = none. A solve whose next chunk of ADMM
            iterations would pass it stops with its iterate (status "run time limit
            reached"), used like a "maximum iterations reached" one.
    """

    time_limit_ms: float = 10.0
    cold_time_limit_ms: float = 50.0
    deadline_fraction: float = 0.0

    def __post_init__(self) -> None:
        check_range("time_limit_ms", self.time_limit_ms, 0.0, 1e4, lo_open=True, unit="ms")
        check_range("cold_time_limit_ms", self.cold_time_limit_ms, 0.0, 1e5, lo_open=True,
                    unit="ms")
        check_range("deadline_fraction", self.deadline_fraction, 0.0, 1.0)


@dataclass(frozen=True)
class FaultPolicy:
    """Which solutions are used, and what stands in for one that is not.

    Attributes:
        accept_inaccurate: accept "solved inaccurate", "maximum iterations reached" and
            deadline iterates when they pass the constraint check; infeasible,
            non-convex, error and time-out statuses are faults.
        constraint_tol: allowed violation of the hard rows (velocity and acceleration
            boxes) by an accepted solution, beyond eps_rel ‖Ax‖∞ [m/s, rad/s, m/s²,
            rad/s²]; the load and joint rows are soft (slacks).
        fallback_cycles: consecutive cycles the last plan, shifted, may stand in for an
            unsolved QP before the fault stop latches [-], 0..100 (0: at once). It is
            used only while every predicted load of it stays ≥ min(
            ``fallback_load_fraction`` × TOF_min,i, its node-1 load of that wheel).
        fallback_load_fraction: see ``fallback_cycles`` [-], 0..1.
    """

    accept_inaccurate: bool = True
    constraint_tol: float = 0.05
    fallback_cycles: int = 3
    fallback_load_fraction: float = 0.5

    def __post_init__(self) -> None:
        _check_bools(self, "accept_inaccurate")
        check_range("constraint_tol", self.constraint_tol, 0.0, 100.0, lo_open=True)
        _check_int("fallback_cycles", self.fallback_cycles, 0, 100)
        check_range("fallback_load_fraction", self.fallback_load_fraction, 0.0, 1.0)


#: section name -> its class, in the order of the preset file
SECTIONS: dict[str, type] = {
    "horizon": HorizonSettings, "cost": CostWeights, "rows": RowSettings,
    "solving": SolverSettings, "realtime": RealTimePolicy, "faults": FaultPolicy,
}
#: preset key -> the section that owns it
SECTION_OF_KEY: dict[str, str] = {f.name: name for name, cls in SECTIONS.items()
                                  for f in dataclasses.fields(cls)}


@dataclass(frozen=True, init=False)
class TofMpcConfig(ControllerConfig):
    """Preset keys of ``tof_mpc``: the shared ``ControllerConfig`` keys and six sections.

    ``TofMpcConfig(**keys)`` takes the flat preset keys (``time_limit_ms=5.0``, ...) and
    whole sections (``realtime=RealTimePolicy(...)``); a key given flat overrides its
    section's value. ``preset_values`` is the flat table back.
    """

    horizon: HorizonSettings = HorizonSettings()
    cost: CostWeights = CostWeights()
    rows: RowSettings = RowSettings()
    solving: SolverSettings = SolverSettings()
    realtime: RealTimePolicy = RealTimePolicy()
    faults: FaultPolicy = FaultPolicy()

    name: ClassVar[str] = "tof_mpc"

    def __init__(self, **keys: Any) -> None:
        shared = {f.name: f.default for f in dataclasses.fields(ControllerConfig)}
        flat: dict[str, dict[str, Any]] = {name: {} for name in SECTIONS}
        sections = {name: cls() for name, cls in SECTIONS.items()}
        for key, value in keys.items():
            if key in shared:
                shared[key] = value
            elif key in SECTIONS:
                if not isinstance(value, SECTIONS[key]):
                    raise ValidationError(key, value, f"a {SECTIONS[key].__name__}")
                sections[key] = value
            elif key in SECTION_OF_KEY:
                flat[SECTION_OF_KEY[key]][key] = value
            else:
                raise ValidationError(key, value, f"one of the keys {sorted(self.preset_keys())}")
        for key, value in shared.items():
            object.__setattr__(self, key, value)
        for name, section in sections.items():
            object.__setattr__(self, name, dataclasses.replace(section, **flat[name])
                               if flat[name] else section)
        self.__post_init__()

    def __post_init__(self) -> None:
        super().__post_init__()
        for c, (a_h, a_m) in enumerate(zip(self.rows.hold_decel, self.a_max, strict=True)):
            check_range(f"hold_decel[{c}]", a_h, 0.0, a_m,
                        unit="rad/s² (a_max)" if c == 2 else "m/s² (a_max)")

    @classmethod
    def preset_keys(cls) -> dict[str, Any]:
        """Flat preset key -> its type (the shared keys and every section's)."""
        keys = {k: v for k, v in typing.get_type_hints(ControllerConfig).items()
                if k in {f.name for f in dataclasses.fields(ControllerConfig)}}
        for section in SECTIONS.values():
            keys.update(typing.get_type_hints(section))
        return keys

    def preset_values(self) -> dict[str, Any]:
        """The flat preset table of this config (key -> value)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(ControllerConfig)}
        for name in SECTIONS:
            section = getattr(self, name)
            values.update({f.name: getattr(section, f.name)
                           for f in dataclasses.fields(section)})
        return values
