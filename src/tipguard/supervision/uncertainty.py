"""Load margins sized for declared model and sensor uncertainty.

The supervisor keeps every predicted wheel load TOF_i (eq. 112) above TOF_min,i. The
prediction uses the DECLARED payload, chassis parameters and the MEASURED attitude; the
machine's true loads differ. :func:`margin_for_uncertainty` returns, per wheel, an extra
margin Δ_i [N] such that

    TOF_i(true parameters) ≥ TOF_i(declared) − Δ_i      for every parameter in the box  (U1)

and :func:`sized_margins` hands the supervisor TOF_min,i + Δ_i each cycle.

Uncertainty box (:class:`UncertaintyBounds`, all half-widths):

- payload mass m ∈ m̂ ± (e_m m̂ + e_m,abs) (clipped at 0) [kg];
- payload COM c_k ∈ ĉ_k ± e_c, each axis of the payload body frame [m];
- chassis mass m_BC ∈ m_BC (1 ± e_BC) [kg];
- chassis COM height z_C ∈ z_C (1 ± e_z) [m], the chassis geometry fixed: the mount
  height above ground h = z_CA + z_C and the contact points on the ground do not move
  (so z_CA = h − z_C; z_CA does not enter the arm dynamics for the planar motion);
- slope angles Φ, Θ (eq. 8) ∈ measured ± (bias + k σ) [rad] (bias bound plus k = 3
  standard deviations of the attitude noise by default; Ψ is not perturbed: a heading
  error does not change the body-frame gravity);
- actuation delay of d control periods plus a first-order lag τ [s].

Method (parametric part, exact for the linear structure, rigorous for the rest):

1. The loads are linear in the arm wrench ^BM F (terms 2-6, eqs. 72-91) and in the
   gravity row r3 (term 1, eqs. 68-71); the wrench is affine in the payload parameters
   π = (m, m c, I_o) (:mod:`tipguard.supervision.estimation`, (E1)) and in r3 (gravity is a base
   acceleration of the RNEA); the load constants are bilinear in (m_BC, z_C)
   (k_roll = g (m_BC z_C + 4 m_w R_w), k_weight = g (m_BC + 4 m_w), m_BC z_C). With the
   payload rotational inertia I_o held at its nominal value, TOF_i is therefore
   MULTILINEAR in (m, c_x, c_y, c_z, m_BC, z_C) for fixed angles, so its minimum over
   that box is attained at a vertex: the vertices are enumerated exactly (≤ 64), with
   the payload wrench from the pinocchio regressor (exact RNEA) and the loads from
   :func:`tipguard.physics.loads.wheel_loads` (THE load formula) for each perturbed ``Machine``.
2. The angles enter through r3(Φ, Θ, Ψ) (trigonometric). The 4 angle vertices are
   enumerated too; between them TOF_i ≥ its bilinear interpolant − ½ w² (P_Φ + P_Θ),
   P = upper bound of the positive part of ∂²TOF_i/∂Φ² (resp. Θ) over the box
   (interval arithmetic on ∂²r3/∂angle² times the range of ∂TOF_i/∂r3 over the
   parameter vertices). r33 = cos Θ cos Φ is concave, so with ∂TOF/∂r33 > 0 (weight)
   this remainder is small (the r31, r32 curvature scales with the slope).
3. The variation of the payload rotational inertia I_o = I_cube(m) + m S(c)ᵀS(c) (6
   parameters, not multilinear) is bounded by interval arithmetic:
   Σ_j |∂TOF_i/∂ι_j| · max |ι_j − ι_j,nominal|.

   Δ_param,i = max(0, TOF_i(nominal) − min_vertices TOF_i + curvature_i + inertia_i).

Delay part: a command computed now acts T_eff = d·Δt + τ later (a first-order lag
delays a ramp by τ), so the loads may have moved by Δ_delay,i = T_eff |dTOF_i/dt|,
with dTOF/dt = ∂TOF/∂F (∂F/∂q q̇ + ∂F/∂q̇ q̈ + ∂F/∂ξ ξ̇ + ∂F/∂ψ ψ̇) + ∂TOF/∂ξ ξ̇
+ ∂TOF/∂ψ ψ̇ (:meth:`tipguard.physics.arm.ArmModel.linearise`,
:func:`tipguard.physics.loads.wheel_load_jacobians`) at the current motion.

Δ_i = Δ_param,i + Δ_delay,i  (the two are added: worst parameters AND delayed action).

Conservatism and what is NOT covered: the parameter effects are combined as a box
(every error at its worst together, including payload mass against chassis mass); the
payload and chassis vertices are exact, the angle curvature and I_o terms are upper
bounds. The attitude NOISE is covered to k σ per axis (a Gaussian sample lies outside
with probability ≈ 0.27 % per axis at k = 3), not with certainty. The delay term uses the
current rate only (no jerk: a command that changes the accelerations during the delay,
and the accelerations the command itself causes, are the supervisor's prediction, not
covered here), and the first-order lag is approximated by a pure delay τ. Not covered:
chassis inertia, wheel mass or COM x/y errors, tyre/suspension compliance, friction,
the error of the arm model itself (link masses), IMU errors in ξ, ξ̇.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import weakref
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import FINITE_MAX, ValidationError, check_vector
from tipguard.observation import Observation
from tipguard.physics.arm import ArmModel
from tipguard.physics.loads import wheel_load_jacobians, wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import rotation_ground_from_chassis, slope_angles_from_rotation
from tipguard.physics.state import ChassisState
from tipguard.supervision.estimation import PayloadEstimate
from tipguard.supervision.payload_regressor import PayloadRegressor, cube_inertia_params

FloatArray = NDArray[np.float64]

_FIELDS_UNITS: dict[str, str] = {
    "payload_mass_rel": "[0, 1]",
    "payload_mass_abs": "[0, 1e4] kg",
    "payload_com": "[0, 2] m",
    "chassis_mass_rel": "[0, 0.9]",
    "com_height_rel": "[0, 0.9]",
    "attitude_bias": "[0, 0.5] rad",
    "attitude_noise": "[0, 0.5] rad",
    "noise_sigmas": "[0, 10]",
    "delay_periods": "[0, 100] control periods",
    "lag_time_constant": "[0, 10] s",
}
_LIMITS: dict[str, float] = {
    "payload_mass_rel": 1.0, "payload_mass_abs": 1e4, "payload_com": 2.0,
    "chassis_mass_rel": 0.9, "com_height_rel": 0.9, "attitude_bias": 0.5,
    "attitude_noise": 0.5, "noise_sigmas": 10.0, "delay_periods": 100.0,
    "lag_time_constant": 10.0,
}


@dataclass(frozen=True)
class UncertaintyBounds:
    """Declared uncertainty the margins must cover (half-widths; module docstring).

    Attributes:
        payload_mass_rel: |m − m̂| ≤ e_m m̂ + e_m,abs: relative part e_m [-].
        payload_mass_abs: Absolute part e_m,abs [kg] (covers an undeclared payload).
        payload_com: |c_k − ĉ_k| ≤ e_c for each axis of the payload body frame [m].
        chassis_mass_rel: |m_BC − m̂_BC| ≤ e_BC m̂_BC [-].
        com_height_rel: |z_C − ẑ_C| ≤ e_z ẑ_C [-].
        attitude_bias: Bound of the roll/pitch (Φ, Θ) bias [rad].
        attitude_noise: RMS attitude noise per axis [rad].
        noise_sigmas: k: the noise is covered to k·RMS [-].
        delay_periods: Actuation delay d [control periods].
        lag_time_constant: First-order actuation lag τ [s].
    """

    payload_mass_rel: float = 0.0
    payload_mass_abs: float = 0.0
    payload_com: float = 0.0
    chassis_mass_rel: float = 0.0
    com_height_rel: float = 0.0
    attitude_bias: float = 0.0
    attitude_noise: float = 0.0
    noise_sigmas: float = 3.0
    delay_periods: float = 0.0
    lag_time_constant: float = 0.0

    def __post_init__(self) -> None:
        for name, hi in _LIMITS.items():
            value = getattr(self, name)
            allowed = _FIELDS_UNITS[name]
            if isinstance(value, bool) or not isinstance(
                    value, (int, float, np.integer, np.floating)):
                raise ValidationError(f"UncertaintyBounds.{name}", value, allowed)
            x = float(value)
            if not (math.isfinite(x) and 0.0 <= x <= hi):
                raise ValidationError(f"UncertaintyBounds.{name}", value, allowed)
            object.__setattr__(self, name, x)

    @classmethod
    def campaign_default(cls) -> UncertaintyBounds:
        """The reliability campaign's distribution: payload mass ±30 %, COM ±0.1 m,
        chassis mass and COM height ±10 %, roll/pitch bias ±2°, 0.5° RMS noise (covered to
        3σ), delay 2 control periods and a first-order lag of 0.05 s."""
        return cls(payload_mass_rel=0.3, payload_com=0.1, chassis_mass_rel=0.1,
                   com_height_rel=0.1, attitude_bias=math.radians(2.0),
                   attitude_noise=math.radians(0.5), noise_sigmas=3.0, delay_periods=2.0,
                   lag_time_constant=0.05)

    @classmethod
    def zero(cls) -> UncertaintyBounds:
        """No uncertainty (zero margin)."""
        return cls()

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> UncertaintyBounds:
        """From a mapping (a TOML table); unknown keys raise ``ValidationError``.

        Angles are in radians; ``*_deg`` keys (``attitude_bias_deg``,
        ``attitude_noise_deg``) are accepted as degrees.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in values.items():
            if key in ("attitude_bias_deg", "attitude_noise_deg"):
                base = key[:-4]
                if base in values:
                    raise ValidationError(f"UncertaintyBounds.{key}", value,
                                          f"either {base} or {key}, not both")
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValidationError(f"UncertaintyBounds.{key}", value, "a number [deg]")
                kwargs[base] = math.radians(float(value))
            elif key in names:
                kwargs[key] = value
            else:
                raise ValidationError(f"UncertaintyBounds.{key}", value,
                                      f"one of {sorted(names)}")
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = "uncertainty") -> UncertaintyBounds:
        """From a TOML file: the table ``[uncertainty]`` (or the top level if None)."""
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        if table is not None:
            if table not in data or not isinstance(data[table], dict):
                raise ValidationError(f"{path}: [{table}]", None, "a TOML table")
            data = data[table]
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain mapping (TOML-ready)."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> UncertaintyBounds:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def attitude_halfwidth(self) -> float:
        """w = bias + k·RMS noise, the half-width of the Φ, Θ box [rad]."""
        return self.attitude_bias + self.noise_sigmas * self.attitude_noise

    def with_estimate(self, estimate: PayloadEstimate, sigmas: float = 3.0,
                      floor_rel: float = 0.02, floor_com: float = 0.02) -> UncertaintyBounds:
        """Payload bounds tightened by a converged payload estimate.

        payload_mass_rel → min(e_m, max(k σ_m / m̂, floor_rel)) and payload_com →
        min(e_c, max(k max σ_c, floor_com)) [m], payload_mass_abs → 0 (an estimate replaces
        the declaration); the floors keep a margin for model errors the posterior σ does
        not see. Unchanged if the estimate has not converged.
        """
        if not estimate.converged or not math.isfinite(estimate.mass):
            return self
        k = float(sigmas)
        rel = max(k * estimate.mass_std / max(estimate.mass, 1e-6), floor_rel)
        com = max(k * float(np.max(estimate.com_std)), floor_com)
        return dataclasses.replace(
            self, payload_mass_rel=min(self.payload_mass_rel, rel), payload_mass_abs=0.0,
            payload_com=min(self.payload_com, com) if math.isfinite(com) else self.payload_com)


@dataclass(frozen=True)
class UncertaintyMargin:
    """Breakdown of :func:`margin_for_uncertainty` (all (4,), FL, FR, RR, RL) [N].

    Attributes:
        total: Δ_i = parametric + delay.
        parametric: Δ_param,i (vertices + curvature + inertia).
        delay: Δ_delay,i = T_eff |dTOF_i/dt|.
        nominal_loads: TOF_i at the declared parameters.
        vertex_min_loads: min over the enumerated vertices of TOF_i.
        curvature: Angle-curvature allowance.
        inertia: Payload rotational-inertia allowance.
        load_rate: dTOF_i/dt at the current motion [N/s].
    """

    total: FloatArray
    parametric: FloatArray
    delay: FloatArray
    nominal_loads: FloatArray
    vertex_min_loads: FloatArray
    curvature: FloatArray
    inertia: FloatArray
    load_rate: FloatArray


_REGRESSORS: weakref.WeakKeyDictionary[Any, PayloadRegressor] = weakref.WeakKeyDictionary()


def _regressor(arm: ArmModel) -> PayloadRegressor:
    reg = _REGRESSORS.get(arm)
    if reg is None:
        reg = PayloadRegressor(arm)
        _REGRESSORS[arm] = reg
    return reg


def _levels(nominal: float, half: float, lo_clip: float | None = None) -> list[float]:
    if half <= 0.0:
        return [nominal]
    lo = nominal - half
    if lo_clip is not None:
        lo = max(lo, lo_clip)
    return [lo, nominal + half] if lo < nominal + half else [nominal]


def _imul(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return min(p), max(p)


def _isq(a: tuple[float, float]) -> tuple[float, float]:
    lo, hi = a
    if lo <= 0.0 <= hi:
        return 0.0, max(lo * lo, hi * hi)
    return min(lo * lo, hi * hi), max(lo * lo, hi * hi)


def _iadd(*xs: tuple[float, float]) -> tuple[float, float]:
    return sum(x[0] for x in xs), sum(x[1] for x in xs)


def _isin(a: tuple[float, float]) -> tuple[float, float]:
    if -0.5 * math.pi <= a[0] and a[1] <= 0.5 * math.pi:
        return math.sin(a[0]), math.sin(a[1])
    return -1.0, 1.0


def _icos(a: tuple[float, float]) -> tuple[float, float]:
    if -0.5 * math.pi <= a[0] and a[1] <= 0.5 * math.pi:
        c0, c1 = math.cos(a[0]), math.cos(a[1])
        return min(c0, c1), (1.0 if a[0] <= 0.0 <= a[1] else max(c0, c1))
    return -1.0, 1.0


def _iscale(k: float, a: tuple[float, float]) -> tuple[float, float]:
    return (k * a[0], k * a[1]) if k >= 0 else (k * a[1], k * a[0])


def _r3_second_derivative_ranges(phi: tuple[float, float], theta: tuple[float, float],
                                 psi: float) -> tuple[list[tuple[float, float]], ...]:
    """Intervals of ∂²r3_k/∂Φ² and ∂²r3_k/∂Θ² over the angle box (eq. 8, Ψ fixed).

    r31 = −sΘ cΨ + cΘ sΦ sΨ, r32 = sΘ sΨ + cΘ sΦ cΨ, r33 = cΘ cΦ, so
    ∂²r3/∂Φ² = (−cΘ sΦ sΨ, −cΘ sΦ cΨ, −cΘ cΦ) and ∂²r3/∂Θ² = −r3.
    """
    sp, cp, st_, ct = _isin(phi), _icos(phi), _isin(theta), _icos(theta)
    s_psi, c_psi = math.sin(psi), math.cos(psi)
    ct_sp = _imul(ct, sp)
    ct_cp = _imul(ct, cp)
    d_phi = [_iscale(-s_psi, ct_sp), _iscale(-c_psi, ct_sp), _iscale(-1.0, ct_cp)]
    r31 = _iadd(_iscale(-c_psi, st_), _iscale(s_psi, ct_sp))
    r32 = _iadd(_iscale(s_psi, st_), _iscale(c_psi, ct_sp))
    d_theta = [_iscale(-1.0, r31), _iscale(-1.0, r32), _iscale(-1.0, ct_cp)]
    return d_phi, d_theta


def _inertia_param_deviation(m_levels: list[float], c_lo: FloatArray, c_hi: FloatArray,
                             iota_nominal: FloatArray, density: float) -> FloatArray:
    """max |ι_j − ι_j,nominal| over the payload box (interval arithmetic) [kg·m²] (6,).

    ι = I_cube(m) 1 + m (|c|² 1 − c cᵀ), pinocchio order (xx, xy, yy, xz, yz, zz).
    """
    m_i = (min(m_levels), max(m_levels))
    side = [(m / density) ** (1.0 / 3.0) for m in m_i]
    cube = (m_i[0] * side[0] ** 2 / 6.0, m_i[1] * side[1] ** 2 / 6.0)
    c = [(float(c_lo[k]), float(c_hi[k])) for k in range(3)]
    sq = [_isq(ck) for ck in c]
    diag = [_iadd(cube, _imul(m_i, _iadd(sq[(k + 1) % 3], sq[(k + 2) % 3]))) for k in range(3)]

    def off(i: int, j: int) -> tuple[float, float]:
        return _iscale(-1.0, _imul(m_i, _imul(c[i], c[j])))

    box = [diag[0], off(0, 1), diag[1], off(0, 2), off(1, 2), diag[2]]
    return np.array([max(abs(hi - n), abs(n - lo)) for (lo, hi), n in zip(box, iota_nominal,
                                                                          strict=True)])


@lru_cache(maxsize=256)
def _perturbed_machine(machine: Machine, m_bc: float, z_c: float) -> Machine:
    """The chassis with m_BC, z_C changed and the mount height above ground kept."""
    if m_bc == machine.m_bc and z_c == machine.z_c:
        return machine
    h_mount = machine.z_ca + machine.z_c
    return machine.replace(m_bc=m_bc, z_c=z_c, z_ca=h_mount - z_c)


def _finite3(name: str, value: Any) -> FloatArray:
    return np.array(check_vector(name, value, 3, -FINITE_MAX, FINITE_MAX, "3 finite values"))


def margin_breakdown(
    machine: Machine, arm: ArmModel, bounds: UncertaintyBounds, q: ArrayLike,
    payload_mass: float, *, payload_com: ArrayLike = (0.0, 0.0, 0.0),
    qd: ArrayLike | None = None, qdd: ArrayLike | None = None,
    orientation: ArrayLike = (0.0, 0.0, 0.0), xi: ArrayLike = (0.0, 0.0, 0.0),
    xi_dot: ArrayLike = (0.0, 0.0, 0.0), control_dt: float = 0.01,
    density: float = 1000.0,
) -> UncertaintyMargin:
    """:func:`margin_for_uncertainty` with its parts (module docstring, (U1)).

    Args:
        machine: Declared chassis (``tipguard.physics.machine.Machine``).
        arm: The :class:`~tipguard.physics.arm.ArmModel` (kinematics; its payload is restored).
        bounds: The uncertainty box.
        q, qd, qdd: Arm joint positions, velocities, accelerations [rad, m, /s, /s²].
        payload_mass: Declared (or estimated) payload m̂ [kg].
        payload_com: Declared payload COM ĉ in the payload body frame [m].
        orientation: Measured (Φ, Θ, Ψ) of eq. 8 [rad].
        xi, xi_dot: ξ = (v_x, v_y, ψ̇), ξ̇ = (v̇_x, v̇_y, ψ̈) (planar chassis motion, as
            ``ArmModel.linearise``) [m/s, rad/s, /s].
        control_dt: Control period Δt [s] (delay = d·Δt + τ).
        density: Payload cube density for I_cube [kg/m³].
    """
    m_hat, dt = _checked_scalars(bounds, payload_mass, control_dt)
    nq = int(arm.nq)
    q = np.asarray(q, dtype=float).reshape(nq)
    qd = np.zeros(nq) if qd is None else np.asarray(qd, dtype=float).reshape(nq)
    qdd = np.zeros(nq) if qdd is None else np.asarray(qdd, dtype=float).reshape(nq)
    c_hat = _finite3("payload_com", payload_com)
    o_nom = _finite3("orientation", orientation)
    xi = _finite3("xi", xi)
    xi_dot = _finite3("xi_dot", xi_dot)
    point = _OperatingPoint(_regressor(arm), q, qd, qdd, xi, xi_dot)

    box = _Box.of(bounds, machine, m_hat, c_hat, o_nom)
    iota_nom = cube_inertia_params(np.concatenate([[m_hat], m_hat * c_hat]), density)

    w0_nom, y4_nom, yi_nom = point.wrench_parts(o_nom)
    pi4_nom = np.concatenate([[m_hat], m_hat * c_hat])
    wrench_nom = w0_nom + y4_nom @ pi4_nom + yi_nom @ iota_nom
    state_nom = ChassisState.from_vectors(o_nom, xi, xi_dot)
    tof_nom = np.asarray(wheel_loads(machine, state_nom, wrench_nom).total, dtype=float)
    # ∂TOF/∂F is the same for every chassis vertex (h, x_CA, y_CA and the map A fixed)
    jac_nom = wheel_load_jacobians(machine, state_nom, wrench_nom)
    d_tof_d_wrench = np.asarray(jac_nom.d_wrench)

    # ---- 1.-2. vertex enumeration, and the range of ∂TOF/∂r3 over the box
    vertex_min, t_lo, t_hi = _vertex_loads(
        machine, point, box.angles, box.pi4, iota_nom, (box.mbc_levels, box.zc_levels),
        d_tof_d_wrench, point.gravity_slopes(machine.g, o_nom, w0_nom, y4_nom, box.pi4))

    # ---- 2. curvature allowance between the angle vertices
    curvature = np.zeros(4)
    if box.w_a > 0.0:
        curvature = _curvature_allowance(box.w_a, box.phi_levels, box.theta_levels,
                                         float(o_nom[2]), t_lo, t_hi)

    # ---- 3. payload rotational inertia allowance
    inertia = np.zeros(4)
    if len(box.pi4) > 1:
        c_lo = np.array([lv[0] for lv in box.c_levels])
        c_hi = np.array([lv[-1] for lv in box.c_levels])
        dev = _inertia_param_deviation(box.m_levels, c_lo, c_hi, iota_nom, density)
        inertia = np.abs(d_tof_d_wrench @ yi_nom) @ dev

    if len(box.pi4) == 1 and len(box.angles) == 1 and len(box.mbc_levels) == len(
            box.zc_levels) == 1:
        parametric = np.zeros(4)  # no parameter uncertainty: exactly zero, no round-off
    else:
        parametric = np.maximum(0.0, tof_nom - vertex_min + curvature + inertia)

    # ---- delay: T_eff |dTOF/dt|
    t_eff = bounds.delay_periods * dt + bounds.lag_time_constant
    rate = np.zeros(4)
    if t_eff > 0.0:
        rate = _load_rate(arm, point, m_hat, c_hat, o_nom, d_tof_d_wrench, jac_nom)
    delay = t_eff * np.abs(rate)
    return UncertaintyMargin(parametric + delay, parametric, delay, tof_nom, vertex_min,
                             curvature, inertia, rate)


def _checked_scalars(bounds: Any, payload_mass: float, control_dt: float
                     ) -> tuple[float, float]:
    """(m̂ [kg], Δt [s]) after checking the bounds' type, m̂ >= 0 and Δt > 0."""
    if not isinstance(bounds, UncertaintyBounds):
        raise ValidationError("bounds", bounds, "an UncertaintyBounds")
    m_hat = float(payload_mass)
    if not (math.isfinite(m_hat) and m_hat >= 0.0):
        raise ValidationError("payload_mass", payload_mass, ">= 0 kg, finite")
    dt = float(control_dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValidationError("control_dt", control_dt, "> 0 s")
    return m_hat, dt


@dataclass(frozen=True)
class _Box:
    """The uncertainty box of (U1): levels (nominal ± half-width) of every parameter, and
    its payload vertices π4 = (m, m c) (P, 4) and attitude vertices (Φ, Θ, Ψ) (A, 3)."""

    m_levels: list[float]
    c_levels: list[list[float]]
    mbc_levels: list[float]
    zc_levels: list[float]
    w_a: float
    phi_levels: list[float]
    theta_levels: list[float]
    pi4: FloatArray
    angles: FloatArray

    @classmethod
    def of(cls, bounds: UncertaintyBounds, machine: Machine, m_hat: float, c_hat: FloatArray,
           o_nom: FloatArray) -> _Box:
        m_levels = _levels(m_hat, bounds.payload_mass_rel * m_hat + bounds.payload_mass_abs,
                           0.0)
        e_c = bounds.payload_com
        c_levels = [_levels(float(c_hat[k]), e_c) for k in range(3)]
        mbc_levels = _levels(machine.m_bc, bounds.chassis_mass_rel * machine.m_bc)
        zc_levels = _levels(machine.z_c, bounds.com_height_rel * machine.z_c)
        w_a = bounds.attitude_halfwidth
        phi_levels = _levels(float(o_nom[0]), w_a)
        theta_levels = _levels(float(o_nom[1]), w_a)
        psi = float(o_nom[2])
        payload_vertices = np.array([
            (m, cx, cy, cz) for m in m_levels for cx in c_levels[0] for cy in c_levels[1]
            for cz in c_levels[2]])                                          # (P, 4)
        pi4 = np.column_stack([payload_vertices[:, 0],
                               payload_vertices[:, :1] * payload_vertices[:, 1:]])
        angles = np.array([(p, t, psi) for p in phi_levels for t in theta_levels])  # (A, 3)
        return cls(m_levels, c_levels, mbc_levels, zc_levels, w_a, phi_levels, theta_levels,
                   pi4, angles)


@dataclass(frozen=True)
class _OperatingPoint:
    """The arm and planar chassis motion a margin is sized at (``margin_breakdown``)."""

    reg: PayloadRegressor
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    xi: FloatArray
    xi_dot: FloatArray

    def motion(self, extra_accel: FloatArray | None = None) -> tuple[FloatArray, ...]:
        """(ω, v, a, ω̇) of the chassis in {B_C} (a + ``extra_accel`` when given)."""
        acc = np.array([self.xi_dot[0], self.xi_dot[1], 0.0])
        return (np.array([0.0, 0.0, self.xi[2]]), np.array([self.xi[0], self.xi[1], 0.0]),
                acc if extra_accel is None else acc + extra_accel,
                np.array([0.0, 0.0, self.xi_dot[2]]))

    def wrench_parts(self, o: FloatArray, extra_accel: FloatArray | None = None
                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Arm-on-chassis wrench at attitude ``o`` = (Φ, Θ, Ψ), affine in the payload:
        (w0, Y4, Y_ι) with W = w0 + Y4 π4 + Y_ι ι."""
        rot = rotation_ground_from_chassis(o[0], o[1], o[2])
        tau0, y_p = self.reg.evaluate(self.q, self.qd, self.qdd, rot,
                                      *self.motion(extra_accel))
        return -tau0[:6], -y_p[:6, :4], -y_p[:6, 4:]

    def gravity_slopes(self, g: float, o_nom: FloatArray, w0_nom: FloatArray,
                       y4_nom: FloatArray, pi4: FloatArray) -> FloatArray:
        """∂W/∂r3 = g ∂W/∂a_M per payload vertex (gravity = upward base acceleration;
        affine in π) (P, 6, 3)."""
        dw_da0 = np.empty((6, 3))
        dw_da4 = np.empty((3, 6, 4))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            w0, y4, _ = self.wrench_parts(o_nom, e)
            dw_da0[:, k] = w0 - w0_nom
            dw_da4[k] = y4 - y4_nom
        return g * (dw_da0[None] + np.einsum("kjp,np->njk", dw_da4, pi4))


def _vertex_loads(machine: Machine, point: _OperatingPoint, angles: FloatArray,
                  pi4: FloatArray, iota_nom: FloatArray,
                  chassis_levels: tuple[list[float], list[float]],
                  d_tof_d_wrench: FloatArray, dw_dr3: FloatArray
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Smallest load per wheel over every vertex of the box [N] (4,), and the range
    (lo, hi) of ∂TOF_i/∂r3 over it (4, 3)."""
    wr = np.empty((len(angles), len(pi4), 6))
    for a_idx, o in enumerate(angles):
        w0, y4, yi = point.wrench_parts(o)
        wr[a_idx] = w0 + pi4 @ y4.T + yi @ iota_nom
    states = ChassisState.from_vectors(angles[:, None, :],
                                       np.broadcast_to(point.xi, (len(angles), 1, 3)),
                                       np.broadcast_to(point.xi_dot, (len(angles), 1, 3)))
    vertex_min = np.full(4, np.inf)
    t_lo = np.full((4, 3), np.inf)
    t_hi = np.full((4, 3), -np.inf)
    for mbc in chassis_levels[0]:
        for zc in chassis_levels[1]:
            mach = _perturbed_machine(machine, mbc, zc)
            loads = np.asarray(wheel_loads(mach, states, wr).total, dtype=float)
            vertex_min = np.minimum(vertex_min, loads.reshape(-1, 4).min(axis=0))
            c = mach.load_constants
            db_dr3 = np.array([[0.0, -c.k_roll, 0.0],
                               [c.k_roll, 0.0, c.k_pitch_wheels],
                               [0.0, 0.0, c.k_weight]])
            t_all = (c.load_map_t @ db_dr3)[None] + np.einsum(
                "ij,pjk->pik", d_tof_d_wrench, dw_dr3)                 # (P, 4, 3)
            t_lo = np.minimum(t_lo, t_all.min(axis=0))
            t_hi = np.maximum(t_hi, t_all.max(axis=0))
    return vertex_min, t_lo, t_hi


def _curvature_allowance(w_a: float, phi_levels: list[float], theta_levels: list[float],
                         psi: float, t_lo: FloatArray, t_hi: FloatArray) -> FloatArray:
    """½ w_a² Σ max(0, upper bound of ∂TOF/∂r3 · ∂²r3) over Φ and Θ [N] (4,)."""
    curvature = np.zeros(4)
    d_phi, d_theta = _r3_second_derivative_ranges(
        (phi_levels[0], phi_levels[-1]), (theta_levels[0], theta_levels[-1]), psi)
    for i in range(4):
        pos_phi = pos_theta = 0.0
        for k in range(3):
            tk = (float(t_lo[i, k]), float(t_hi[i, k]))
            pos_phi += max(0.0, _imul(tk, d_phi[k])[1])
            pos_theta += max(0.0, _imul(tk, d_theta[k])[1])
        curvature[i] = 0.5 * w_a * w_a * (pos_phi + pos_theta)
    return curvature


def _load_rate(arm: ArmModel, point: _OperatingPoint, m_hat: float, c_hat: FloatArray,
               o_nom: FloatArray, d_tof_d_wrench: FloatArray, jac_nom: Any) -> FloatArray:
    """dTOF/dt at the operating point [N/s] (4,) (the arm's payload is restored)."""
    rot_nom = rotation_ground_from_chassis(o_nom[0], o_nom[1], o_nom[2])
    previous = float(arm.payload_mass)
    arm.set_payload(m_hat, c_hat)
    try:
        lin = arm.linearise(point.q, point.qd, point.qdd, rot_nom, point.xi, point.xi_dot)
    finally:
        arm.set_payload(previous)
    orientation_rate = np.array([0.0, 0.0, point.xi[2]])
    wrench_rate = (lin.d_q @ point.qd + lin.d_qd @ point.qdd + lin.d_xi @ point.xi_dot
                   + lin.d_orientation @ orientation_rate)
    return (d_tof_d_wrench @ wrench_rate + np.asarray(jac_nom.d_xi) @ point.xi_dot
            + np.asarray(jac_nom.d_orientation) @ orientation_rate)


def margin_for_uncertainty(
    machine: Machine, arm: ArmModel, bounds: UncertaintyBounds, q: ArrayLike,
    payload_mass: float, **kwargs: Any,
) -> FloatArray:
    """Extra load margin Δ_i per wheel covering the worst case of ``bounds`` [N] (4,).

    FL, FR, RR, RL; (U1) of the module docstring. Keyword arguments as
    :func:`margin_breakdown` (payload_com, qd, qdd, orientation, xi, xi_dot, control_dt).
    """
    return margin_breakdown(machine, arm, bounds, q, payload_mass, **kwargs).total


def sized_margins(base_tof_min: ArrayLike, machine: Machine, arm: ArmModel,
                  bounds: UncertaintyBounds, obs: Observation, *,
                  payload_com: ArrayLike = (0.0, 0.0, 0.0), control_dt: float = 0.01
                  ) -> FloatArray:
    """Per-wheel TOF_min,i + Δ_i for this cycle [N] (4,): hand it to the supervisor.

    Uses the observation's posture, attitude (Φ, Θ, Ψ from ``obs.rotation``, eq. 8),
    ξ, ξ̇ and ``obs.payload_mass`` (declared, or estimated after
    :func:`tipguard.supervision.estimation.corrected_observation`).

    Args:
        base_tof_min: The preset's TOF_min (scalar or (4,)) [N].
        machine, arm, bounds: As :func:`margin_for_uncertainty`.
        obs: The observation the supervisor is about to use.
        payload_com: Declared payload COM [m].
        control_dt: Control period [s].
    """
    base = np.broadcast_to(np.asarray(base_tof_min, dtype=float), (4,)).copy()
    if not np.all(np.isfinite(base)):
        raise ValidationError("base_tof_min", base_tof_min, "finite [N], scalar or (4,)")
    phi, theta, psi = slope_angles_from_rotation(obs.rotation, atol=1e-4)
    margin = margin_for_uncertainty(
        machine, arm, bounds, obs.arm_q, float(obs.payload_mass), payload_com=payload_com,
        qd=obs.arm_qd, qdd=obs.arm_qdd, orientation=(float(phi), float(theta), float(psi)),
        xi=obs.twist, xi_dot=obs.twist_dot, control_dt=control_dt)
    return base + margin
