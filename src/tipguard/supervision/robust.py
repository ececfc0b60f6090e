"""A supervisor fed through the payload estimator and given uncertainty-sized margins."""

from __future__ import annotations

from typing import Any

import numpy as np

from tipguard.observation import Observation
from tipguard.supervision.estimation import (
    PayloadEstimate,
    PayloadEstimator,
    _is_finite,
    corrected_observation,
)
from tipguard.supervision.uncertainty import sized_margins


class RobustSupervisor:
    """A supervisor fed through the payload estimator and/or given uncertainty-sized margins.

    Each ``step(obs, nominal)``:

    1. with an ``estimator``: ``obs = estimator.correct(obs)`` (payload mass, optionally the
       attitude, replaced by the converged estimate);
    2. with ``uncertainty`` bounds: TOF_min,i = ``sized_margins(base_tof_min, machine, arm,
       bounds, obs)`` (:mod:`tipguard.supervision.uncertainty`), the payload bounds first tightened
       by a converged estimate (``UncertaintyBounds.with_estimate``), handed to the
       supervisor as this cycle's TOF_min (``step(obs, nominal, tof_min=)``: the
       supervisor hands its controller TOF_opt shifted by the same Δ_i, so TOF_opt ≥
       TOF_min stays true; nothing is written into the controller); a planned lift is
       planned with the bounds' heavier payload (``Supervisor.planned_lift_mass``);
    3. ``supervisor.step(obs, nominal, tof_min=...)`` (without bounds: ``step(obs,
       nominal)``).

    Every other attribute is the wrapped supervisor's, so the scenario runner takes it as
    is (``run_scenario(..., supervisor=RobustSupervisor(sup, est, uncertainty=b))``).
    ``Supervisor(..., estimator=, uncertainty=)`` does the same inside the supervisor;
    this wrapper applies it to a supervisor built elsewhere.

    Args:
        supervisor: A ``tipguard.supervision.supervisor.Supervisor``.
        estimator: A :class:`PayloadEstimator` (may share the supervisor's ArmModel), or None.
        uncertainty: ``tipguard.supervision.uncertainty.UncertaintyBounds``, or None (margins
            unchanged).
        correct_attitude: Also correct the attitude by the estimated IMU bias.
        base_tof_min: TOF_min before sizing [N] (default: the supervisor's preset value).
    """

    def __init__(self, supervisor: Any, estimator: PayloadEstimator | None = None, *,
                 uncertainty: Any = None, correct_attitude: bool = False,
                 base_tof_min: Any = None) -> None:
        self.supervisor = supervisor
        self.estimator = estimator
        self.uncertainty = uncertainty
        if uncertainty is not None and hasattr(supervisor, "lift_uncertainty"):
            supervisor.lift_uncertainty = uncertainty  # a planned lift's mass bound too
        self.correct_attitude = bool(correct_attitude)
        base = supervisor.tof_min if base_tof_min is None else base_tof_min
        self.base_tof_min = np.broadcast_to(np.asarray(base, dtype=float), (4,)).copy()
        self.last_tof_min = self.base_tof_min.copy()

    def step(self, obs: Observation, nominal: Any) -> Any:
        """One supervised cycle (class docstring)."""
        estimate = None
        if self.estimator is not None:
            estimate = self.estimator.update(obs)
            obs = corrected_observation(obs, estimate, attitude=self.correct_attitude)
        if self.uncertainty is not None and _is_finite(obs):
            bounds = self.uncertainty
            com = np.zeros(3)
            if estimate is not None and estimate.converged:
                bounds = bounds.with_estimate(estimate)
                com = estimate.com_offset
            sup = self.supervisor
            try:
                tof_min = sized_margins(self.base_tof_min, sup.machine, sup.arm, bounds, obs,
                                        payload_com=com, control_dt=sup.control_dt)
            except ValueError:
                tof_min = self.last_tof_min  # e.g. a malformed rotation: the supervisor faults
            self.last_tof_min = tof_min
            return sup.step(obs, nominal, tof_min=tof_min)
        return self.supervisor.step(obs, nominal)

    def reset(self) -> None:
        """Reset the supervisor and forget the estimator's data."""
        self.supervisor.reset()
        if self.estimator is not None:
            self.estimator.reset()

    @property
    def estimate(self) -> PayloadEstimate | None:
        """The estimator's last estimate (None without an estimator)."""
        return None if self.estimator is None else self.estimator.estimate

    def __getattr__(self, name: str) -> Any:
        if name in ("supervisor", "estimator", "uncertainty", "correct_attitude",
                    "base_tof_min", "last_tof_min"):
            raise AttributeError(name)
        return getattr(self.supervisor, name)
