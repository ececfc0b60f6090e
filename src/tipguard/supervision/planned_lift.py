"""The arm's approach to a planned lift, along the operator's path.

During a planned lift (``Observation.payload_planned`` above the payload on the tool) the
supervisor plans with the announced payload on the tool; the arm's approach is then
slowed or held as a whole, never reshaped joint by joint (``along_the_path``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tipguard.observation import Command

FloatArray = NDArray[np.float64]


def along_the_path(cmd: Command, nominal: Command, previous: Command, qdd_max: FloatArray,
                   dt: float) -> Command:
    """The arm command along the operator's path: every joint the nominal moves gets the
    same share λ of its nominal rate, the share of the controller's arm command along the
    nominal's direction (its least-squares fit),

        λ = clip(⟨q̇_cmd, q̇_nom⟩ / ⟨q̇_nom, q̇_nom⟩, 0, 1)   (joints with q̇_nom,j ≠ 0),
        q̇_j = clip(λ q̇_nom,j, q̇_prev,j − q̈_max,j Δt, q̇_prev,j + q̈_max,j Δt),

    (q̈_max [rad/s², m/s²], Δt the control period [s]) so the approach to the lift is
    slowed or held as a whole, not reshaped joint by joint: a reach whose tilt is held
    while the boom still lowers ends with the tool in the ground (campaign
    overreach_pickup variants), and one held at its start posture by the most limited
    joint (λ = the smallest share) grips the log there, worse than at the end of the
    nominal approach. Joints the nominal does not move stop, at their q̈_max. A command
    that is the nominal's is left as it is (passthrough).
    """
    nom = np.asarray(nominal.arm_qd, dtype=float)
    qd = np.asarray(cmd.arm_qd, dtype=float)
    if np.array_equal(qd, nom):
        return cmd
    moving = np.abs(nom) > 1e-9
    lam = 0.0
    if np.any(moving):
        n_m = nom[moving]
        lam = float(np.clip(np.dot(qd[moving], n_m) / np.dot(n_m, n_m), 0.0, 1.0))
    prev = previous.arm_qd
    step = np.asarray(qdd_max, dtype=float) * dt
    return Command(cmd.twist, np.clip(lam * nom, prev - step, prev + step))
