"""The paper's Section VIII experiment on our plant, a static check and a virtual tilt table.

Three checks of the analytic wheel loads (eqs. 64-111, TOF of eq. 112) against the MuJoCo
plant, all with the chassis parameters read from the robot MJCF
(:func:`tipguard.models.mjcf.machine_from_model`) and the arm wrench ^BM F (eqs. 56, 62) from
the pinocchio arm model (:class:`tipguard.physics.arm.ArmModel`) fed with what the plant's
sensors report (``Observation``; by default the plant's period-mean measurement, so the
accelerations and the ground-truth loads are both means over the 10 ms control period):

1. **Dynamic manoeuvre** (Petrović & Mattila 2022, Section VIII, Figs. 8-11): flat ground,
   the arm slewed π/4 towards the front-left wheel, the authors' joint excitation
   (docs/PHYSICS.md: lift = 20° + 10° sin t, tilt = θ_0 + 15° sin 2t, extension
   = 0.3 + 0.2 sin t m) tracked through the plant's velocity servos (command = derivative
   of the reference + a P correction), while the chassis drives, steers left/right and
   brakes (:class:`ManoeuvreConfig`); with the default 150 kg payload the rear-right
   wheel goes down to ≈ 18 % of its share. Errors (analytic − plant, per wheel) are taken
   over the samples where all four tyres touch the ground — the formula's domain. A
   second, heavier run (the *lift run*, 350 kg) goes on until RR actually lifts, as in
   the paper's Fig. 10. Our serial arm's tool would be 0.1 m below the ground at the
   authors' tilt mean −70°, so θ_0 = −15°; amplitudes and frequencies are theirs.
   The errors are also given with MuJoCo's own mount wrench in place of pinocchio's
   (arm-model error vs load-formula error) and with :func:`out_of_plane_correction`
   (the chassis roll/pitch/heave terms the planar formula leaves out).
2. **Static**: several arm poses and payloads at rest, level and on slopes; error as % of
   the static wheel share (total weight / 4).
3. **Tilt table** (the ISO 22915 idea): gravity is rotated slowly about the table's x axis
   (the ground stays level in MuJoCo's world; the chassis attitude w.r.t. gravity is
   R_x(α) ^W R_BC, eq. 8 with Φ = α), for several arm poses and headings. The analytic
   first-lift-off angle (the root of the lightest analytic load along the ramp, from the
   measured — sprung — chassis attitude) is compared with the plant's (first lasting
   tyre contact loss). The rigid prediction (model only, ground-plane attitude) is
   reported too. At each first single-wheel lift-off (lift run and tilt table) we record
   whether ITOM (Ding et al., :mod:`tipguard.physics.moments`) still reads "stable" (< 0) and
   whether TOF of that wheel had reached its margin (the Fig. 10-11 claim).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.control.base import ControllerConfig
from tipguard.experiments.validation_cases import (
    DEFAULT_STATIC,
    DEFAULT_TILT,
    LIFT_PERSIST_S,
    LIFT_RUN_PAYLOAD,
    TILT_LIFT_PERSIST_S,
    ManoeuvreConfig,
    StaticCase,
    TiltCase,
)
from tipguard.experiments.validation_report import (
    LiftEvent,
    ManoeuvreResult,
    StaticResult,
    TiltResult,
    ValidationReport,
    first_lift,
)
from tipguard.models import load_arm
from tipguard.models.mjcf import machine_from_model
from tipguard.observation import Command
from tipguard.physics.loads import WHEEL_NAMES, wheel_loads
from tipguard.physics.moments import tipover_moments
from tipguard.physics.orientation import rotation_ground_from_chassis
from tipguard.physics.state import ChassisState
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

FloatArray = NDArray[np.float64]


def state_from_observation(obs: Any, rotation: FloatArray | None = None) -> Any:
    """ChassisState (eq. 8 angles, ξ, ξ̇) of an Observation; ``rotation`` overrides ^G R_BC."""
    rot = obs.rotation if rotation is None else rotation
    return ChassisState.from_rotation(rot, obs.twist, obs.twist_dot)


class _Models:
    """Machine, arm and load functions, built once."""

    def __init__(self) -> None:
        self.machine = machine_from_model()
        self.arm = load_arm()
        self.wheel_loads = wheel_loads
        self.tipover_moments = tipover_moments

    def evaluate(self, obs: Any, rotation: FloatArray | None = None,
                 wrench_override: FloatArray | None = None) -> tuple[FloatArray, float, FloatArray]:
        """(analytic loads [N] (4,), ITOM overall [N·m], arm wrench [N, N·m] (6,))."""
        state = state_from_observation(obs, rotation)
        if wrench_override is None:
            if rotation is not None:
                obs = dataclasses.replace(obs, rotation=rotation)
            wrench = self.arm.wrench_from_observation(obs)
        else:
            wrench = wrench_override
        loads = np.asarray(self.wheel_loads(self.machine, state, wrench).total, dtype=float)
        itom = float(self.tipover_moments(self.machine, state, wrench).itom_overall)
        return loads, itom, wrench

    def loads_only(self, obs: Any, wrench: FloatArray,
                   rotation: FloatArray | None = None) -> FloatArray:
        state = state_from_observation(obs, rotation)
        return np.asarray(self.wheel_loads(self.machine, state, wrench).total, dtype=float)


def out_of_plane_correction(machine: Any, obs: Any) -> FloatArray:
    """Equivalent arm wrench [N, N·m] (6,) that adds the chassis terms the planar formula
    drops (diagnostic only: it tells the formula's own error from the plant's).

    Eqs. 52-55 keep the chassis Euler moment and COM acceleration of planar motion only:
    E_p = (I_xz ψ̈ − I_yz ψ̇², I_yz ψ̈ + I_xz ψ̇², ·), a_p = (v̇_x − v_y ψ̇, v̇_y + v_x ψ̇, 0).
    With the full E = I ω̇ + ω × I ω and a = v̇ + ω × v, the right-hand sides of (59)-(61)
    change by Δb1 = ΔE_x − m_BC z_C Δa_y, Δb2 = ΔE_y + m_BC z_C Δa_x, Δb3 = m_BC Δa_z.
    Since b1 ∋ −y_CA f_z − m_x, b2 ∋ x_CA f_z − m_y and b3 ∋ −f_z, the same change is made
    by the wrench Δf_z = −Δb3, Δm_x = −Δb1 − y_CA Δf_z, Δm_y = x_CA Δf_z − Δb2.
    """
    inertia = np.asarray(machine.inertia, dtype=float)
    w = np.asarray(obs.angular_velocity, dtype=float)
    wd = np.asarray(obs.angular_acceleration, dtype=float)
    v = np.asarray(obs.linear_velocity, dtype=float)
    vd = np.asarray(obs.accel_body, dtype=float)
    e_full = inertia @ wd + np.cross(w, inertia @ w)
    r, rd = w[2], wd[2]
    e_planar = np.array([inertia[0, 2] * rd - inertia[1, 2] * r * r,
                         inertia[1, 2] * rd + inertia[0, 2] * r * r, 0.0])
    a_full = vd + np.cross(w, v)
    a_planar = np.array([vd[0] - v[1] * r, vd[1] + v[0] * r, 0.0])
    de, da = e_full - e_planar, a_full - a_planar
    m, zc = machine.m_bc, machine.z_c
    db1 = de[0] - m * zc * da[1]
    db2 = de[1] + m * zc * da[0]
    db3 = m * da[2]
    fz = -db3
    return np.array([0.0, 0.0, fz, -db1 - machine.y_ca * fz, machine.x_ca * fz - db2, 0.0])


def _measurement(kind: str) -> dict[str, str]:
    """``{"measurement": kind}`` if this PlantConfig has the field, else {}."""
    names = {f.name for f in dataclasses.fields(PlantConfig)}
    return {"measurement": kind} if "measurement" in names else {}


def _tof_margin() -> FloatArray:
    return np.asarray(ControllerConfig().tof_min, dtype=float)


def _lift_event(source: str, times: FloatArray, in_contact: NDArray[np.bool_],
                analytic: FloatArray, itom: FloatArray, margin: FloatArray,
                persist: float = LIFT_PERSIST_S) -> LiftEvent | None:
    found = first_lift(times, in_contact, persist)
    if found is None:
        return None
    i, k = found
    below = np.flatnonzero(analytic[: i + 1, k] <= margin[k])
    return LiftEvent(
        source=source, wheel=WHEEL_NAMES[k], time=float(times[i]), itom=float(itom[i]),
        tof_at_lift=float(analytic[i, k]), tof_margin=float(margin[k]),
        tof_first_below_margin=float(times[below[0]]) if below.size else float("nan"),
    )


def run_manoeuvre(config: ManoeuvreConfig | None = None, models: _Models | None = None,
                  progress: bool = False, stop_at_lift: bool = False,
                  source: str = "manoeuvre") -> ManoeuvreResult:
    """Run the Section VIII manoeuvre on scene "flat" (see module docstring).

    ``stop_at_lift``: end the run 0.1 s after the first lift-off (:func:`first_lift`).
    """
    cfg = config if config is not None else ManoeuvreConfig()
    models = models if models is not None else _Models()
    q0, _ = cfg.reference(0.0)
    plant = Plant(PlantConfig(
        scene="flat", payload_mass=cfg.payload_mass, arm_q0=tuple(float(x) for x in q0),
        arm_speed_limit=cfg.arm_speed_limit, arm_accel_limit=cfg.arm_accel_limit,
        settle_time=1.0, control_dt=cfg.control_dt, **_measurement(cfg.measurement),
    ))
    rows: dict[str, list[Any]] = {k: [] for k in (
        "time", "plant", "analytic", "analytic_mj", "analytic_ext", "itom", "in_contact",
        "w_arm", "w_mj", "twist", "other")}
    try:
        obs = plant.reset()
        dt = plant.config.control_dt
        n = round(cfg.duration / dt)
        for i in range(n + 1):
            gt = plant.ground_truth()
            loads, itom, wrench = models.evaluate(obs)
            rows["time"].append(obs.time)
            rows["plant"].append(gt.wheel_loads.copy())
            rows["analytic"].append(loads)
            rows["analytic_mj"].append(models.loads_only(obs, gt.wrench_arm_on_chassis))
            rows["analytic_ext"].append(models.loads_only(
                obs, wrench + out_of_plane_correction(models.machine, obs)))
            rows["itom"].append(itom)
            rows["in_contact"].append(gt.in_contact.copy())
            rows["w_arm"].append(wrench)
            rows["w_mj"].append(gt.wrench_arm_on_chassis.copy())
            rows["twist"].append(obs.twist)
            rows["other"].append(gt.other_contacts)
            if i == n:
                break
            if stop_at_lift and i % 5 == 0:
                found = first_lift(np.asarray(rows["time"]), np.asarray(rows["in_contact"]))
                if found is not None and obs.time > rows["time"][found[0]] + 0.1:
                    break
            t_next = obs.time + dt
            q_ref, qd_ref = cfg.reference(t_next)
            arm_qd = qd_ref + cfg.correction_gain(t_next) * (q_ref - obs.arm_q)
            obs = plant.step(Command(cfg.twist(obs.time), arm_qd))
            if progress and i % 200 == 0:
                print(f"  manoeuvre t = {obs.time:5.2f} s", flush=True)
    finally:
        plant.close()
    arr = {k: np.asarray(v) for k, v in rows.items()}
    result = ManoeuvreResult(
        time=arr["time"], plant=arr["plant"], analytic=arr["analytic"],
        analytic_mj_wrench=arr["analytic_mj"], analytic_extended=arr["analytic_ext"],
        itom=arr["itom"],
        in_contact=arr["in_contact"].astype(bool), wrench_arm=arr["w_arm"],
        wrench_mj=arr["w_mj"], twist=arr["twist"], other_contacts=arr["other"].astype(int),
    )
    result.lift = _lift_event(source, result.time, result.in_contact, result.analytic,
                              result.itom, _tof_margin())
    return result


def run_static(cases: tuple[StaticCase, ...] = DEFAULT_STATIC, models: _Models | None = None,
               settle_time: float = 2.0) -> StaticResult:
    """Analytic vs plant loads at rest for each case (after ``settle_time`` [s])."""
    models = models if models is not None else _Models()
    plant_rows, analytic_rows, shares = [], [], []
    for case in cases:
        plant = Plant(PlantConfig(
            scene="flat", payload_mass=case.payload_mass, arm_q0=case.arm_q,
            slope_phi=case.slope_phi, slope_theta=case.slope_theta, heading=case.heading,
            settle_time=settle_time,
        ))
        try:
            obs = plant.reset()
            gt = plant.ground_truth()
        finally:
            plant.close()
        loads, _, _ = models.evaluate(obs)
        plant_rows.append(gt.wheel_loads.copy())
        analytic_rows.append(loads)
        mass = models.machine.m_bc + 4 * models.machine.m_w + models.arm.total_mass
        shares.append(mass * models.machine.g / 4.0)
    return StaticResult(cases, np.array(plant_rows), np.array(analytic_rows), np.array(shares))


def rigid_lift_angle(models: _Models, case: TiltCase, alpha_max: float = 0.8) -> float:
    """First-lift-off table angle of the rigid model [rad]: the root in α of the lightest
    analytic load with ^G R_BC = R_x(α) R_z(ψ) (eq. 8, Φ = α, Θ = 0) at rest (bisection).
    NaN if no wheel unloads below ``alpha_max``."""
    arm = models.arm
    arm.set_payload(case.payload_mass)
    z3, z4 = np.zeros(3), np.zeros(4)

    def lightest(alpha: float) -> float:
        rot = np.asarray(rotation_ground_from_chassis(alpha, 0.0, case.heading))
        wrench = arm.wrench_on_chassis(np.asarray(case.arm_q), z4, z4, rot, z3, z3, z3, z3)
        state = ChassisState(phi=alpha, theta=0.0, psi=case.heading)
        return float(np.min(models.wheel_loads(models.machine, state, wrench).total))

    lo, hi = 0.0, alpha_max
    if lightest(lo) <= 0.0:
        return 0.0
    if lightest(hi) > 0.0:
        return float("nan")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lightest(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def _crossing(alpha: FloatArray, values: FloatArray) -> float:
    """First α where ``values`` reaches ≤ 0 (linear interpolation), NaN if never."""
    below = np.flatnonzero(values <= 0.0)
    if below.size == 0:
        return float("nan")
    i = int(below[0])
    if i == 0:
        return float(alpha[0])
    a0, a1, v0, v1 = alpha[i - 1], alpha[i], values[i - 1], values[i]
    return float(a0 + (a1 - a0) * v0 / (v0 - v1)) if v0 != v1 else float(a1)


def run_tilt(case: TiltCase, models: _Models | None = None, rate_deg_s: float = 1.0,
             lead_deg: float | None = None, overshoot_deg: float = 1.0, source: str = "tilt",
             ) -> TiltResult:
    """Tilt-table run: start at α = 0 (or ``lead_deg`` below the rigid prediction, settled
    there), ramp α at ``rate_deg_s`` until the plant has lost a contact for good
    (:data:`TILT_LIFT_PERSIST_S`) + ``overshoot_deg``.

    The gravity of the plant's model is rotated: g_W = −g R_x(−α) e_z; the chassis attitude
    w.r.t. gravity is R_x(α) ^W R_BC; loads are normal to the (level) ground.
    """
    models = models if models is not None else _Models()
    margin = _tof_margin()
    rigid = rigid_lift_angle(models, case)
    limit = math.radians(35.0)
    start = 0.0
    if lead_deg is not None and np.isfinite(rigid):
        start = max(0.0, rigid - math.radians(lead_deg))
    plant = Plant(PlantConfig(scene="flat", payload_mass=case.payload_mass,
                              arm_q0=case.arm_q, heading=case.heading, settle_time=1.5))
    g = float(np.linalg.norm(plant.model.opt.gravity))

    def set_alpha(alpha: float) -> None:
        tilt = rotation_ground_from_chassis(-alpha, 0.0, 0.0)
        plant.model.opt.gravity[:] = -g * (tilt @ np.array([0.0, 0.0, 1.0]))

    alphas, plant_loads, analytic, itoms, contact, times = [], [], [], [], [], []
    try:
        set_alpha(start)
        obs = plant.reset()
        dt = plant.config.control_dt
        rate = math.radians(rate_deg_s)
        alpha, lifted_at = start, None
        stop = Command.stop(plant.n_arm)
        while alpha < limit:
            gt = plant.ground_truth()
            rot = rotation_ground_from_chassis(alpha, 0.0, 0.0) @ obs.rotation
            loads, itom, _ = models.evaluate(obs, rotation=rot)
            alphas.append(alpha)
            plant_loads.append(gt.wheel_loads.copy())
            analytic.append(loads)
            itoms.append(itom)
            contact.append(gt.in_contact.copy())
            times.append(obs.time)
            if lifted_at is None and first_lift(np.asarray(times), np.asarray(contact),
                                                TILT_LIFT_PERSIST_S):
                lifted_at = alpha
            if lifted_at is not None and alpha > lifted_at + math.radians(overshoot_deg):
                break
            alpha += rate * dt
            set_alpha(alpha)
            obs = plant.step(stop)
    finally:
        plant.close()
    a = np.asarray(alphas)
    pl, an = np.asarray(plant_loads), np.asarray(analytic)
    cont = np.asarray(contact, dtype=bool)
    found = first_lift(np.asarray(times), cont, TILT_LIFT_PERSIST_S)
    plant_lift = float(a[found[0]]) if found is not None else float("nan")
    lift = _lift_event(source, np.asarray(times), cont, an, np.asarray(itoms), margin,
                       TILT_LIFT_PERSIST_S)
    return TiltResult(case=case, alpha=a, plant=pl, analytic=an, plant_lift=plant_lift,
                      analytic_lift=_crossing(a, np.min(an, axis=1)), rigid_lift=rigid,
                      lift=lift)


def validate(quick: bool = False, duration: float | None = None,
             progress: bool = False) -> ValidationReport:
    """All three checks.

    Full: 12 s manoeuvre, 5 static and 5 tilt cases (tilt from 0° at 1°/s).
    ``quick`` (CI): 10 s manoeuvre, 2 static and 2 tilt cases (tilt from 20° below the
    rigid prediction at 2°/s). Both run the lift run (stopped at the RR lift-off).
    """
    models = _Models()
    dur = duration if duration is not None else (10.0 if quick else 12.0)
    cfg = ManoeuvreConfig(duration=dur)
    if progress:
        print(f"manoeuvre ({dur:.1f} s)", flush=True)
    man = run_manoeuvre(cfg, models, progress=progress)
    if progress:
        print(f"lift run (payload {LIFT_RUN_PAYLOAD:.0f} kg, until RR lifts)", flush=True)
    lift_run = run_manoeuvre(dataclasses.replace(cfg, payload_mass=LIFT_RUN_PAYLOAD), models,
                             stop_at_lift=True, source="lift_run")
    static_cases = DEFAULT_STATIC[1:4:2] if quick else DEFAULT_STATIC
    if progress:
        print(f"static ({len(static_cases)} cases)", flush=True)
    static = run_static(static_cases, models, settle_time=1.5 if quick else 2.0)
    tilt_cases = DEFAULT_TILT[:2] if quick else DEFAULT_TILT
    tilts = []
    for i, case in enumerate(tilt_cases):
        if progress:
            print(f"tilt table case {i + 1}/{len(tilt_cases)}", flush=True)
        tilts.append(run_tilt(case, models, rate_deg_s=2.0 if quick else 1.0,
                              lead_deg=20.0 if quick else None, source=f"tilt[{i}]"))
    return ValidationReport(manoeuvre=man, static=static, tilt=tilts, config=cfg, quick=quick,
                            lift_run=lift_run)


