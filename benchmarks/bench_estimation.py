"""Payload estimation and uncertainty margins: speed and accuracy figures.

Run: python benchmarks/bench_estimation.py [--closed-loop] [--n 2000]

Prints
1. µs per ``PayloadEstimator.update`` (and the regressor alone), ms per
   ``margin_for_uncertainty`` with the campaign bounds;
2. against the MuJoCo plant (400 kg set, 280 kg declared = −30 %, COM offset
   (0.05, 0.03, −0.05) m, arm slewing/lifting/tilting/extending): mass and COM error over
   time, time to converge, residual RMS; the same with a still arm (static only);
3. the wheel-load prediction error [N] of the analytic model (THE load formula with the
   pinocchio wrench) against the plant's contact loads, with the declared payload and
   with the estimate;
4. the campaign-default margins Δ_i [N] for a few postures;
5. with ``--closed-loop``: scenario ``overreach_pickup`` (750 kg picked, declared 525 kg)
   with the tof_mpc supervisor, with and without the estimator
   (``RobustSupervisor``): lightest ground-truth load, lifted steps, tip-over.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from collections.abc import Callable

import numpy as np
from timing import repeat_times

from tipguard.models import load_arm, load_machine
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command, Observation
from tipguard.physics.arm import ArmModel
from tipguard.physics.loads import wheel_loads
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.supervision.estimation import PayloadEstimator, PayloadEstimatorConfig
from tipguard.supervision.payload_regressor import PayloadRegressor
from tipguard.supervision.uncertainty import (
    UncertaintyBounds,
    margin_breakdown,
    margin_for_uncertainty,
)


def per_call_us(fun: Callable[[], object], n: int, repeats: int = 5) -> float:
    """Median of ``repeats`` × ``n`` calls [µs]."""
    return statistics.median(repeat_times(fun, repeats, n)) * 1e6


def synthetic_observations(arm: ArmModel, n: int, rng: np.random.Generator) -> list:
    out = []
    arm.set_payload(400.0, (0.05, 0.0, -0.05))
    for k in range(n):
        q = np.array([rng.uniform(-1, 1), rng.uniform(-0.3, 1.3), rng.uniform(-2.5, 0.3),
                      rng.uniform(0.05, 1.15)])
        qd, qdd = rng.normal(size=4) * 0.3, rng.normal(size=4) * 0.3
        rot = rotation_ground_from_chassis(*rng.uniform(-0.2, 0.2, 3))
        w, v, a, al = (rng.normal(size=3) * 0.2 for _ in range(4))
        tau = arm.joint_torques(q, qd, qdd, rot, w, v, a, al)
        out.append(Observation(0.01 * k, rot, w, v, a, al, q, qd, qdd, 280.0, tau))
    arm.set_payload(0.0)
    return out


def speed(arm: ArmModel, n: int) -> None:
    rng = np.random.default_rng(0)
    obs = synthetic_observations(arm, n, rng)
    est = PayloadEstimator(arm, PayloadEstimatorConfig(joint_damping=(0.0,) * 4))
    it = iter(obs * 10)
    us = per_call_us(lambda: est.update(next(it)), n, repeats=5)
    reg = PayloadRegressor(arm)
    o = obs[0]
    us_reg = per_call_us(lambda: reg.evaluate_observation(o), n)
    print(f"PayloadEstimator.update: {us:7.1f} µs  (regressor + RNEA part: {us_reg:5.1f} µs)")
    machine = machine_from_model()
    bounds = UncertaintyBounds.campaign_default()
    kw = dict(qd=o.arm_qd, qdd=o.arm_qdd, orientation=(0.1, -0.1, 0.3), xi=(0.5, 0.0, 0.1),
              xi_dot=(0.3, 0.0, 0.05))
    us_m = per_call_us(lambda: margin_for_uncertainty(machine, arm, bounds, o.arm_q, 300.0,
                                                      **kw), max(n // 10, 50))
    print(f"margin_for_uncertainty (campaign bounds, 64 vertices × 4 angles): "
          f"{us_m / 1e3:6.2f} ms")


def plant_run(arm: ArmModel, moving: bool, seconds: float = 5.0, noisy: bool = False) -> dict:
    """Estimator on the plant; ``noisy``: IMU/encoder noise of the plant, a 2° pitch bias
    and 200 N·m (N) effort noise added here (the plant has no effort noise)."""
    from tipguard.simulation.plant import Plant
    from tipguard.simulation.plant_config import PlantConfig

    true_mass, com, declared = 400.0, (0.05, 0.03, -0.05), 280.0
    noise = dict(attitude_noise=math.radians(0.5), gyro_noise=0.005, accel_noise=0.05,
                 joint_noise=0.001, seed=4) if noisy else {}
    plant = Plant(PlantConfig(arm_q0=(0.0, 0.8, -1.0, 0.3), payload_mass=true_mass,
                              payload_com=com, **noise))
    plant.reset()
    plant.set_payload(true_mass, com, declared_mass=declared)
    rng = np.random.default_rng(5)
    bias = rotation_ground_from_chassis(0.0, math.radians(2.0), 0.0)
    cfg = PayloadEstimatorConfig(effort_noise=(200.0,) * 4, max_jerk=math.inf) if noisy \
        else PayloadEstimatorConfig()
    est = PayloadEstimator(arm, cfg)
    machine = machine_from_model()
    rows = []
    errors_declared, errors_estimated = [], []
    for k in range(round(seconds / 0.01)):
        t = 0.01 * k
        qd = ([0.3 * math.sin(1.5 * t), 0.15 * math.sin(t), 0.15 * math.sin(2 * t),
               0.2 * math.cos(t)] if moving else [0.0] * 4)
        obs = plant.step(Command(np.zeros(3), np.array(qd)))
        if noisy:
            obs = dataclasses.replace(obs, rotation=obs.rotation @ bias,
                                      arm_effort=obs.arm_effort + rng.normal(0, 200.0, 4))
        e = est.update(obs)
        gt = plant.ground_truth()
        rows.append((obs.time, e.mass, *e.com_offset, e.mass_std, e.residual_rms))
        state = ChassisState.from_rotation(obs.rotation, obs.twist, obs.twist_dot)
        for mass, com_used, sink in ((declared, (0.0, 0.0, 0.0), errors_declared),
                                     (e.mass, e.com_offset, errors_estimated)):
            arm.set_payload(mass, com_used)
            wrench = arm.wrench_on_chassis(obs.arm_q, obs.arm_qd, obs.arm_qdd, obs.rotation,
                                           obs.angular_velocity, obs.linear_velocity,
                                           obs.accel_body, obs.angular_acceleration)
            tof = np.asarray(wheel_loads(machine, state, wrench).total)
            sink.append(tof - gt.wheel_loads_mean)
    arm.set_payload(0.0)
    plant.close()
    h = np.array(rows)
    err = np.abs(h[:, 1] - true_mass)
    bad = np.flatnonzero(err >= 0.01 * true_mass)
    t_conv = 0.0 if bad.size == 0 else (h[bad[-1] + 1, 0] if bad[-1] + 1 < len(h) else math.inf)
    return dict(hist=h, t_conv=t_conv, com=np.array(com), true_mass=true_mass, est=e,
                err_declared=np.array(errors_declared), err_est=np.array(errors_estimated))


def accuracy(arm: ArmModel) -> None:
    for moving, noisy in ((True, False), (False, False), (True, True)):
        r = plant_run(arm, moving, noisy=noisy)
        h, com, e = r["hist"], r["com"], r["est"]
        label = "moving arm (slew/lift/tilt/extend)" if moving else "still arm (static only)"
        if noisy:
            label += ", NOISY: 0.5° attitude noise + 2° pitch bias, 200 N·m effort noise"
        print(f"\nPlant, 400 kg set, 280 kg declared, COM {tuple(com.tolist())} m — {label}:")
        print("   t [s]   mass [kg]  err [kg]   c_x     c_y     c_z    std_m [kg]  resid [N·m]")
        for t_show in (0.01, 0.1, 0.5, 1.0, 2.0, 3.0, 4.99):
            k = int(np.argmin(np.abs(h[:, 0] - t_show)))
            row = h[k]
            print(f"  {row[0]:6.2f}  {row[1]:9.2f}  {row[1] - 400.0:8.2f}  {row[2]:6.3f}  "
                  f"{row[3]:6.3f}  {row[4]:6.3f}  {row[5]:9.2f}  {row[6]:9.2f}")
        print(f"  time to converge within 1 % (4 kg) and stay: {r['t_conv']:.2f} s; "
              f"final COM error {np.round(e.com_offset - com, 4)} m, "
              f"COM std {np.round(e.com_std, 4)} m; used {e.n_used}, gated {e.n_gated}")
        for name, key in (("declared 280 kg", "err_declared"), ("estimated", "err_est")):
            d = r[key][50:]
            print(f"  load prediction error vs plant ({name:15s}): RMS "
                  f"{np.sqrt(np.mean(d**2)):7.1f} N, max |.| {np.max(np.abs(d)):7.1f} N, "
                  f"per wheel mean {np.round(d.mean(axis=0), 0)} N")


def margins(arm: ArmModel) -> None:
    machine = machine_from_model()
    bounds = UncertaintyBounds.campaign_default()
    print("\nCampaign-default margins Δ_i [N] (FL, FR, RR, RL):")
    cases = [
        ("level, still, 400 kg, boom forward", (0.0, 0.8, -1.0, 0.3), (0, 0, 0), (0,) * 4),
        ("15° side slope, slewed 90°, 700 kg", (1.57, 0.6, -0.8, 1.0), (0.26, 0, 0), (0,) * 4),
        ("5° incline, moving arm, 400 kg", (0.4, 0.6, -0.8, 0.6), (0, 0.087, 0),
         (0.3, 0.1, -0.1, 0.2)),
    ]
    for label, q, o, qd in cases:
        m = 700.0 if "700" in label else 400.0
        r = margin_breakdown(machine, arm, bounds, q, m, qd=qd, orientation=o,
                             xi=(0.5, 0.0, 0.0), xi_dot=(0.2, 0.0, 0.0))
        print(f"  {label:38s} nominal {np.round(r.nominal_loads, 0)}  Δ {np.round(r.total, 0)}"
              f"  (param {np.round(r.parametric, 0)}, delay {np.round(r.delay, 0)}, "
              f"curv. {np.round(r.curvature, 1)}, inertia {np.round(r.inertia, 1)})")
    only = {
        "payload mass ±30 %": UncertaintyBounds(payload_mass_rel=0.3),
        "payload COM ±0.1 m": UncertaintyBounds(payload_com=0.1),
        "chassis mass ±10 %": UncertaintyBounds(chassis_mass_rel=0.1),
        "COM height ±10 %": UncertaintyBounds(com_height_rel=0.1),
        "attitude 2° + 3×0.5°": UncertaintyBounds(attitude_bias=math.radians(2),
                                                  attitude_noise=math.radians(0.5)),
    }
    print("  contribution of each bound alone (case 1):")
    for label, b in only.items():
        r = margin_breakdown(machine, arm, b, cases[0][1], 400.0)
        print(f"    {label:22s} Δ {np.round(r.total, 0)} N")


def closed_loop() -> None:
    from tipguard.experiments.runner import run_scenario
    from tipguard.experiments.scenario_file import load_scenario
    from tipguard.supervision.robust import RobustSupervisor
    from tipguard.supervision.supervisor import Supervisor

    scen = load_scenario("overreach_pickup")
    events = tuple(dataclasses.replace(ev, declared_mass=0.7 * ev.mass)
                   if ev.kind == "payload" else ev for ev in scen.events)
    scen = dataclasses.replace(scen, events=events)
    bounds = UncertaintyBounds.campaign_default()
    print("\nClosed loop, overreach_pickup, 750 kg picked at t = 4 s, declared 525 kg (−30 %),"
          " tof_mpc (TOF_min 2000 N):")
    variants = (("declared only", False, False), ("estimator", True, False),
                ("sized margins", False, True), ("estimator+margins", True, True))
    for label, use_est, use_margin in variants:
        sup = Supervisor.from_preset("tof_mpc", *load_machine(), control_dt=scen.control_dt)
        wrapped = RobustSupervisor(sup, PayloadEstimator(sup.arm) if use_est else None,
                                   uncertainty=bounds if use_margin else None)
        t0 = time.perf_counter()
        res = run_scenario(scen, "tof_mpc", supervisor=wrapped, progress=False)
        loads = res.log["loads"]
        pred = res.log["predicted_loads"]
        after = res.log["time"] >= 4.5
        err = pred[after] - loads[after]
        s = res.summary
        print(f"  {label:18s}: min true load {loads.min():6.0f} N (t ≥ 4.5 s "
              f"{loads[after].min():6.0f} N), tipped "
              f"{res.meta['tipped_time']}, steps < lift threshold "
              f"{int(np.sum(loads < scen.criteria.lift_threshold_n)):3d}, pred. error after "
              f"pickup RMS {np.sqrt(np.nanmean(err**2)):5.0f} N, completion "
              f"{s.get('completion', float('nan')):.3f}, faults "
              f"{int(np.sum(res.log['fault']))}, wall {time.perf_counter() - t0:5.1f} s")
        if use_margin:
            print(f"    last sized TOF_min {np.round(wrapped.last_tof_min, 0)} N")
        if wrapped.estimate is not None:
            e = wrapped.estimate
            print(f"    final estimate {e.mass:.1f} kg ± {e.mass_std:.1f}, COM "
                  f"{np.round(e.com_offset, 3)} m, used {e.n_used}, gated {e.n_gated}, "
                  f"restarts {e.n_restarts}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="calls per timing repeat")
    parser.add_argument("--closed-loop", action="store_true", help="run the mini campaign")
    args = parser.parse_args()
    arm = load_arm()
    speed(arm, args.n)
    accuracy(arm)
    margins(arm)
    if args.closed_loop:
        closed_loop()


if __name__ == "__main__":
    main()
