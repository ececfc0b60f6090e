"""The Supervisor: Decision contents against the numpy load formula, levels, what was
changed, presets, construction errors, and the no-MuJoCo embedding path."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tipguard.control.mpc import TofMpc, TofMpcConfig
from tipguard.control.testing import PointMassArm, make_observation
from tipguard.control.tof_gradient import TofGradientConfig
from tipguard.errors import ValidationError
from tipguard.models import load_arm
from tipguard.observation import Command
from tipguard.physics.loads import TERM_NAMES, WHEEL_NAMES, wheel_loads
from tipguard.physics.machine import Machine
from tipguard.physics.state import ChassisState
from tipguard.supervision.planned_lift import along_the_path
from tipguard.supervision.supervisor import Decision, Supervisor

SAFE_Q = np.array([0.0, 0.3, -0.5, 0.0])
CRITICAL_Q = np.array([0.785, 0.26, -0.44, 0.3])


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def test_decision_loads_match_numpy_formula(models):
    machine, arm = models
    sup = Supervisor(machine, arm, TofGradientConfig())
    prev = Command([0.4, 0.0, 0.1], [0.0, 0.05, 0.0, 0.0])
    sup.step(make_observation(0.0, twist=prev.twist, arm_q=CRITICAL_Q, arm_qd=prev.arm_qd,
                              payload_mass=350.0), prev)
    nominal = Command([0.45, 0.0, 0.12], [0.02, 0.05, 0.0, 0.01])
    obs = make_observation(0.01, twist=prev.twist, arm_q=CRITICAL_Q, arm_qd=prev.arm_qd,
                           payload_mass=350.0)
    previous = sup._previous
    d = sup.step(obs, nominal)
    assert isinstance(d, Decision)
    # independent recomputation: implied accelerations, RNEA wrench, numpy formula
    xi = d.command.twist
    xid = np.clip((xi - previous.twist) / 0.01, -np.asarray(sup.config.a_max),
                  np.asarray(sup.config.a_max))
    qdd = np.clip((d.command.arm_qd - previous.arm_qd) / 0.01, -arm.qdd_max, arm.qdd_max)
    w = arm.wrench_on_chassis(obs.arm_q, d.command.arm_qd, qdd, obs.rotation,
                              [0, 0, xi[2]], [xi[0], xi[1], 0], [xid[0], xid[1], 0],
                              [0, 0, xid[2]])
    ref = wheel_loads(machine, ChassisState.from_rotation(obs.rotation, xi, xid), w)
    assert np.allclose(d.predicted_loads, ref.total, atol=1e-6)
    assert np.allclose(d.margins, ref.total - np.asarray(sup.config.tof_min))
    k = int(np.argmin(d.margins))
    assert d.limiting_wheel == WHEEL_NAMES[k] == "RR"
    order = np.argsort(ref.terms[k])[:3]
    assert [n for n, _ in d.dominant_terms] == [TERM_NAMES[j] for j in order]
    assert np.allclose([v for _, v in d.dominant_terms], ref.terms[k][order])
    assert d.solve_time_ms > 0.0


def test_safe_situation_left_alone(models):
    machine, arm = models
    sup = Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3))
    nominal = Command([0.5, 0.0, 0.05], [0.05, 0.0, 0.0, 0.0])
    t, q = 0.0, SAFE_Q.copy()
    for _ in range(100):
        prev = sup._previous if sup._previous is not None else Command.stop(4)
        d = sup.step(make_observation(t, twist=prev.twist, arm_q=q, arm_qd=prev.arm_qd),
                     nominal)
        q = q + 0.01 * d.command.arm_qd
        t += 0.01
    # after the drives' ramp (a_max, q̈_max): exactly the nominal, level ok, nothing changed
    assert d.level == "ok" and d.changed == {} and d.fault is None
    assert np.allclose(d.command.twist, nominal.twist, atol=1e-6)
    assert np.allclose(d.command.arm_qd, nominal.arm_qd, atol=1e-6)
    assert d.plan is not None and d.plan.shape == (sup.controller.n,)


def test_limit_level_and_changed(models):
    machine, arm = models
    sup = Supervisor(machine, arm, TofMpcConfig(tof_min=(1000.0,) * 4, tof_opt=(2000.0,) * 4,
                                                time_limit_ms=1e3))
    nominal = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.2])  # extend: lowers RR
    t, q = 0.0, CRITICAL_Q.copy()
    levels = []
    for _ in range(60):
        prev = sup._previous if sup._previous is not None else Command.stop(4)
        d = sup.step(make_observation(t, twist=prev.twist, arm_q=q, arm_qd=prev.arm_qd,
                                      payload_mass=350.0), nominal)
        levels.append(d.level)
        q = q + 0.01 * d.command.arm_qd
        t += 0.01
    assert "limit" in levels
    assert "extend" in d.changed and d.changed["extend"] < 0.0
    assert d.limiting_wheel == "RR"
    assert d.margins[2] < sup.config.warn_margin


def test_payload_is_taken_from_the_observation(models):
    machine, arm = models
    sup = Supervisor(machine, arm, "passthrough")
    d0 = sup.step(make_observation(0.0, arm_q=CRITICAL_Q, payload_mass=0.0), Command.stop(4))
    d1 = sup.step(make_observation(0.01, arm_q=CRITICAL_Q, payload_mass=350.0),
                  Command.stop(4))
    # 350 kg more at the tip, slewed to the front-left: FL gains, RR loses
    assert d1.predicted_loads[0] > d0.predicted_loads[0] + 1000.0
    assert d1.predicted_loads[2] < d0.predicted_loads[2] - 1000.0
    g = machine.g
    assert np.isclose(d1.predicted_loads.sum() - d0.predicted_loads.sum(), 350.0 * g, rtol=1e-6)


def test_every_preset_builds_a_supervisor(models):
    from tipguard.control.presets import available_presets

    machine, arm = models
    names = available_presets()
    assert {"tof_mpc", "tof_gradient", "passthrough", "itom_gradient", "fa_scaling"} <= set(names)
    for name in names:
        sup = Supervisor.from_preset(name, machine=machine, arm=arm)
        d = sup.step(make_observation(0.0, arm_q=SAFE_Q), Command.stop(4))
        assert d.level in ("ok", "warn") and d.fault is None, name


def test_construction_errors(models):
    machine, arm = models
    with pytest.raises(ValidationError, match="controller"):
        Supervisor(machine, arm, "no_such_controller")
    with pytest.raises(ValidationError, match="control_dt"):
        Supervisor(machine, arm, "passthrough", control_dt=0.0)
    with pytest.raises(ValidationError, match="controller_or_preset"):
        Supervisor(machine, arm, 42)
    from tipguard.control.base import ControllerContext

    ctl = TofMpc(TofMpcConfig(), ControllerContext(machine, arm, 0.02))
    with pytest.raises(ValidationError, match="control_dt"):
        Supervisor(machine, arm, ctl, control_dt=0.01)
    assert Supervisor(machine, arm, ctl, control_dt=0.02).controller is ctl


def test_point_mass_arm_closed_form():
    """Static: f = −m g r3, m = d × f. Dynamic: the boom-tip acceleration of the closed
    form equals the second finite difference of its position along a trajectory."""
    from tipguard.physics.orientation import rotation_ground_from_chassis

    arm = PointMassArm(mass=500.0)
    rot = rotation_ground_from_chassis(0.1, -0.2, 0.7)
    q = np.array([0.4, 0.5, -0.2, 0.6])
    w = arm.wrench_on_chassis(q, np.zeros(4), np.zeros(4), rot, np.zeros(3), np.zeros(3),
                              np.zeros(3), np.zeros(3))
    assert np.allclose(w[:3], -500.0 * arm.g * rot[2, :])
    d, _, _ = arm._boom(q, np.zeros(4), np.zeros(4))
    assert np.allclose(w[3:], np.cross(d, w[:3]))
    qd, qdd = np.array([0.3, -0.2, 0.1, 0.25]), np.array([0.5, 0.4, -0.3, -0.2])
    h = 1e-4

    def pos(t):
        return arm._boom(q + qd * t + 0.5 * qdd * t * t, qd, qdd)[0]

    fd = (pos(h) - 2 * pos(0.0) + pos(-h)) / h**2
    assert np.allclose(arm._boom(q, qd, qdd)[2], fd, atol=1e-5)


def test_supervisor_path_does_not_import_mujoco():
    code = (
        "import sys, numpy as np\n"
        "import tipguard\n"
        "from tipguard.control.testing import PointMassArm, make_observation\n"
        "sup = tipguard.Supervisor(tipguard.Machine.table1(), PointMassArm(), 'tof_mpc')\n"
        "d = sup.step(make_observation(0.0, arm_q=[0, 0.3, -0.5, 0.0]),\n"
        "             tipguard.Command([0.2, 0, 0], [0, 0, 0, 0]))\n"
        "assert d.fault is None, d.fault\n"
        "assert 'mujoco' not in sys.modules, 'mujoco imported'\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_table1_machine_with_point_mass_arm_runs_every_controller():
    from tipguard.control import CONTROLLERS

    for name in CONTROLLERS:
        sup = Supervisor(Machine.table1(), PointMassArm(), name)
        d = sup.step(make_observation(0.0, arm_q=[0.0, 0.3, -0.5, 0.0]),
                     Command([0.1, 0, 0], [0, 0, 0, 0]))
        assert d.fault is None, (name, d.fault)


def test_estimation_hook_sizes_the_margins(models):
    """With uncertainty bounds the margins grow per cycle (sized_margins) and reach the
    controller; the Decision's margins are relative to the sized TOF_min."""
    from tipguard.supervision.estimation import PayloadEstimator
    from tipguard.supervision.uncertainty import UncertaintyBounds

    machine, arm = models
    sup = Supervisor(machine, arm, "tof_gradient", estimator=PayloadEstimator(arm),
                     uncertainty=UncertaintyBounds.campaign_default())
    d = sup.step(make_observation(0.0, arm_q=SAFE_Q, payload_mass=200.0), Command.stop(4))
    assert d.fault is None
    assert np.all(sup.tof_min > sup.tof_min0 + 100.0)
    assert np.allclose(sup.last_margins.tof_min, sup.tof_min)
    assert np.allclose(sup.last_margins.tof_opt - sup.last_margins.tof_min,
                       sup.tof_opt0 - sup.tof_min0)
    assert np.allclose(d.margins, d.predicted_loads - sup.tof_min)


def test_planned_lift_limits_the_reach_before_the_grip(models):
    """Observation.payload_planned: with 350 kg announced, tof_mpc extends the empty arm
    (slewed to the front-left) only as far as the loads stay above the planned lift's
    margin (0.75 TOF_min by default) *with* the 350 kg on the tool, where without the
    announcement it extends freely; the Decision's predicted loads stay those of the
    empty arm (the numpy formula + RNEA, payload 0). With ``planned_lift = false`` the
    announcement is ignored."""
    machine, arm = models
    margins = {"tof_min": (1000.0,) * 4, "tof_opt": (2000.0,) * 4, "time_limit_ms": 1e3}
    nominal = Command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.2])  # extend: lowers RR
    q_start = np.array([0.785, 0.26, -0.44, 0.0])

    def extend(planned: float, act: bool = True, error: float = 0.0,
               payload: float = 0.0) -> tuple[float, Decision]:
        sup = Supervisor(machine, arm, TofMpcConfig(**margins, planned_lift=act,
                                                    planned_lift_mass_error=error))
        t, q = 0.0, q_start.copy()
        for _ in range(300):
            prev = sup._previous if sup._previous is not None else Command.stop(4)
            d = sup.step(make_observation(t, twist=prev.twist, arm_q=q, arm_qd=prev.arm_qd,
                                          payload_mass=payload, payload_planned=planned),
                         nominal)
            assert d.fault is None, d.fault
            q = q + 0.01 * d.command.arm_qd
            t += 0.01
        return float(q[3]), d

    free, _ = extend(0.0)
    held, last = extend(350.0)
    assert free > 0.55, free  # the empty arm extends (0.2 m/s for 3 s, after the ramp)
    assert held < free - 0.2, (held, free)
    assert extend(350.0, act=False)[0] == pytest.approx(free)  # preset planned_lift = false
    # planned_lift_mass_error: 350 kg ± 20 % plans as 420 kg announced, a shorter reach
    upper = extend(350.0, error=0.2)[0]
    assert upper == pytest.approx(extend(420.0)[0], abs=1e-9) and upper < held - 0.02
    # once the announced 350 kg is on the tool the lift is over, error or not
    on_tool = extend(350.0, payload=350.0)[0]
    assert extend(350.0, error=0.2, payload=350.0)[0] == pytest.approx(on_tool, abs=1e-9)
    # the loads the held pose would have with 350 kg on the tool: RR near TOF_min
    q_held = q_start.copy()
    q_held[3] = held
    arm.set_payload(350.0)
    w = arm.wrench_on_chassis(q_held, np.zeros(4), np.zeros(4), np.eye(3), [0, 0, 0],
                              [0, 0, 0], [0, 0, 0], [0, 0, 0])
    with_load = wheel_loads(machine, ChassisState.from_rotation(np.eye(3), np.zeros(3),
                                                                np.zeros(3)), w).total
    arm.set_payload(0.0)
    assert with_load.min() > 0.75 * 1000.0 - 100.0, with_load
    assert with_load.min() < 1000.0, with_load  # the relaxed margin, not TOF_min
    w0 = arm.wrench_on_chassis(q_held, last.command.arm_qd, np.zeros(4), np.eye(3),
                               [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0])
    empty = wheel_loads(machine, ChassisState.from_rotation(np.eye(3), np.zeros(3),
                                                            np.zeros(3)), w0).total
    assert last.predicted_loads.min() > with_load.min() + 1000.0  # the empty arm's
    assert np.allclose(last.predicted_loads, empty, atol=300.0)


def test_planned_lift_mass_is_the_upper_bound_of_the_declared_uncertainty(models):
    """Supervisor.planned_lift_mass: (1 + max(e_p, e_m)) m + e_m,abs, with the payload
    bounds of the sized margins — the Supervisor's own ``uncertainty`` or a
    RobustSupervisor's — and e_p alone without them."""
    from tipguard.supervision.robust import RobustSupervisor
    from tipguard.supervision.uncertainty import UncertaintyBounds

    machine, arm = models
    plain = Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3,
                                                  planned_lift_mass_error=0.1))
    assert plain.planned_lift_mass(500.0) == pytest.approx(550.0)
    bounds = UncertaintyBounds(payload_mass_rel=0.3, payload_mass_abs=20.0)
    sized = Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3,
                                                  planned_lift_mass_error=0.1),
                       uncertainty=bounds)
    assert sized.planned_lift_mass(500.0) == pytest.approx(1.3 * 500.0 + 20.0)
    looser = Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3,
                                                   planned_lift_mass_error=0.5),
                        uncertainty=bounds)
    assert looser.planned_lift_mass(500.0) == pytest.approx(1.5 * 500.0 + 20.0)
    wrapped = RobustSupervisor(Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3)),
                               uncertainty=bounds)
    assert wrapped.planned_lift_mass(500.0) == pytest.approx(670.0)
    bare = RobustSupervisor(Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3)))
    assert bare.planned_lift_mass(500.0) == pytest.approx(500.0)


def test_planned_lift_judges_a_start_from_rest_with_the_payload_on_the_tool(models):
    """Eq. M4 during a planned lift: nose down a 12° slope with the arm at its forward
    reach, 700 kg on the tool leaves the rear wheels ≈ 500 N (numpy formula + RNEA), and
    a start followed by a stop at ``hold_decel`` would take them below the start floor
    (0.3 TOF_min = 450 N): the machine stays at rest. With the 700 kg only announced,
    the empty machine — rear wheels ≈ 3.7 kN — drives off as without the announcement
    (before, the start was judged with the announced log on the tool and the chassis
    was held: campaign overreach_pickup with ``planned_lift_mass_error``)."""
    from tipguard.physics.orientation import rotation_ground_from_chassis

    machine, arm = models
    rot = rotation_ground_from_chassis(0.0, 0.21, 0.0)
    q = np.array([0.0, 0.26, -0.44, 0.6])
    cfg = TofMpcConfig(tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4, time_limit_ms=1e3,
                       cold_time_limit_ms=1e3, load_feedback=False, tracking_monitor=False,
                       planned_lift=True, start_floor_fraction=0.3,
                       hold_decel=(0.25, 0.25, 0.25))

    def speed_after_1s(planned: float, payload: float) -> tuple[float, np.ndarray]:
        sup = Supervisor(machine, arm, cfg)
        for k in range(100):
            prev = sup._previous if sup._previous is not None else Command.stop(4)
            d = sup.step(make_observation(0.01 * k, rotation=rot, twist=prev.twist, arm_q=q,
                                          payload_mass=payload, payload_planned=planned),
                         Command([0.5, 0.0, 0.0], [0.0] * 4))
            assert d.fault is None, d.fault
        return float(d.command.twist[0]), d.predicted_loads

    held, loads = speed_after_1s(0.0, 700.0)
    assert held == 0.0
    assert 300.0 < loads[2:].min() < 700.0, loads
    free, _ = speed_after_1s(0.0, 0.0)
    lift, loads = speed_after_1s(700.0, 0.0)
    assert free == pytest.approx(0.5, abs=1e-3)
    assert lift == pytest.approx(free, abs=1e-3)
    assert loads[2:].min() > 3000.0, loads


@pytest.mark.parametrize("planned", [float("nan"), float("inf"), -1.0, 1e9])
def test_bad_planned_payload_is_a_fault(models, planned):
    machine, arm = models
    sup = Supervisor(machine, arm, TofMpcConfig(time_limit_ms=1e3))
    d = sup.step(make_observation(0.0, arm_q=SAFE_Q, payload_planned=planned), Command.stop(4))
    assert d.fault is not None
    assert "payload_planned" in d.fault or "not finite" in d.fault, d.fault
    assert d.level == "fault"


def test_planned_lift_moves_the_arm_along_the_nominal_path(models):
    """During a planned lift every joint the nominal moves gets the same share λ of its
    nominal rate — the least-squares fit of the controller's arm command along the
    nominal's direction — within q̈_max of the previous command, a joint the nominal does
    not move stops at its q̈_max, and a command equal to the nominal is left alone."""
    _, arm = models
    dt = 0.01
    step = np.asarray(arm.qdd_max) * dt

    def along(cmd, nominal, previous):
        return along_the_path(cmd, nominal, previous, arm.qdd_max, dt)

    nominal = Command(np.zeros(3), np.array([0.2, -0.1, 0.2, 0.0]))
    controller = Command(np.zeros(3), np.array([0.1, -0.05, 0.02, 0.5 * step[3]]))
    # λ by brute force: the share whose multiple of the nominal is nearest the command
    grid = np.linspace(0.0, 1.0, 100001)
    resid = [np.sum((g * nominal.arm_qd[:3] - controller.arm_qd[:3]) ** 2) for g in grid]
    lam = grid[int(np.argmin(resid))]
    previous = Command(np.zeros(3), np.append(lam * nominal.arm_qd[:3] + 0.001,
                                              0.5 * step[3]))
    out = along(controller, nominal, previous).arm_qd
    np.testing.assert_allclose(out[:3] / nominal.arm_qd[:3], lam, atol=1e-5)
    assert out[3] == 0.0  # the joint the nominal does not move: stopped (within q̈_max)
    # far from the previous command: each joint moves at most q̈_max Δt towards it
    rest = Command(np.zeros(3), np.zeros(4))
    np.testing.assert_allclose(np.abs(along(controller, nominal, rest).arm_qd[:3]),
                               np.minimum(step[:3], lam * np.abs(nominal.arm_qd[:3])))
    same = Command(np.zeros(3), nominal.arm_qd.copy())
    assert along(same, nominal, rest) is same


def test_planned_lift_stops_the_chassis_at_the_operators_rate(models):
    """The controller plans with the announced payload on the tool: nose down a 12°
    slope with 600 kg announced at the arm's forward reach, every brake unloads the rear
    below the planned lift's margin, so the plan brakes only at ``hold_decel`` (here
    0.1 m/s²). The empty machine can take the operator's stop: the supervisor slows at
    the nominal's rate (a_max = 1 m/s², 0.8 m/s → 0 in 0.8 s), each step's loads with
    the payload on the tool (none) ≥ TOF_min. Where those loads would not keep TOF_min
    (the same stop with the 600 kg on the tool), the controller's command stands — and
    the operator's stop is still honoured at ``stop_decel_min``."""
    from tipguard.physics.orientation import rotation_ground_from_chassis

    machine, arm = models
    rot = rotation_ground_from_chassis(0.0, 0.21, 0.0)
    q = np.array([0.0, 0.26, -0.44, 0.6])
    cfg = TofMpcConfig(tof_min=(1500.0,) * 4, tof_opt=(3000.0,) * 4, time_limit_ms=1e3,
                       cold_time_limit_ms=1e3, hold_decel=(0.1, 0.1, 0.1),
                       load_feedback=False, tracking_monitor=False)

    def speeds(planned: float, payload: float) -> np.ndarray:
        sup = Supervisor(machine, arm, cfg)
        sup._previous = Command([0.8, 0.0, 0.0], [0.0] * 4)
        out = []
        for k in range(100):
            prev = sup._previous
            d = sup.step(make_observation(0.01 * k, rotation=rot, twist=prev.twist, arm_q=q,
                                          payload_mass=payload, payload_planned=planned),
                         Command.stop(4))
            assert d.fault is None, d.fault
            out.append(float(d.command.twist[0]))
        return np.array(out)

    free = speeds(0.0, 0.0)  # nothing planned: the empty machine's own plan
    lift = speeds(600.0, 0.0)
    held = speeds(0.0, 600.0)  # the log already on the tool: the controller's plan
    assert lift[79] < 0.02 and lift[-1] < 0.005, (lift[79], lift[-1])
    assert np.all(np.diff(np.concatenate([[0.8], lift])) >= -0.01 - 1e-9)  # ≤ a_max
    np.testing.assert_allclose(lift, free, atol=0.02)
    # the log already on the tool: the plan would brake at hold_decel (0.1 m/s²); the
    # operator's stop is honoured at the declared minimum, stop_decel_min
    assert held[-1] <= 0.8 - cfg.stop_decel_min[0] * 1.0 + 1e-9, held[-1]
    assert held[-1] > lift[-1] + 0.2, held[-1]  # slower than the empty machine
    sup = Supervisor(machine, arm, cfg)
    sup._previous = Command([0.8, 0.0, 0.0], [0.0] * 4)
    own = Command([0.799, 0.0, 0.0], [0.0] * 4)
    obs = make_observation(0.0, rotation=rot, twist=[0.8, 0.0, 0.0], arm_q=q,
                           payload_mass=600.0, payload_planned=800.0)
    sup.arm.set_payload(600.0)
    try:
        kept, loads = sup._stop_before_the_lift(own, Command.stop(4), obs, [0.0, 0.21, 0.0])
        assert kept is own and loads is None
    finally:
        sup.arm.set_payload(0.0)
