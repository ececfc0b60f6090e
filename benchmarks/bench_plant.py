"""Plant speed: control steps per second and real-time factor per scene and integrator.

Run:  python benchmarks/bench_plant.py [--steps 1000]

Prints, per configuration, the wall time of ``Plant.step`` (one 10 ms control period of
physics substeps, wheel controller, limits, warning checks and the observation), the
steps per second, the real-time factor (simulated / wall time), the cost of
``ground_truth()`` and of ``reset()`` (which settles the machine for ``settle_time``),
and the cost of a bare ``mj_step`` on the same model (its share of the plant step tells
the MuJoCo time from the Python overhead; on a loaded shared machine all figures rise
together).
"""

from __future__ import annotations

import argparse
import copy
import time

import mujoco
import numpy as np

from tipguard.observation import Command
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

CASES: list[tuple[str, dict]] = [
    ("flat", {}),
    ("slope 15° (Φ)", {"scene": "slope", "slope_phi": 0.2618}),
    ("kerb", {"scene": "kerb"}),
    ("low_friction", {"scene": "low_friction"}),
    ("flat, dt 1 ms", {"timestep": 0.001}),
    ("flat, RK4", {"integrator": "RK4"}),
]


def bench(name: str, overrides: dict, steps: int) -> None:
    cfg = PlantConfig(arm_q0=(0.5, 0.3, -0.8, 0.4), payload_mass=200.0, **overrides)
    plant = Plant(cfg)
    t0 = time.perf_counter()
    plant.reset()
    t_reset = time.perf_counter() - t0
    bare = copy.copy(plant.data)  # the settled state, for the bare-MuJoCo reference
    commands = [
        Command((0.8 * min(1.0, k / 100), 0.0, 0.2 * np.sin(0.01 * k)),
                (0.2 * np.sin(0.02 * k), 0.05, -0.05, 0.05 * np.cos(0.01 * k)))
        for k in range(steps)
    ]
    t0 = time.perf_counter()
    status = "ok"
    try:
        for cmd in commands:
            plant.step(cmd)
    except Exception as exc:  # report, do not hide: a diverging case is a result too
        status = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(200):
        plant.ground_truth()
    t_gt = (time.perf_counter() - t0) / 200
    n_raw = steps * plant.n_substeps
    t0 = time.perf_counter()
    for _ in range(n_raw):  # bare MuJoCo from the same settled state, for reference
        mujoco.mj_step(plant.model, bare)
    raw = (time.perf_counter() - t0) / n_raw
    per_step = wall / steps
    print(f"{name:18s} substeps {plant.n_substeps:2d}  step {per_step * 1e3:6.3f} ms  "
          f"{1.0 / per_step:7.0f} steps/s  RTF {cfg.control_dt / per_step:6.1f}  "
          f"(bare mj_step {raw * 1e6:4.0f} µs = {raw * plant.n_substeps / per_step:4.0%})  "
          f"ground_truth {t_gt * 1e6:4.0f} µs  reset {t_reset * 1e3:4.0f} ms  {status}")
    plant.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    for name, overrides in CASES:
        bench(name, overrides, args.steps)


if __name__ == "__main__":
    main()
