"""``passthrough``: no supervision — the nominal command, clipped to the velocity limits.

The baseline every scenario is compared against. Faults (NaN, stale data) still give the
controlled stop: that is the supervisor's job, not the controller's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tipguard.control.base import Controller, ControllerConfig, ControlOutput, Cycle


@dataclass(frozen=True)
class PassthroughConfig(ControllerConfig):
    """Only the shared keys (``ControllerConfig``): margins are reported, not enforced;
    the supervisor's own interventions on the command — the stop of a motion that lowers
    a measured light wheel, the tool clearance — are off by default (the unsupervised
    reference). The operator's slow-downs are its own nominal, honoured as they are."""

    measured_stop: bool = False
    tool_clearance: float = 0.0

    name: ClassVar[str] = "passthrough"


class Passthrough(Controller):
    """Send the nominal command (clipped to v_max and the arm's qd_max)."""

    name: ClassVar[str] = "passthrough"
    config_class: ClassVar[type[ControllerConfig]] = PassthroughConfig

    def compute(self, cycle: Cycle) -> ControlOutput:
        return ControlOutput(self.clip_command(cycle.nominal.twist, cycle.nominal.arm_qd))
