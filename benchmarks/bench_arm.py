"""Speed of the arm model: µs per ArmModel call (the MPC calls it ~10× per 10 ms cycle).

Run: python benchmarks/bench_arm.py [--n 5000]
Prints the best of 7 repeats of n calls each (the machine is shared: the minimum
is the least disturbed), for wrench_on_chassis,
wrench_from_observation, linearise and, for reference, the bare pinocchio rnea and
computeRNEADerivatives on the same model.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from timing import repeat_times

from tipguard.models import load_arm
from tipguard.observation import Observation
from tipguard.physics.orientation import rotation_ground_from_chassis


def per_call_us(fun: Callable[[], object], n: int, repeats: int = 7) -> float:
    """Best of ``repeats`` × ``n`` calls [µs]."""
    return min(repeat_times(fun, repeats, n)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=5000)
    n = parser.parse_args().n
    arm = load_arm()
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.q_min, arm.q_max)
    qd, qdd = rng.normal(size=4) * 0.2, rng.normal(size=4) * 0.3
    rot = np.asarray(rotation_ground_from_chassis(0.1, -0.05, 0.7))
    w, v, a, wd = (rng.normal(size=3) for _ in range(4))
    obs = Observation(time=0.0, rotation=rot, angular_velocity=w, linear_velocity=v,
                      accel_body=a, angular_acceleration=wd, arm_q=q, arm_qd=qd,
                      arm_qdd=qdd, payload_mass=300.0)
    xi, xi_dot = np.array([1.0, 0.2, 0.3]), np.array([0.5, -0.2, 0.4])
    qf = np.concatenate([[0, 0, 0], pin.Quaternion(rot).coeffs(), q])
    vf, af = np.concatenate([v, w, qd]), np.concatenate([a, wd, qdd])
    rows = [
        ("wrench_on_chassis", lambda: arm.wrench_on_chassis(q, qd, qdd, rot, w, v, a, wd)),
        ("wrench_from_observation", lambda: arm.wrench_from_observation(obs)),
        ("linearise", lambda: arm.linearise(q, qd, qdd, rot, xi, xi_dot)),
        ("pin.rnea (bare)", lambda: pin.rnea(arm.model, arm.data, qf, vf, af)),
        ("pin.computeRNEADerivatives (bare)",
         lambda: pin.computeRNEADerivatives(arm.model, arm.data, qf, vf, af)),
    ]
    print(f"ArmModel timings, best of 7 × {n} calls (1 process)")
    for name, fun in rows:
        print(f"  {name:36s} {per_call_us(fun, n):8.1f} µs")


if __name__ == "__main__":
    main()
