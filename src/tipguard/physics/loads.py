"""THE analytic wheel-load formula (Petrović & Mattila 2022, eqs. 51-111), any D.

Each of the 11 terms k of eqs. 64-67 contributes a triple (b1_k, b2_k, b3_k) to the
right-hand side of eq. 58 (b1: moment about x_BC, b2: moment about y_BC of the normal
loads about the ground point under the chassis COM, b3: their sum; eqs. 59-61). The
loads are one fixed linear map of the triple (eq. 58 with eq. 57 for any D):

    F = (l1 b3 - b2)/(l1 + l2),   R = (l2 b3 + b2)/(l1 + l2)     front / rear axle sums
    FL = F/2 + D b1/(2w),         FR = F/2 - D b1/(2w),
    RR = R/2 - (1-D) b1/(2w),     RL = R/2 + (1-D) b1/(2w).

With D = 0.5 this is eqs. 68-111 term by term, ζ_i,k = (A^T b_k)_i. Notes on the paper:
eq. 52 reads I_xy where I_yz is meant (eq. 59 is right); the unknown vector of eq. 58
is (FL, FR, RR, RL).

The triples are written once, in :func:`load_triples`, over a backend ``ops`` (sin/cos;
the expressions use + - × only), shared by numpy arrays, plain floats (``math``) and
casadi symbols (:mod:`tipguard.physics.symbolic`).

Frames and signs (docs/CONVENTIONS.md): {B_C} at the chassis COM, z along the ground normal;
the wrench (f_x, f_y, f_z, m_x, m_y, m_z) is what the ARM exerts ON the chassis at the
mount B_M, in {B_C} axes; a static arm of mass m has f_z ≈ -m g r33. m_z does not enter
the normal loads.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError
from tipguard.physics.machine import LoadConstants, Machine
from tipguard.physics.orientation import gravity_row, gravity_row_jacobian
from tipguard.physics.state import ChassisState

FloatArray = NDArray[np.float64]

#: Wheel order everywhere.
WHEEL_NAMES: tuple[str, str, str, str] = ("FL", "FR", "RR", "RL")

#: Short names of the 11 terms ζ_i,1..ζ_i,11 of eqs. 64-67.
TERM_NAMES: tuple[str, ...] = (
    "slope_weight",  # 1: chassis + wheel weight on the slope (68-71)
    "arm_fx",  # 2: arm force along x (72-75)
    "arm_fy",  # 3: arm force along y (76-79)
    "arm_fz",  # 4: arm force along z (80-83)
    "arm_mx",  # 5: arm moment about x (84-87)
    "arm_my",  # 6: arm moment about y (88-91)
    "accel_x",  # 7: d/dt v_x (92-95)
    "accel_y",  # 8: d/dt v_y (96-99)
    "yaw_coupling",  # 9: v × ψ̇ (100-103)
    "yaw_rate_sq",  # 10: ψ̇² with products of inertia (104-107)
    "yaw_accel",  # 11: ψ̈ with products of inertia (108-111)
)

#: Indices into TERM_NAMES: static (68-71), stato-dynamic (72-91), dynamic (92-111).
TERM_GROUPS: dict[str, tuple[int, ...]] = {
    "static": (0,),
    "stato-dynamic": (1, 2, 3, 4, 5),
    "dynamic": (6, 7, 8, 9, 10),
}

N_TERMS = len(TERM_NAMES)
WRENCH_FIELDS: tuple[str, ...] = ("f_x", "f_y", "f_z", "m_x", "m_y", "m_z")


def load_triples(
    c: LoadConstants,
    orientation: Any,
    xi: Any,
    xi_dot: Any,
    wrench: Any,
    ops: Any = np,
) -> tuple[tuple[Any, Any, Any], ...]:
    """The 11 right-hand-side triples (b1_k, b2_k, b3_k) of eq. 58 (eqs. 59-61 split by term).

    With m = m_BC, z_C, h = z_CA + z_C, I = chassis inertia, (r31, r32, r33) of eq. 8:

    ==  ============  =====================  ============================  =============
    k   term          b1 [N·m]               b2 [N·m]                      b3 [N]
    ==  ============  =====================  ============================  =============
    1   slope/weight  -k_roll r32            k_roll r31 + k_pw r33         k_weight r33
    2   arm f_x       0                      -h f_x                        0
    3   arm f_y       h f_y                  0                             0
    4   arm f_z       -y_CA f_z              x_CA f_z                      -f_z
    5   arm m_x       -m_x                   0                             0
    6   arm m_y       0                      -m_y                          0
    7   v̇_x           0                      m z_C v̇_x                     0
    8   v̇_y           -m z_C v̇_y             0                             0
    9   ψ̇ coupling    -m z_C v_x ψ̇           -m z_C v_y ψ̇                  0
    10  ψ̇²            -I_yz ψ̇²               I_xz ψ̇²                       0
    11  ψ̈             I_xz ψ̈                 I_yz ψ̈                        0
    ==  ============  =====================  ============================  =============

    where k_roll = g (m z_C + 4 m_w R_w), k_pw = 2 g (l1 - l2) m_w, k_weight = g (m + 4 m_w).
    Summed over k they are b1, b2, b3 of eqs. 59-61.

    Args:
        c: ``machine.load_constants``.
        orientation: (Φ, Θ, Ψ) [rad] as a sequence of three floats/arrays/symbols.
        xi: (v_x, v_y, ψ̇) [m/s, m/s, rad/s].
        xi_dot: (v̇_x, v̇_y, ψ̈) [m/s², m/s², rad/s²].
        wrench: (f_x, f_y, f_z, m_x, m_y[, m_z]) [N, N·m], arm on chassis at B_M.
        ops: Backend with ``sin``/``cos`` (``math``, ``numpy`` or ``casadi``).

    Returns:
        11 triples; entries that vanish identically are the float 0.0.
    """
    phi, theta, psi = orientation[0], orientation[1], orientation[2]
    vx, vy, psi_dot = xi[0], xi[1], xi[2]
    vx_dot, vy_dot, psi_ddot = xi_dot[0], xi_dot[1], xi_dot[2]
    f_x, f_y, f_z, m_x, m_y = wrench[0], wrench[1], wrench[2], wrench[3], wrench[4]
    r31, r32, r33 = gravity_row(phi, theta, psi, ops)
    m_zc = c.m_zc
    psi_dot_sq = psi_dot * psi_dot
    return (
        (-c.k_roll * r32, c.k_roll * r31 + c.k_pitch_wheels * r33, c.k_weight * r33),
        (0.0, -c.h * f_x, 0.0),
        (c.h * f_y, 0.0, 0.0),
        (-c.y_ca * f_z, c.x_ca * f_z, -f_z),
        (-m_x, 0.0, 0.0),
        (0.0, -m_y, 0.0),
        (0.0, m_zc * vx_dot, 0.0),
        (-m_zc * vy_dot, 0.0, 0.0),
        (-m_zc * vx * psi_dot, -m_zc * vy * psi_dot, 0.0),
        (-c.i_yz * psi_dot_sq, c.i_xz * psi_dot_sq, 0.0),
        (c.i_xz * psi_ddot, c.i_yz * psi_ddot, 0.0),
    )


class WheelLoads:
    """Normal wheel loads TOF_i = ^Ti f_z (eqs. 64-67, 112) and their 11 terms.

    Attributes:
        total: Normal loads [N], shape (..., 4), wheels FL, FR, RR, RL.
        terms: ζ_i,k [N], shape (..., 4, 11); ``terms.sum(-1) == total`` (to rounding).
            For batches built by ``wheel_loads`` the terms are computed on first access
            (one (4, 3) × (3, 11·n) product) and cached, so a caller that needs only the
            totals does not pay for the (..., 4, 11) array.

    Treat the arrays as read-only.
    """

    __slots__ = ("_terms", "_terms_source", "total")

    def __init__(
        self,
        total: ArrayLike,
        terms: ArrayLike | None = None,
        *,
        terms_source: Callable[[], FloatArray] | None = None,
    ) -> None:
        self.total: FloatArray = np.asarray(total, dtype=float)
        if terms is None and terms_source is None:
            raise ValidationError("WheelLoads.terms", None, "an array (..., 4, 11) or a source")
        self._terms: FloatArray | None = None if terms is None else np.asarray(terms, float)
        self._terms_source = terms_source

    @property
    def terms(self) -> FloatArray:
        """ζ_i,k [N], shape (..., 4, 11) (eqs. 68-111 generalised to any D)."""
        if self._terms is None:
            assert self._terms_source is not None
            self._terms = self._terms_source()
            self._terms_source = None
        return self._terms

    def __repr__(self) -> str:
        return f"WheelLoads(total={self.total!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (WheelLoads, (self.total, self.terms))

    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape (``()`` for one state)."""
        return tuple(self.total.shape[:-1])

    def lightest(self) -> LightestWheel:
        """Index and name of the wheel with the smallest load (see ``lightest_wheel``)."""
        return lightest_wheel(self)

    def margins(self, tof_min: ArrayLike) -> FloatArray:
        """TOF_i - TOF_i,min [N] (see ``load_margins``)."""
        return load_margins(self, tof_min)

    def group_totals(self) -> FloatArray:
        """Per-wheel sums of the static / stato-dynamic / dynamic terms [N], (..., 4, 3)."""
        return np.stack(
            [self.terms[..., list(idx)].sum(axis=-1) for idx in TERM_GROUPS.values()], axis=-1
        )

    def dominant_terms(self, k: int = 3) -> DominantTerms:
        """The k terms of largest magnitude per wheel, largest first.

        Args:
            k: Number of terms, 1..11.

        Returns:
            ``DominantTerms`` with ``indices`` (..., 4, k) into TERM_NAMES, ``names``
            (..., 4, k) strings and signed ``values`` (..., 4, k) [N].
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= N_TERMS:
            raise ValidationError("k", k, f"integer in [1, {N_TERMS}]")
        order = np.argsort(-np.abs(self.terms), axis=-1, kind="stable")[..., :k]
        values = np.take_along_axis(self.terms, order, axis=-1)
        names = np.asarray(TERM_NAMES)[order]
        return DominantTerms(order, names, values)


class LightestWheel(NamedTuple):
    """The lightest wheel: index into WHEEL_NAMES and its name (arrays for batches)."""

    index: Any
    name: Any


class DominantTerms(NamedTuple):
    """Largest-magnitude terms per wheel (see ``WheelLoads.dominant_terms``)."""

    indices: NDArray[np.intp]
    names: NDArray[np.str_]
    values: FloatArray


def _totals_of(loads: WheelLoads | ArrayLike) -> FloatArray:
    total = loads.total if isinstance(loads, WheelLoads) else np.asarray(loads, dtype=float)
    if total.ndim == 0 or total.shape[-1] != 4:
        raise ValidationError("loads", loads, "WheelLoads or an array of shape (..., 4) [N]")
    return total


def lightest_wheel(loads: WheelLoads | ArrayLike) -> LightestWheel:
    """The wheel with the smallest normal load.

    Args:
        loads: ``WheelLoads`` or loads (..., 4) [N].

    Returns:
        (index, name): an int and a str for one state, arrays of shape (...) otherwise.
    """
    total = _totals_of(loads)
    idx = np.argmin(total, axis=-1)
    if idx.ndim == 0:
        i = int(idx)
        return LightestWheel(i, WHEEL_NAMES[i])
    return LightestWheel(idx, np.asarray(WHEEL_NAMES)[idx])


def _check_per_wheel(field: str, value: ArrayLike, unit: str = "N") -> FloatArray:
    allowed = f"finite scalar or array of shape (4,) or (..., 4) [{unit}]"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, value, allowed, "not numeric") from exc
    if arr.ndim > 0 and arr.shape[-1] != 4:
        raise ValidationError(field, value, allowed, f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(field, value, allowed, "not finite")
    return arr


def load_margins(loads: WheelLoads | ArrayLike, tof_min: ArrayLike) -> FloatArray:
    """Load margins TOF_i - TOF_i,min [N] (eq. 113 with the margin as reference).

    Args:
        loads: ``WheelLoads`` or loads (..., 4) [N].
        tof_min: Minimum admissible load, scalar or per wheel (4,) [N].

    Returns:
        Margins (..., 4) [N]; negative means a wheel below its minimum.
    """
    total = _totals_of(loads)
    return total - _check_per_wheel("tof_min", tof_min)


# -- input handling ----------------------------------------------------------------------


def _scalar_wrench(wrench: Any) -> tuple[float, ...] | None:
    """The wrench as 6 Python floats if it is a single finite wrench, else None."""
    if wrench is None:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if isinstance(wrench, np.ndarray):
        if wrench.shape != (6,):
            return None
        values = wrench.tolist()
    elif isinstance(wrench, (tuple, list)) and len(wrench) == 6:
        values = list(wrench)
    else:
        return None
    out = []
    for v in values:
        if type(v) is not float:
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                return None
            v = float(v)
        if not math.isfinite(v):
            allowed = "finite (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m]"
            raise ValidationError("wrench", wrench, allowed, "not finite")
        out.append(v)
    return tuple(out)


def as_wrench_array(wrench: Any) -> FloatArray:
    """Validate an arm-on-chassis wrench (..., 6) [N, N·m]; ``None`` means zero."""
    allowed = "finite array of shape (..., 6) = (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m]"
    if wrench is None:
        return np.zeros(6)
    try:
        arr = np.asarray(wrench, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError("wrench", wrench, allowed, "not numeric") from exc
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise ValidationError("wrench", wrench, allowed, f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError("wrench", wrench, allowed, "not finite")
    return arr


def _check_args(machine: Any, state: Any) -> None:
    if not isinstance(machine, Machine):
        raise ValidationError("machine", machine, "a tipguard.Machine")
    if not isinstance(state, ChassisState):
        raise ValidationError("state", state, "a tipguard.ChassisState")


# -- evaluation --------------------------------------------------------------------------


def _wheel_loads_scalar(c: LoadConstants, state: ChassisState, w: tuple[float, ...]) -> WheelLoads:
    """Plain-float path for one state: the triples through ``math``, the map by hand.

    The totals are A^T Σ_k b_k (12 products); the (4, 11) terms A^T b_k are computed
    only if ``terms`` is accessed.
    """
    triples = load_triples(
        c,
        (state.phi, state.theta, state.psi),
        (state.vx, state.vy, state.psi_dot),
        (state.vx_dot, state.vy_dot, state.psi_ddot),
        w,
        math,
    )
    total = np.array(totals_from_triples(c, triples))
    return WheelLoads(total, terms_source=lambda: _terms_scalar(c, triples))


def totals_from_triples(
    c: LoadConstants, triples: tuple[tuple[float, float, float], ...]
) -> list[float]:
    """Wheel loads (FL, FR, RR, RL) [N] of one state from its float triples.

    Σ_k (b1, b2, b3)_k, then the fixed map of eqs. 57-58 written out (12 products), in
    plain floats: the scalar fast paths of ``wheel_loads`` and of the controllers' load
    model share this one summation order.
    """
    b1 = b2 = b3 = 0.0
    for t1, t2, t3 in triples:
        b1 += t1
        b2 += t2
        b3 += t3
    (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = c.load_map_rows
    return [a10 * b1 + a20 * b2 + a30 * b3, a11 * b1 + a21 * b2 + a31 * b3,
            a12 * b1 + a22 * b2 + a32 * b3, a13 * b1 + a23 * b2 + a33 * b3]


def _terms_scalar(c: LoadConstants, triples: tuple[tuple[Any, Any, Any], ...]) -> FloatArray:
    """ζ (4, 11) of one state from its float triples."""
    return c.load_map_t @ np.array(triples, dtype=float).T


def _terms_from_triples(
    c: LoadConstants, triples: tuple[tuple[Any, Any, Any], ...], shape: tuple[int, ...]
) -> FloatArray:
    """ζ (..., 4, 11): the triples stacked batch-last to (3, 11, n), one product with A^T."""
    stacked = np.zeros((3, N_TERMS, *shape))
    for k, triple in enumerate(triples):
        for j, value in enumerate(triple):
            if not (isinstance(value, float) and value == 0.0):
                stacked[j, k] = value
    terms = (c.load_map_t @ stacked.reshape(3, -1)).reshape(4, N_TERMS, *shape)
    return np.moveaxis(terms, (0, 1), (-2, -1))


def wheel_loads(
    machine: Machine, state: ChassisState, wrench: ArrayLike | None = None
) -> WheelLoads:
    """Normal loads of the four wheels and their 11 terms (eqs. 57-111, any D).

    TOF_i = Σ_k ζ_i,k (eqs. 64-67, 112) with ζ_i,k = (A^T b_k)_i, b_k the triples of
    :func:`load_triples` and A the (3, 4) map of eqs. 57-58; the totals are A^T Σ_k b_k
    (eqs. 59-61).

    Args:
        machine: Chassis parameters.
        state: Orientation, ξ and ξ̇ (floats or arrays that broadcast).
        wrench: Wrench of the arm ON the chassis at B_M, {B_C} axes,
            (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m], shape (..., 6) broadcasting with
            the state; ``None`` = no arm (zero wrench).

    Returns:
        ``WheelLoads`` with ``total`` (..., 4) [N] and ``terms`` (..., 4, 11) [N]; the
        batch shape is the broadcast of ``state.shape`` and ``wrench.shape[:-1]``.
        A single state with a (6,) wrench takes a plain-float fast path.

    Raises:
        ValidationError: bad machine/state type, bad wrench shape, NaN/inf.
    """
    _check_args(machine, state)
    c = machine.load_constants
    if state.is_scalar:
        w = _scalar_wrench(wrench)
        if w is not None:
            return _wheel_loads_scalar(c, state, w)
    wrench_arr = as_wrench_array(wrench)
    try:
        shape = np.broadcast_shapes(state.shape, wrench_arr.shape[:-1])
    except ValueError as exc:
        raise ValidationError(
            "wrench", wrench_arr.shape, f"shape (..., 6) broadcasting with state {state.shape}"
        ) from exc
    triples = load_triples(
        c,
        (state.phi, state.theta, state.psi),
        (state.vx, state.vy, state.psi_dot),
        (state.vx_dot, state.vy_dot, state.psi_ddot),
        np.moveaxis(wrench_arr, -1, 0),
        np,
    )
    b = np.zeros((*shape, 3))
    for triple in triples:
        for j, value in enumerate(triple):
            if not (isinstance(value, float) and value == 0.0):
                b[..., j] += value
    total = b @ c.load_map
    return WheelLoads(total, terms_source=lambda: _terms_from_triples(c, triples, shape))


# -- analytic Jacobians (the loads are linear in ξ̇ and the wrench, bilinear in ξ) --------


@dataclass(frozen=True)
class LoadJacobians:
    """Partial derivatives of the loads TOF (..., 4).

    Attributes:
        d_xi: ∂TOF/∂ξ, (..., 4, 3) [N/(m/s), N/(rad/s)].
        d_xi_dot: ∂TOF/∂ξ̇, (..., 4, 3) [N/(m/s²), N/(rad/s²)] (constant).
        d_wrench: ∂TOF/∂wrench, (..., 4, 6) [-, 1/m] (constant; m_z column is 0).
        d_orientation: ∂TOF/∂(Φ, Θ, Ψ), (..., 4, 3) [N/rad] (term 1 only, eqs. 68-71).
    """

    d_xi: FloatArray
    d_xi_dot: FloatArray
    d_wrench: FloatArray
    d_orientation: FloatArray


@lru_cache(maxsize=128)
def _constant_jacobians(machine: Machine) -> tuple[FloatArray, FloatArray]:
    """(∂TOF/∂ξ̇ (4, 3), ∂TOF/∂wrench (4, 6)) of one machine: A^T ∂b/∂ξ̇, A^T ∂b/∂wrench.

    ∂b/∂ξ̇ from terms 7, 8, 11; ∂b/∂wrench from terms 2-6 (table of ``load_triples``).
    """
    c = machine.load_constants
    db_dxi_dot = np.array(
        [
            [0.0, -c.m_zc, c.i_xz],
            [c.m_zc, 0.0, c.i_yz],
            [0.0, 0.0, 0.0],
        ]
    )
    db_dwrench = np.array(
        [
            [0.0, c.h, -c.y_ca, -1.0, 0.0, 0.0],
            [-c.h, 0.0, c.x_ca, 0.0, -1.0, 0.0],
            [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
        ]
    )
    d_xi_dot = c.load_map_t @ db_dxi_dot
    d_wrench = c.load_map_t @ db_dwrench
    d_xi_dot.setflags(write=False)
    d_wrench.setflags(write=False)
    return d_xi_dot, d_wrench


def wheel_load_jacobians(
    machine: Machine, state: ChassisState, wrench: ArrayLike | None = None
) -> LoadJacobians:
    """Analytic ∂TOF/∂ξ, ∂TOF/∂ξ̇ and ∂TOF/∂wrench (chain rule through eq. 58's map A).

    ∂TOF_i/∂p = Σ_j A_ji ∂b_j/∂p with b = Σ_k b_k (eqs. 59-61). Only terms 9 and 10
    depend on ξ (eqs. 100-107):
    ∂b1/∂(v_x, v_y, ψ̇) = (-m z_C ψ̇, 0, -m z_C v_x - 2 I_yz ψ̇),
    ∂b2/∂(v_x, v_y, ψ̇) = (0, -m z_C ψ̇, -m z_C v_y + 2 I_xz ψ̇), ∂b3/∂ξ = 0.
    ∂TOF/∂ξ̇ and ∂TOF/∂wrench are constant (terms 2-8, 11); m_z does not enter, and at
    ψ̇ = 0 neither do v_x, v_y (docs/PHYSICS.md). The orientation enters through term 1 only:
    ∂b/∂(Φ, Θ, Ψ) = (-k_roll ∂r32, k_roll ∂r31 + k_pw ∂r33, k_weight ∂r33) with ∂r from
    :func:`tipguard.physics.orientation.gravity_row_jacobian`.

    Args:
        machine, state, wrench: as for :func:`wheel_loads` (the wrench only sets the
            batch shape; the loads are linear in it).

    Returns:
        ``LoadJacobians`` broadcast to the batch shape of ``wheel_loads`` (read-only
        broadcast views for the constant parts).
    """
    _check_args(machine, state)
    c = machine.load_constants
    d_xi_dot, d_wrench = _constant_jacobians(machine)
    if wrench is None:
        batch: tuple[int, ...] = ()
    else:
        wrench_arr = as_wrench_array(wrench)
        batch = wrench_arr.shape[:-1]
    try:
        shape = np.broadcast_shapes(state.shape, batch)
    except ValueError as exc:
        raise ValidationError(
            "wrench", batch, f"shape (..., 6) broadcasting with state {state.shape}"
        ) from exc
    a_t = c.load_map_t
    if not shape:
        vx, vy, pd = state.vx, state.vy, state.psi_dot
        db_dxi = np.array(
            [
                [-c.m_zc * pd, 0.0, -c.m_zc * vx - 2.0 * c.i_yz * pd],
                [0.0, -c.m_zc * pd, -c.m_zc * vy + 2.0 * c.i_xz * pd],
                [0.0, 0.0, 0.0],
            ]
        )
        return LoadJacobians(
            a_t @ db_dxi, d_xi_dot, d_wrench, a_t @ _db_dorientation(c, state, np, shape)
        )
    vx = np.broadcast_to(state.vx, shape)
    vy = np.broadcast_to(state.vy, shape)
    psi_dot = np.broadcast_to(state.psi_dot, shape)
    # ∂TOF/∂ξ = A^T[:, :2] ∂(b1, b2)/∂ξ, written out column by column
    d_xi = np.empty((*shape, 4, 3))
    col_vx = -c.m_zc * psi_dot
    col_pd_b1 = -c.m_zc * vx - 2.0 * c.i_yz * psi_dot
    col_pd_b2 = -c.m_zc * vy + 2.0 * c.i_xz * psi_dot
    for i in range(4):
        d_xi[..., i, 0] = a_t[i, 0] * col_vx
        d_xi[..., i, 1] = a_t[i, 1] * col_vx
        d_xi[..., i, 2] = a_t[i, 0] * col_pd_b1 + a_t[i, 1] * col_pd_b2
    return LoadJacobians(
        d_xi,
        np.broadcast_to(d_xi_dot, (*shape, 4, 3)),
        np.broadcast_to(d_wrench, (*shape, 4, 6)),
        a_t @ _db_dorientation(c, state, np, shape),
    )


def _db_dorientation(
    c: LoadConstants, state: ChassisState, ops: Any, shape: tuple[int, ...]
) -> FloatArray:
    """∂(b1, b2, b3)/∂(Φ, Θ, Ψ), (..., 3, 3), from term 1 of ``load_triples``."""
    d31, d32, d33 = gravity_row_jacobian(state.phi, state.theta, state.psi, ops)
    out = np.empty((*shape, 3, 3))
    for p in range(3):
        out[..., 0, p] = -c.k_roll * d32[p]
        out[..., 1, p] = c.k_roll * d31[p] + c.k_pitch_wheels * d33[p]
        out[..., 2, p] = c.k_weight * d33[p]
    return out
