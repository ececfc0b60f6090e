"""The wrench a force on the tool exerts on the chassis at the arm mount.

A force f on the tool point p (a snag, a pull, a log resting on a pile, the ground)
reaches the chassis through the arm; quasi-statically, at the mount B_M and in the axes
of {B_C}::

    W(f, p) = (f, (p − r_M) × f)                                               (X1)

with p and the mount r_M in {B_C} [m], f [N], W [N, N·m]. It adds to the arm's own
wrench ^{B_M}F in the load formula (``tipguard.physics.loads``, eqs. 59-61). With the
tool point moving with the joints, p = p(q),

    ∂W/∂q_j = (0, ∂p/∂q_j × f) = (0, −[f]× ∂p/∂q_j)                           (X3)

for a force held constant in {B_C} axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def tool_force_wrench(force: ArrayLike, tool_point: ArrayLike, mount: ArrayLike) -> FloatArray:
    """W(f, p) of (X1): (f_x, f_y, f_z, m_x, m_y, m_z) at the mount [N, N·m] (6,)."""
    f = np.asarray(force, dtype=float).reshape(3)
    lx, ly, lz = (np.asarray(tool_point, dtype=float).reshape(3)
                  - np.asarray(mount, dtype=float)).tolist()
    fx, fy, fz = f.tolist()
    # (p − r_M) × f in floats: the products and differences of ``np.cross``, in its order
    return np.array([fx, fy, fz, ly * fz - lz * fy, lz * fx - lx * fz, lx * fy - ly * fx])


def tool_force_wrench_jacobian(force: ArrayLike, tool_jacobian: ArrayLike) -> FloatArray:
    """∂W/∂q of (X3) [N/rad, N·m/rad] (6, nq) for ``tool_jacobian`` = ∂p/∂q (3, nq) [m/rad]."""
    f = np.asarray(force, dtype=float).reshape(3)
    jac = np.asarray(tool_jacobian, dtype=float).reshape(3, -1)
    out = np.zeros((6, jac.shape[1]))
    fx, fy, fz = f.tolist()
    # ∂p/∂q_j × f per column: the products and differences of ``np.cross``, in its order
    out[3] = jac[1] * fz - jac[2] * fy
    out[4] = jac[2] * fx - jac[0] * fz
    out[5] = jac[0] * fy - jac[1] * fx
    return out
