"""The ``payload_estimator`` preset key: a supervisor built with it runs
``tipguard.supervision.estimation.PayloadEstimator`` on the arm joint efforts and predicts the wheel
loads with the estimated payload instead of the declared one.

Checked two ways: the supervisor's predicted loads (declared 0 kg, efforts of a 300 kg
payload) against ``wheel_loads`` evaluated independently with a second arm model that
carries the true 300 kg; and against the same supervisor without the key, which must stay
off by the payload's whole load transfer.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tipguard.control.base import ControllerConfig
from tipguard.control.testing import PointMassArm
from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.observation import Command, Observation
from tipguard.physics.machine import Machine

TRUE_PAYLOAD = 300.0  # [kg]


@pytest.fixture(scope="module")
def shipped():
    from tipguard.models.mjcf import machine_from_model
    from tipguard.physics.arm import ArmModel

    return machine_from_model(), load_arm, ArmModel


def _config(on: bool):
    from tipguard.control.presets import load_preset

    _, cfg = load_preset("passthrough")
    return dataclasses.replace(cfg, payload_estimator=on)


def _observations(truth_arm, n: int):
    """Quasi-static samples at a slowly varying posture, efforts of the true payload."""
    truth_arm.set_payload(TRUE_PAYLOAD)
    zero3, zero4 = np.zeros(3), np.zeros(4)
    for k in range(n):
        s = k / n
        q = np.array([0.3 * np.sin(2 * np.pi * s), 0.5 + 0.3 * s, -0.6 + 0.4 * s, 0.2 + 0.6 * s])
        tau = truth_arm.joint_torques(q, zero4, zero4, np.eye(3), zero3, zero3, zero3, zero3)
        yield Observation(time=0.01 * (k + 1), rotation=np.eye(3), angular_velocity=zero3,
                          linear_velocity=zero3, accel_body=zero3,
                          angular_acceleration=zero3, arm_q=q, arm_qd=zero4, arm_qdd=zero4,
                          payload_mass=0.0, arm_effort=tau)


def test_preset_key_is_validated():
    with pytest.raises(ValidationError) as err:
        ControllerConfig(payload_estimator=1)  # type: ignore[arg-type]
    assert err.value.field == "payload_estimator"


def test_needs_a_pinocchio_arm():
    from tipguard.supervision.supervisor import Supervisor

    with pytest.raises(ValidationError) as err:
        Supervisor(Machine.table1(), PointMassArm(), _config(True))
    assert err.value.field == "payload_estimator"
    # off: the mujoco/pinocchio-free path still works
    assert Supervisor(Machine.table1(), PointMassArm(), _config(False)).estimator is None


def test_estimated_payload_reaches_the_load_prediction(shipped):
    from tipguard.physics.loads import wheel_loads
    from tipguard.physics.state import ChassisState
    from tipguard.supervision.estimation import PayloadEstimator
    from tipguard.supervision.supervisor import Supervisor

    machine, from_model, _ = shipped
    with_est = Supervisor(machine, from_model(), _config(True))
    without = Supervisor(machine, from_model(), _config(False))
    assert isinstance(with_est.estimator, PayloadEstimator)
    truth = from_model()
    stop = Command.stop(4)
    dec = dec0 = None
    for obs in _observations(truth, 300):
        dec = with_est.step(obs, stop)
        dec0 = without.step(obs, stop)
    assert dec is not None and dec0 is not None and dec.fault is None
    est = with_est.estimator.update(obs)
    assert est.converged and abs(est.mass - TRUE_PAYLOAD) < 0.03 * TRUE_PAYLOAD
    # independent evaluation: the true payload's wrench through the load formula
    zero3, zero4 = np.zeros(3), np.zeros(4)
    w = truth.wrench_on_chassis(obs.arm_q, zero4, zero4, np.eye(3), zero3, zero3, zero3, zero3)
    expected = wheel_loads(machine, ChassisState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                           w).total
    np.testing.assert_allclose(dec.predicted_loads, expected, atol=60.0)
    # the declared-payload supervisor misses the payload's load transfer
    assert np.max(np.abs(dec0.predicted_loads - expected)) > 500.0


def test_reset_forgets_the_estimate(shipped):
    from tipguard.supervision.supervisor import Supervisor

    machine, from_model, _ = shipped
    sup = Supervisor(machine, from_model(), _config(True))
    for obs in _observations(from_model(), 100):
        sup.step(obs, Command.stop(4))
    assert sup.estimator.estimate is not None and sup.estimator.estimate.converged
    sup.reset()
    assert sup.estimator.estimate is None
