"""Step time of ``Supervisor.step`` per controller: median and p99 over >= 1000 steps.

A realistic moving state: the shipped machine and arm (pinocchio), a 350 kg payload, the
arm slewing from the front towards the front-left while luffing and extending, the
chassis driving and turning on a 6° side slope, so the loads move through the warning
zone and the controllers actually work. The loop is closed kinematically (the arm
posture integrates the supervised command); loads and wrenches come from the models.
The observation carries strut forces (the last predicted loads minus the unsprung weight,
plus 100 N noise), so the measured-load feedback of the presets that use it runs too
(``--no-struts``: without them, the model alone).

Run:  python benchmarks/bench_supervisor.py [--steps 1500] [--only tof_mpc]
      [--no-struts]
Prints a table in ms: wall time of ``step`` (median, p99, max; on a 2-core machine
shared with other jobs p99 includes scheduler noise), the process CPU time per step, and
``ctl`` = ``Decision.solve_time_ms`` (the controller alone, without the supervisor's
checks and load report).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from tipguard.control import CONTROLLERS
from tipguard.control.base import rotation_from_angles
from tipguard.control.testing import make_observation
from tipguard.models import load_arm
from tipguard.observation import Command
from tipguard.supervision.supervisor import Supervisor


def nominal_at(t: float) -> Command:
    twist = [0.6 + 0.3 * math.sin(0.5 * t), 0.0, 0.25 * math.sin(0.8 * t)]
    arm = [0.25 * math.cos(0.4 * t), 0.08 * math.sin(0.6 * t), -0.1 * math.sin(0.5 * t),
           0.12 * math.sin(0.3 * t)]
    return Command(twist, arm)


def run(name: str, steps: int, machine, arm, struts: bool = True) -> dict[str, float]:
    import dataclasses

    sup = Supervisor.from_preset(name, machine=machine, arm=arm)
    rng = np.random.default_rng(0)
    strut = np.full(4, 6000.0)
    q = np.array([0.2, 0.35, -0.5, 0.3])
    prev = Command.stop(4)
    psi = 0.0
    wall, cpu, solve, levels = [], [], [], {}
    for k in range(steps + 20):
        t = 0.01 * k
        rot = rotation_from_angles(math.radians(6.0), 0.0, psi)
        obs = make_observation(t, rotation=rot, twist=prev.twist, arm_q=q, arm_qd=prev.arm_qd,
                               payload_mass=350.0)
        if struts:
            obs = dataclasses.replace(obs, strut_force=strut + rng.normal(0.0, 100.0, 4))
        t0, c0 = time.perf_counter(), time.process_time()
        d = sup.step(obs, nominal_at(t))
        t1, c1 = time.perf_counter(), time.process_time()
        if k >= 20:  # skip the cold start
            wall.append((t1 - t0) * 1e3)
            cpu.append((c1 - c0) * 1e3)
            solve.append(d.solve_time_ms)
            levels[d.level] = levels.get(d.level, 0) + 1
        q = np.clip(q + 0.01 * d.command.arm_qd, arm.q_min, arm.q_max)
        psi += 0.01 * d.command.twist[2]
        prev = d.command
        if np.all(np.isfinite(d.predicted_loads)):
            model = d.predicted_loads - np.asarray(d.info.get("load_correction", 0.0))
            strut = model - machine.m_w * machine.g * rot[2, 2]
        if d.level == "fault":
            sup.reset()
    w, c = np.array(wall), np.array(cpu)
    return {"median": float(np.median(w)), "p99": float(np.percentile(w, 99)),
            "max": float(w.max()), "cpu_median": float(np.median(c)),
            "cpu_p99": float(np.percentile(c, 99)), "levels": levels,
            "solve_median": float(np.median(solve)), "solve_p99": float(np.percentile(solve, 99))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--only", default=None, help="one controller name")
    parser.add_argument("--no-struts", action="store_true",
                        help="observations without strut forces (no load feedback)")
    args = parser.parse_args()
    from tipguard.models.mjcf import machine_from_model

    machine, arm = machine_from_model(), load_arm()
    names = [args.only] if args.only else list(CONTROLLERS)
    print(f"Supervisor.step over {args.steps} steps (100 Hz, moving state"
          f"{', no strut forces' if args.no_struts else ', with strut forces'}), times in ms")
    print(f"{'controller':15s} {'median':>8s} {'p99':>8s} {'max':>8s} {'cpu p50':>8s} "
          f"{'cpu p99':>8s} {'ctl p50':>8s} {'ctl p99':>8s}  levels")
    for name in names:
        r = run(name, args.steps, machine, arm, struts=not args.no_struts)
        print(f"{name:15s} {r['median']:8.3f} {r['p99']:8.3f} {r['max']:8.3f} "
              f"{r['cpu_median']:8.3f} {r['cpu_p99']:8.3f} {r['solve_median']:8.3f} "
              f"{r['solve_p99']:8.3f}  {r['levels']}")


if __name__ == "__main__":
    main()
