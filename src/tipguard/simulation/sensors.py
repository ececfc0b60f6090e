"""What the plant's sensors report (``Observation``) and what it measures for evaluation
only (``GroundTruth``: contact loads along the ground normal, the arm-on-chassis wrench).

:class:`PlantSensors` is the measuring half of :class:`tipguard.simulation.plant.Plant`;
it reads the MuJoCo state and the ids and period means the plant keeps.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tipguard.observation import Observation
from tipguard.simulation.plant_config import (
    GroundTruth,
)

FloatArray = NDArray[np.float64]


class PlantSensors:
    """The measurements of a :class:`~tipguard.simulation.plant.Plant` (its base class)."""

    model: Any
    data: Any
    config: Any

    def observation(self) -> Observation:
        """What the machine measures now (IMU, chassis velocities/accelerations, arm).

        rotation = ^G R_BC; angular_velocity ω in {B_C} [rad/s]; linear_velocity
        v = ^G R_BC^T ṗ_C in {B_C} [m/s]; accel_body = d/dt of those components (the ξ̇ of
        the paper, R^T p̈_C − ω × v, not the inertial acceleration) [m/s²];
        angular_acceleration ω̇ in {B_C} [rad/s²]; arm q, q̇, q̈ [rad, m, ...].

        With ``PlantConfig.measurement = "period_mean"`` (default) the accelerations are the
        means over the last control period, (x(t) − x(t − T))/T, pairing with the period-
        mean loads and wrench of ``ground_truth()``; with ``"instant"`` they are MuJoCo's
        ``qacc`` at the sample (the state ``cfrc_int`` describes: an RNEA of the arm from
        the observation then reproduces MuJoCo's instantaneous wrench exactly). Right after
        ``reset`` the instantaneous values are returned in both modes.
        """
        self._check_open()
        d = self.data
        rot = d.xmat[self._chassis].reshape(3, 3).copy()
        omega = d.qvel[3:6].copy()
        vel = rot.T @ d.qvel[0:3]
        if self._accel_mean is None or self.config.measurement == "instant":
            acc = rot.T @ d.qacc[0:3] - np.cross(omega, vel)
            alpha = d.qacc[3:6].copy()
            arm_qdd = d.qacc[self._arm_vadr].copy()
        else:
            acc = self._accel_mean[0:3].copy()
            alpha = self._accel_mean[3:6].copy()
            arm_qdd = self._accel_mean[6:].copy()
        arm_q = d.qpos[self._arm_qadr].copy()
        cfg = self.config
        if cfg.attitude_noise > 0:
            vec = self._rng.normal(0.0, cfg.attitude_noise, 3)
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, vec / max(np.linalg.norm(vec), 1e-300),
                                      float(np.linalg.norm(vec)))
            noise = np.zeros(9)
            mujoco.mju_quat2Mat(noise, dq)
            rot = rot @ noise.reshape(3, 3)
        if cfg.gyro_noise > 0:
            omega = omega + self._rng.normal(0.0, cfg.gyro_noise, 3)
        if cfg.accel_noise > 0:
            acc = acc + self._rng.normal(0.0, cfg.accel_noise, 3)
        if cfg.joint_noise > 0:
            arm_q = arm_q + self._rng.normal(0.0, cfg.joint_noise, self.n_arm)
        if self._strut_mean is None or cfg.measurement == "instant":
            strut = -d.qfrc_passive[self._susp_vadr]
        else:
            strut = self._strut_mean.copy()
        if cfg.strut_noise > 0:
            strut = strut + self._rng.normal(0.0, cfg.strut_noise, 4)
        return Observation(
            time=float(d.time),
            rotation=rot,
            angular_velocity=omega,
            linear_velocity=vel,
            accel_body=acc,
            angular_acceleration=alpha,
            arm_q=arm_q,
            arm_qd=d.qvel[self._arm_vadr].copy(),
            arm_qdd=arm_qdd,
            payload_mass=float(self._payload_declared),
            payload_planned=float(self._payload_planned),
            arm_effort=d.qfrc_actuator[self._arm_vadr].copy(),
            strut_force=strut,
        )

    def ground_truth(self) -> GroundTruth:
        """Contact loads and the arm-on-chassis wrench, for evaluation only.

        Both the values at the sample instant and their means over the last control period
        are returned; ``wheel_loads`` / ``wrench_arm_on_chassis`` / ``in_contact`` follow
        ``PlantConfig.measurement``.
        """
        self._check_open()
        m, d = self.model, self.data
        mujoco.mj_rnePostConstraint(m, d)
        n = self._ground_normal
        rot = d.xmat[self._chassis].reshape(3, 3).copy()
        p_c = d.xpos[self._chassis].copy()
        loads = np.zeros(4)
        moment_pts = np.zeros((4, 3))
        other = 0
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g2 in self._tyre_of_geom:
                k, sign = self._tyre_of_geom[g2], 1.0
            elif g1 in self._tyre_of_geom:
                k, sign = self._tyre_of_geom[g1], -1.0
            else:
                other += 1
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            frame = c.frame.reshape(3, 3)
            force_on_tyre = sign * (frame.T @ f6[0:3])
            fn = float(force_on_tyre @ n)
            loads[k] += fn
            moment_pts[k] += fn * c.pos
        points = np.full((4, 3), np.nan)
        for k in np.flatnonzero(loads > 0.0):
            points[k] = rot.T @ (moment_pts[k] / loads[k] - p_c)
        wrench = self._mount_wrench()
        mean = self.config.measurement == "period_mean"
        arm_mass = float(sum(m.body_mass[b] for b in self._arm_bodies))
        arm_com_world = d.subtree_com[self._slew_body]
        tilt = math.acos(max(-1.0, min(1.0, float(rot[:, 2] @ n))))
        return GroundTruth(
            time=float(d.time),
            wheel_loads=self._loads_mean.copy() if mean else loads.copy(),
            wheel_loads_instant=loads,
            wheel_loads_mean=self._loads_mean.copy(),
            in_contact=self._loads_mean > 0.0 if mean else loads > 0.0,
            contact_points=points,
            chassis_position=p_c,
            chassis_rotation=rot,
            ground_normal=n.copy(),
            wrench_arm_on_chassis=self._wrench_mean.copy() if mean else wrench.copy(),
            wrench_instant=wrench,
            wrench_mean=self._wrench_mean.copy(),
            arm_mass=arm_mass,
            arm_com=rot.T @ (arm_com_world - p_c),
            other_contacts=other,
            tilt=tilt,
        )

    def _mount_wrench(self) -> FloatArray:
        """Arm-on-chassis wrench at B_M in {B_C} axes from ``cfrc_int`` [N, N·m].

        ``cfrc_int[slew]`` = (torque, force) the chassis exerts on the arm subtree, about
        ``subtree_com`` of the tree root, world axes; moved to the mount (eq. 4-5:
        τ_M = τ_c + (c − p_M) × f), rotated into {B_C} and negated (arm ON chassis).
        Needs ``mj_rnePostConstraint`` first.
        """
        d = self.data
        cf = d.cfrc_int[self._slew_body]
        rx, ry, rz = (d.subtree_com[self._tree_root] - d.site_xpos[self._mount_site]).tolist()
        fx, fy, fz = cf[3:6].tolist()
        wrench = np.array([fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx])
        wrench[3:6] += cf[0:3]
        rot = d.xmat[self._chassis].reshape(3, 3)
        return -(wrench.reshape(2, 3) @ rot).reshape(6)

    def _body_velocities(self) -> FloatArray:
        """(v in {B_C}, ω in {B_C}, arm q̇) stacked, shape (10,)."""
        d = self.data
        rot = d.xmat[self._chassis].reshape(3, 3)
        return np.concatenate([rot.T @ d.qvel[0:3], d.qvel[3:6], d.qvel[self._arm_vadr]])

    def _normal_loads(self) -> FloatArray:
        """Normal contact force on each tyre along the ground normal, this substep [N].

        Uses the normal rows of ``efc_force`` (the forces of the step just taken); friction
        rows are left out, exact on a plane, an approximation on kerb ramps.
        """
        d = self.data
        if d.ncon == 0:
            return np.zeros(4)
        con = d.contact
        addr = con.efc_address
        geom = con.geom
        k1 = self._tyre_lut[geom[:, 0]]
        k = np.maximum(k1, self._tyre_lut[geom[:, 1]])
        sel = (k >= 0) & (addr >= 0)
        if not sel.any():
            return np.zeros(4)
        along = con.frame[sel, 0:3] @ self._ground_normal
        sign = np.where(k1[sel] >= 0, -1.0, 1.0)
        force = sign * d.efc_force[addr[sel]] * along
        return np.bincount(k[sel], weights=force, minlength=4)
