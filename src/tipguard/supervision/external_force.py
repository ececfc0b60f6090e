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

**A support is ambiguous with the payload's mass** (L7). A support under the tool and a
payload lighter than declared make the same residual; so do a payload heavier than
declared and a smaller support. What the struts measure is their sum, the *net* force
on the tool, and when the support vanishes the wheels lose the whole support, not the
net. The three-component fit (X2) also takes the model's other errors into f̂ (an IMU
bias, a chassis COM or mass off the model shift load between wheels exactly as a force
at the tool does; G's columns span total load, pitch and roll), so on the wheel the
support loads, ê_i falls short of the support's share by what those errors put on that
wheel: measured on a side reach with a 7 kN support under a 630 kg log and the
campaign's perturbations, ê_i = 1.9-4.1 kN on the far wheel against 3.6-5.6 kN that
the support carried there.
With ``release_support`` the release floor also takes the share of a vertical support
s ĝ (ĝ the upward vertical in {B_C}, from the attitude; g = G ĝ, (4,) [N/N]),
fitted alone, and enlarged by the payload's mass uncertainty::

    s = max(gᵀd / gᵀg, 0),   e^s_i = max(g_i, 0) (s + e_s m_p g₀)
    when s > e_s m_p g₀ and max_i e^s_i > δ_n, else e^s = 0                       (L7)

(d the filtered residual of L2 [N], m_p the declared payload [kg], g₀ the machine's
gravity [m/s²], e_s = ``release_mass_error``, δ_n the deadband of L5), and e⁺_i of (L6) becomes
max(e⁺_i, e^s_i). It is not capped at the wheel's own surplus c_i: the payload's extra
weight lowers that surplus by as much as it hides of the support. A vertical fit spends
no freedom on moments the model's errors make, and the mass term bounds the one error it
cannot tell from a support. A vertical fit no larger than e_s m_p g₀ is what the
payload's mass error (or the model's other errors, an IMU bias above all) can make by
itself, with no support at all, and adds nothing; so does a force that is not a support
(a pull, s = 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.physics.tool_force import tool_force_wrench

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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
        # both fits of the one G in one least-squares call (each column's solution is
        # the one its own call gives)
        forces = np.linalg.lstsq(response, np.stack([np.asarray(residual.filtered, dtype=float),
                                                     np.asarray(residual.correction,
                                                                dtype=float)], axis=1),
                                 rcond=None)[0].T.copy()
        share = response @ forces[0]
        if (float(np.abs(share).max()) > deadband
                and float(np.linalg.norm(forces[0])) <= max_force):
            return forces[0], share, True
        return forces[1], response @ forces[1], False
    force, share = tool_force_share(residual.correction, response)
    return force, share, False


def support_share(residual: FloatArray, response: FloatArray, up: FloatArray,
                  payload_mass: float, mass_error: float, deadband: float,
                  gravity: float) -> FloatArray:
    """e^s (4,) [N] of (L7): the share of a vertical support fitted to the residual d
    (4,) [N] alone, enlarged by ``mass_error`` × the declared payload's weight
    (``payload_mass`` [kg], ``gravity`` g₀ the machine's [m/s²]); ``up`` the upward
    vertical in {B_C} (3,), ``response`` G (4, 3) [N/N]; zero for a fit no larger than
    that weight, or whose share is within ``deadband`` [N]."""
    g = np.asarray(response, dtype=float) @ np.asarray(up, dtype=float)
    gg = float(g @ g)
    if gg <= 0.0:
        return np.zeros(4)
    s = max(float(g @ np.asarray(residual, dtype=float)) / gg, 0.0)
    hidden = mass_error * payload_mass * gravity
    share = np.maximum(g, 0.0) * (s + hidden)
    if s <= hidden or float(share.max()) <= deadband:
        return np.zeros(4)
    return share


def release_floor(correction: FloatArray, share: FloatArray, tof_min: FloatArray,
                  ratio: float, swing: float = 1.0, support: FloatArray | None = None
                  ) -> tuple[FloatArray, BoolArray]:
    """(shift, binds) of (L6): the shift of the controller's TOF_min,i [N] (4,),
    TOF_min,i^ctrl − TOF_min,i, for the correction c, its tool-force share ê, the floor
    ratio r_r, the swing κ_r and the support share e^s of (L7) (None: none); and the
    wheels where the release floor, not TOF_min,i − c_i, sets it (4,) bool."""
    c = np.asarray(correction, dtype=float)
    carried = np.minimum(np.maximum(np.asarray(share, dtype=float), 0.0), np.maximum(c, 0.0))
    if support is not None:
        carried = np.maximum(carried, np.asarray(support, dtype=float))
    tof_min = np.asarray(tof_min, dtype=float)
    floor = ratio * tof_min + (1.0 + swing) * carried - c - tof_min
    return np.maximum(-c, floor), (floor > -c) & (carried > 0.0)


def release_shift(correction: FloatArray, share: FloatArray, tof_min: FloatArray,
                  ratio: float, swing: float = 1.0) -> FloatArray:
    """The shift of the controller's TOF_min,i [N] (4,): TOF_min,i^ctrl − TOF_min,i of
    (L6) for the correction c, its tool-force share ê, the floor ratio r_r and the
    swing κ_r (``release_floor`` without a support share)."""
    return release_floor(correction, share, tof_min, ratio, swing)[0]
