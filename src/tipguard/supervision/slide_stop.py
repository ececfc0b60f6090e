"""The stop of a machine that slides faster than its drives can roll: the arm draws the
load in before the grip (eqs. S7, S8).

A locked or lagging wheel can only hold the machine back: what moves the machine is its
own drives, and they cannot roll faster than their limit v_drive,j (the drives' twist
limit |v_x|, |v_y|, |ψ̇| [m/s, m/s, rad/s]; the shipped machine's (2, 1, 0.8)). A slide
on ice down a slope steeper than atan μ can (eq. S5: the slope accelerates the machine
whatever its wheels do). So a measured twist beyond the drives in some component,

    |ξ_meas,j| > v_drive,j + tol_j   for some j                                      (S7)

(tol = ``SLIDE_TOLERANCE``, above the measurement noise) tells a slide from a locked
wheel with certainty, and it tells more: no wheel command can match the ground, the grip
arrests at least |ξ_meas,j| − v_drive,j at once (eq. S6), and the impulse is coming
whatever the stop does with the chassis. What the stop can still change is the lever of
the impulse. From the first cycle (S7) holds in a stop that follows a slide, the arm
draws the load in: every joint i along which the arm's centre of mass (payload included)
moves mostly horizontally towards the chassis centre,

    ∂r/∂q_i · s_i < 0,   |∂r/∂q_i| ≥ 2 |∂z/∂q_i|,   |∂r/∂q_i| ≥ ``REACH_RATE_MIN``   (S8)

with r = |(x, y)| and z of the arm COM in {B_C} [m] (finite differences of
``com_in_chassis``) and s_i the joint's direction, runs at its speed limit q̇_max,i in
that direction (on the shipped arm: the telescope in; boom and jib move the COM mostly
up or down — a higher COM lengthens the lever of the impulse, a lower tool meets the
ground — and are held). The command stops at the joint's limit (q + q̇ Δt within
[q_min, q_max]) and is scaled by the tool-clearance factor λ of (C1)
(``tipguard.supervision.tool_clearance``), so the tool never goes below its clearance
and the machine never lifts itself on it. The draw-in lasts until the stop is reset.

Where the measured motion stays within the drives the stop holds the arm as before:
drawing in a telescope with 300 kg on it in the stop of a machine dragged by a locked
wheel takes a wheel to 0 N, and (S7) never holds there. A machine whose drive limit is
not given (``drive_limit`` None) never draws in.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tipguard.control.safety import SLIDE_TOLERANCE, follow_the_slide, still_sliding
from tipguard.errors import check_vector
from tipguard.observation import Command
from tipguard.supervision.tool_clearance import ToolClearanceConfig, clearance_scale

#: a joint draws the load in when the COM's reach changes at least this fast along it
#: [m/rad or m/m] (eq. S8)
REACH_RATE_MIN = 0.05
#: step of the finite differences of the arm COM [rad or m]
_DQ = 1e-4


def outruns_drives(measured_twist: Any, drive_limit: Any) -> bool:
    """(S7): some measured twist component beyond the drive limit by more than
    ``SLIDE_TOLERANCE`` [m/s, m/s, rad/s]."""
    excess = np.abs(np.asarray(measured_twist, dtype=float)) - np.asarray(drive_limit,
                                                                          dtype=float)
    return bool(np.any(excess > np.asarray(SLIDE_TOLERANCE)))


def draw_in_command(arm: Any, q: Any, z_c: float, clearance: ToolClearanceConfig,
                    control_dt: float) -> np.ndarray:
    """The arm command of (S8) at the posture ``q`` [rad/s, m/s] (n,): the joints that
    draw the arm COM in at their speed limit, within the joint limits, scaled by the
    tool-clearance factor λ of (C1); zeros when no joint draws in."""
    q = np.asarray(q, dtype=float)
    com = np.asarray(arm.com_in_chassis(q), dtype=float)
    reach = float(np.hypot(com[0], com[1]))
    qd = np.zeros(q.size)
    for i in range(q.size):
        dq = np.zeros(q.size)
        dq[i] = _DQ
        moved = np.asarray(arm.com_in_chassis(q + dq), dtype=float)
        d_reach = (float(np.hypot(moved[0], moved[1])) - reach) / _DQ
        d_height = (float(moved[2]) - float(com[2])) / _DQ
        if abs(d_reach) >= max(REACH_RATE_MIN, 2.0 * abs(d_height)):
            qd[i] = -np.sign(d_reach) * float(arm.qd_max[i])
    lo = (np.asarray(arm.q_min, dtype=float) - q) / control_dt
    hi = (np.asarray(arm.q_max, dtype=float) - q) / control_dt
    qd = np.minimum(np.maximum(qd, np.minimum(lo, 0.0)), np.maximum(hi, 0.0))
    if not qd.any():
        return qd
    return qd * clearance_scale(arm, q, qd, z_c, clearance)


class SlideStop:
    """The arm in the stop of a machine that slides (module docstring).

    Args:
        arm: the supervisor's arm model (payload set each cycle).
        machine: its ``Machine`` (the chassis COM height z_C above the ground [m]).
        clearance: the tool clearance (C1) the draw-in keeps.
        control_dt: control period Δt [s].
        drive_limit: the drives' |v_x|, |v_y|, |ψ̇| limits [m/s, m/s, rad/s]; None: not
            known, the arm is held.
    """

    def __init__(self, arm: Any, machine: Any, clearance: ToolClearanceConfig,
                 control_dt: float, drive_limit: Any = None) -> None:
        self.arm = arm
        self.z_c = float(machine.z_c)
        self.clearance = clearance
        self.control_dt = float(control_dt)
        self.drive_limit = None if drive_limit is None else check_vector(
            "drive_limit", drive_limit, 3, 1e-6, 100.0, "3 values in (0, 100] m/s, rad/s")
        self.reset()

    def reset(self) -> None:
        """A new stop: the arm held until (S7) holds."""
        #: (S7) has held in this stop: the arm draws the load in
        self.outrun = False

    def start(self, previous: Command, measured_twist: Any) -> tuple[Command, bool]:
        """(the stop's starting command, still sliding): ``follow_the_slide`` (eq. S3) and
        ``still_sliding`` (eq. S4) of the command sent last cycle."""
        return follow_the_slide(previous, measured_twist), still_sliding(previous, measured_twist)

    def command(self, stop: Command, obs: Any) -> Command:
        """The stop command ``stop`` with the arm of (S8) at the observed posture once
        the observed twist has outrun the drives in this stop (S7); ``stop`` itself
        otherwise."""
        if self.drive_limit is None:
            return stop
        if not self.outrun:
            self.outrun = outruns_drives(obs.twist, self.drive_limit)
            if not self.outrun:
                return stop
        qd = draw_in_command(self.arm, obs.arm_q, self.z_c, self.clearance, self.control_dt)
        return Command(stop.twist, qd)


__all__ = ["REACH_RATE_MIN", "SlideStop", "draw_in_command", "outruns_drives"]
