"""Embed the tip-over supervisor in your own control loop.

Your stack fills an ``Observation`` from its sensors and sends the command the supervisor
returns. Here the MuJoCo plant stands in for the machine; only the public API is used:
``tipguard.Plant``, ``tipguard.PlantConfig``, ``tipguard.Supervisor``, ``tipguard.Command``.

The operator asks for the paper's hazardous case: the arm swung to the front-left,
the telescope extended with a 300 kg payload, then an abrupt right turn. The loop prints
the lightest wheel as the plant measures it and as the supervisor predicts it.

    python examples/embed_supervisor.py [--controller tof_mpc] [--duration 6]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import tipguard


def nominal_command(t: float) -> tipguard.Command:
    """What the operator asks for at time t [s]: extend, drive, then turn right."""
    extend = 0.25 if 0.5 <= t < 3.0 else 0.0  # [m/s]
    v_x = 1.0 if t >= 0.5 else 0.0  # [m/s]
    psi_dot = -0.6 if t >= 3.5 else 0.0  # [rad/s]
    return tipguard.Command(np.array([v_x, 0.0, psi_dot]), np.array([0.0, 0.0, 0.0, extend]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="tof_mpc", help="preset name or path")
    parser.add_argument("--duration", type=float, default=6.0, help="seconds to run")
    args = parser.parse_args(argv)

    plant = tipguard.Plant(tipguard.PlantConfig(
        scene="flat", payload_mass=300.0, control_dt=0.01,
        arm_q0=(math.radians(45.0), math.radians(15.0), math.radians(-25.0), 0.0),
    ))
    supervisor = tipguard.Supervisor.from_preset(args.controller, *tipguard.load_machine(),
                                                 control_dt=0.01)
    observation = plant.reset()
    lightest_true = math.inf
    changed_steps = 0
    steps = round(args.duration / 0.01)
    for k in range(steps):
        nominal = nominal_command(k * 0.01)
        decision = supervisor.step(observation, nominal)
        observation = plant.step(decision.command)
        loads = plant.ground_truth().wheel_loads  # [N], FL FR RR RL
        lightest_true = min(lightest_true, float(np.min(loads)))
        changed_steps += bool(decision.changed)
        if k % 100 == 0:
            print(f"t = {k * 0.01:4.1f} s  lightest wheel: plant {np.min(loads):7.0f} N, "
                  f"predicted {np.min(decision.predicted_loads):7.0f} N "
                  f"({decision.limiting_wheel}, {decision.level})")
    plant.close()
    print(f"lightest wheel over the run: {lightest_true:.0f} N; "
          f"command changed in {100.0 * changed_steps / steps:.0f} % of the steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
