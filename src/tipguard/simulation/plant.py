"""The MuJoCo plant: the reference machine on flat, sloped, kerb or slippery ground.

``Plant(config)`` loads a scene of ``tipguard/models`` (the scene ``<include>``s the robot
file ``tipguard_machine.xml``), tilts the ground to the slope (Φ, Θ) of eq. 8, settles the
machine and then advances one control period per :meth:`Plant.step`. The command is the
chassis twist ξ = (v_x, v_y, ψ̇) [m/s, m/s, rad/s] in {B_C} plus the arm joint velocities
(slew, lift, tilt, extend) [rad/s, m/s]; the plant

1. clips and rate-limits both (hydraulic speed and acceleration limits of ``PlantConfig``),
2. turns ξ into steering angles and wheel speeds with :mod:`tipguard.simulation.wheel_control`
   (eqs. 16-34),
3. drives every velocity servo with u = q̇_ref + k_p (q_ref − q), q_ref the integral of
   the limited command (an outer position loop: hydraulic valves hold a load, a pure
   velocity servo would creep under gravity),
4. steps the physics, raising :class:`PlantDivergence` on any MuJoCo warning (instability,
   bad qacc, contact or constraint buffer full) or non-finite state — never silently.

What a real machine measures comes back as ``tipguard.observation.Observation``; the
ground truth for evaluation (per-wheel normal loads from the contact forces, the arm's
wrench on the chassis measured inside MuJoCo) is kept apart in :class:`GroundTruth`.

Frames: {G} world (z up, gravity −g z); {B_C} the chassis body frame, origin at the
chassis COM (the chassis body's inertial sits at its origin).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipguard.errors import TipguardError, ValidationError
from tipguard.models.machine_file import MachineDescription, describe
from tipguard.models.mjcf import CORNERS, static_suspension_qpos
from tipguard.observation import Command, Observation
from tipguard.physics.arm import payload_principal_inertia
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.simulation.plant_config import (
    _INTEGRATORS,
    PlantConfig,
    PlantDivergence,
    _real,
    _vector,
)
from tipguard.simulation.scenes import _load_scene
from tipguard.simulation.sensors import PlantSensors
from tipguard.simulation.wheel_control import (
    WheelCommand,
    WheelGeometry,
    wheel_commands,
    wheel_speeds_for,
)

FloatArray = NDArray[np.float64]

#: Clearance of the lowest tyre above the ground when the machine is placed at reset [m].
RESET_CLEARANCE = 1e-4
#: Wheel speed above which the drives are pure velocity servos (below: position hold,
#: the parking brake of a hydrostatic drive) [rad/s].
_MOVING_WHEEL_SPEED = 0.02
#: Steering misalignment [rad] below which the twist is not reduced, and the extra
#: misalignment over which it is scaled to zero (steer-first behaviour).
_ALIGN_TOL = 0.05
_ALIGN_SPAN = 0.25


def _scaled_step(delta: FloatArray, max_step: FloatArray) -> FloatArray:
    """``delta`` shrunk uniformly so that |delta_i| ≤ max_step_i (direction preserved).

    Used for the twist: scaling all components together keeps the instantaneous centre of
    rotation of a ramping twist fixed, so the steering does not have to chase it.
    """
    ratio = np.max(np.abs(delta) / max_step)
    return delta if ratio <= 1.0 else delta / ratio


def _quat(rot: FloatArray) -> FloatArray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot).reshape(9))
    return q


@dataclass
class _Refs:
    """Outer-loop references and the last limited commands (mutable plant state)."""

    twist: FloatArray = field(default_factory=lambda: np.zeros(3))
    arm_qd: FloatArray = field(default_factory=lambda: np.zeros(4))
    arm_q: FloatArray = field(default_factory=lambda: np.zeros(4))
    steer: FloatArray = field(default_factory=lambda: np.zeros(4))
    drive_q: FloatArray = field(default_factory=lambda: np.zeros(4))
    tool_force: FloatArray = field(default_factory=lambda: np.zeros(3))
    tool_force_until: float = math.inf


class Plant(PlantSensors):
    """The reference machine in MuJoCo: ``reset`` / ``step`` / ``observation`` / ``close``.

    Example::

        plant = Plant(PlantConfig(scene="slope", slope_phi=0.1))
        obs = plant.reset()
        obs = plant.step(Command(twist=[0.5, 0, 0], arm_qd=[0.2, 0, 0, 0]))
        loads = plant.ground_truth().wheel_loads   # [N], FL FR RR RL
    """

    def __init__(self, config: PlantConfig | None = None) -> None:
        self.config = config if config is not None else PlantConfig()
        cfg = self.config
        #: the machine simulated (names, rated payload, limits)
        self.description: MachineDescription = describe(cfg.machine)
        self.model = _load_scene(cfg.scene, cfg.machine, self.description)
        m = self.model
        if cfg.timestep is not None:
            m.opt.timestep = cfg.timestep
        if cfg.integrator is not None:
            m.opt.integrator = _INTEGRATORS[cfg.integrator]
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        ratio = cfg.control_dt / m.opt.timestep
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValidationError(
                "PlantConfig.control_dt", cfg.control_dt,
                f"an integer multiple of the scene timestep {m.opt.timestep} s",
            )
        self.n_substeps = round(ratio)
        self.data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self._ids()
        self._limits = self._machine_limits()
        self._tilt_world(cfg.slope_phi, cfg.slope_theta)
        self._world_friction0 = m.geom_friction[self._world_geoms, 0].copy()
        self.geometry = self._wheel_geometry()
        self._rng = np.random.default_rng(cfg.seed)
        self._refs = _Refs(arm_qd=np.zeros(self.n_arm), arm_q=np.zeros(self.n_arm))
        self._payload_declared = 0.0
        self._payload_planned = 0.0
        self._renderers: dict[tuple[int, int], Any] = {}
        self._closed = False
        self._warning_counts = self.data.warning.number  # a live view of mjData.warning
        self._warnings = np.zeros(len(self.data.warning), dtype=int)
        self.wheel_command: WheelCommand | None = None
        self._loads_mean = np.zeros(4)
        self._wrench_mean = np.zeros(6)
        self._strut_mean: FloatArray | None = None
        self._accel_mean: FloatArray | None = None
        self._diverged: str | None = None

    # ------------------------------------------------------------------ set-up helpers
    def _machine_limits(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(twist, twist step, arm speed, arm step) limits: the config's, else the machine
        file's; the payload limit and the start posture are checked here too."""
        cfg, desc, n = self.config, self.description, len(self.description.arm_joints)
        self.payload_limit = desc.payload_limit_kg
        what = "the machine's rated payload" if desc.rated_payload_kg is not None \
            else "the format's bound"
        self._payload_allowed = f"0 to {self.payload_limit:g} kg ({what})"
        _real("payload_mass", cfg.payload_mass, 0.0, self.payload_limit, self._payload_allowed)
        q0 = cfg.arm_q0 if cfg.arm_q0 is not None else desc.arm_q0
        self._arm_q0 = np.asarray(_vector("arm_q0", q0, n, -10.0, 10.0,
                                          f"{n} values, one per arm joint"))
        out = []
        for name, own, k in (("twist_limit", desc.twist_limit, 3),
                             ("twist_accel_limit", desc.twist_accel_limit, 3),
                             ("arm_speed_limit", desc.joint_speed, n),
                             ("arm_accel_limit", desc.joint_accel, n)):
            value = getattr(cfg, name)
            value = own if value is None else value
            out.append(np.asarray(_vector(name, value, k, 1e-6, 100.0,
                                          f"{k} values in (0, 100]")))
        dt = cfg.control_dt
        return out[0], out[1] * dt, out[2], out[3] * dt

    def _ids(self) -> None:
        m = self.model
        obj = mujoco.mjtObj
        self._chassis = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "chassis")
        desc = self.description
        self._slew_body = mujoco.mj_name2id(m, obj.mjOBJ_BODY, desc.arm_root)
        self._tool = mujoco.mj_name2id(m, obj.mjOBJ_BODY, desc.tool)
        self._payload = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "payload")
        self._mount_site = mujoco.mj_name2id(m, obj.mjOBJ_SITE, "arm_mount")
        self._tool_tip = mujoco.mj_name2id(m, obj.mjOBJ_SITE, "tool_tip")
        self._tree_root = int(m.body_rootid[max(self._slew_body, 0)])
        self._tyres = np.array(
            [mujoco.mj_name2id(m, obj.mjOBJ_GEOM, f"tyre_{w}") for w in CORNERS]
        )
        if min(self._chassis, self._slew_body, self._payload, self._mount_site, *self._tyres) < 0:
            raise ValidationError("PlantConfig.scene", self.config.scene, "the tipguard machine")
        self._arm_bodies = [b for b in range(m.nbody) if _descends(m, b, self._slew_body)]
        arm_joints = desc.arm_joints

        def joint(name: str) -> tuple[int, int]:
            j = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, name)
            return int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])

        self._arm_qadr = np.array([joint(n)[0] for n in arm_joints])
        self._arm_vadr = np.array([joint(n)[1] for n in arm_joints])
        self._arm_range = np.array([m.jnt_range[m.joint(n).id] if m.jnt_limited[m.joint(n).id]
                                    else (-np.inf, np.inf) for n in arm_joints])
        self._steer_qadr = np.array([joint(f"steer_{w}")[0] for w in CORNERS])
        self._steer_vadr = np.array([joint(f"steer_{w}")[1] for w in CORNERS])
        self._drive_qadr = np.array([joint(f"drive_{w}")[0] for w in CORNERS])
        self._drive_vadr = np.array([joint(f"drive_{w}")[1] for w in CORNERS])
        self._susp_qadr = np.array([joint(f"susp_{w}")[0] for w in CORNERS])
        self._susp_vadr = np.array([joint(f"susp_{w}")[1] for w in CORNERS])

        def act(name: str) -> int:
            return mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, name)

        self._act_steer = np.array([act(f"steer_{w}") for w in CORNERS])
        self._act_drive = np.array([act(f"drive_{w}") for w in CORNERS])
        self._act_arm = np.array([act(n) for n in arm_joints])
        if min(*self._act_steer, *self._act_drive, *self._act_arm) < 0:
            raise ValidationError("PlantConfig.scene", self.config.scene,
                                  "a velocity actuator named after every steering, drive "
                                  "and arm joint")
        self._world_geoms = np.flatnonzero(m.geom_bodyid == 0)
        self._tyre_of_geom = {int(g): i for i, g in enumerate(self._tyres)}
        sensors = [mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, f"load_{w}") for w in CORNERS]
        planar = bool(np.all(m.geom_type[np.flatnonzero(m.geom_bodyid == 0)]
                             == mujoco.mjtGeom.mjGEOM_PLANE))
        # touch sensors give the contact-normal force: equal to the ground-normal load on
        # planar ground; elsewhere (kerb ramps) the exact projection is computed instead
        self._touch_adr = (
            np.array([m.sensor_adr[i] for i in sensors])
            if min(sensors) >= 0 and planar else None
        )
        self._tyre_lut = -np.ones(m.ngeom, dtype=int)
        self._tyre_lut[self._tyres] = np.arange(4)

    def _tilt_world(self, phi: float, theta: float) -> None:
        """Rotate every world geom about the origin by R_y(Θ) R_x(Φ) (the slope)."""
        m = self.model
        rot = rotation_ground_from_chassis(phi, theta, 0.0)
        self._ground_rot = rot
        self._ground_normal = rot[:, 2].copy()
        q_rot = _quat(rot)
        for g in self._world_geoms:
            m.geom_pos[g] = rot @ m.geom_pos[g]
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, q_rot, m.geom_quat[g].copy())
            m.geom_quat[g] = q

    def _wheel_geometry(self) -> WheelGeometry:
        """Contact points (x_i, y_i) and R_w read from the model (wheel bodies at corners)."""
        m = self.model
        pos = []
        for w in CORNERS:
            b = m.body(f"susp_{w}")
            pos.append(m.body_pos[b.id][:2].copy())
        radius = float(m.geom_size[self._tyres[0], 0])
        steer_joint = m.joint("steer_fl").id
        limit = min(float(m.jnt_range[steer_joint, 1]), math.pi)
        return WheelGeometry(
            positions=np.array(pos), radius=radius,
            steer_limit=max(0.5 * math.pi, min(limit - 0.05, math.pi)),
            steer_rate_limit=self.config.steer_rate_limit,
        )

    # ------------------------------------------------------------------ public API
    @property
    def n_arm(self) -> int:
        """Number of arm joints (4 for the contract arm: slew, lift, tilt, extend)."""
        return len(self.description.arm_joints)

    @property
    def twist_limit(self) -> FloatArray:
        """|v_x|, |v_y|, |ψ̇| limits in force [m/s, m/s, rad/s] (config, else machine)."""
        return self._limits[0].copy()

    @property
    def arm_speed_limit(self) -> FloatArray:
        """Arm joint speed limits in force [rad/s, m/s] (config, else machine)."""
        return self._limits[2].copy()

    @property
    def time(self) -> float:
        """Simulation time since the end of settling [s]."""
        return float(self.data.time)

    @property
    def period_mean_accelerations(self) -> FloatArray | None:
        """Means over the last control period of (v̇ in {B_C} [m/s²], ω̇ in {B_C} [rad/s²],
        arm q̈), i.e. (x(t) − x(t − T))/T of the body-frame components, shape (10,);
        ``None`` right after ``reset``. They pair with ``GroundTruth.wheel_loads_mean``
        and ``wrench_mean`` (the observation carries them in the default mode).
        """
        return None if self._accel_mean is None else self._accel_mean.copy()

    def reset(self, seed: int | None = None) -> Observation:
        """Place the machine on the ground, settle it for ``settle_time`` and return t = 0.

        Args:
            seed: Re-seeds the sensor noise (default: ``PlantConfig.seed``).
        """
        self._check_open()
        cfg = self.config
        m, d = self.model, self.data
        self._rng = np.random.default_rng(cfg.seed if seed is None else seed)
        mujoco.mj_resetData(m, d)
        self._warnings[:] = 0
        self._diverged = None
        if cfg.friction is not None:
            self.set_friction(cfg.friction)
        else:
            m.geom_friction[self._world_geoms, 0] = self._world_friction0
        self.set_payload(cfg.payload_mass, cfg.payload_com)
        self._payload_planned = 0.0
        rot = self._ground_rot @ rotation_ground_from_chassis(0.0, 0.0, cfg.heading)
        q0 = np.clip(self._arm_q0, self._arm_range[:, 0], self._arm_range[:, 1])
        d.qpos[self._arm_qadr] = q0
        d.qpos[self._susp_qadr] = static_suspension_qpos(m, float(np.linalg.norm(m.opt.gravity)))
        d.qpos[0:3] = self._ground_rot @ np.array([0.0, 0.0, self._ride_height()])
        d.qpos[3:7] = _quat(rot)
        self._refs = _Refs(arm_q=q0.copy(), arm_qd=np.zeros(q0.size))
        self._refs.drive_q = d.qpos[self._drive_qadr].copy()
        self._refs.steer = d.qpos[self._steer_qadr].copy()
        self.wheel_command = None
        mujoco.mj_forward(m, d)
        self._check_warnings()
        n_settle = round(cfg.settle_time / cfg.control_dt)
        stop = Command.stop(self.n_arm)
        for _ in range(n_settle):
            self._advance(stop)
        d.time = 0.0
        self._accel_mean = None
        self._strut_mean = None
        self._refs.tool_force_until = math.inf
        mujoco.mj_forward(m, d)
        self._check_warnings()
        if n_settle == 0:
            self._loads_mean = self._normal_loads()
            mujoco.mj_rnePostConstraint(m, d)
            self._wrench_mean = self._mount_wrench()
        self._loads_mean = np.maximum(self._loads_mean, 0.0)
        return self.observation()

    def _ride_height(self) -> float:
        """Height of the chassis body origin above the ground at which the lowest tyre
        touches it (+ ``RESET_CLEARANCE``) in the state ``data`` holds [m]: the machine's
        own ride height at its suspension and arm state, level, in ground axes."""
        m, d = self.model, self._scratch
        d.qpos[:] = self.data.qpos
        d.qpos[0:7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        bottom = d.geom_xpos[self._tyres, 2] - m.geom_size[self._tyres, 0]
        return float(-np.min(bottom)) + RESET_CLEARANCE

    def step(self, command: Command) -> Observation:
        """Apply ``command`` for one control period and return the new observation.

        Raises:
            PlantDivergence: on any MuJoCo warning or a non-finite / runaway state, and on
                every later call until :meth:`reset` (a diverged run cannot go on).
            ValidationError: on a malformed command.
        """
        self._check_open()
        if self._diverged is not None:
            raise PlantDivergence(f"plant diverged earlier ({self._diverged}); call reset()")
        if not isinstance(command, Command):
            raise ValidationError("command", command, "a tipguard.observation.Command")
        if command.arm_qd.shape != (self.n_arm,):
            raise ValidationError("Command.arm_qd", command.arm_qd, f"{self.n_arm} velocities")
        if not (np.all(np.isfinite(command.twist)) and np.all(np.isfinite(command.arm_qd))):
            raise ValidationError("command", command, "finite twist and arm velocities")
        try:
            self._advance(command)
        except PlantDivergence as exc:
            self._diverged = str(exc)
            raise
        return self.observation()

    def _advance(self, command: Command) -> None:
        """Limit the command, set the servos and run one control period of substeps."""
        twist_prev = self._limit_command(command)
        wc, steer_rate = self._steer_first(twist_prev)
        self._substeps(self._set_servos(wc, steer_rate))

    def _limit_command(self, command: Command) -> FloatArray:
        """Step 1, the hydraulic / drive limits |Δu| ≤ a dt, |u| ≤ u_max, into the
        references (arm kept inside its joint ranges); returns the previous twist."""
        dt = self.config.control_dt
        refs = self._refs
        twist_max, twist_acc, qd_max, qd_acc = self._limits
        target = np.clip(command.twist, -twist_max, twist_max)
        twist_prev = refs.twist
        refs.twist = twist_prev + _scaled_step(target - twist_prev, twist_acc)
        qd_target = np.clip(command.arm_qd, -qd_max, qd_max)
        arm_qd = refs.arm_qd + np.clip(qd_target - refs.arm_qd, -qd_acc, qd_acc)
        lo, hi = self._arm_range[:, 0], self._arm_range[:, 1]
        q_next = refs.arm_q + arm_qd * dt
        arm_qd = np.where((q_next > hi) | (q_next < lo), (np.clip(q_next, lo, hi) - refs.arm_q)
                          / dt, arm_qd)
        refs.arm_qd = arm_qd
        refs.arm_q = np.clip(refs.arm_q + arm_qd * dt, lo, hi)
        return twist_prev

    def _steer_first(self, twist_prev: FloatArray) -> tuple[Any, FloatArray]:
        """Step 2, the wheel commands of the twist reference; returns them and the
        steering rates [rad/s]."""
        dt = self.config.control_dt
        refs = self._refs
        # 2. wheel kinematics (eqs. 16-34). Steer first: while a wheel is far from the
        #    target angle of the new twist, only a fraction of the CHANGE of the twist is
        #    applied (none at a misalignment ≥ tol + span); the wheels keep steering towards
        #    the new targets and their speeds are the projections of the applied twist's
        #    contact velocities on the actual headings. A machine in motion keeps moving;
        #    one at rest turns its wheels before it drives.
        #    A wheel's misalignment is weighted by its share of the fastest contact speed:
        #    a wheel near the instantaneous centre (whose β_i swings with any change of ξ)
        #    barely scrubs and must not hold the machine back.
        wc = wheel_commands(self.geometry, refs.twist, refs.steer, dt)
        weight = wc.contact_speed / max(float(np.max(wc.contact_speed)), 1e-9)
        misalign = float(np.max(np.abs(wc.steer_target - wc.steer) * weight))
        scale = min(1.0, max(0.0, 1.0 - (misalign - _ALIGN_TOL) / _ALIGN_SPAN))
        if scale < 1.0:
            refs.twist = twist_prev + scale * (refs.twist - twist_prev)
            wc = dataclasses.replace(
                wc, wheel_speed=wheel_speeds_for(self.geometry, refs.twist, wc.steer)
            )
        steer_rate = (wc.steer - refs.steer) / dt
        refs.steer = wc.steer
        refs.drive_q = refs.drive_q + wc.wheel_speed * dt
        self.wheel_command = wc
        return wc, steer_rate

    def _set_servos(self, wc: Any, steer_rate: FloatArray) -> FloatArray:
        """Step 3, the servo set-points (and the tool force) for this control period;
        returns the set-points before it (the substeps ramp from them)."""
        d = self.data
        refs = self._refs
        kp = self.config.position_gain
        qd_max = self._limits[2]
        # 3. velocity servos with an outer position loop (errors bounded: anti wind-up); the
        #    set-points are ramped linearly over the substeps (valves do not jump)
        ctrl_start = d.ctrl.copy()
        q = d.qpos
        arm_err = np.clip(refs.arm_q - q[self._arm_qadr], -0.05, 0.05)
        d.ctrl[self._act_arm] = np.clip(refs.arm_qd + kp * arm_err, -qd_max, qd_max)
        steer_err = np.clip(refs.steer - q[self._steer_qadr], -0.05, 0.05)
        d.ctrl[self._act_steer] = steer_rate + 2.0 * kp * steer_err
        if np.any(np.abs(wc.wheel_speed) > _MOVING_WHEEL_SPEED):
            drive_err = np.zeros(4)
        else:
            drive_err = np.clip(refs.drive_q - q[self._drive_qadr], -0.3, 0.3)
        refs.drive_q = q[self._drive_qadr] + drive_err
        d.ctrl[self._act_drive] = wc.wheel_speed + kp * drive_err
        # tool force (at the tool tip, world frame)
        self._apply_tool_force()
        return ctrl_start

    def _substeps(self, ctrl_start: FloatArray) -> None:
        """Step 4, the physics: the substeps of one control period, their mean loads,
        mount wrench and strut forces; PlantDivergence on a blow-up."""
        cfg = self.config
        m, d = self.model, self.data
        dt = cfg.control_dt
        # 4. physics
        vel_start = self._body_velocities()
        load_sum = np.zeros(4)
        wrench_sum = np.zeros(6)
        strut_sum = np.zeros(4)
        susp = self._susp_vadr
        touch = self._touch_adr
        ctrl_end = d.ctrl.copy()
        ctrl_step = (ctrl_end - ctrl_start) / self.n_substeps
        h = m.opt.timestep
        qvel, ctrl, counts, seen = d.qvel, d.ctrl, self._warning_counts, self._warnings
        for k in range(1, self.n_substeps + 1):
            ctrl[:] = ctrl_start + k * ctrl_step
            qvel_before = qvel.copy()
            mujoco.mj_step(m, d)
            if (counts > seen).any():
                self._check_warnings()
            # forces of the step just taken (its forward pass ran at the start of the step);
            # the wrench from an RNE with the REALISED acceleration Δq̇/h of the step (with
            # implicit integration of the stiff servos, qacc left by mj_step is not it)
            load_sum += d.sensordata[touch] if touch is not None else self._normal_loads()
            d.qacc[:] = (qvel - qvel_before) / h
            mujoco.mj_rnePostConstraint(m, d)
            wrench_sum += self._mount_wrench()
            strut_sum -= d.qfrc_passive[susp]
        self._strut_mean = strut_sum / self.n_substeps
        self._loads_mean = np.maximum(load_sum / self.n_substeps, 0.0)
        self._wrench_mean = wrench_sum / self.n_substeps
        mujoco.mj_forward(m, d)  # kinematics, qacc and contact forces at the new state
        self._check_warnings()
        self._accel_mean = (self._body_velocities() - vel_start) / dt
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise PlantDivergence(f"non-finite state at t = {d.time:.4f} s")
        speed = float(np.linalg.norm(d.qvel[0:3]))
        if speed > cfg.max_speed:
            raise PlantDivergence(
                f"chassis speed {speed:.1f} m/s > max_speed {cfg.max_speed} m/s at "
                f"t = {d.time:.4f} s"
            )

    def _check_warnings(self) -> None:
        counts = self._warning_counts
        if (counts > self._warnings).any():
            counts = counts.astype(int)
            new = np.flatnonzero(counts > self._warnings)
            names = [mujoco.mjtWarning(int(i)).name for i in new]
            self._warnings = counts
            raise PlantDivergence(
                f"MuJoCo warning {', '.join(names)} at t = {self.data.time:.4f} s "
                f"(scene {self.config.scene!r})"
            )

    def _apply_tool_force(self) -> None:
        d = self.data
        refs = self._refs
        xfrc = d.xfrc_applied[self._tool]
        if d.time >= refs.tool_force_until:
            refs.tool_force = np.zeros(3)
            refs.tool_force_until = math.inf
        if not np.any(refs.tool_force):
            xfrc[:] = 0.0
            return
        lever = d.site_xpos[self._tool_tip] - d.xipos[self._tool]
        xfrc[0:3] = refs.tool_force
        xfrc[3:6] = np.cross(lever, refs.tool_force)

    def set_payload(
        self,
        mass: float,
        com_offset: ArrayLike = (0.0, 0.0, 0.0),
        declared_mass: float | None = None,
    ) -> None:
        """Change the payload at run time.

        Args:
            mass: Payload mass [kg], 0 to the machine's ``payload_limit``.
            com_offset: Payload COM in the payload body frame [m].
            declared_mass: What the operator declares (``Observation.payload_mass``) [kg];
                default = ``mass``.
        """
        self._check_open()
        mass = _real("payload_mass", mass, 0.0, self.payload_limit, self._payload_allowed)
        com = np.asarray(_vector("payload_com", com_offset, 3, -2.0, 2.0, "|.| ≤ 2 m"))
        m = self.model
        m.body_mass[self._payload] = mass
        m.body_inertia[self._payload] = payload_principal_inertia(mass)
        m.body_ipos[self._payload] = com
        m.body_iquat[self._payload] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_setConst(m, self._scratch)
        if declared_mass is None:
            declared_mass = mass
        self._payload_declared = _real(
            "declared_mass", declared_mass, 0.0, self.payload_limit, self._payload_allowed
        )

    def set_planned_payload(self, declared_mass: float) -> None:
        """Announce the payload about to be picked up (``Observation.payload_planned``)
        [kg], 0 to the machine's ``payload_limit``; 0 = none. Nothing changes in the simulation."""
        self._check_open()
        self._payload_planned = _real("payload_planned", declared_mass, 0.0,
                                      self.payload_limit, self._payload_allowed)

    def set_tool_force(self, force_world: ArrayLike) -> None:
        """Apply a constant force at the tool tip, in {G} [N], until changed."""
        self._check_open()
        f = np.asarray(_vector("tool_force", force_world, 3, -1e6, 1e6, "|f| ≤ 1e6 N"))
        self._refs.tool_force = f
        self._refs.tool_force_until = math.inf

    def apply_tool_force(self, force_world: ArrayLike, duration: float) -> None:
        """Apply a force at the tool tip, in {G} [N], for ``duration`` [s]."""
        self.set_tool_force(force_world)
        dur = _real("tool_force_duration", duration, 0.0, 1e6, "≥ 0 s")
        self._refs.tool_force_until = float(self.data.time) + dur

    def set_friction(self, mu: float) -> None:
        """Set the tyre-ground sliding friction μ (ground geoms carry priority) [-]."""
        self._check_open()
        mu = _real("friction", mu, 1e-3, 3.0, "μ in [0.001, 3]")
        self.model.geom_friction[self._world_geoms, 0] = mu
        self.model.geom_friction[self._tyres, 0] = mu

    def render(
        self, width: int = 640, height: int = 480, camera: str | int | None = None
    ) -> NDArray[np.uint8]:
        """Offscreen RGB image (height, width, 3). Needs MUJOCO_GL=egl or osmesa headless.

        ``camera``: a scene camera name/id (``"overview"``, ``"side"``) or ``None`` for a
        camera tracking the chassis.
        """
        self._check_open()
        key = (int(width), int(height))
        renderer = self._renderers.get(key)
        if renderer is None:
            renderer = mujoco.Renderer(self.model, height=key[1], width=key[0])
            self._renderers[key] = renderer
        if camera is None:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self._chassis
            cam.distance = 11.0
            cam.azimuth = 135.0
            cam.elevation = -20.0
            renderer.update_scene(self.data, camera=cam)
        else:
            renderer.update_scene(self.data, camera=camera)
        return renderer.render()

    def close(self) -> None:
        """Release the renderers; the plant cannot be used afterwards."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise TipguardError("Plant is closed")

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _descends(model: Any, body: int, root: int) -> bool:
    """True when ``body`` is ``root`` or lies in its subtree."""
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False
