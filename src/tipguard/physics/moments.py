"""Moment-based tip-over measures about the support-polygon edges: TOM and ITOM.

Baselines beside the wheel loads (TOF), computed from the same inputs
(machine, state, arm wrench):

- **TOM** (tipping-over moment, the Moosavian/Rastegari 2006 style): the moment about
  each support-polygon edge of the gravity forces of chassis + wheels and of the arm
  wrench — the ``G_BC`` term only of the left-hand side of Petrović & Mattila eq. 48.
- **ITOM** (improved TOM, Ding et al. 2019): the same plus the chassis inertial terms,
  i.e. the complete left-hand side of eq. 48: the d'Alembert force -m_bc a at the chassis
  COM, a = (v̇x - vy ψ̇, v̇y + vx ψ̇, 0) (eqs. 54-55), and the Euler terms
  -(I ω̇ + ω × I ω), ω = (0, 0, ψ̇) (eqs. 52-53). Wheel inertia is neglected as in the load
  formula (Assumption 7): the wheels contribute their weights only.

Edges, in order (:data:`EDGE_NAMES`): front FL-FR, right FR-RR, rear RR-RL, left RL-FL,
the contact points at z = -z_c in {B_C}. For edge e from contact p_e to p_{e+1} (the
clockwise numbering of the Force-Angle measure) the *tipping* axis is
u_e = (p_e - p_{e+1}) / ||p_e - p_{e+1}||, the opposite of the Force-Angle's stabilising
â_e, so that a positive moment about u_e rolls the machine out over that edge:

    TOM_e  = u_e · [ Σ_j (r_j - p_e) × m_j g_BC + (r_M - p_e) × f_arm + m_arm ]
    ITOM_e = TOM_e - u_e · [ (r_C - p_e) × m_bc a + I ω̇ + ω × I ω ]

with g_BC = -g (r31, r32, r33) (eq. 8), r_j the chassis COM (origin) and the wheel
centres (R_w above the contacts), r_M = (x_CA, y_CA, z_CA) the mount (eq. 63). Negative =
stable; positive = tipping about that edge. The overall value is the max over edges.
These are computed directly from the forces, not from the wheel loads.

Why they only see two-wheel lift-off. Take moments about edge e of the whole chassis +
wheels. The reactions at the two contacts ON the edge have no moment about it; the
tangential tyre forces at the two other contacts lie in the ground plane, which contains
the edge, so they have none either. What is left is the normal loads N of the two
OFF-edge wheels, at the perpendicular distance d_e of the rectangle (l1 + l2 for front
and rear, 2 w for the sides), pushing along +z: their moment about u_e is
+d_e (N_a + N_b). Newton-Euler about the edge (non-support moments + support moments =
rate of angular momentum, already moved into ITOM as d'Alembert terms) gives

    ITOM_e = -d_e (N_a + N_b),

the identity that ``tests/test_moments.py`` checks against
:func:`tipguard.physics.loads.wheel_loads`
(it holds for any D of eq. 57: it uses only axle and side sums, which D does not change).
So ITOM_e turns positive only when the *sum* of the two off-edge loads is negative, i.e.
when both off-edge wheels have unloaded. One wheel at zero load while its neighbour on
the same side of the edge still carries weight reads "stable", although that wheel has
lost contact and the rigid-chassis load distribution is already invalid — the case
Petrović & Mattila show in their Fig. 11, and the reason they monitor the wheel loads
(TOF, eq. 112) instead. The Force-Angle measure has the same blind spot in its sign: its
||d_i|| ||f*_i|| is |ITOM_i| and σ_i = -sign(ITOM_i) (see :mod:`tipguard.physics.force_angle`).

Units: moments [N·m], SI throughout.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import ValidationError
from tipguard.physics.loads import as_wrench_array
from tipguard.physics.machine import Machine
from tipguard.physics.orientation import gravity_row
from tipguard.physics.state import ChassisState

FloatArray = NDArray[np.float64]

__all__ = [
    "EDGE_NAMES",
    "EDGE_WHEELS",
    "OFF_EDGE_WHEELS",
    "EdgeGeometry",
    "MomentJacobians",
    "TipoverMoments",
    "edge_geometry",
    "itom_jacobians",
    "tipover_moments",
]

#: Support-polygon edges, in order: FL-FR, FR-RR, RR-RL, RL-FL.
EDGE_NAMES: tuple[str, str, str, str] = ("front", "right", "rear", "left")
#: Wheel indices (into WHEEL_NAMES = FL, FR, RR, RL) on each edge.
EDGE_WHEELS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 3), (3, 0))
#: Wheel indices off each edge (whose loads balance the moment about it).
OFF_EDGE_WHEELS: tuple[tuple[int, int], ...] = ((2, 3), (3, 0), (0, 1), (1, 2))


@dataclass(frozen=True, eq=False)
class TipoverMoments:
    """TOM and ITOM about the four support-polygon edges.

    Attributes:
        tom: TOM_e, gravity (chassis + wheels) and arm wrench only [N·m], (..., 4).
        itom: ITOM_e, TOM plus chassis inertial force and Euler terms (eq. 48) [N·m],
            (..., 4).
        tom_overall: max_e TOM_e [N·m], (...); < 0 stable.
        itom_overall: max_e ITOM_e [N·m], (...); < 0 stable.
        tom_edge: argmax_e TOM_e, index into EDGE_NAMES, (...).
        itom_edge: argmax_e ITOM_e, index into EDGE_NAMES, (...).
    """

    tom: FloatArray
    itom: FloatArray
    tom_overall: FloatArray
    itom_overall: FloatArray
    tom_edge: NDArray[np.intp]
    itom_edge: NDArray[np.intp]

    @property
    def stable(self) -> NDArray[np.bool_]:
        """ITOM overall < 0 [-], (...)."""
        return np.asarray(self.itom_overall < 0.0)

    @property
    def inertial(self) -> FloatArray:
        """ITOM_e - TOM_e, the chassis inertial contribution [N·m], (..., 4)."""
        return self.itom - self.tom

    @property
    def critical_edge_name(self) -> Any:
        """Name of the ITOM-critical edge (a str, or an array of str for a batch)."""
        idx = np.asarray(self.itom_edge)
        if idx.ndim == 0:
            return EDGE_NAMES[int(idx)]
        return np.asarray(EDGE_NAMES)[idx]


@dataclass(frozen=True)
class EdgeGeometry:
    """Per-edge constants of a machine: moment = force · lever row (u_e × (r - p_e)).

    For a force F at point r, u_e · ((r - p_e) × F) = F · (u_e × (r - p_e)), so each
    point of application gives one (4, 3) matrix of "lever rows" per edge.

    Attributes:
        axes: Unit tipping axes u_e [-], (4, 3).
        distances: d_e, perpendicular distance of the off-edge contacts [m], (4,).
        lever_weight: Σ_j m_j u_e × (r_j - p_e), chassis + wheels [kg·m], (4, 3);
            TOM gravity part = lever_weight @ g_BC.
        lever_mount: u_e × (r_M - p_e) [m], (4, 3).
        lever_chassis: u_e × (r_C - p_e), r_C = 0 (chassis COM) [m], (4, 3).
    """

    axes: FloatArray
    distances: FloatArray
    lever_weight: FloatArray
    lever_mount: FloatArray
    lever_chassis: FloatArray


@functools.lru_cache(maxsize=64)
def edge_geometry(machine: Machine) -> EdgeGeometry:
    """The per-edge constants of ``machine`` (cached per machine value)."""
    contacts = np.asarray(machine.p_wheels_in_chassis, dtype=float)
    nxt = np.roll(contacts, -1, axis=0)
    tip = contacts - nxt
    length = np.linalg.norm(tip, axis=1)
    axes = tip / length[:, None]
    # perpendicular distance from edge e to an off-edge contact, in the ground plane
    off = contacts[[pair[0] for pair in OFF_EDGE_WHEELS]] - contacts
    off -= np.sum(off * axes, axis=1)[:, None] * axes
    distances = np.linalg.norm(off, axis=1)
    centres = contacts + np.array([0.0, 0.0, machine.r_w])
    masses = np.array([machine.m_bc] + [machine.m_w] * 4)
    points = np.vstack([np.zeros((1, 3)), centres])  # chassis COM, wheel centres
    lever_weight = np.zeros((4, 3))
    for m_j, r_j in zip(masses, points, strict=True):
        lever_weight += m_j * np.cross(axes, r_j - contacts)
    mount = np.array([machine.x_ca, machine.y_ca, machine.z_ca])
    geometry = EdgeGeometry(
        axes=axes,
        distances=distances,
        lever_weight=lever_weight,
        lever_mount=np.cross(axes, mount - contacts),
        lever_chassis=np.cross(axes, -contacts),
    )
    for arr in (geometry.axes, geometry.distances, geometry.lever_weight,
                geometry.lever_mount, geometry.lever_chassis):
        arr.setflags(write=False)
    return geometry


def _check_inputs(machine: Any, state: Any, wrench: Any) -> FloatArray:
    if not isinstance(machine, Machine):
        raise ValidationError("machine", machine, "a tipguard.Machine")
    if not isinstance(state, ChassisState):
        raise ValidationError("state", state, "a tipguard.ChassisState")
    arr = as_wrench_array(wrench)
    try:
        np.broadcast_shapes(state.shape, arr.shape[:-1])
    except ValueError as exc:
        raise ValidationError("wrench", arr.shape,
                              f"shape (..., 6) broadcasting with state {state.shape}") from exc
    return arr


def tipover_moments(
    machine: Machine, state: ChassisState, wrench: ArrayLike | None = None
) -> TipoverMoments:
    """TOM and ITOM about the four support-polygon edges (module docstring).

    Args:
        machine: Chassis parameters.
        state: Orientation, ξ and ξ̇ (fields broadcast).
        wrench: Wrench of the arm ON the chassis at B_M, {B_C} axes,
            (f_x, f_y, f_z, m_x, m_y, m_z) [N, N·m], (..., 6); None = no arm.

    Returns:
        TipoverMoments over the broadcast of ``state.shape`` and ``wrench.shape[:-1]``.

    Raises:
        ValidationError: bad machine/state type, bad wrench shape or non-finite values.
    """
    wrench_arr = _check_inputs(machine, state, wrench)
    if state.is_scalar and wrench_arr.shape == (6,):
        return _tipover_moments_scalar(machine, state, wrench_arr.tolist())
    geo = edge_geometry(machine)
    g = machine.g
    r31, r32, r33 = gravity_row(state.phi, state.theta, state.psi, np)
    shape = np.broadcast_shapes(state.shape, wrench_arr.shape[:-1])
    g_bc = np.empty((*shape, 3))
    g_bc[..., 0] = -g * r31
    g_bc[..., 1] = -g * r32
    g_bc[..., 2] = -g * r33
    f_arm = wrench_arr[..., :3]
    m_arm = wrench_arr[..., 3:]
    tom = g_bc @ geo.lever_weight.T + f_arm @ geo.lever_mount.T + m_arm @ geo.axes.T
    psi_dot = np.asarray(state.psi_dot, dtype=float)
    psi_ddot = np.asarray(state.psi_ddot, dtype=float)
    # d'Alembert force of the chassis, m_bc a with a = (v̇x - vy ψ̇, v̇y + vx ψ̇, 0)
    inertial_force = np.zeros((*shape, 3))
    inertial_force[..., 0] = machine.m_bc * (state.vx_dot - state.vy * psi_dot)
    inertial_force[..., 1] = machine.m_bc * (state.vy_dot + state.vx * psi_dot)
    # Euler terms I ω̇ + ω × I ω with ω = (0, 0, ψ̇): ψ̈ I[:, 2] + ψ̇² (-I_yz, I_xz, 0)
    inertia = machine.inertia
    euler = np.zeros((*shape, 3))
    euler[..., 0] = psi_ddot * inertia[0, 2] - psi_dot**2 * inertia[1, 2]
    euler[..., 1] = psi_ddot * inertia[1, 2] + psi_dot**2 * inertia[0, 2]
    euler[..., 2] = psi_ddot * inertia[2, 2]
    itom = tom - inertial_force @ geo.lever_chassis.T - euler @ geo.axes.T
    tom_edge = np.argmax(tom, axis=-1)
    itom_edge = np.argmax(itom, axis=-1)
    return TipoverMoments(
        tom=tom,
        itom=itom,
        tom_overall=np.take_along_axis(tom, tom_edge[..., None], axis=-1)[..., 0],
        itom_overall=np.take_along_axis(itom, itom_edge[..., None], axis=-1)[..., 0],
        tom_edge=tom_edge,
        itom_edge=itom_edge,
    )


@functools.lru_cache(maxsize=64)
def _edge_rows(machine: Machine) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """The rows of :func:`edge_geometry` as float tuples, per edge:
    (u_e, lever_weight_e, lever_mount_e, lever_chassis_e), each a 3-tuple."""
    geo = edge_geometry(machine)
    return tuple(
        tuple(tuple(float(v) for v in arr[e]) for arr in
              (geo.axes, geo.lever_weight, geo.lever_mount, geo.lever_chassis))
        for e in range(4)
    )


def _tipover_moments_scalar(machine: Machine, state: ChassisState,
                            wrench: list[float]) -> TipoverMoments:
    """One state in plain floats (the cheap single-state path); same formulas."""
    g = machine.g
    r31, r32, r33 = gravity_row(state.phi, state.theta, state.psi, math)
    gx, gy, gz = -g * r31, -g * r32, -g * r33
    fx, fy, fz, mx, my, mz = wrench
    psi_dot, psi_ddot = state.psi_dot, state.psi_ddot
    bx = machine.m_bc * (state.vx_dot - state.vy * psi_dot)
    by = machine.m_bc * (state.vy_dot + state.vx * psi_dot)
    inertia = machine.inertia
    i_xz, i_yz, i_zz = float(inertia[0, 2]), float(inertia[1, 2]), float(inertia[2, 2])
    ex = psi_ddot * i_xz - psi_dot * psi_dot * i_yz
    ey = psi_ddot * i_yz + psi_dot * psi_dot * i_xz
    ez = psi_ddot * i_zz
    tom: list[float] = []
    itom: list[float] = []
    for u, lw, lm, lc in _edge_rows(machine):
        t = (gx * lw[0] + gy * lw[1] + gz * lw[2]
             + fx * lm[0] + fy * lm[1] + fz * lm[2]
             + mx * u[0] + my * u[1] + mz * u[2])
        tom.append(t)
        itom.append(t - (bx * lc[0] + by * lc[1]) - (ex * u[0] + ey * u[1] + ez * u[2]))
    tom_edge = max(range(4), key=tom.__getitem__)
    itom_edge = max(range(4), key=itom.__getitem__)
    return TipoverMoments(
        tom=np.array(tom),
        itom=np.array(itom),
        tom_overall=np.array(tom[tom_edge]),
        itom_overall=np.array(itom[itom_edge]),
        tom_edge=np.array(tom_edge, dtype=np.intp),
        itom_edge=np.array(itom_edge, dtype=np.intp),
    )


@dataclass(frozen=True)
class MomentJacobians:
    """Partial derivatives of ITOM (..., 4) (TOM: only ``d_wrench`` applies).

    Attributes:
        d_xi: ∂ITOM/∂ξ, ξ = (v_x, v_y, ψ̇), (..., 4, 3) [N·s, N·s, N·m·s].
        d_xi_dot: ∂ITOM/∂ξ̇, ξ̇ = (v̇_x, v̇_y, ψ̈), (..., 4, 3) [N·s², N·s², N·m·s²]
            (constant).
        d_wrench: ∂ITOM/∂wrench = ∂TOM/∂wrench, (..., 4, 6) [m, -] (constant).
    """

    d_xi: FloatArray
    d_xi_dot: FloatArray
    d_wrench: FloatArray


def itom_jacobians(
    machine: Machine, state: ChassisState, wrench: ArrayLike | None = None
) -> MomentJacobians:
    """Analytic derivatives of ITOM with respect to ξ, ξ̇ and the arm wrench.

    ITOM_e = g_BC · W_e + f_arm · M_e + m_arm · u_e - m_bc a · C_e - E · u_e, with the
    lever rows W_e, M_e, C_e of :class:`EdgeGeometry`, a = (v̇x - vy ψ̇, v̇y + vx ψ̇, 0)
    and E = (ψ̈ I_xz - ψ̇² I_yz, ψ̈ I_yz + ψ̇² I_xz, ψ̈ I_zz), so

        ∂/∂v_x = -m_bc ψ̇ C_e,y,     ∂/∂v_y = m_bc ψ̇ C_e,x,
        ∂/∂ψ̇  = -m_bc (vx C_e,y - vy C_e,x) - 2 ψ̇ (I_xz u_e,y - I_yz u_e,x),
        ∂/∂v̇_x = -m_bc C_e,x,        ∂/∂v̇_y = -m_bc C_e,y,
        ∂/∂ψ̈  = -(I_xz u_e,x + I_yz u_e,y + I_zz u_e,z),
        ∂/∂(f_arm, m_arm) = (M_e, u_e).

    Args:
        machine, state, wrench: as for :func:`tipover_moments` (the wrench only sets the
            batch shape: ITOM is linear in it).

    Returns:
        MomentJacobians broadcast to the batch shape of :func:`tipover_moments`.
    """
    wrench_arr = _check_inputs(machine, state, wrench)
    geo = edge_geometry(machine)
    shape = np.broadcast_shapes(state.shape, wrench_arr.shape[:-1])
    m_bc = machine.m_bc
    inertia = machine.inertia
    i_xz, i_yz, i_zz = float(inertia[0, 2]), float(inertia[1, 2]), float(inertia[2, 2])
    cx, cy = geo.lever_chassis[:, 0], geo.lever_chassis[:, 1]
    ux, uy, uz = geo.axes[:, 0], geo.axes[:, 1], geo.axes[:, 2]
    vx = np.asarray(state.vx, dtype=float)[..., None]
    vy = np.asarray(state.vy, dtype=float)[..., None]
    psi_dot = np.asarray(state.psi_dot, dtype=float)[..., None]
    d_xi = np.zeros((*shape, 4, 3))
    d_xi[..., 0] = -m_bc * psi_dot * cy
    d_xi[..., 1] = m_bc * psi_dot * cx
    d_xi[..., 2] = -m_bc * (vx * cy - vy * cx) - 2.0 * psi_dot * (i_xz * uy - i_yz * ux)
    d_xi_dot = np.stack([-m_bc * cx, -m_bc * cy, -(i_xz * ux + i_yz * uy + i_zz * uz)],
                        axis=-1)
    d_wrench = np.concatenate([geo.lever_mount, geo.axes], axis=-1)
    return MomentJacobians(
        d_xi=d_xi,
        d_xi_dot=np.broadcast_to(d_xi_dot, (*shape, 4, 3)),
        d_wrench=np.broadcast_to(d_wrench, (*shape, 4, 6)),
    )
