"""The external force on the tool that the struts reveal, estimated online.

A force f on the tool (a snag, a pull, a log resting on a pile, the ground) reaches the
chassis through the arm as the wrench W(f) = (f, (p − r_M) × f) at the mount B_M (X1,
``tipguard.physics.tool_force``; p the tool point and r_M the mount in {B_C} [m]). Its
effect on the wheel loads is linear, e = ∂TOF/∂W · W(f) = G f (G (4, 3), from the load
model's constant ∂TOF/∂^{B_M}F, eqs. 59-61). The measured-load correction c of the load feedback
(``tipguard.supervision.load_feedback``, eq. L3) contains it; the least-squares fit::

    f̂ = argmin ‖G f − c‖²,   ê = G f̂                                            (X2)

is the part of c a force at the tool explains. G's columns span the loads a rigid
support shares out (total, pitch, roll); what is left, c − ê, is what no force at the
tool can produce — the chassis warping on its springs over a kerb (one diagonal pair
gains what the other loses) — and is not a force that can vanish. The estimate is
re-made every cycle, so it follows a force that moves with the tool. A controller that
carries it over its horizon (tof_mpc, ``Cycle.external``) is fitted to the filtered
residual d (L2) instead of c, holds f̂ constant in {B_C} axes and adds its wrench at
every node's tool point (``tipguard.control.mpc.linear_model``); its margins are then
shifted by ê less (``tool_force_estimate``; the supervisor carries a force once the
residual filter has run for its τ). For the others the force's share stays
part of c (the constant-disturbance model).

``ê`` is what the wheels lose or gain if the force vanishes at once. The supervisor's
controller keeps TOF_i + c_i ≥ TOF_min,i (eq. L3), and also the loads without the force
above the release floor::

    e⁺_i = min(max(ê_i, 0), max(c_i, 0))
    TOF_min,i^ctrl = max(TOF_min,i − c_i, r_r TOF_min,i + (1 + κ_r) e⁺_i − c_i)      (L6)

(r_r = ``release_floor_ratio``, κ_r = ``release_swing``). e⁺_i is the load the force
carries on wheel i that the struts do measure there (a wheel's share of the fit beyond
its own measured surplus is the fit's, not the wheel's). When the force — a log resting
on a pile, a tool propped on the ground, a snag — vanishes, the wheel keeps
TOF_i + c_i − e⁺_i, and the suspension swings below that by κ_r e⁺_i (measured: a 5 kN
support under the tool released at once dips the far wheel by 0.54-0.62 e⁺ below its
new static load), so the controller keeps TOF_i + c_i − (1 + κ_r) e⁺_i ≥ r_r TOF_min,i
(soft, as every load constraint: where no command can hold it, the shortfall is only
minimised). The part of c no tool force explains (a chassis warped over a kerb) is
credited as it is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.physics.tool_force import tool_force_wrench

FloatArray = NDArray[np.float64]


def force_response(d_wrench: FloatArray, tool_point: FloatArray,
                   mount: FloatArray) -> FloatArray:
    """G of (X1): the wheel-load change per unit force on the tool [N/N] (4, 3), columns
    f_x, f_y, f_z in {B_C}."""
    d_wrench = np.asarray(d_wrench, dtype=float).reshape(4, 6)
    g = np.empty((4, 3))
    for k in range(3):
        f = np.zeros(3)
        f[k] = 1.0
        g[:, k] = d_wrench @ tool_force_wrench(f, tool_point, mount)
    return g


def tool_force_share(correction: FloatArray, response: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """(f̂ (3,) [N], ê (4,) [N]) of (X2): the tool force that explains the correction
    best, and its share of the correction."""
    force = np.linalg.lstsq(response, np.asarray(correction, dtype=float), rcond=None)[0]
    return force, response @ force


def tool_force_estimate(residual: Any, response: FloatArray, carries: bool,
                        deadband: float, max_force: float
                        ) -> tuple[FloatArray, FloatArray, bool]:
    """(f̂ [N] (3,), ê [N] (4,), carried) of (X2) for one update of the load feedback
    (``LoadResidual``) and the response G (4, 3).

    For a controller that carries the force over its horizon (``carries``) the force is
    the one the filtered residual d (L2) shows, without the lead (L4) and oscillation
    (L5) allowances of c (margins, not a force). It is carried only when its share of
    some wheel exceeds ``deadband`` [N] (the noise deadband of L5) and |f̂| ≤
    ``max_force`` [N] (the machine's weight: a larger force on the tool is none the
    machine could stand against, so the residual is a model error, not a force);
    otherwise the fit is to the correction c and nothing is carried."""
    if carries:
        force, share = tool_force_share(residual.filtered, response)
        if (float(np.abs(share).max()) > deadband
                and float(np.linalg.norm(force)) <= max_force):
            return force, share, True
    force, share = tool_force_share(residual.correction, response)
    return force, share, False


def release_shift(correction: FloatArray, share: FloatArray, tof_min: FloatArray,
                  ratio: float, swing: float = 1.0) -> FloatArray:
    """The shift of the controller's TOF_min,i [N] (4,): TOF_min,i^ctrl − TOF_min,i of
    (L6) for the correction c, its tool-force share ê, the floor ratio r_r and the
    swing κ_r."""
    c = np.asarray(correction, dtype=float)
    carried = np.minimum(np.maximum(np.asarray(share, dtype=float), 0.0), np.maximum(c, 0.0))
    tof_min = np.asarray(tof_min, dtype=float)
    return np.maximum(-c, ratio * tof_min + (1.0 + swing) * carried - c - tof_min)
