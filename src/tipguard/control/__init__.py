"""Supervising controllers: the ``Controller`` ABC and its implementations.

Each controller is a module ``tipguard.control.<name>`` defining a ``Controller``
subclass and its frozen config dataclass (the keys of ``controllers/<name>.toml``):

- ``tof_mpc``: linear time-varying MPC on the analytic wheel loads (OSQP).
- ``tof_gradient``: the paper's σ-gradient scheme (eq. 114) on ξ and the arm velocities.
- ``passthrough``: no supervision (the nominal, clipped to the limits).
- ``itom_gradient``: the same gradient scheme driven by ITOM (Ding et al. 2019).
- ``fa_scaling``: Force-Angle slow-down (Papadopoulos & Rey).
"""

from __future__ import annotations

import importlib
from typing import Any

from tipguard.errors import ValidationError

#: controller name -> (module, controller class, config class)
CONTROLLERS: dict[str, tuple[str, str, str]] = {
    "tof_mpc": ("tipguard.control.mpc", "TofMpc", "TofMpcConfig"),
    "tof_gradient": ("tipguard.control.tof_gradient", "TofGradient", "TofGradientConfig"),
    "passthrough": ("tipguard.control.passthrough", "Passthrough", "PassthroughConfig"),
    "itom_gradient": ("tipguard.control.itom_gradient", "ItomGradient", "ItomGradientConfig"),
    "fa_scaling": ("tipguard.control.fa_scaling", "FaScaling", "FaScalingConfig"),
}


def controller_classes(name: str) -> tuple[Any, Any]:
    """(Controller subclass, config dataclass) of a registered controller name."""
    entry = CONTROLLERS.get(name)
    if entry is None:
        raise ValidationError("controller", name, f"one of {sorted(CONTROLLERS)}")
    module = importlib.import_module(entry[0])
    return getattr(module, entry[1]), getattr(module, entry[2])
