"""The plant's configuration (``PlantConfig``, checked on construction), its scenes and
what it measures for evaluation only (``GroundTruth``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tipguard.errors import TipguardError, ValidationError, check_real, check_vector
from tipguard.models.machine_file import FORMAT_PAYLOAD_BOUND_KG
from tipguard.models.mjcf import SCENES, scene_path

FloatArray = NDArray[np.float64]


#: Largest payload the plant accepts on a machine without a rating [kg] (the scenario
#: format's bound); a machine file's ``rating.payload_kg`` lowers it.
MAX_PAYLOAD = FORMAT_PAYLOAD_BOUND_KG


class PlantDivergence(TipguardError):
    """MuJoCo reported a warning (unstable, bad qacc, buffer full) or the state blew up."""


def scene_file(scene: str) -> Path:
    """Path of a scene: a name of ``SCENES`` or a path to an MJCF file."""
    if scene in SCENES:
        return scene_path(scene)
    path = Path(scene)
    if path.suffix == ".xml" and path.is_file():
        return path
    raise ValidationError(
        "PlantConfig.scene", scene, f"one of {sorted(SCENES)} or an existing .xml file"
    )


def _real(name: str, value: Any, lo: float, hi: float, allowed: str) -> float:
    return check_real(f"PlantConfig.{name}", value, lo, hi, allowed)


def _vector(name: str, value: Any, n: int, lo: float, hi: float, allowed: str) -> tuple:
    return check_vector(f"PlantConfig.{name}", value, n, lo, hi, allowed)


@dataclass(frozen=True)
class PlantConfig:
    """Configuration of :class:`Plant` (maps 1:1 to a TOML table).

    Attributes:
        scene: ``"flat"``, ``"slope"``, ``"kerb"``, ``"low_friction"`` or a path to a scene.
        slope_phi: Ground roll Φ of eq. 8 [rad], |Φ| ≤ 0.6.
        slope_theta: Ground pitch Θ of eq. 8 [rad], |Θ| ≤ 0.6.
        heading: Initial heading Ψ in the ground plane [rad].
        friction: Tyre-ground friction coefficient μ [-]; ``None`` keeps the scene's.
        machine: The machine: a machine file (``.toml``, ``tipguard.models.machine_file``) or a
            robot model; None = the shipped machine. Its model must be the robot the
            scene includes (a scene other than the shipped ones is taken as it is; with
            a shipped scene name the plant includes the machine's model itself). The
            machine file's rated payload and drive and joint limits are the plant's.
        payload_mass: Payload at reset [kg], 0 to the machine's rated payload (a machine
            without a rating: 0 to the format's bound, 20 t).
        payload_com: Payload COM offset in the payload body frame [m].
        control_dt: Control period [s] (one :meth:`Plant.step`).
        timestep: Physics time step [s]; ``None`` keeps the scene's (0.002 s).
            ``control_dt`` must be an integer multiple of it.
        integrator: ``"implicitfast"``, ``"implicit"``, ``"RK4"``, ``"Euler"`` or ``None``.
        seed: Seed of the sensor-noise generator.
        settle_time: Time simulated at reset with a zero command before t = 0 [s]
            (default 1.5 s). The machine is placed at its static spring deflection and
            its own ride height, so it is at rest from the start.
        arm_q0: Initial arm joint positions, in the machine's joint order [rad, m];
            None: the machine file's ``posture.arm_q0`` ((0, 0.35, −1.2, 0) for the
            contract arm).
        arm_speed_limit: Hydraulic speed limits |q̇| [rad/s, m/s]; None: the machine
            file's ``joint_speed``.
        arm_accel_limit: Limits on the change of the commanded arm velocity [rad/s², m/s²];
            None: the machine file's ``joint_accel``.
        twist_limit: |v_x|, |v_y|, |ψ̇| limits [m/s, m/s, rad/s]; None: the machine
            file's ``twist``.
        twist_accel_limit: Limits on the change of the commanded twist [m/s², m/s², rad/s²];
            None: the machine file's ``twist_accel``.
        steer_rate_limit: Steering rate limit of the wheel controller [rad/s].
        position_gain: Gain k_p of the outer position loops [1/s].
        gyro_noise: Gyro noise standard deviation [rad/s] (0 = off).
        accel_noise: Accelerometer (accel_body) noise standard deviation [m/s²].
        attitude_noise: Attitude noise standard deviation (small rotation) [rad].
        joint_noise: Arm joint position noise standard deviation [rad or m].
        strut_noise: Suspension strut force sensor noise standard deviation [N].
        max_speed: Any chassis speed above this is treated as divergence [m/s].
        measurement: ``"period_mean"`` (default): the observation's accelerations and the
            ground truth's loads and mount wrench are means over the last control period
            (robust, mutually consistent, what a control-rate estimator sees);
            ``"instant"``: their values at the sample instant (an RNEA of the arm from the
            observation then reproduces MuJoCo's wrench to machine precision). Both
            variants are always in ``GroundTruth`` (``*_instant`` / ``*_mean``).
    """

    scene: str = "flat"
    machine: str | None = None
    slope_phi: float = 0.0
    slope_theta: float = 0.0
    heading: float = 0.0
    friction: float | None = None
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    control_dt: float = 0.01
    timestep: float | None = None
    integrator: str | None = None
    seed: int = 0
    settle_time: float = 1.5
    arm_q0: tuple[float, ...] | None = None
    arm_speed_limit: tuple[float, ...] | None = None
    arm_accel_limit: tuple[float, ...] | None = None
    twist_limit: tuple[float, ...] | None = None
    twist_accel_limit: tuple[float, ...] | None = None
    steer_rate_limit: float = 1.5
    position_gain: float = 10.0
    gyro_noise: float = 0.0
    accel_noise: float = 0.0
    attitude_noise: float = 0.0
    joint_noise: float = 0.0
    strut_noise: float = 0.0
    max_speed: float = 50.0
    measurement: str = "period_mean"

    def __post_init__(self) -> None:
        if not isinstance(self.scene, str):
            raise ValidationError("PlantConfig.scene", self.scene, "a scene name or path")
        scene_file(self.scene)
        _real("slope_phi", self.slope_phi, -0.6, 0.6, "|Φ| ≤ 0.6 rad")
        _real("slope_theta", self.slope_theta, -0.6, 0.6, "|Θ| ≤ 0.6 rad")
        _real("heading", self.heading, -4 * math.pi, 4 * math.pi, "|Ψ| ≤ 4π rad")
        if self.friction is not None:
            _real("friction", self.friction, 1e-3, 3.0, "μ in [0.001, 3]")
        if self.machine is not None and not isinstance(self.machine, str):
            object.__setattr__(self, "machine", str(self.machine))
        _real("payload_mass", self.payload_mass, 0.0, MAX_PAYLOAD, f"0 to {MAX_PAYLOAD:g} kg")
        object.__setattr__(
            self, "payload_com", _vector("payload_com", self.payload_com, 3, -2, 2, "|.| ≤ 2 m")
        )
        dt = _real("control_dt", self.control_dt, 1e-4, 1.0, "1e-4 to 1 s")
        if self.timestep is not None:
            h = _real("timestep", self.timestep, 1e-5, 0.01, "1e-5 to 0.01 s")
            ratio = dt / h
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ValidationError(
                    "PlantConfig.timestep", self.timestep,
                    f"a divisor of control_dt = {dt} s",
                )
        if self.integrator is not None and self.integrator not in _INTEGRATORS:
            raise ValidationError("PlantConfig.integrator", self.integrator, str(_INTEGRATORS))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValidationError("PlantConfig.seed", self.seed, "an integer")
        _real("settle_time", self.settle_time, 0.0, 30.0, "0 to 30 s")
        if self.arm_q0 is not None:
            n = len(tuple(self.arm_q0))
            object.__setattr__(self, "arm_q0", _vector("arm_q0", self.arm_q0, max(n, 1), -10.0,
                                                       10.0, "one value per arm joint"))
        for name, n, hi in (
            ("arm_speed_limit", None, 10.0), ("arm_accel_limit", None, 100.0),
            ("twist_limit", 3, 10.0), ("twist_accel_limit", 3, 100.0),
        ):
            if getattr(self, name) is None:
                continue
            k = n if n is not None else max(len(tuple(getattr(self, name))), 1)
            vec = _vector(name, getattr(self, name), k, 1e-6, hi, f"{k} values in (0, {hi}]")
            object.__setattr__(self, name, vec)
        _real("steer_rate_limit", self.steer_rate_limit, 1e-3, 20.0, "(0, 20] rad/s")
        _real("position_gain", self.position_gain, 0.0, 0.5 / dt, f"0 to {0.5 / dt} 1/s")
        for name in ("gyro_noise", "accel_noise", "attitude_noise", "joint_noise"):
            _real(name, getattr(self, name), 0.0, 10.0, "0 to 10 (standard deviation)")
        _real("strut_noise", self.strut_noise, 0.0, 1e4, "0 to 1e4 N (standard deviation)")
        _real("max_speed", self.max_speed, 1.0, 1e3, "1 to 1000 m/s")
        if self.measurement not in ("period_mean", "instant"):
            raise ValidationError("PlantConfig.measurement", self.measurement,
                                  "'period_mean' or 'instant'")


_INTEGRATORS: dict[str, int] = {
    "Euler": int(mujoco.mjtIntegrator.mjINT_EULER),
    "RK4": int(mujoco.mjtIntegrator.mjINT_RK4),
    "implicit": int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
    "implicitfast": int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
}


@dataclass(frozen=True)
class GroundTruth:
    """Quantities measured inside the simulator, for evaluation only.

    Attributes:
        time: Time [s] (0 at the end of settling).
        wheel_loads: Normal load of each tyre, order FL, FR, RR, RL [N]:
            ``wheel_loads_mean`` or ``wheel_loads_instant`` per ``PlantConfig.measurement``.
        wheel_loads_instant: At the sample instant: the sum over all contacts of the tyre
            geom of the contact force on the tyre (``mj_contactForce``) projected on the
            ground normal [N].
        wheel_loads_mean: The same averaged over the physics substeps of the last control
            period [N] (a load cell's view; robust against the sub-millimetre wheel hops a
            scrubbing tyre shows, which make single samples read 0 for one step).
        in_contact: Whether each tyre carried a positive load (mean: during the last control
            period, so one-sample dropouts are not lift-offs; instant: now).
        contact_points: Load-weighted mean contact point of each tyre in {B_C} [m]
            (NaN when out of contact).
        chassis_position: Chassis COM in {G} [m].
        chassis_rotation: ^G R_BC [3×3].
        ground_normal: Unit normal of the ground plane in {G}.
        wrench_arm_on_chassis: (f_x, f_y, f_z, m_x, m_y, m_z) the arm exerts ON the chassis
            at the mount B_M, axes of {B_C} [N, N·m] (from MuJoCo's ``cfrc_int`` of ``slew``,
            eqs. 4-5, 56), mean or instant per ``PlantConfig.measurement``.
        wrench_instant: That wrench at the sample instant [N, N·m].
        wrench_mean: That wrench averaged over the substeps of the last period [N, N·m].
        arm_mass: Mass of the arm subtree incl. payload [kg].
        arm_com: COM of the arm subtree in {B_C} [m].
        other_contacts: Number of contacts not between a tyre and the world (chassis belly
            or arm touching the ground) — the analytic model does not cover those.
        tilt: Angle between the chassis z axis and the ground normal [rad].
    """

    time: float
    wheel_loads: FloatArray
    wheel_loads_instant: FloatArray
    wheel_loads_mean: FloatArray
    in_contact: NDArray[np.bool_]
    contact_points: FloatArray
    chassis_position: FloatArray
    chassis_rotation: FloatArray
    ground_normal: FloatArray
    wrench_arm_on_chassis: FloatArray
    wrench_instant: FloatArray
    wrench_mean: FloatArray
    arm_mass: float
    arm_com: FloatArray
    other_contacts: int
    tilt: float

    @property
    def total_load(self) -> float:
        """Σ wheel loads [N]."""
        return float(np.sum(self.wheel_loads))

    @property
    def min_load(self) -> float:
        """Lightest wheel load [N]."""
        return float(np.min(self.wheel_loads))
