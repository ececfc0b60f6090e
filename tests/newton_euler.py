"""Independent Newton-Euler solve of the chassis + wheels for the four normal loads.

Written from the rigid-body equations only (not from eqs. 59-111 nor from
``tipguard.physics.loads``): the chassis (mass m_bc, inertia I about its COM) and four point
wheels (mass m_w at (l2, ±w_f) and (-l1, ±w_r), height -z_c + r_w, no inertia,
Assumption 7) form one body; the front and rear tracks may differ. Known
loads: gravity -g (r31, r32, r33) in {B_C} on every mass, the arm wrench at the mount,
the chassis inertial force m a with a = (v̇_x - v_y ψ̇, v̇_y + v_x ψ̇, 0) and its Euler
term I ω̇ + ω × I ω, ω = (0, 0, ψ̇). Unknowns: four normal forces and the tangential tyre
forces; taking the z-force balance and the x/y moment balances about the ground point O
under the COM removes the tangential forces (they act in the plane through O). The
fourth equation is eq. 57: the front axle carries the share D of the roll moment of the
lateral load differences, w_f (FL - FR) = D [w_f (FL - FR) + w_r (RL - RR)].
"""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def newton_euler_loads(
    machine,
    orientation,
    xi,
    xi_dot,
    wrench,
    split: str = "d",
) -> tuple[np.ndarray, float]:
    """Normal loads (FL, FR, RR, RL) [N] and a magnitude scale [N] for tolerances.

    ``split="d"`` closes the system with eq. 57 and ``machine.d_split``;
    ``split="springs"`` instead models the chassis as rigid on four equal vertical
    springs: the loads k δ_i follow a plane δ = a + b x + c y over the contact points,
    i.e. they are orthogonal to the one vector v with v·1 = v·x = v·y = 0.

    Args:
        machine: Any object with the Machine fields (only its parameters are read).
        orientation: (phi, theta, psi) [rad]; ^G R_BC = R_y(theta) R_x(phi) R_z(psi).
        xi: (v_x, v_y, psi_dot); xi_dot: (v_x_dot, v_y_dot, psi_ddot).
        wrench: (f_x, f_y, f_z, m_x, m_y, m_z) of the arm on the chassis at the mount.
    """
    phi, theta, psi = orientation
    vx, vy, psi_dot = xi
    vx_dot, vy_dot, psi_ddot = xi_dot
    f_arm = np.asarray(wrench[:3], dtype=float)
    m_arm = np.asarray(wrench[3:6], dtype=float)
    g = machine.g
    inertia = np.asarray(machine.inertia, dtype=float)

    rotation = rot_y(theta) @ rot_x(phi) @ rot_z(psi)
    g_body = rotation.T @ np.array([0.0, 0.0, -g])

    origin = np.array([0.0, 0.0, -machine.z_c])  # O, ground point under the COM
    w_f = getattr(machine, "w_front", None) or machine.w
    w_r = machine.w
    wheel_xy = [
        (machine.l2, w_f),
        (machine.l2, -w_f),
        (-machine.l1, -w_r),
        (-machine.l1, w_r),
    ]
    contacts = [np.array([x, y, -machine.z_c]) for x, y in wheel_xy]
    wheel_centres = [np.array([x, y, -machine.z_c + machine.r_w]) for x, y in wheel_xy]
    mount = np.array([machine.x_ca, machine.y_ca, machine.z_ca])

    # Known external forces and their moments about O.
    force_known = machine.m_bc * g_body + 4 * machine.m_w * g_body + f_arm
    moment_known = np.cross(-origin, machine.m_bc * g_body)
    for c in wheel_centres:
        moment_known = moment_known + np.cross(c - origin, machine.m_w * g_body)
    moment_known = moment_known + np.cross(mount - origin, f_arm) + m_arm

    # Rate of change of momentum (wheel inertial forces neglected).
    accel = np.array([vx_dot - vy * psi_dot, vy_dot + vx * psi_dot, 0.0])
    omega = np.array([0.0, 0.0, psi_dot])
    omega_dot = np.array([0.0, 0.0, psi_ddot])
    force_inertial = machine.m_bc * accel
    moment_inertial = (
        inertia @ omega_dot
        + np.cross(omega, inertia @ omega)
        + np.cross(-origin, machine.m_bc * accel)
    )

    # Unknown normal forces N_i e_z at the contacts: z-force and x/y moments about O.
    a = np.zeros((4, 4))
    rhs = np.zeros(4)
    for i, c in enumerate(contacts):
        ez_moment = np.cross(c - origin, np.array([0.0, 0.0, 1.0]))
        a[0, i] = 1.0
        a[1, i] = ez_moment[0]
        a[2, i] = ez_moment[1]
    rhs[0] = force_inertial[2] - force_known[2]
    rhs[1] = moment_inertial[0] - moment_known[0]
    rhs[2] = moment_inertial[1] - moment_known[1]
    if split == "d":
        # Eq. 57 as a moment share: (1 - D) w_f (FL - FR) - D w_r (RL - RR) = 0
        # (equal tracks: FR - FL = D (FR + RR - FL - RL)).
        d = machine.d_split
        a[3] = [(1.0 - d) * w_f, -(1.0 - d) * w_f, d * w_r, -d * w_r]
    elif split == "springs":
        basis = np.array([[1.0, c[0], c[1]] for c in contacts])  # (4, 3): 1, x, y
        a[3] = np.linalg.svd(basis.T)[2][-1]  # null vector of basis^T
    else:
        raise ValueError(split)
    rhs[3] = 0.0
    loads = np.linalg.solve(a, rhs)
    span = min(w_f, w_r, machine.l1 + machine.l2)
    pieces = [force_known, force_inertial, moment_known / span, moment_inertial / span, loads]
    scale = float(max(np.max(np.abs(p)) for p in pieces))
    return loads, scale


# -- random inputs for the property tests ------------------------------------------------


def random_inertia(rng: np.random.Generator) -> np.ndarray:
    """A full symmetric positive-definite inertia tensor [kg·m²] (non-zero products)."""
    lower = np.tril(rng.uniform(-30.0, 30.0, (3, 3)), -1)
    lower += np.diag(rng.uniform(8.0, 45.0, 3))
    return lower @ lower.T


def random_machine_params(rng: np.random.Generator) -> dict:
    """Keyword arguments of a random valid Machine (l1 ≠ l2, w_f ≠ w_r, full inertia,
    any D)."""
    return dict(
        m_bc=rng.uniform(300.0, 20000.0),
        l1=rng.uniform(0.3, 3.0),
        l2=rng.uniform(0.3, 3.0),
        w=rng.uniform(0.3, 2.0),
        m_w=rng.uniform(5.0, 600.0),
        r_w=rng.uniform(0.1, 1.0),
        z_c=rng.uniform(0.1, 2.0),
        x_ca=rng.uniform(-2.0, 2.0),
        y_ca=rng.uniform(-1.5, 1.5),
        z_ca=rng.uniform(-0.5, 2.0),
        inertia=random_inertia(rng),
        d_split=rng.uniform(0.0, 1.0),
        g=rng.uniform(9.7, 9.9),
        w_front=rng.uniform(0.3, 2.0),
    )


def random_inputs(rng: np.random.Generator, n: int | None = None) -> tuple[np.ndarray, ...]:
    """(orientation, xi, xi_dot, wrench) with a batch axis of n (or single if None)."""
    size = () if n is None else (n,)
    orientation = np.stack(
        [
            rng.uniform(-0.6, 0.6, size),
            rng.uniform(-0.6, 0.6, size),
            rng.uniform(-np.pi, np.pi, size),
        ],
        axis=-1,
    )
    xi = np.stack(
        [rng.uniform(-3.0, 3.0, size), rng.uniform(-2.0, 2.0, size), rng.uniform(-1.5, 1.5, size)],
        axis=-1,
    )
    xi_dot = rng.uniform(-3.0, 3.0, (*size, 3))
    wrench = np.concatenate(
        [rng.uniform(-3e4, 3e4, (*size, 3)), rng.uniform(-5e4, 5e4, (*size, 3))], axis=-1
    )
    return orientation, xi, xi_dot, wrench


def _hypothesis_strategies():
    from hypothesis import strategies as st

    def fl(lo: float, hi: float):
        return st.floats(lo, hi, allow_nan=False, allow_infinity=False)

    @st.composite
    def inertias(draw) -> np.ndarray:
        diag = [draw(fl(8.0, 45.0)) for _ in range(3)]
        off = [draw(fl(-30.0, 30.0)) for _ in range(3)]
        lower = np.array(
            [[diag[0], 0.0, 0.0], [off[0], diag[1], 0.0], [off[1], off[2], diag[2]]]
        )
        return lower @ lower.T

    @st.composite
    def machine_params(draw) -> dict:
        return dict(
            m_bc=draw(fl(300.0, 20000.0)),
            l1=draw(fl(0.3, 3.0)),
            l2=draw(fl(0.3, 3.0)),
            w=draw(fl(0.3, 2.0)),
            m_w=draw(fl(5.0, 600.0)),
            r_w=draw(fl(0.1, 1.0)),
            z_c=draw(fl(0.1, 2.0)),
            x_ca=draw(fl(-2.0, 2.0)),
            y_ca=draw(fl(-1.5, 1.5)),
            z_ca=draw(fl(-0.5, 2.0)),
            inertia=draw(inertias()),
            d_split=draw(fl(0.0, 1.0)),
            g=draw(fl(9.7, 9.9)),
            w_front=draw(fl(0.3, 2.0)),
        )

    @st.composite
    def load_inputs(draw) -> tuple[np.ndarray, ...]:
        orientation = np.array([draw(fl(-0.6, 0.6)), draw(fl(-0.6, 0.6)), draw(fl(-np.pi, np.pi))])
        xi = np.array([draw(fl(-3.0, 3.0)), draw(fl(-2.0, 2.0)), draw(fl(-1.5, 1.5))])
        xi_dot = np.array([draw(fl(-3.0, 3.0)) for _ in range(3)])
        wrench = np.array(
            [draw(fl(-3e4, 3e4)) for _ in range(3)] + [draw(fl(-5e4, 5e4)) for _ in range(3)]
        )
        return orientation, xi, xi_dot, wrench

    return machine_params(), load_inputs()


MACHINE_PARAMS, LOAD_INPUTS = _hypothesis_strategies()
