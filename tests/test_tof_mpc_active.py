"""The active arm of ``tof_mpc_active`` (eqs. A1, A2): the plan moves the arm where the
nominal does not when that raises the lightest wheel load (checked with the numpy load
formula and the arm's RNEA, not the QP's model), returns it to the nominal's posture once
the margin is met again, never past a joint limit, never back against the nominal's
progress and never down to the tool's clearance; path preservation slows a turn along its
own arc; the keys are inert in ``tof_mpc``; in the plant the preset completes more of a
turn at speed, of an unfold on a slope and of a slope crossing with the load slewed
down- and uphill than ``tof_mpc`` with nothing lifted."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_tof_mpc import CRITICAL_Q, MARGINS, cycle_at, kinematic_loop, make_mpc
from tipguard.control.base import CycleMargins
from tipguard.control.mpc import TofMpcConfig
from tipguard.control.presets import load_preset, repeatable_text
from tipguard.errors import ValidationError
from tipguard.experiments.runner import run_scenario
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command
from tipguard.physics.loads import wheel_loads
from tipguard.physics.state import ChassisState
from tipguard.supervision.tool_clearance import tool_height

ACTIVE = {"arm_free": True, "w_arm_posture": (100.0,) * 4}
#: a slow straight drive, the arm still: the chassis task the free arm keeps going
DRIVE = Command([0.2, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def models():
    return machine_from_model(), load_arm()


def static_loads(mpc, q) -> np.ndarray:
    """Wheel loads of the machine at rest, level, arm at q (numpy formula + RNEA) [N]."""
    z = np.zeros(3)
    w = mpc.context.arm.wrench_on_chassis(np.asarray(q, dtype=float), np.zeros(4), np.zeros(4),
                                          np.eye(3), z, z, z, z)
    return wheel_loads(mpc.context.machine, ChassisState.from_vectors(), w).total


def margins_of(tof_min: float) -> CycleMargins:
    return CycleMargins(np.full(4, tof_min), np.full(4, 2.0 * tof_min), np.zeros(4))


def margin_loop(mpc, q0, tof_mins: list[float], steps: int) -> np.ndarray:
    """The arm's posture after each phase of ``steps`` cycles of ``DRIVE``, TOF_min moved
    per phase (an ideal plant: q integrates the command), (phases, nq)."""
    q, prev = np.array(q0, dtype=float), Command.stop(4)
    postures = []
    for tof_min in tof_mins:
        for _ in range(steps):
            cyc = dataclasses.replace(cycle_at(q, DRIVE, prev, twist=tuple(prev.twist)),
                                      margins=margins_of(tof_min))
            out = mpc.compute(cyc)
            assert out.fault is None, out.fault
            q = q + 0.01 * out.command.arm_qd
            prev = out.command
        postures.append(q.copy())
    return np.array(postures)


def test_the_free_arm_raises_the_lightest_load_that_tof_mpc_can_only_hold(models):
    """A slow drive with the loaded arm over the front-left (RR ≈ 860 N at rest) and
    TOF_min = 1200 N, the arm still in the nominal: tof_mpc sends no arm motion (its hull
    is {0}); the free arm moves, within the joint limits, to a posture whose RR load
    (recomputed at rest) is higher."""
    models[1].set_payload(350.0)
    held = make_mpc(models, tof_min=(1200.0,) * 4, tof_opt=(2400.0,) * 4)
    cmds, _, q_held = kinematic_loop(held, CRITICAL_Q, DRIVE, 60)
    assert np.all(cmds == 0.0) and np.array_equal(q_held, CRITICAL_Q)
    free = make_mpc(models, tof_min=(1200.0,) * 4, tof_opt=(2400.0,) * 4, **ACTIVE)
    cmds, _, q_end = kinematic_loop(free, CRITICAL_Q, DRIVE, 200)
    assert np.abs(cmds).max() > 0.05
    before, after = static_loads(free, CRITICAL_Q), static_loads(free, q_end)
    assert before.min() < 1000.0
    assert after.min() > before.min() + 200.0, (before, after)
    arm = models[1]
    assert np.all(q_end >= np.asarray(arm.q_min) - 1e-6)
    assert np.all(q_end <= np.asarray(arm.q_max) + 1e-6)


def test_the_free_arm_returns_to_the_nominal_posture_once_the_margin_is_met(models):
    """On a slow drive, the margin raised (TOF_min 1200 N) moves the arm away from its
    posture; back at a margin the posture meets (300 N) the posture return (eq. A2) takes
    it back to where the nominal (the arm still) left it, once every wheel has been clear
    of TOF_opt for the risk hold (eq. A3)."""
    models[1].set_payload(350.0)
    mpc = make_mpc(models, **ACTIVE)
    away, back = margin_loop(mpc, CRITICAL_Q, [1200.0, 300.0], 400)
    moved = np.abs(away - CRITICAL_Q).max()
    assert moved > 0.05
    assert np.abs(back - CRITICAL_Q).max() < 0.1 * moved


def test_without_a_posture_weight_the_free_arm_stays_where_it_went(models):
    """Eq. A2 is what brings the arm back: with w_arm_posture = 0 it stays away."""
    models[1].set_payload(350.0)
    mpc = make_mpc(models, arm_free=True)
    away, back = margin_loop(mpc, CRITICAL_Q, [1200.0, 300.0], 250)
    assert np.abs(away - CRITICAL_Q).max() > 0.05
    assert np.abs(back - CRITICAL_Q).max() > 0.5 * np.abs(away - CRITICAL_Q).max()


def test_the_free_arm_does_not_undo_what_the_nominal_asked_of_a_joint(models):
    """The telescope extended by the nominal (P > 0) and then left still: with the margin
    raised the free arm may retract it (which raises RR) only back to the nominal's own
    posture, which it is at, so it stays; the joints the nominal never moved may move."""
    models[1].set_payload(350.0)
    mpc = make_mpc(models, tof_min=(1200.0,) * 4, tof_opt=(2400.0,) * 4, **ACTIVE)
    mpc.nominal_progress = np.array([0.0, 0.0, 0.0, 0.3])
    mpc._nominal_qd = np.zeros(4)
    q, prev = CRITICAL_Q.copy(), Command.stop(4)
    for _ in range(150):
        out = mpc.compute(cycle_at(q, DRIVE, prev, twist=tuple(prev.twist)))
        assert out.fault is None, out.fault
        q, prev = q + 0.01 * out.command.arm_qd, out.command
    assert q[3] >= CRITICAL_Q[3] - 1e-9  # never retracted below the nominal's extension
    assert np.abs(q[:3] - CRITICAL_Q[:3]).max() > 0.05  # the others moved


def tool_heights(mpc, steps: int) -> np.ndarray:
    """The tool's height above the ground plane (recomputed from the arm's kinematics,
    not the controller's) after each of ``steps`` cycles of ``DRIVE`` from the critical
    posture (an ideal plant: q integrates the command) [m]."""
    arm, z_c = mpc.context.arm, mpc.context.machine.z_c
    q, prev, heights = CRITICAL_Q.copy(), Command.stop(4), []
    for _ in range(steps):
        out = mpc.compute(cycle_at(q, DRIVE, prev, twist=tuple(prev.twist)))
        assert out.fault is None, out.fault
        q, prev = q + 0.01 * out.command.arm_qd, out.command
        heights.append(tool_height(arm, q, z_c))
    return np.array(heights)


def test_a_free_joint_does_not_take_the_tool_down_to_its_clearance(models):
    """With the margin raised, the free arm lowers the tool (from 0.61 m to 0.37 m) to
    raise the light wheel when no clearance is kept; with a clearance h_c = 0.3 m it
    stops within the band above it (h_c + 0.1 m): eq. C1 would otherwise scale every
    joint's command, those the nominal moves too, once the tool reached h_c."""
    models[1].set_payload(350.0)
    margins = {"tof_min": (1200.0,) * 4, "tof_opt": (2400.0,) * 4}
    free = tool_heights(make_mpc(models, tool_clearance=0.0, **margins, **ACTIVE), 200)
    kept = tool_heights(make_mpc(models, tool_clearance=0.3, **margins, **ACTIVE), 200)
    assert free.min() < 0.38 and free[0] > 0.6
    assert kept.min() >= 0.4 - 2e-3, kept.min()


def test_the_posture_return_never_pulls_a_joint_the_nominal_moves_backwards(models):
    """A slew held while the nominal went on (q ahead of the nominal's posture by
    0.5 rad on the side it has left): once the nominal reverses it, the offset is
    dropped (the return would pull the joint back against the way it is now asked to
    go); while the nominal still moves it the same way, the lag is kept."""
    mpc = make_mpc(models, **ACTIVE)
    for nominal, kept in ((-0.4, 0.5), (0.4, 0.0)):
        mpc.reset()
        mpc.posture_offset = np.array([0.5, 0.0, 0.0, 0.0])
        command = Command([0.0, 0.0, 0.0], [nominal, 0.0, 0.0, 0.0])
        mpc.track_posture(cycle_at(CRITICAL_Q, command, Command.stop(4)))
        assert mpc.posture_offset[0] == pytest.approx(kept)


def test_the_new_keys_at_their_defaults_leave_tof_mpc_bit_identical(models):
    """The shipped tof_mpc with the active and path keys set explicitly to their defaults,
    and with a posture weight that is inert without arm_free, sends the same commands bit
    for bit over a stream that extends the telescope into the margin."""
    _, shipped = load_preset("tof_mpc")
    assert shipped.rows.arm_free is False and shipped.rows.path_preserving is False
    assert not any(shipped.cost.w_arm_posture)
    models[1].set_payload(350.0)
    nominal = Command([0.3, 0.0, 0.1], [0.1, 0.0, 0.0, 0.2])
    runs = []
    for extra in ({}, {"arm_free": False, "path_preserving": False, "w_arm_posture": (0.0,)},
                  {"w_arm_posture": (30.0,) * 4}):
        mpc = make_mpc(models, **extra)
        runs.append(kinematic_loop(mpc, CRITICAL_Q, nominal, 80)[0])
    assert runs[0].any()
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def arm_reaction(mpc, q, eps: float = 1e-3) -> np.ndarray:
    """H = ∂TOF/∂q̈ (4, nq) of the machine at rest, level, arm at q, by finite differences
    of the numpy load formula with the arm's RNEA wrench [N s²/rad, N s²/m]."""
    z = np.zeros(3)
    arm = mpc.context.arm

    def loads(qdd: np.ndarray) -> np.ndarray:
        w = arm.wrench_on_chassis(np.asarray(q, dtype=float), np.zeros(4), qdd, np.eye(3),
                                  z, z, z, z)
        return wheel_loads(mpc.context.machine, ChassisState.from_vectors(), w).total

    base = loads(np.zeros(4))
    return np.array([(loads(eps * np.eye(4)[j]) - base) / eps for j in range(4)]).T


def free_commands(mpc, steps: int) -> np.ndarray:
    """The arm commands (steps, nq) of ``steps`` cycles of ``DRIVE`` from the critical
    posture at rest (an ideal plant: q integrates the command)."""
    q, prev, seen = CRITICAL_Q.copy(), Command.stop(4), []
    for _ in range(steps):
        out = mpc.compute(cycle_at(q, DRIVE, prev, twist=tuple(prev.twist)))
        assert out.fault is None, out.fault
        q, prev = q + 0.01 * out.command.arm_qd, out.command
        seen.append(prev.arm_qd.copy())
    return np.array(seen)


def test_below_the_deep_floor_no_free_joint_starts_whose_reaction_unloads_the_wheel(models):
    """With TOF_min = 5 kN the rear-right wheel (≈ 0.9 kN at rest, 1.3 kN in the plan)
    is below its deep floor (0.3 × 5 kN): the free arm starts only joints whose reaction
    (H from the numpy formula and the arm's RNEA, not the QP's model) does not take load
    off it (eq. A4) — here the tilt, whose posture raises it too; the same machine
    without the deep tier (no floor: A4 off) also starts joints that unload it."""
    models[1].set_payload(350.0)
    margins = {"tof_min": (5000.0,) * 4, "tof_opt": (10000.0,) * 4}
    mpc = make_mpc(models, **margins, deep_floor_fraction=0.3, **ACTIVE)
    h_rr = arm_reaction(mpc, CRITICAL_Q)[2]
    moved = free_commands(mpc, 30)
    assert np.abs(moved).max() > 0.01  # the free arm does act
    assert np.all(moved * h_rr[None, :] >= -1e-9), (h_rr, moved[-1])
    without = free_commands(make_mpc(models, **margins, deep_floor_fraction=0.0, **ACTIVE),
                            30)
    assert np.any(without * h_rr[None, :] < -1e-3), (h_rr, without[-1])


def test_the_active_preset_is_tof_mpc_with_the_arm_free():
    _, base = load_preset("tof_mpc")
    _, active = load_preset("tof_mpc_active")
    assert active.rows.arm_free and np.all(np.asarray(active.cost.w_arm_posture) > 0.0)
    assert active.rows.selective  # the chassis stays selective
    assert active.horizon == base.horizon and active.faults == base.faults


@pytest.mark.parametrize(("key", "value"), [("w_arm_posture", -1.0), ("arm_free", "yes"),
                                            ("path_preserving", 1)])
def test_bad_active_keys_are_rejected_by_name(key, value):
    with pytest.raises(ValidationError, match=key):
        TofMpcConfig(**MARGINS, **{key: value})


@pytest.mark.slow
@pytest.mark.parametrize(("name", "gain"), [("turn_at_speed", 0.08),
                                            ("downhill_unfold", 0.05),
                                            ("slope_crossing_slew", 0.03)])
def test_the_active_preset_completes_more_than_tof_mpc_with_nothing_lifted(name, gain,
                                                                          tmp_path):
    """In the plant (lift-off from the contact forces), both on the solver's iteration
    budget (repeatable): the free arm keeps more of the task going than tof_mpc (a turn
    at speed with the loaded boom out sideways: 99 % against 85 %; unfolding on a
    downhill slope: 60 % against 51 %; crossing a slope while slewing the load down-
    and back uphill, the free joints keeping the light uphill wheel loaded and the tool
    clear of the ground, so the slew back is not held: 94 % against 88 %), and lifts
    nothing."""
    summaries = []
    for preset in ("tof_mpc", "tof_mpc_active"):
        path = tmp_path / f"{preset}.toml"
        path.write_text(repeatable_text(preset))
        summaries.append(run_scenario(name, path, progress=False).summary)
    held, active = summaries
    for s in (held, active):
        assert not s["lifted"] and not s["tipped"] and not s["plant_error"], s
    assert active["completion"] > held["completion"] + gain, (held["completion"],
                                                              active["completion"])


def test_path_preservation_slows_a_turn_along_its_own_line(models):
    """A turn at 1.2 m/s and −0.5 rad/s with the loaded arm over the front-left and a
    margin above its loads: per-component limiting slows the yaw rate and keeps the
    speed (a wider arc); with ``path_preserving`` every command is λ × the nominal twist
    (the arc radius v_x / |ψ̇| recomputed from the components) with 0 ≤ λ ≤ 1."""
    models[1].set_payload(350.0)
    nominal = Command([1.2, 0.0, -0.5], [0.0, 0.0, 0.0, 0.0])
    twists = {}
    for path in (False, True):
        mpc = make_mpc(models, tof_min=(1000.0,) * 4, tof_opt=(2000.0,) * 4,
                       path_preserving=path)
        prev, seen = nominal, []
        for _ in range(40):
            out = mpc.compute(cycle_at(CRITICAL_Q, nominal, prev, twist=tuple(prev.twist)))
            assert out.fault is None, out.fault
            prev = out.command
            seen.append(prev.twist.copy())
        twists[path] = np.array(seen)
    ratio = {p: -t[:, 0] / t[:, 2] for p, t in twists.items()}  # v_x / |ψ̇|: the arc radius
    assert np.abs(twists[False][-1] - nominal.twist).max() > 0.1  # it was limited
    assert ratio[False][-1] > 1.2 * 2.4  # a wider arc than the nominal's 2.4 m
    assert np.allclose(ratio[True], 2.4, rtol=1e-3)  # the a_max clip of a step: ≤ 0.01 %
    lam = twists[True][:, 0] / 1.2
    assert np.all((lam >= 0.0) & (lam <= 1.0)) and lam[-1] < 0.95
    assert np.all(twists[True][:, 1] == 0.0)
