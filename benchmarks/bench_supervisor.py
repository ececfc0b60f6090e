"""The supervisor step against its floor, as ratios measured in one run on one stream.

A closed-loop run of a scenario (default ``diagonal_reach_turn``, ``tof_mpc`` on its
iteration budget: ``--repeatable``) records the cycles ``Supervisor.step`` saw (the
observation and the nominal command). Then, cycle by cycle and interleaved, so that the
machine's load affects every figure alike:

- the step of fresh supervisors of ``tof_mpc`` (repeatable), ``tof_gradient`` and
  ``passthrough`` on that cycle (wall time of ``Supervisor.step``);
- tof_mpc's floor on the same cycle: the shipped casadi Function evaluated raw on the
  inputs of that cycle's horizon (zero-copy buffers, every node), pinocchio's RNEA
  derivatives at the nodes the controller linearised the arm at, and one OSQP update +
  solve of that cycle's QP (a separate solver instance, set up like the controller's,
  warm-started by its own previous solve). The inputs are those of a recording pass.

The replayed tof_mpc commands are compared bit for bit with those of the recording. A
supervisor whose check latches the stop on the replayed stream (tof_gradient's tracking
check: the recorded machine does not follow its commands) is reset and the count
reported.
On a sample of the recorded QPs the accepted iterates are compared with a cold solve at
tolerance 1e-9: the largest constraint violation (QP units: kN for the load rows, m/s and
rad/s, m/s² and rad/s² for the boxes) and the largest error of the first plan node's
velocities [m/s, rad/s] (what the command is made of).

Run:  python benchmarks/bench_supervisor.py [--cycles 950] [--json F] [--scenario S]
Only ratios mean something on a shared machine; the figures name the versions.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from tipguard.control.mpc import TofMpc
from tipguard.control.presets import repeatable_text
from tipguard.experiments.runner import make_supervisor, run_scenario
from tipguard.experiments.scenario_file import load_scenario

COLD_CYCLES = 20  # left out of the statistics (start-up)
#: the clock of every figure: the process's CPU time, which a shared machine's other
#: jobs do not inflate the way they inflate wall time (wall times are reported too)
CLOCK = time.process_time
REFERENCE_EPS = 1e-9


@dataclass
class Stream:
    """The recorded cycles and the tof_mpc commands sent on them."""

    cycles: list[tuple[Any, Any]] = field(default_factory=list)
    commands: list[np.ndarray] = field(default_factory=list)


@dataclass
class FloorInputs:
    """Per cycle: casadi inputs, RNEA argument triples, the QP and its accepted x."""

    casadi: list[list[np.ndarray]] = field(default_factory=list)
    rnea: list[list[tuple[np.ndarray, ...]]] = field(default_factory=list)
    qps: list[dict[str, Any] | None] = field(default_factory=list)


def repeatable_preset(name: str, folder: Path) -> Path:
    path = folder / f"{name}-repeatable.toml"
    path.write_text(repeatable_text(name), encoding="utf-8")
    return path


def record_stream(scenario: Any, preset: Path, cycles: int) -> Stream:
    """The cycles of a closed-loop run (its first ``cycles``) and its commands."""
    sup = make_supervisor(scenario, preset)
    stream = Stream()
    step = sup.step

    def recording(obs: Any, nominal: Any) -> Any:
        decision = step(obs, nominal)
        if len(stream.cycles) < cycles:
            stream.cycles.append((obs, nominal))
            stream.commands.append(np.concatenate([decision.command.twist,
                                                   decision.command.arm_qd]))
        return decision

    sup.step = recording
    run_scenario(scenario, preset, supervisor=sup, progress=False,
                 duration=cycles * scenario.control_dt)
    return stream


class _RneaRecorder:
    """Stands in for the pinocchio module of an arm: records the arguments of
    ``computeRNEADerivatives`` and forwards every call."""

    def __init__(self, module: Any, sink: list[tuple[np.ndarray, ...]]) -> None:
        self._module, self._sink = module, sink

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)

    def computeRNEADerivatives(self, model: Any, data: Any, q: Any, v: Any,
                               a: Any) -> Any:
        self._sink.append((np.array(q), np.array(v), np.array(a)))
        return self._module.computeRNEADerivatives(model, data, q, v, a)


def record_floor_inputs(scenario: Any, preset: Path, stream: Stream) -> FloorInputs:
    """Replay the stream once through a tof_mpc supervisor, recording what its kernels
    were given."""
    sup = make_supervisor(scenario, preset)
    ctl = sup.controller
    assert isinstance(ctl, TofMpc)
    inputs = FloorInputs()
    casadi_now: list[np.ndarray] = []
    rnea_now: list[tuple[np.ndarray, ...]] = []
    qp_now: list[dict[str, Any]] = []
    loads = ctl.context.loads
    evaluate_many, solve = loads.evaluate_many, ctl.solver.solve

    def evaluating(o: Any, xi: Any, xi_dot: Any, wrench: Any) -> Any:
        casadi_now[:] = [np.ascontiguousarray(np.asarray(v, dtype=float))
                         for v in (o, xi, xi_dot, wrench)]
        return evaluate_many(o, xi, xi_dot, wrench)

    def solving(qp: Any, x0: Any, y0: Any, **kwargs: Any) -> Any:
        res = solve(qp, x0, y0, **kwargs)
        qp_now.append(dict(ax=qp.ax.copy(), q=qp.q.copy(),
                           l=qp.lower.copy(), u=qp.upper.copy(), x0=x0, cold=y0 is None,
                           x=None if res.x is None else res.x.copy(), status=res.status,
                           refined=res.refined, polish=res.polish))
        return res

    loads.evaluate_many, ctl.solver.solve = evaluating, solving
    ctl.context.arm._pin = _RneaRecorder(ctl.context.arm._pin, rnea_now)
    for obs, nominal in stream.cycles:
        casadi_now.clear()
        rnea_now.clear()
        qp_now.clear()
        sup.step(obs, nominal)
        inputs.casadi.append(list(casadi_now))
        inputs.rnea.append(list(rnea_now))
        inputs.qps.append(dict(qp_now[-1]) if qp_now else None)
    return inputs


class Floor:
    """The raw kernels of one tof_mpc cycle, timed separately."""

    def __init__(self, ctl: TofMpc) -> None:
        import osqp

        self.arm = ctl.context.arm
        self.fmap = ctl.context.loads._mapped(ctl.n)
        self.buffer, self.kernel = self.fmap.buffer()
        self.outputs = [np.zeros(self.fmap.nnz_out(j)) for j in range(self.fmap.n_out())]
        for j, out in enumerate(self.outputs):
            self.buffer.set_res(j, memoryview(out))
        st, cfg = ctl.structure, ctl.cfg
        self.prob = osqp.OSQP()
        self.prob.setup(sp.csc_matrix(st.p_upper), np.zeros(st.variables.size),
                        st.a_pattern, -np.full(st.rows.size, 1e30),
                        np.full(st.rows.size, 1e30), warm_starting=True,
                        polishing=cfg.solving.polish, verbose=False,
                        eps_abs=cfg.solving.eps_abs, eps_rel=cfg.solving.eps_rel,
                        max_iter=cfg.solving.max_iter, adaptive_rho=True,
                        adaptive_rho_interval=25, check_termination=10,
                        check_dualgap=False, scaling=10)

    def casadi(self, args: list[np.ndarray]) -> float:
        """Seconds of one raw evaluation of the mapped Function (inputs as recorded:
        (N, 3), (N, 3), (N, 3), (N, 6) row-major = the Function's column-major (3, N)...)."""
        for i, arr in enumerate(args):
            self.buffer.set_arg(i, memoryview(arr))
        t0 = CLOCK()
        self.kernel()
        return CLOCK() - t0

    def rnea(self, triples: list[tuple[np.ndarray, ...]]) -> float:
        pin, model, data = self.arm._pin, self.arm.model, self.arm.data
        t0 = CLOCK()
        for q, v, a in triples:
            pin.computeRNEADerivatives(model, data, q, v, a)
        return CLOCK() - t0

    def osqp(self, qp: dict[str, Any]) -> float:
        t0 = CLOCK()
        self.prob.update(q=qp["q"], l=qp["l"], u=qp["u"], Ax=qp["ax"])
        if qp["cold"]:
            self.prob.warm_start(x=qp["x0"])
        self.prob.solve(raise_error=False)
        return CLOCK() - t0


def timed_step(sup: Any, obs: Any, nominal: Any) -> tuple[float, float, Any]:
    """(CPU seconds, wall seconds, decision) of one step."""
    c0, t0 = CLOCK(), time.perf_counter()
    decision = sup.step(obs, nominal)
    return CLOCK() - c0, time.perf_counter() - t0, decision


def measure(scenario: Any, presets: dict[str, Path | str], stream: Stream,
            inputs: FloorInputs) -> dict[str, Any]:
    """Interleaved, cycle by cycle: each supervisor's step and tof_mpc's floor [ms]."""
    sups = {name: make_supervisor(scenario, p) for name, p in presets.items()}
    floor = Floor(sups["tof_mpc"].controller)
    steps: dict[str, list[float]] = {name: [] for name in sups}
    walls: dict[str, list[float]] = {name: [] for name in sups}
    parts: dict[str, list[float]] = {"casadi": [], "rnea": [], "osqp": []}
    identical = True
    faults = {name: 0 for name in sups}
    for k, (obs, nominal) in enumerate(stream.cycles):
        for name, sup in sups.items():
            cpu, wall, decision = timed_step(sup, obs, nominal)
            steps[name].append(cpu * 1e3)
            walls[name].append(wall * 1e3)
            if decision.level == "fault":
                # a replayed stream is not the machine this controller drives: its
                # tracking check may latch the stop; start again, as after a restart
                faults[name] += 1
                sup.reset()
            if name == "tof_mpc":
                sent = np.concatenate([decision.command.twist, decision.command.arm_qd])
                identical = identical and bool(np.array_equal(sent, stream.commands[k]))
        qp = inputs.qps[k]
        parts["casadi"].append(floor.casadi(inputs.casadi[k]) * 1e3 if inputs.casadi[k]
                               else 0.0)
        parts["rnea"].append(floor.rnea(inputs.rnea[k]) * 1e3)
        parts["osqp"].append(floor.osqp(qp) * 1e3 if qp is not None else 0.0)
    keep = slice(COLD_CYCLES, None)
    return {"steps": {n: np.array(v)[keep] for n, v in steps.items()},
            "walls": {n: np.array(v)[keep] for n, v in walls.items()},
            "parts": {n: np.array(v)[keep] for n, v in parts.items()},
            "identical": identical, "faults": faults}


def accuracy(ctl: TofMpc, inputs: FloorInputs, samples: int) -> dict[str, float]:
    """Accepted iterates against cold solves at ``REFERENCE_EPS`` on a sample."""
    import osqp

    st = ctl.structure
    hard = ctl.hard_rows
    plan_nu = ctl.nu
    solved = [qp for qp in inputs.qps[COLD_CYCLES:] if qp is not None and qp["x"] is not None]
    # the refined solves first (the ones a polish failure left to ADMM), then a spread
    refined = [qp for qp in solved if qp["refined"] or qp["polish"] != 1]
    sample = (refined + solved[:: max(1, len(solved) // samples)])[:samples]
    worst = {"violation": 0.0, "hard_violation": 0.0, "first_velocity_error": 0.0}
    pattern = st.a_pattern
    for qp in sample:
        a = pattern.copy()
        a.data[:] = qp["ax"]
        ax = a @ qp["x"]
        viol = np.maximum(np.maximum(qp["l"] - ax, ax - qp["u"]), 0.0)
        prob = osqp.OSQP()
        prob.setup(sp.csc_matrix(st.p_upper), qp["q"], a, qp["l"], qp["u"], verbose=False,
                   eps_abs=REFERENCE_EPS, eps_rel=REFERENCE_EPS, max_iter=10**6,
                   polishing=True, check_dualgap=False)
        ref = prob.solve(raise_error=False)
        err = float(np.max(np.abs(qp["x"][:plan_nu] - np.asarray(ref.x)[:plan_nu])))
        worst["violation"] = max(worst["violation"], float(viol.max()))
        worst["hard_violation"] = max(worst["hard_violation"], float(viol[hard].max()))
        worst["first_velocity_error"] = max(worst["first_velocity_error"], err)
    worst["samples"] = len(sample)
    worst["solves"] = len(solved)
    worst["refined"] = sum(bool(qp["refined"]) for qp in solved)
    worst["unpolished"] = sum(qp["polish"] != 1 for qp in solved)
    return worst


def stats(cpu: np.ndarray, wall: np.ndarray) -> dict[str, float]:
    return {"step_median_ms": float(np.median(cpu)), "step_p99_ms": float(np.percentile(cpu, 99)),
            "wall_median_ms": float(np.median(wall)), "wall_p99_ms": float(np.percentile(wall, 99))}


def report(result: dict[str, Any], acc: dict[str, float], args: Any) -> dict[str, Any]:
    steps, parts = result["steps"], result["parts"]
    floor = parts["casadi"] + parts["rnea"] + parts["osqp"]
    floor_ms = float(np.median(floor))
    walls = result["walls"]
    mpc = stats(steps["tof_mpc"], walls["tof_mpc"])
    mpc.update(floor_ms=floor_ms, floor_p99_ms=float(np.percentile(floor, 99)),
               floor_parts_median_ms={k: float(np.median(v)) for k, v in parts.items()},
               median_over_floor=mpc["step_median_ms"] / floor_ms,
               p99_over_floor=mpc["step_p99_ms"] / floor_ms,
               commands_identical_to_recording=result["identical"], accuracy=acc)
    grad = stats(steps["tof_gradient"], walls["tof_gradient"])
    bare = stats(steps["passthrough"], walls["passthrough"])
    grad["median_over_passthrough"] = grad["step_median_ms"] / bare["step_median_ms"]
    for name, r in (("tof_mpc", mpc), ("tof_gradient", grad), ("passthrough", bare)):
        r["faults_in_replay"] = result["faults"][name]
    versions = {p: version(p) for p in ("numpy", "scipy", "casadi", "osqp", "pin", "mujoco")}
    return {"scenario": args.scenario, "cycles": int(steps["tof_mpc"].size),
            "python": sys.version.split()[0], "versions": versions,
            "tof_mpc": mpc, "tof_gradient": grad, "passthrough": bare}


def print_report(out: dict[str, Any]) -> None:
    mpc, grad, bare = out["tof_mpc"], out["tof_gradient"], out["passthrough"]
    parts = mpc["floor_parts_median_ms"]
    print(f"{out['scenario']}: {out['cycles']} cycles; " +
          ", ".join(f"{k} {v}" for k, v in out["versions"].items()))
    print(f"{'CPU time [ms]':14s} {'median':>8s} {'p99':>8s}   wall: {'median':>8s} {'p99':>8s}")
    for name, r in (("tof_mpc", mpc), ("tof_gradient", grad), ("passthrough", bare)):
        print(f"{name:14s} {r['step_median_ms']:8.3f} {r['step_p99_ms']:8.3f}         "
              f"{r['wall_median_ms']:8.3f} {r['wall_p99_ms']:8.3f}")
    print(f"{'floor':14s} {mpc['floor_ms']:8.3f} {mpc['floor_p99_ms']:8.3f}  (casadi "
          f"{parts['casadi']:.3f}, rnea {parts['rnea']:.3f}, osqp {parts['osqp']:.3f})")
    print(f"tof_mpc: median {mpc['median_over_floor']:.2f} x floor, p99 "
          f"{mpc['p99_over_floor']:.2f} x floor; commands identical to the recording: "
          f"{mpc['commands_identical_to_recording']}")
    print(f"tof_gradient: {grad['median_over_passthrough']:.2f} x passthrough")
    acc = mpc["accuracy"]
    print(f"accuracy on {acc['samples']} QPs (against eps {REFERENCE_EPS:g}): largest "
          f"violation {acc['violation']:.2e} (hard rows {acc['hard_violation']:.2e}), "
          f"largest first-node velocity error {acc['first_velocity_error']:.2e}; of "
          f"{acc['solves']} solves {acc['refined']} refined after a polish failure, "
          f"{acc['unpolished']} left unpolished")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="diagonal_reach_turn")
    parser.add_argument("--cycles", type=int, default=950)
    parser.add_argument("--samples", type=int, default=60,
                        help="QPs compared with a tight reference solve")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = parser.parse_args()
    import tempfile

    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        mpc_preset = repeatable_preset("tof_mpc", Path(tmp))
        stream = record_stream(scenario, mpc_preset, args.cycles)
        inputs = record_floor_inputs(scenario, mpc_preset, stream)
        presets = {"tof_mpc": mpc_preset, "tof_gradient": "tof_gradient",
                   "passthrough": "passthrough"}
        result = measure(scenario, presets, stream, inputs)
        ctl = make_supervisor(scenario, mpc_preset).controller
    out = report(result, accuracy(ctl, inputs, args.samples), args)
    print_report(out)
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
