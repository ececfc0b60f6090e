"""ArmModel (pinocchio) against MuJoCo, and its derivatives against finite differences.

Parity: the same robot MJCF compiled by MuJoCo (the whole machine, chassis free joint
driven with the chassis motion) and by pinocchio (arm subtree on a floating mount):
arm mass and COM, tool position, arm joint torques vs ``mj_inverse``, the mount wrench
vs MuJoCo's ``cfrc_int`` of body ``slew``, with and without payload.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.models.mjcf import (
    default_model_path,
    model_gravity,
    mount_wrench_from_mujoco,
    set_chassis_motion,
    set_mujoco_payload,
)
from tipguard.observation import Observation
from tipguard.physics.arm import ARM_JOINTS, ArmModel, WrenchLinearisation
from tipguard.physics.orientation import rotation_ground_from_chassis

REL = 1e-6


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return load_arm()


class MjArm:
    """The full robot in MuJoCo, with helpers to impose a state and read the arm."""

    def __init__(self) -> None:
        self.m = mujoco.MjModel.from_xml_path(str(default_model_path()))
        self.m.opt.gravity[:] = (0.0, 0.0, -model_gravity())
        self.d = mujoco.MjData(self.m)
        jid = [mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
        self.qadr = [int(self.m.jnt_qposadr[j]) for j in jid]
        self.vadr = [int(self.m.jnt_dofadr[j]) for j in jid]
        set_mujoco_payload(self.m, 0.001)

    def set_payload(self, mass: float, offset=(0.0, 0.0, 0.0)) -> None:
        set_mujoco_payload(self.m, mass, offset)

    def inverse(self, q, qd, qdd, rot, w, v, a, wd, rng=None):
        d = self.d
        d.qpos[:] = self.m.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        if rng is not None:  # wheels/suspension move too: must not affect the arm
            d.qvel[:] = rng.normal(size=self.m.nv)
            d.qacc[:] = rng.normal(size=self.m.nv)
        set_chassis_motion(self.m, d, rot, w, v, a, wd)
        d.qpos[self.qadr] = q
        d.qvel[self.vadr] = qd
        d.qacc[self.vadr] = qdd
        mujoco.mj_inverse(self.m, d)
        mujoco.mj_rnePostConstraint(self.m, d)
        passive = d.qfrc_passive[self.vadr] - self.m.dof_armature[self.vadr] * qdd
        tau = d.qfrc_inverse[self.vadr] + passive
        return mount_wrench_from_mujoco(self.m, d), tau

    def chassis_frame(self, name: str, kind: str = "x"):
        chassis = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        r = self.d.xmat[chassis].reshape(3, 3)
        b = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, name)
        p = {"x": self.d.xpos, "com": self.d.subtree_com}[kind][b]
        return r.T @ (p - self.d.xipos[chassis])


@pytest.fixture(scope="module")
def mja() -> MjArm:
    return MjArm()


def random_state(rng: np.random.Generator, arm: ArmModel, moving: bool = True):
    q = rng.uniform(arm.q_min, arm.q_max)
    qd = rng.uniform(-1, 1, 4) * arm.qd_max * 2
    qdd = rng.uniform(-1, 1, 4) * arm.qdd_max * 3
    rot = np.asarray(rotation_ground_from_chassis(*rng.uniform(-0.4, 0.4, 2),
                                                  rng.uniform(-np.pi, np.pi)))
    if not moving:
        return q, qd, qdd, rot, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    w, v = rng.normal(size=3) * 0.5, rng.normal(size=3) * 2.0
    a, wd = rng.normal(size=3) * 2.0, rng.normal(size=3) * 1.0
    return q, qd, qdd, rot, w, v, a, wd


def assert_rel(actual, expected, rel=REL) -> None:
    scale = max(1.0, float(np.max(np.abs(expected))))
    assert float(np.max(np.abs(np.asarray(actual) - expected))) <= rel * scale


def test_api(arm: ArmModel) -> None:
    assert arm.joint_names == ("slew", "lift", "tilt", "extend") and arm.nq == 4
    for x in (arm.q_min, arm.q_max, arm.qd_max, arm.qdd_max):
        assert x.shape == (4,)
    assert np.all(arm.q_min < arm.q_max) and np.all(arm.qd_max > 0) and np.all(arm.qdd_max > 0)
    np.testing.assert_allclose(arm.mount_in_chassis, (0.5, 0.0, 0.25))


def test_mass_com_tool_parity(arm: ArmModel, mja: MjArm) -> None:
    rng = np.random.default_rng(1)
    slew = mujoco.mj_name2id(mja.m, mujoco.mjtObj.mjOBJ_BODY, "slew")
    for mass in (0.001, 350.0):
        arm.set_payload(mass)
        mja.set_payload(mass)
        mujoco.mj_setConst(mja.m, mja.d)
        assert arm.total_mass == pytest.approx(float(mja.m.body_subtreemass[slew]), rel=1e-12)
        assert arm.payload_mass == mass
        for _ in range(5):
            state = random_state(rng, arm)
            mja.inverse(*state)
            np.testing.assert_allclose(arm.com_in_chassis(state[0]),
                                       mja.chassis_frame("slew", "com"), atol=1e-10)
            np.testing.assert_allclose(arm.tool_position(state[0]),
                                       mja.chassis_frame("tool"), atol=1e-10)
    arm.set_payload(0.001)
    mja.set_payload(0.001)


@pytest.mark.parametrize("moving", [False, True], ids=["chassis_fixed", "chassis_moving"])
def test_rnea_vs_mj_inverse_and_cfrc_int(arm: ArmModel, mja: MjArm, moving: bool) -> None:
    """Arm joint torques = MuJoCo's inverse dynamics; mount wrench = −cfrc_int[slew]
    moved to the mount, chassis axes (relative 1e-6)."""
    rng = np.random.default_rng(2 + moving)
    for _ in range(20):
        state = random_state(rng, arm, moving)
        wrench_mj, tau_mj = mja.inverse(*state, rng=rng)
        assert_rel(arm.joint_torques(*state), tau_mj)
        assert_rel(arm.wrench_on_chassis(*state), wrench_mj)


def test_payload_parity(arm: ArmModel, mja: MjArm) -> None:
    """A payload (mass and COM offset) changed identically in both models keeps parity, and
    actually changes the wrench."""
    rng = np.random.default_rng(4)
    state = random_state(rng, arm)
    empty = arm.wrench_on_chassis(*state)
    try:
        for mass, offset in ((600.0, (0.0, 0.0, 0.0)), (250.0, (0.1, -0.05, -0.2))):
            arm.set_payload(mass, offset)
            mja.set_payload(mass, offset)
            wrench_mj, tau_mj = mja.inverse(*state)
            wrench = arm.wrench_on_chassis(*state)
            assert_rel(wrench, wrench_mj)
            assert_rel(arm.joint_torques(*state), tau_mj)
            assert np.max(np.abs(wrench - empty)) > 100.0
    finally:
        arm.set_payload(0.001)
        mja.set_payload(0.001)
    with pytest.raises(ValidationError):
        arm.set_payload(-5.0)
    with pytest.raises(ValidationError):
        arm.set_payload(float("nan"))


@settings(max_examples=40, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1.0, 1.0)] * 4),
    angles=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-3.1, 3.1)),
    payload=st.floats(0.0, 800.0),
)
def test_static_wrench_is_weight_at_com(arm: ArmModel, q, angles, payload) -> None:
    """At rest: f = m g_B with g_B = −g (r31, r32, r33) (f_z = −m g r33), and
    m = (c − r_M) × f — Newton-Euler of the arm as one body, independent of RNEA."""
    arm.set_payload(payload)
    qa = arm.q_min + (np.asarray(q) + 1.0) / 2.0 * (arm.q_max - arm.q_min)
    rot = np.asarray(rotation_ground_from_chassis(*angles))
    zero = np.zeros(4)
    wrench = arm.wrench_on_chassis(qa, zero, zero, rot, *[np.zeros(3)] * 4)
    g = model_gravity()
    f = -arm.total_mass * g * rot[2, :]
    arm_c = arm.com_in_chassis(qa) - arm.mount_in_chassis
    np.testing.assert_allclose(wrench[:3], f, atol=1e-8 * arm.total_mass * g)
    np.testing.assert_allclose(wrench[3:], np.cross(arm_c, f), atol=1e-7 * arm.total_mass * g)
    arm.set_payload(0.001)


def test_wrench_from_observation(arm: ArmModel) -> None:
    rng = np.random.default_rng(5)
    q, qd, qdd, rot, w, v, a, wd = random_state(rng, arm)
    obs = Observation(time=0.0, rotation=rot, angular_velocity=w, linear_velocity=v,
                      accel_body=a, angular_acceleration=wd, arm_q=q, arm_qd=qd,
                      arm_qdd=qdd, payload_mass=420.0)
    got = arm.wrench_from_observation(obs)
    assert arm.payload_mass == 420.0
    np.testing.assert_array_equal(got, arm.wrench_on_chassis(q, qd, qdd, rot, w, v, a, wd))
    arm.set_payload(0.001)


def test_bad_input(arm: ArmModel) -> None:
    z3, z4 = np.zeros(3), np.zeros(4)
    with pytest.raises(ValidationError) as exc:
        arm.wrench_on_chassis(np.zeros(3), z4, z4, np.eye(3), z3, z3, z3, z3)
    assert exc.value.field == "arm q"
    with pytest.raises(ValidationError):
        arm.wrench_on_chassis(z4, z4, z4, np.eye(2), z3, z3, z3, z3)
    with pytest.raises(ValidationError):
        arm.linearise(z4, z4, z4, np.eye(3), np.zeros(2), z3)


def _planar(arm: ArmModel, q, qd, qdd, angles, xi, xi_dot):
    rot = np.asarray(rotation_ground_from_chassis(*angles))
    return arm.wrench_on_chassis(q, qd, qdd, rot, [0.0, 0.0, xi[2]], [xi[0], xi[1], 0.0],
                                 [xi_dot[0], xi_dot[1], 0.0], [0.0, 0.0, xi_dot[2]])


def _fd(fun, x, h):
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_linearise_vs_finite_differences(arm: ArmModel, seed: int) -> None:
    rng = np.random.default_rng(seed)
    arm.set_payload(rng.uniform(0.0, 600.0))
    q = rng.uniform(arm.q_min + 0.1, arm.q_max - 0.1)
    qd, qdd = rng.normal(size=4) * 0.5, rng.normal(size=4)
    angles = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi)])
    xi, xi_dot = rng.normal(size=3), rng.normal(size=3)
    rot = np.asarray(rotation_ground_from_chassis(*angles))
    lin = arm.linearise(q, qd, qdd, rot, xi, xi_dot)
    assert isinstance(lin, WrenchLinearisation)
    np.testing.assert_allclose(lin.wrench, _planar(arm, q, qd, qdd, angles, xi, xi_dot),
                               rtol=1e-12, atol=1e-9)
    h = 1e-6
    checks = {
        "d_q": (lin.d_q, _fd(lambda x: _planar(arm, x, qd, qdd, angles, xi, xi_dot), q, h)),
        "d_qd": (lin.d_qd, _fd(lambda x: _planar(arm, q, x, qdd, angles, xi, xi_dot), qd, h)),
        "d_qdd": (lin.d_qdd, _fd(lambda x: _planar(arm, q, qd, x, angles, xi, xi_dot), qdd, h)),
        "d_xi": (lin.d_xi, _fd(lambda x: _planar(arm, q, qd, qdd, angles, x, xi_dot), xi, h)),
        "d_xi_dot": (lin.d_xi_dot,
                     _fd(lambda x: _planar(arm, q, qd, qdd, angles, xi, x), xi_dot, h)),
        "d_orientation": (lin.d_orientation,
                          _fd(lambda x: _planar(arm, q, qd, qdd, x, xi, xi_dot), angles, h)),
    }
    for name, (analytic, numeric) in checks.items():
        assert analytic.shape == numeric.shape, name
        scale = max(1.0, float(np.max(np.abs(numeric))))
        err = float(np.max(np.abs(analytic - numeric)))
        assert err <= 1e-6 * scale, (name, err, scale)
    arm.set_payload(0.001)


def test_linearise_predicts_mujoco(arm: ArmModel, mja: MjArm) -> None:
    """The first-order model of the wrench predicts MuJoCo's mount wrench after a small
    step in every input (second-order residual only)."""
    rng = np.random.default_rng(9)
    q = rng.uniform(arm.q_min + 0.1, arm.q_max - 0.1)
    qd, qdd = rng.normal(size=4) * 0.3, rng.normal(size=4)
    angles, xi, xi_dot = rng.uniform(-0.2, 0.2, 3), rng.normal(size=3), rng.normal(size=3)
    lin = arm.linearise(q, qd, qdd, np.asarray(rotation_ground_from_chassis(*angles)),
                        xi, xi_dot)
    eps = 1e-4
    dq, dqd, dqdd, dang, dxi, dxid = (rng.normal(size=n) * eps for n in (4, 4, 4, 3, 3, 3))
    pred = (lin.wrench + lin.d_q @ dq + lin.d_qd @ dqd + lin.d_qdd @ dqdd
            + lin.d_orientation @ dang + lin.d_xi @ dxi + lin.d_xi_dot @ dxid)
    xi2, xid2 = xi + dxi, xi_dot + dxid
    wrench_mj, _ = mja.inverse(q + dq, qd + dqd, qdd + dqdd,
                               np.asarray(rotation_ground_from_chassis(*(angles + dang))),
                               [0, 0, xi2[2]], [xi2[0], xi2[1], 0], [xid2[0], xid2[1], 0],
                               [0, 0, xid2[2]])
    first_order = np.max(np.abs(pred - lin.wrench))
    assert first_order > 1e-3
    assert np.max(np.abs(pred - wrench_mj)) < 1e-3 * first_order


def test_pinocchio_xml_is_explicit() -> None:
    """The XML handed to pinocchio carries explicit inertials and no geoms."""
    from tipguard.models.arm import arm_mjcf_for_pinocchio

    xml = arm_mjcf_for_pinocchio(default_model_path())
    assert "<geom" not in xml and "freejoint" in xml
    assert xml.count("<inertial") == 6  # slew, boom, jib, telescope, tool, payload
