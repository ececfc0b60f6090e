"""Chassis parameters of a four-wheeled mobile manipulator (Petrović & Mattila 2022).

``Machine`` holds the symbols of the paper's Table 1 and eqs. 57-63 in snake_case. The
frames are those of docs/CONVENTIONS.md: {B_C} at the chassis COM, x forward, y left, z up
along the ground normal; contact points FL (l2, w_f), FR (l2, -w_f), RR (-l1, -w_r),
RL (-l1, w_r), all at z = -z_c. The paper's chassis is symmetric (w_f = w_r = w); front
and rear tracks may differ here (``w_front``, eq. T1 of ``load_constants``).

Inertia convention: ``inertia`` is the 3×3 tensor about the chassis COM as it appears in
the Euler equation I·ω̇ + ω × I·ω, so its off-diagonal entries are the tensor entries
(I_xz = inertia[0, 2] = -∫ x z dm). Eqs. 104-111 use this convention.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import FINITE_MAX, POSITIVE_MIN, ValidationError, check_real

FloatArray = NDArray[np.float64]

#: Positive scalar fields [kg or m], with units for messages.
_POSITIVE_FIELDS: dict[str, str] = {
    "m_bc": "kg",
    "l1": "m",
    "l2": "m",
    "w": "m",
    "m_w": "kg",
    "r_w": "m",
    "z_c": "m",
}
#: Fields that may take any finite sign [m].
_FINITE_FIELDS: tuple[str, ...] = ("x_ca", "y_ca", "z_ca")

#: Default chassis inertia of the authors' simulation, diag(100, 1200, 1000) [kg·m²].
TABLE1_INERTIA: tuple[tuple[float, float, float], ...] = (
    (100.0, 0.0, 0.0),
    (0.0, 1200.0, 0.0),
    (0.0, 0.0, 1000.0),
)


def _check_inertia(value: Any) -> FloatArray:
    allowed = "symmetric positive-definite finite 3×3 tensor [kg·m²]"
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError("Machine.inertia", value, allowed, "not numeric") from exc
    if arr.shape != (3, 3):
        raise ValidationError("Machine.inertia", value, allowed, f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError("Machine.inertia", value, allowed, "not finite")
    scale = float(np.max(np.abs(arr)))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-9 * max(scale, 1.0)):
        raise ValidationError("Machine.inertia", value, allowed, "not symmetric")
    arr = 0.5 * (arr + arr.T)
    if float(np.min(np.linalg.eigvalsh(arr))) <= 0.0:
        raise ValidationError("Machine.inertia", value, allowed, "not positive definite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class LoadConstants:
    """Machine-dependent constants of the load formula, computed once per ``Machine``.

    Attributes:
        m_bc: Chassis mass m_BC [kg].
        m_zc: m_BC·z_C [kg·m] (terms 7-9, eqs. 92-103).
        h: Height of the arm mount above the ground z_CA + z_C [m] (terms 2-3).
        x_ca: Arm mount x_CA [m].
        y_ca: Arm mount y_CA [m].
        i_xz: Inertia tensor entry I_xz [kg·m²].
        i_yz: Inertia tensor entry I_yz [kg·m²].
        k_roll: g (m_BC z_C + 4 m_w R_w) [N·m], slope moment coefficient (eqs. 59-60).
        k_pitch_wheels: 2 g (l1 - l2) m_w [N·m], wheel-weight pitch moment (eq. 60).
        k_weight: g (m_BC + 4 m_w) [N], total weight (eq. 61).
        load_map: (3, 4) matrix A with loads = (b1, b2, b3) @ A (eqs. 57-58, any D).
        load_map_t: A^T as a C-contiguous (4, 3) array (fast batched matmul).
        load_map_rows: A as nested tuples of floats (scalar path).
    """

    m_bc: float
    m_zc: float
    h: float
    x_ca: float
    y_ca: float
    i_xz: float
    i_yz: float
    k_roll: float
    k_pitch_wheels: float
    k_weight: float
    load_map: FloatArray = field(repr=False)
    load_map_t: FloatArray = field(repr=False)
    load_map_rows: tuple[tuple[float, float, float, float], ...] = field(repr=False)


@dataclass(frozen=True, eq=False)
class Machine:
    """Chassis parameters of the paper's four-wheeled mobile manipulator.

    Attributes:
        m_bc: Chassis mass m_BC [kg] (> 0).
        l1: Chassis COM to rear axle, along x [m] (> 0).
        l2: Chassis COM to front axle, along x [m] (> 0).
        w: Chassis COM to each wheel along y [m] (> 0): the rear half-track w_r, and the
            front one too unless ``w_front`` is given.
        m_w: Mass of each wheel m_w [kg] (> 0).
        r_w: Wheel radius R_w [m] (> 0).
        z_c: Chassis COM height above the ground z_C [m] (> 0).
        x_ca: Arm mount B_M in {B_C}, x [m] (eq. 63, any finite sign).
        y_ca: Arm mount B_M in {B_C}, y [m].
        z_ca: Arm mount B_M in {B_C}, z [m].
        inertia: 3×3 chassis inertia tensor about the chassis COM in {B_C} axes, as in
            I·ω (I_xz = inertia[0, 2] = -∫xz dm) [kg·m²]; any array-like, stored as a
            read-only float ndarray; must be symmetric positive definite. Required (no
            default: a wrong inertia silently changes terms 10-11); ``Machine.table1``
            defaults it to the authors' diag(100, 1200, 1000).
        d_split: D of eq. 57, the front axle's share of the roll moment taken by the
            lateral load differences, in [0, 1]; None (default): a rigid chassis on four
            equal vertical springs, D = w_f² / (w_f² + w_r²) (0.5 when the tracks are
            equal; eq. T2 of ``load_constants``).
        g: Gravity acceleration [m/s²] (> 0).
        w_front: Front half-track w_f [m] (> 0); None: w_f = w.

    Equality and hashing use the parameter values, so a ``Machine`` can key a cache.
    """

    m_bc: float
    l1: float
    l2: float
    w: float
    m_w: float
    r_w: float
    z_c: float
    x_ca: float
    y_ca: float
    z_ca: float
    inertia: Any
    d_split: float | None = None
    g: float = 9.8066
    w_front: float | None = None

    def __post_init__(self) -> None:
        for name, unit in _POSITIVE_FIELDS.items():
            allowed = f"finite > 0 {unit}"
            x = check_real(f"Machine.{name}", getattr(self, name), POSITIVE_MIN, FINITE_MAX,
                           allowed)
            object.__setattr__(self, name, x)
        for name in _FINITE_FIELDS:
            x = check_real(f"Machine.{name}", getattr(self, name), -FINITE_MAX, FINITE_MAX,
                           "finite real [m]")
            object.__setattr__(self, name, x)
        if self.w_front is None:
            object.__setattr__(self, "w_front", self.w)
        w_f = check_real("Machine.w_front", self.w_front, POSITIVE_MIN, FINITE_MAX,
                         "finite > 0 m")
        object.__setattr__(self, "w_front", w_f)
        if self.d_split is None:
            object.__setattr__(self, "d_split", w_f**2 / (w_f**2 + self.w**2))
        d = check_real("Machine.d_split", self.d_split, 0.0, 1.0, "in [0, 1]")
        object.__setattr__(self, "d_split", d)
        g = check_real("Machine.g", self.g, POSITIVE_MIN, FINITE_MAX, "finite > 0 m/s²")
        object.__setattr__(self, "g", g)
        object.__setattr__(self, "inertia", _check_inertia(self.inertia))
        object.__setattr__(self, "_identity", self._make_key())

    # -- identity -------------------------------------------------------------------

    def _key(self) -> tuple[Any, ...]:
        return self._identity  # type: ignore[attr-defined,no-any-return]

    def _make_key(self) -> tuple[Any, ...]:
        return (
            self.m_bc, self.l1, self.l2, self.w, self.m_w, self.r_w, self.z_c,
            self.x_ca, self.y_ca, self.z_ca,
            tuple(float(v) for v in np.asarray(self.inertia).ravel()),
            self.d_split, self.g, self.w_front,
        )  # fmt: skip

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Machine):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    # -- constructors ---------------------------------------------------------------

    @classmethod
    def table1(cls, inertia: ArrayLike = TABLE1_INERTIA, **changes: Any) -> Machine:
        """The paper's Table 1 chassis (docs/PHYSICS.md).

        m_BC = 2200 kg, l1 = l2 = 1.15 m, w = 0.875 m, m_w = 60 kg, R_w = 0.35 m,
        z_C = 0.45 m, arm mount (0.5, 0, 0.25) m, g = 9.8066 m/s², D = 0.5 (equal springs,
        equal tracks).

        Args:
            inertia: Chassis inertia about the COM [kg·m²]. Default: the authors'
                simulation value diag(100, 1200, 1000) kg·m², with which terms 10 and 11
                (eqs. 104-111) vanish; pass a tensor with products of inertia to
                exercise them.
            **changes: Any other field to override (validated).
        """
        params: dict[str, Any] = dict(
            m_bc=2200.0, l1=1.15, l2=1.15, w=0.875, m_w=60.0, r_w=0.35, z_c=0.45,
            x_ca=0.5, y_ca=0.0, z_ca=0.25, inertia=inertia, d_split=None, g=9.8066,
            w_front=None,
        )  # fmt: skip
        unknown = set(changes) - set(params)
        if unknown:
            name = sorted(unknown)[0]
            raise ValidationError(f"Machine.{name}", changes[name], "a Machine field")
        params.update(changes)
        return cls(**params)

    def replace(self, **changes: Any) -> Machine:
        """A copy with some fields changed; the result is validated again."""
        names = {f.name for f in dataclasses.fields(self)}
        for name in changes:
            if name not in names:
                raise ValidationError(f"Machine.{name}", changes[name], "a Machine field")
        return dataclasses.replace(self, **changes)

    # -- derived quantities ---------------------------------------------------------

    @property
    def wheelbase(self) -> float:
        """l1 + l2 [m]."""
        return self.l1 + self.l2

    @property
    def total_mass(self) -> float:
        """m_BC + 4 m_w [kg] (chassis plus wheels, no arm)."""
        return self.m_bc + 4.0 * self.m_w

    def static_wheel_load(self, arm_mass: float = 0.0) -> float:
        """Mean static wheel load W̄ = g (m_BC + 4 m_w + m_arm) / 4 [N] on level ground.

        The machine's own load scale (no payload): relative margins are a share of it
        (``ControllerConfig.for_machine``).

        Args:
            arm_mass: Mass of the arm without payload [kg], >= 0.
        """
        m = check_real("Machine.arm_mass", arm_mass, 0.0, FINITE_MAX, "finite >= 0 kg")
        return self.g * (self.total_mass + m) / 4.0

    @property
    def w_rear(self) -> float:
        """Rear half-track w_r = ``w`` [m]."""
        return self.w

    @property
    def p_wheels_in_chassis(self) -> FloatArray:
        """Tyre contact points in {B_C}, rows FL, FR, RR, RL, at z = -z_c [m] (4, 3)."""
        zc, w_f, w_r = -self.z_c, float(self.w_front), self.w  # type: ignore[arg-type]
        return np.array(
            [
                [self.l2, w_f, zc],
                [self.l2, -w_f, zc],
                [-self.l1, -w_r, zc],
                [-self.l1, w_r, zc],
            ]
        )

    @property
    def p_mount_in_chassis(self) -> FloatArray:
        """Arm mount B_M = (x_CA, y_CA, z_CA) in {B_C} [m] (eq. 63)."""
        return np.array([self.x_ca, self.y_ca, self.z_ca])

    @cached_property
    def load_constants(self) -> LoadConstants:
        """Constants of the load formula (computed once per machine, cached).

        The map A of eq. 58 for tracks 2 w_f (front) and 2 w_r (rear). With F, R the axle
        sums and b1, b2, b3 the moments and the sum of eqs. 59-61 (about the ground point
        under the COM), equilibrium gives F + R = b3, l2 F − l1 R = −b2 and
        w_f (FL − FR) + w_r (RL − RR) = b1; the front axle takes D of b1 (eq. 57):

            FL, FR = F/2 ± D b1 / (2 w_f),   RL, RR = R/2 ± (1 − D) b1 / (2 w_r)     (T1)

        The wheel weights stand symmetric about x within each axle, so eqs. 59-61 keep
        their form. A rigid chassis on four equal vertical springs deflects planarly,
        N_i = a + b x_i + c y_i, so FL − FR = 2 c w_f and RL − RR = 2 c w_r, and

            D = w_f² / (w_f² + w_r²)                                              (T2)

        (the default of ``d_split``; 0.5 for equal tracks, eq. 57 of the paper).
        """
        m, zc = self.m_bc, self.z_c
        big_l = self.l1 + self.l2
        d, w_f, w_r = float(self.d_split), float(self.w_front), self.w  # type: ignore[arg-type]
        rows = (
            (d / (2 * w_f), -d / (2 * w_f), -(1 - d) / (2 * w_r), (1 - d) / (2 * w_r)),
            (-1 / (2 * big_l), -1 / (2 * big_l), 1 / (2 * big_l), 1 / (2 * big_l)),
            (
                self.l1 / (2 * big_l),
                self.l1 / (2 * big_l),
                self.l2 / (2 * big_l),
                self.l2 / (2 * big_l),
            ),
        )
        load_map = np.array(rows)
        load_map.setflags(write=False)
        load_map_t = np.ascontiguousarray(load_map.T)
        load_map_t.setflags(write=False)
        inertia = np.asarray(self.inertia)
        return LoadConstants(
            m_bc=m,
            m_zc=m * zc,
            h=self.z_ca + zc,
            x_ca=self.x_ca,
            y_ca=self.y_ca,
            i_xz=float(inertia[0, 2]),
            i_yz=float(inertia[1, 2]),
            k_roll=self.g * (m * zc + 4.0 * self.m_w * self.r_w),
            k_pitch_wheels=2.0 * self.g * (self.l1 - self.l2) * self.m_w,
            k_weight=self.g * (m + 4.0 * self.m_w),
            load_map=load_map,
            load_map_t=load_map_t,
            load_map_rows=rows,
        )
