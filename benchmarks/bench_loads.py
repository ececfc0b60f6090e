"""Speed of the analytic wheel loads, batched and single-state, numpy and casadi.

Run: python benchmarks/bench_loads.py [--n 100000] [--repeats 7]

Prints medians over ``--repeats`` runs. One "wheel-load evaluation" = one wheel of one
state, so a batch of n states is 4 n evaluations; states/s are printed as well. The
batched figure is given twice: totals only (``terms`` computed lazily, not touched) and
totals + the (n, 4, 11) terms array. If ``tipguard.physics.force_angle`` /
``tipguard.physics.moments``
are importable, Force-Angle and TOM/ITOM are timed on the same inputs, each also as a
ratio of its time to ``wheel_loads``'s.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable

import numpy as np
from timing import repeat_times

from tipguard import (
    ChassisState,
    Machine,
    build_load_function,
    wheel_load_jacobians,
    wheel_loads,
)
from tipguard.physics.cost import sigma_gradients

BEST: dict[str, float] = {}


def median_s(fun: Callable[[], object], repeats: int, inner: int = 1, key: str = "") -> float:
    """Median wall time of one call [s] (each repeat runs ``inner`` calls).

    The best repeat is kept in ``BEST[key]`` (the machine is shared; the median is the
    figure, the best shows how much of it is contention).
    """
    times = repeat_times(fun, repeats, inner)
    if key:
        BEST[key] = min(times)
    return statistics.median(times)


def random_batch(rng: np.random.Generator, n: int) -> tuple[ChassisState, np.ndarray]:
    state = ChassisState(
        phi=rng.uniform(-0.4, 0.4, n),
        theta=rng.uniform(-0.4, 0.4, n),
        psi=rng.uniform(-np.pi, np.pi, n),
        vx=rng.uniform(-2, 2, n),
        vy=rng.uniform(-1, 1, n),
        psi_dot=rng.uniform(-1, 1, n),
        vx_dot=rng.uniform(-2, 2, n),
        vy_dot=rng.uniform(-2, 2, n),
        psi_ddot=rng.uniform(-2, 2, n),
    )
    wrench = np.concatenate([rng.uniform(-2e4, 2e4, (n, 3)), rng.uniform(-3e4, 3e4, (n, 3))], 1)
    return state, wrench


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=100_000, help="batch size [states]")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--single", type=int, default=2000, help="calls per single repeat")
    args = parser.parse_args()
    n, repeats = args.n, args.repeats

    machine = Machine.table1(inertia=[[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]])
    rng = np.random.default_rng(0)
    state, wrench = random_batch(rng, n)
    single_state = ChassisState(
        phi=0.1, theta=-0.05, psi=0.7, vx=1.0, vy=0.2, psi_dot=0.3,
        vx_dot=0.4, vy_dot=-0.1, psi_ddot=0.2,
    )  # fmt: skip
    single_wrench = wrench[0].copy()

    print(f"tipguard wheel-load benchmark: batch of n = {n} states, median of {repeats}")
    print("(1 evaluation = 1 wheel of 1 state; a batch is 4 n evaluations)\n")

    t_tot = median_s(lambda: wheel_loads(machine, state, wrench), repeats, key="tot")
    t_terms = median_s(lambda: wheel_loads(machine, state, wrench).terms, repeats, key="terms")
    print(
        f"wheel_loads batched, totals   : {t_tot * 1e3:8.2f} ms  "
        f"{4 * n / t_tot:12.3e} evaluations/s  {n / t_tot:10.3e} states/s"
        f"  (best {BEST['tot'] * 1e3:.2f} ms)"
    )
    print(
        f"wheel_loads batched, + terms  : {t_terms * 1e3:8.2f} ms  "
        f"{4 * n / t_terms:12.3e} evaluations/s  {n / t_terms:10.3e} states/s"
        f"  (best {BEST['terms'] * 1e3:.2f} ms)"
    )
    t_one = median_s(
        lambda: wheel_loads(machine, single_state, single_wrench), repeats, args.single
    )
    t_one_terms = median_s(
        lambda: wheel_loads(machine, single_state, single_wrench).terms, repeats, args.single
    )
    print(f"wheel_loads single state      : {t_one * 1e6:8.2f} µs  (terms included: "
          f"{t_one_terms * 1e6:.2f} µs)")  # fmt: skip
    t_state = median_s(lambda: ChassisState(0.1, -0.05, 0.7, 1.0, 0.2, 0.3), repeats, args.single)
    print(f"ChassisState construction     : {t_state * 1e6:8.2f} µs")
    t_jac = median_s(lambda: wheel_load_jacobians(machine, state, wrench), repeats)
    print(f"wheel_load_jacobians batched  : {t_jac * 1e3:8.2f} ms  ({n / t_jac:10.3e} states/s)")
    t_grad = median_s(
        lambda: sigma_gradients(machine, single_state, single_wrench, 3000.0), repeats, args.single
    )
    print(f"sigma_gradients single state  : {t_grad * 1e6:8.2f} µs")

    f = build_load_function(machine)
    o = np.array([0.1, -0.05, 0.7])
    xi = np.array([1.0, 0.2, 0.3])
    xd = np.array([0.4, -0.1, 0.2])
    t_ca = median_s(lambda: f(o, xi, xd, single_wrench), repeats, args.single)
    print(f"casadi 'tof' + Jacobians      : {t_ca * 1e6:8.2f} µs per call (DM in/out)")
    m = min(n, 10_000)
    fm = f.map(m)
    big = [np.ascontiguousarray(a[:m].T) for a in (state.orientation, state.xi, state.xi_dot)]
    big.append(np.ascontiguousarray(wrench[:m].T))
    t_map = median_s(lambda: fm(*big), max(3, repeats // 2))
    print(f"casadi map({m}) + Jacobians : {t_map * 1e3:8.2f} ms  "
          f"{4 * m / t_map:12.3e} evaluations/s")  # fmt: skip

    print()
    try:
        from tipguard.physics.force_angle import force_angle_for_machine
    except ImportError as exc:
        print(f"Force-Angle: not available ({exc})")
    else:
        t_fa = median_s(lambda: force_angle_for_machine(machine, state, wrench), repeats)
        t_fa1 = median_s(
            lambda: force_angle_for_machine(machine, single_state, single_wrench),
            repeats,
            args.single,
        )
        print(f"Force-Angle batched           : {t_fa * 1e3:8.2f} ms  "
              f"({t_fa / t_tot:.2f}× wheel_loads totals)")  # fmt: skip
        print(f"Force-Angle single state      : {t_fa1 * 1e6:8.2f} µs  "
              f"({t_fa1 / t_one:.2f}× wheel_loads)")  # fmt: skip
    try:
        from tipguard.physics.moments import tipover_moments
    except ImportError as exc:
        print(f"TOM/ITOM: not available ({exc})")
    else:
        t_it = median_s(lambda: tipover_moments(machine, state, wrench), repeats)
        t_it1 = median_s(
            lambda: tipover_moments(machine, single_state, single_wrench), repeats, args.single
        )
        print(f"TOM/ITOM batched              : {t_it * 1e3:8.2f} ms  "
              f"({t_it / t_tot:.2f}× wheel_loads totals)")  # fmt: skip
        print(f"TOM/ITOM single state         : {t_it1 * 1e6:8.2f} µs  "
              f"({t_it1 / t_one:.2f}× wheel_loads)")  # fmt: skip


if __name__ == "__main__":
    main()
