"""Faults injected into the closed loop: observation faults, a locked wheel, a failing solver.

A :class:`Fault` names what goes wrong and when; ``tipguard.experiments.perturbation``'s
``PerturbedPlant`` applies the observation and wheel faults to what the supervisor sees
and commands, ``inject_solver_failure`` makes the controller's solver fail. The behaviour
the supervisor gives each one is stated in docs/CAMPAIGN.md ("Faults in the loop").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from tipguard.control.mpc import QpResult
from tipguard.errors import ValidationError
from tipguard.errors import check_real as _real
from tipguard.observation import Observation
from tipguard.physics.loads import WHEEL_NAMES

#: observation fields a fault may target (arrays)
OBSERVATION_FIELDS: tuple[str, ...] = (
    "rotation", "angular_velocity", "linear_velocity", "accel_body", "angular_acceleration",
    "arm_q", "arm_qd", "arm_qdd", "payload_mass", "arm_effort", "strut_force", "time",
)
FAULT_KINDS: tuple[str, ...] = ("nan", "inf", "stale", "stuck", "spike", "solver", "wheel")


@dataclass(frozen=True)
class Fault:
    """A fault to inject (module docstring for the behaviour each one gets).

    Attributes:
        kind: one of ``FAULT_KINDS``.
        t_start: first sample time it affects [s] (plant time after settling).
        duration: how long [s]; ``None`` = to the end (a ``"spike"`` lasts one sample).
        field: observation field for nan/inf/spike (``OBSERVATION_FIELDS``).
        index: flat index within that field.
        value: the spike value (added to the true one).
        wheel: ``"FL"``... for ``"wheel"``; actuator: ``"drive"``, ``"steer"`` or ``"both"``.
    """

    kind: str
    t_start: float = 0.0
    duration: float | None = None
    field: str = "accel_body"
    index: int = 0
    value: float = 1e6
    wheel: str = "FL"
    actuator: str = "drive"

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValidationError("Fault.kind", self.kind, f"one of {FAULT_KINDS}")
        _real("Fault.t_start", self.t_start, 0.0, 1e6, ">= 0 s")
        if self.duration is not None:
            _real("Fault.duration", self.duration, 0.0, 1e6, ">= 0 s or None")
        if self.field not in OBSERVATION_FIELDS:
            raise ValidationError("Fault.field", self.field, f"one of {OBSERVATION_FIELDS}")
        if isinstance(self.index, bool) or not isinstance(self.index, (int, np.integer)) \
                or self.index < 0:
            raise ValidationError("Fault.index", self.index, "an integer >= 0")
        if not isinstance(self.value, (int, float, np.integer, np.floating)) or isinstance(
                self.value, bool):
            raise ValidationError("Fault.value", self.value, "a number")
        if self.wheel not in WHEEL_NAMES:
            raise ValidationError("Fault.wheel", self.wheel, f"one of {WHEEL_NAMES}")
        if self.actuator not in ("drive", "steer", "both"):
            raise ValidationError("Fault.actuator", self.actuator, "'drive', 'steer' or 'both'")

    def active(self, t: float) -> bool:
        """True when the fault affects the sample at time ``t`` [s]."""
        if t < self.t_start - 1e-9:
            return False
        if self.kind == "spike":
            return t < self.t_start + 1e-6
        return self.duration is None or t < self.t_start + self.duration - 1e-9


def with_value(obs: Observation, name: str, index: int, fn: Callable[[float], float]
                ) -> Observation:
    """``obs`` with element ``index`` of field ``name`` replaced by ``fn`` of its value
    (the last element when the field is shorter; an empty field unchanged)."""
    if name in ("time", "payload_mass"):
        return dataclasses.replace(obs, **{name: fn(float(getattr(obs, name)))})
    arr = np.array(getattr(obs, name), dtype=float, copy=True)
    if arr.size == 0:
        return obs
    flat = arr.reshape(-1)
    k = min(index, flat.size - 1)
    flat[k] = fn(float(flat[k]))
    return dataclasses.replace(obs, **{name: flat.reshape(arr.shape)})


def disable_wheel_actuator(plant: Any, wheel: str, actuator: str = "drive") -> list[int]:
    """Make one wheel's drive and/or steering servo ignore its command.

    The MuJoCo velocity servo's force is k_v (u − q̇) (gain k_v, bias −k_v q̇); setting the
    gain to 0 leaves f = −k_v q̇: the servo holds its joint still whatever it is commanded
    (a hydraulic valve stuck closed: a locked wheel, or steering frozen at its angle).
    The change is to the MuJoCo model: it persists through ``Plant.reset``.
    Returns the actuator ids changed.
    """
    if wheel not in WHEEL_NAMES:
        raise ValidationError("wheel", wheel, f"one of {WHEEL_NAMES}")
    kinds = ("drive", "steer") if actuator == "both" else (actuator,)
    model = plant.model
    ids = []
    for kind in kinds:
        if kind not in ("drive", "steer"):
            raise ValidationError("actuator", actuator, "'drive', 'steer' or 'both'")
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{kind}_{wheel.lower()}")
        if aid < 0:
            raise ValidationError("actuator", f"{kind}_{wheel.lower()}", "an actuator of the model")
        model.actuator_gainprm[aid, 0] = 0.0
        ids.append(int(aid))
    return ids


def inject_solver_failure(supervisor: Any, first_call: int, n_calls: int | None = None
                          ) -> dict[str, int]:
    """Make the controller's solver fail from its ``first_call``-th call (0-based) for
    ``n_calls`` calls (None = for ever). Returns a live counter dict {"calls", "failed"}.

    ``tof_mpc`` (a ``solver`` with ``solve``): the QP returns status "injected failure",
    as OSQP does for an infeasible/timed-out problem. Controllers without a QP: their
    ``compute`` raises ``RuntimeError("injected solver failure")``.
    """
    controller = getattr(supervisor, "supervisor", supervisor).controller
    counter = {"calls": 0, "failed": 0}

    def failing(k: int) -> bool:
        return k >= first_call and (n_calls is None or k < first_call + n_calls)

    solver = getattr(controller, "solver", None)
    if solver is not None and hasattr(solver, "solve"):
        original = solver.solve

        def solve(*args: Any, **kwargs: Any) -> Any:
            k = counter["calls"]
            counter["calls"] += 1
            if failing(k):
                counter["failed"] += 1
                return QpResult(False, "injected failure", None, None)
            return original(*args, **kwargs)

        solver.solve = solve
        return counter
    original_compute = controller.compute

    def compute(cycle: Any) -> Any:
        k = counter["calls"]
        counter["calls"] += 1
        if failing(k):
            counter["failed"] += 1
            raise RuntimeError("injected solver failure")
        return original_compute(cycle)

    controller.compute = compute
    return counter


__all__ = ["FAULT_KINDS", "OBSERVATION_FIELDS", "Fault", "disable_wheel_actuator",
           "inject_solver_failure", "with_value"]
