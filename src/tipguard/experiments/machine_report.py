"""What a person bringing up a machine wants to see: ``tipguard machine``.

:func:`machine_report` reads a machine (machine file or robot model) the way a run does
(``machine_file.describe``, ``contract_model.contract_model_path``,
``models.mjcf.machine_from_model``, ``models.arm.load_arm``) and reports:

- the total mass and the chassis parameters of the paper's Table 1 (with both tracks);
- the arm joints with their ranges and speed / acceleration limits;
- the static wheel loads at the default posture (the machine file's ``posture.arm_q0``),
  no payload, level ground — the analytic formula (eqs. 64-112) with the arm's wrench;
- the margins the default preset derives for the machine (``ControllerConfig.
  for_machine``) and whether the machine holds them at rest;
- the tilt-table first lift-off angle by heading: the ground rolled by α about the
  table's x axis with the machine at heading ψ on it, chassis attitude R_x(α) R_z(ψ)
  (eq. 8 with Φ = α, Θ = 0), α* the smallest α at which the lightest analytic load
  reaches zero (the arm held at the default posture, its wrench evaluated at each α).
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tipguard.control.base import ControllerContext, static_wheel_load
from tipguard.control.presets import load_preset
from tipguard.control.rest_margins import rest_margins
from tipguard.models.arm import load_arm
from tipguard.models.contract_model import contract_model_path
from tipguard.models.machine_file import describe
from tipguard.models.mjcf import machine_from_model
from tipguard.physics.arm import ArmModel
from tipguard.physics.loads import WHEEL_NAMES, wheel_loads
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState

#: headings of the tilt table [deg]
TILT_HEADINGS_DEG: tuple[float, ...] = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
#: the largest table angle searched [deg]
TILT_MAX_DEG = 60.0


@dataclass(frozen=True)
class ArmJoint:
    """One arm joint: name, range [rad or m], speed [rad/s or m/s], accel [/s²]."""

    name: str
    q_min: float
    q_max: float
    speed: float
    accel: float


@dataclass(frozen=True)
class MachineReport:
    """The figures of ``tipguard machine`` (JSON keys = field names).

    Attributes:
        model: The robot model file.
        machine_file: The machine file, or None (a contract model).
        mass_kg: Chassis + wheels + arm, no payload [kg].
        chassis: Table 1 parameters (m_bc, l1, l2, w (rear), w_front, m_w, r_w, z_c,
            x_ca, y_ca, z_ca [kg, m], d_split [-], g [m/s²]).
        arm_joints: Joint names, root first.
        joints: Each joint's range and limits.
        rated_payload_kg: The rating, None if not declared.
        default_posture: The arm posture of the static loads [rad or m].
        static_loads_n: Wheel loads at the default posture FL FR RR RL [N].
        static_wheel_load_n: W̄ = g × mass / 4 [N].
        preset: The preset whose margins are shown.
        tof_min_n: Its TOF_min,i for this machine FL FR RR RL [N].
        tof_opt_n: Its TOF_opt,i [N].
        margin_held_at_rest: every static load ≥ its TOF_min.
        tilt_lift_off_deg: heading [deg] → first lift-off angle [deg] (None: none up to
            ``TILT_MAX_DEG``).
        tilt_lift_off_wheel: heading [deg] → the wheel that lifts first.
    """

    model: str
    machine_file: str | None
    mass_kg: float
    chassis: dict[str, float]
    arm_joints: list[str]
    joints: list[ArmJoint]
    rated_payload_kg: float | None
    default_posture: list[float]
    static_loads_n: list[float]
    static_wheel_load_n: float
    preset: str
    tof_min_n: list[float]
    tof_opt_n: list[float]
    margin_held_at_rest: bool
    tilt_lift_off_deg: dict[str, float | None]
    tilt_lift_off_wheel: dict[str, str | None]

    def to_json(self) -> str:
        """The report as JSON text."""
        return json.dumps(asdict(self), indent=2)


def _min_load(machine: Any, arm: ArmModel, q: np.ndarray, alpha: float,
              psi: float) -> tuple[float, int]:
    rot = rotation_ground_from_chassis(alpha, 0.0, psi)
    zero, nq0 = np.zeros(3), np.zeros(arm.nq)
    wrench = arm.wrench_on_chassis(q, nq0, nq0, rot, zero, zero, zero, zero)
    tof = wheel_loads(machine, ChassisState(alpha, 0.0, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                      wrench).total
    k = int(np.argmin(tof))
    return float(tof[k]), k


def tilt_lift_off(machine: Any, arm: ArmModel, q: Any, psi: float
                  ) -> tuple[float | None, str | None]:
    """First lift-off angle α* [rad] of the tilt table at heading ψ and its wheel: a
    0.5° scan of the lightest analytic load, then bisection to 1e-4 rad."""
    q = np.asarray(q, dtype=float)
    step = math.radians(0.5)
    lo, hi = 0.0, None
    alpha = 0.0
    while alpha < math.radians(TILT_MAX_DEG):
        alpha = min(alpha + step, math.radians(TILT_MAX_DEG))
        if _min_load(machine, arm, q, alpha, psi)[0] <= 0.0:
            hi = alpha
            break
        lo = alpha
    if hi is None:
        return None, None
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        if _min_load(machine, arm, q, mid, psi)[0] <= 0.0:
            hi = mid
        else:
            lo = mid
    return hi, WHEEL_NAMES[_min_load(machine, arm, q, hi, psi)[1]]


def machine_report(path: str | Path | None = None, preset: str = "tof_mpc") -> MachineReport:
    """The report of a machine file or robot model (None = the shipped machine).

    Raises:
        ConfigError / ValidationError: a machine that cannot be read.
    """
    desc = describe(path)
    with tempfile.TemporaryDirectory(prefix="tipguard-machine-") as tmp:
        robot = contract_model_path(desc, tmp)
        machine = machine_from_model(robot)
        arm = load_arm(robot, description=desc)
    context = ControllerContext(machine, arm)
    _, config = load_preset(preset)
    resolved = config.for_machine(static_wheel_load(context))
    q0 = np.clip(np.asarray(desc.arm_q0, dtype=float), arm.q_min, arm.q_max)
    rest = rest_margins(context, resolved.tof_min, q0)
    chassis = {k: float(getattr(machine, k)) for k in (
        "m_bc", "l1", "l2", "w", "w_front", "m_w", "r_w", "z_c", "x_ca", "y_ca", "z_ca",
        "d_split", "g")}
    tilt: dict[str, float | None] = {}
    tilt_wheel: dict[str, str | None] = {}
    for heading in TILT_HEADINGS_DEG:
        angle, wheel = tilt_lift_off(machine, arm, q0, math.radians(heading))
        tilt[f"{heading:g}"] = None if angle is None else math.degrees(angle)
        tilt_wheel[f"{heading:g}"] = wheel
    joints = [ArmJoint(n, float(arm.q_min[i]), float(arm.q_max[i]), float(arm.qd_max[i]),
                       float(arm.qdd_max[i])) for i, n in enumerate(arm.joint_names)]
    return MachineReport(
        model=str(desc.model), machine_file=None if desc.source is None else str(desc.source),
        mass_kg=float(machine.total_mass + arm.total_mass - arm.payload_mass),
        chassis=chassis, arm_joints=list(arm.joint_names), joints=joints,
        rated_payload_kg=desc.rated_payload_kg, default_posture=q0.tolist(),
        static_loads_n=rest.loads.tolist(), static_wheel_load_n=rest.static_wheel_load,
        preset=preset, tof_min_n=list(resolved.tof_min), tof_opt_n=list(resolved.tof_opt),
        margin_held_at_rest=not rest.short, tilt_lift_off_deg=tilt,
        tilt_lift_off_wheel=tilt_wheel,
    )


def format_report(r: MachineReport) -> str:
    """The report as text for a terminal."""
    c = r.chassis
    lines = [
        f"machine      {r.model}" + (f"  (machine file {r.machine_file})" if r.machine_file
                                      else "  (naming contract, no machine file)"),
        f"mass         {r.mass_kg:.1f} kg (chassis {c['m_bc']:.1f}, 4 corners of "
        f"{c['m_w']:.1f}, arm {r.mass_kg - c['m_bc'] - 4 * c['m_w']:.1f})",
        f"chassis      l1 {c['l1']:.3f} m  l2 {c['l2']:.3f} m  w_front {c['w_front']:.3f} m  "
        f"w_rear {c['w']:.3f} m  R_w {c['r_w']:.3f} m  z_C {c['z_c']:.3f} m  D {c['d_split']:.3f}",
        f"arm mount    ({c['x_ca']:.3f}, {c['y_ca']:.3f}, {c['z_ca']:.3f}) m",
        "rated payload " + ("not declared" if r.rated_payload_kg is None
                            else f"{r.rated_payload_kg:g} kg"),
        "arm joints   name           range                 speed     accel",
    ]
    for j in r.joints:
        lines.append(f"             {j.name:<14} [{j.q_min:+.3f}, {j.q_max:+.3f}]  "
                     f"{j.speed:8.3f}  {j.accel:8.3f}")
    loads = "  ".join(f"{n} {v:.0f}" for n, v in zip(WHEEL_NAMES, r.static_loads_n,
                                                      strict=True))
    lines += [
        f"static loads {loads} N  (default posture, no payload; W̄ {r.static_wheel_load_n:.0f} N)",
        f"margins      {r.preset}: TOF_min {r.tof_min_n[0]:.0f} N, TOF_opt {r.tof_opt_n[0]:.0f} N"
        + ("" if r.margin_held_at_rest else "  — NOT held at rest: lower margin_share"),
        "tilt table   heading [deg] -> first lift-off [deg] (wheel)",
    ]
    for h, a in r.tilt_lift_off_deg.items():
        wheel = r.tilt_lift_off_wheel[h]
        lines.append(f"             {h:>5} -> " + (f"{a:5.1f} ({wheel})" if a is not None
                                                    else f"none up to {TILT_MAX_DEG:g}"))
    return "\n".join(lines)
