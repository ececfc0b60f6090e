"""``itom_gradient``: the gradient scheme of Ding et al. (2019) driven by ITOM.

The same scheme as ``tof_gradient`` (see ``GradientScheme``: command-change
accelerations, arm posture preview, Gauss-Newton step on a one-sided σ, smooth switch,
direction-selective), with the measure M_e = −ITOM_e per support-polygon edge
(front, right, rear, left; ``tipguard.physics.moments``, Petrović & Mattila eq. 48: TOM plus
the chassis inertial force and Euler terms) [N·m]; ITOM < 0 is stable, so M_e > 0 is
the stability margin. σ = ½ Σ_e max(0, M_opt − M_e)² with targets ``itom_opt`` and
``itom_min`` [N·m], or, relative to the machine (``itom_min_share``, ``itom_opt_share``),
shares of its restoring moment at rest about the nearest edge,

    M̄ = 4 W̄ · min(w_f, w_r, l1, l2)   [N·m]   (W̄ = ``Machine.static_wheel_load``)   (S2)

Jacobians: ∂ITOM/∂ξ, ∂ξ̇, ∂F from ``tipguard.physics.moments.itom_jacobians`` (analytic);
∂/∂(φ, θ, ψ) by central differences of ``tipover_moments``.

ITOM cannot see a single wheel lifting (Petrović & Mattila, Fig. 11): that is the point
of the comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tipguard.control.base import ControllerConfig, Cycle, static_wheel_load
from tipguard.control.tof_gradient import GradientConfig, GradientScheme, MeasureEvaluation
from tipguard.errors import ValidationError, check_range
from tipguard.physics.moments import itom_jacobians, tipover_moments
from tipguard.physics.state import ChassisState


@dataclass(frozen=True)
class ItomGradientConfig(GradientConfig):
    """``itom_gradient`` preset keys.

    Attributes:
        itom_min: smallest allowed margin −ITOM_e about every edge [N·m].
        itom_opt: margin below which σ acts [N·m] (>= itom_min).
        itom_min_share: itom_min as a share of M̄ (eq. S2) [-], 0 to 1; 0: ``itom_min``.
        itom_opt_share: itom_opt as a share of M̄ [-], 0 to 1 (>= itom_min_share);
            0: ``itom_opt``.
    """

    itom_min: float = 3000.0
    itom_opt: float = 8000.0
    itom_min_share: float = 0.0
    itom_opt_share: float = 0.0

    name: ClassVar[str] = "itom_gradient"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("itom_min", self.itom_min, 0.0, 1e7, unit="N·m")
        check_range("itom_opt", self.itom_opt, 0.0, 1e7, unit="N·m")
        if self.itom_opt < self.itom_min:
            raise ValidationError("itom_opt", self.itom_opt, f">= itom_min = {self.itom_min}")
        check_range("itom_min_share", self.itom_min_share, 0.0, 1.0)
        check_range("itom_opt_share", self.itom_opt_share, 0.0, 1.0)
        if self.itom_opt_share < self.itom_min_share:
            raise ValidationError("itom_opt_share", self.itom_opt_share,
                                  f">= itom_min_share = {self.itom_min_share}")


def restoring_moment(context: Any) -> float:
    """M̄ = 4 W̄ · min(w_f, w_r, l1, l2) of eq. S2 [N·m]: the machine's weight times its
    COM's distance to the nearest support edge, the scale of its ITOM margins."""
    m = context.machine
    edge = min(float(m.w_front), float(m.w), float(m.l1), float(m.l2))
    return 4.0 * static_wheel_load(context) * edge


class ItomGradient(GradientScheme):
    """σ-gradient on the ITOM margins −ITOM_e."""

    name: ClassVar[str] = "itom_gradient"
    config_class: ClassVar[type[ControllerConfig]] = ItomGradientConfig

    def targets(self, cycle: Cycle) -> tuple[np.ndarray, np.ndarray]:
        """(itom_min, itom_opt) per edge [N·m], relative ones derived once (eq. S2)."""
        cached = getattr(self, "_targets", None)
        if cached is None:
            cfg: ItomGradientConfig = self.config  # type: ignore[assignment]
            scale = restoring_moment(self.context)
            lo = cfg.itom_min_share * scale if cfg.itom_min_share > 0.0 else cfg.itom_min
            hi = cfg.itom_opt_share * scale if cfg.itom_opt_share > 0.0 else cfg.itom_opt
            cached = self._targets = (np.full(4, lo), np.full(4, max(hi, lo)))
        return cached

    def measure(self, orientation: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray,
                wrench: np.ndarray) -> MeasureEvaluation:

        machine = self.context.machine
        h = 1e-6
        offsets = np.concatenate([np.zeros((1, 3)), h * np.eye(3), -h * np.eye(3)])
        states = ChassisState.from_vectors(orientation[None, :] + offsets,
                                           np.tile(xi, (7, 1)), np.tile(xi_dot, (7, 1)))
        itom = np.asarray(tipover_moments(machine, states, np.tile(wrench, (7, 1))).itom)
        d_or = ((itom[1:4] - itom[4:7]) / (2.0 * h)).T
        jac = itom_jacobians(machine, ChassisState.from_vectors(orientation, xi, xi_dot),
                             wrench)
        return MeasureEvaluation(-itom[0], -d_or, -np.asarray(jac.d_xi),
                                 -np.asarray(jac.d_xi_dot), -np.asarray(jac.d_wrench))
