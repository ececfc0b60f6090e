"""Tip-over cost of eq. 114 and its one-sided variant, with analytic gradients.

σ = ½ Σ_i (TOF_i - TOF_i,opt)² (eqs. 113-114), i = FL, FR, RR, RL, TOF_i the normal load
of wheel i (eq. 112). Its gradients follow by the chain rule through the linear map of
eq. 58: ∂σ/∂p = Σ_i ΔTOF_i ∂TOF_i/∂p, with ∂TOF/∂p from
:func:`tipguard.physics.loads.wheel_load_jacobians` (the loads are linear in ξ̇ and in the arm
wrench, and depend on ξ only through ψ̇: bilinear v·ψ̇ and quadratic ψ̇² terms).

σ_below = ½ Σ_i min(0, TOF_i - TOF_i,opt)² penalises only wheels lighter than their
target. A heavily loaded wheel is not a tip-over hazard (tip-over starts when a wheel
unloads, eq. 112); the symmetric σ would push load off the heavy wheels — i.e. ask the
controller to move away from a safe, strongly supported posture — and so trade safety
margin on the light side for nothing. σ_below is zero whenever every wheel is at or above
target, is C¹ (its gradient is continuous at the target), and equals σ when every wheel
is below target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError
from tipguard.physics.loads import wheel_load_jacobians, wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.state import ChassisState

FloatArray = NDArray[np.float64]


def _residual(total: ArrayLike, tof_opt: ArrayLike) -> FloatArray:
    t = np.asarray(total, dtype=float)
    if t.ndim == 0 or t.shape[-1] != 4:
        raise ValidationError("total", total, "loads of shape (..., 4) [N]")
    allowed = "finite scalar or per-wheel array (4,) / (..., 4) [N]"
    try:
        opt = np.asarray(tof_opt, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError("tof_opt", tof_opt, allowed, "not numeric") from exc
    if opt.ndim > 0 and opt.shape[-1] != 4:
        raise ValidationError("tof_opt", tof_opt, allowed, f"shape {opt.shape}")
    if not np.all(np.isfinite(opt)):
        raise ValidationError("tof_opt", tof_opt, allowed, "not finite")
    return t - opt


def sigma(total: ArrayLike, tof_opt: ArrayLike) -> FloatArray:
    """σ = ½ Σ_i (TOF_i - TOF_i,opt)² [N²] (eqs. 113-114).

    Args:
        total: Loads TOF (..., 4) [N] (e.g. ``wheel_loads(...).total``).
        tof_opt: Target loads, scalar or per wheel (4,) [N].

    Returns:
        σ, shape (...) [N²].
    """
    r = _residual(total, tof_opt)
    return 0.5 * np.sum(r * r, axis=-1)


def sigma_below(total: ArrayLike, tof_opt: ArrayLike) -> FloatArray:
    """σ_below = ½ Σ_i min(0, TOF_i - TOF_i,opt)² [N²]: only loads below target count.

    Args:
        total: Loads TOF (..., 4) [N].
        tof_opt: Target (minimum desired) loads, scalar or per wheel (4,) [N].

    Returns:
        σ_below, shape (...) [N²].
    """
    r = np.minimum(_residual(total, tof_opt), 0.0)
    return 0.5 * np.sum(r * r, axis=-1)


@dataclass(frozen=True)
class SigmaGradients:
    """A cost value and its gradients.

    Attributes:
        value: σ (or σ_below), shape (...) [N²].
        d_xi: ∂σ/∂ξ, (..., 3) [N²/(m/s), N²/(m/s), N²/(rad/s)].
        d_xi_dot: ∂σ/∂ξ̇, (..., 3) [N²/(m/s²), ..., N²/(rad/s²)].
        d_wrench: ∂σ/∂wrench, (..., 6) [N, N/m] (m_z entry is 0).
        tof: The loads TOF (..., 4) [N] the cost was evaluated at.
    """

    value: FloatArray
    d_xi: FloatArray
    d_xi_dot: FloatArray
    d_wrench: FloatArray
    tof: FloatArray


def _row_times(r: FloatArray, jac: FloatArray) -> FloatArray:
    """Σ_i r_i J_ip over the wheel axis: (..., 4) × (..., 4, p) -> (..., p)."""
    if r.ndim == 1 and jac.ndim == 2:
        return r @ jac
    return (r[..., None, :] @ jac)[..., 0, :]


def _gradients(
    machine: Machine,
    state: ChassisState,
    wrench: ArrayLike | None,
    tof_opt: ArrayLike,
    one_sided: bool,
) -> SigmaGradients:
    tof = wheel_loads(machine, state, wrench).total
    r = _residual(tof, tof_opt)
    if one_sided:
        r = np.minimum(r, 0.0)
    jac = wheel_load_jacobians(machine, state, wrench)
    return SigmaGradients(
        value=0.5 * np.sum(r * r, axis=-1),
        d_xi=_row_times(r, jac.d_xi),
        d_xi_dot=_row_times(r, jac.d_xi_dot),
        d_wrench=_row_times(r, jac.d_wrench),
        tof=tof,
    )


def sigma_gradients(
    machine: Machine,
    state: ChassisState,
    wrench: ArrayLike | None,
    tof_opt: ArrayLike,
) -> SigmaGradients:
    """σ of eq. 114 and its analytic gradients in ξ, ξ̇ and the arm wrench.

    ∂σ/∂p = Σ_i (TOF_i - TOF_i,opt) ∂TOF_i/∂p (chain rule through eq. 58).

    Args:
        machine: Chassis parameters.
        state: Chassis state (floats or arrays).
        wrench: Arm-on-chassis wrench at B_M (..., 6) [N, N·m], or None (zero).
        tof_opt: Target loads, scalar or per wheel (4,) [N].
    """
    return _gradients(machine, state, wrench, tof_opt, one_sided=False)


def sigma_below_gradients(
    machine: Machine,
    state: ChassisState,
    wrench: ArrayLike | None,
    tof_opt: ArrayLike,
) -> SigmaGradients:
    """σ_below and its analytic gradients: ∂σ_below/∂p = Σ_i min(0, ΔTOF_i) ∂TOF_i/∂p."""
    return _gradients(machine, state, wrench, tof_opt, one_sided=True)
