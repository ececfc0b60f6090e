"""tipguard — online tip-over avoidance for wheeled mobile manipulators.

The analytic wheel loads (TOF) of Petrović & Mattila 2022, the supervisor that keeps
them above a margin, and the MuJoCo plant they are judged on.

Public names are imported lazily, so that ``import tipguard`` stays cheap and the
supervisor path never imports MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> module that defines it
_EXPORTS: dict[str, str] = {
    # errors
    "TipguardError": "tipguard.errors",
    "ValidationError": "tipguard.errors",
    "ConfigError": "tipguard.errors",
    # foundation (issue 2)
    "Machine": "tipguard.machine",
    "ChassisState": "tipguard.state",
    "rotation_ground_from_chassis": "tipguard.orientation",
    "slope_angles_from_rotation": "tipguard.orientation",
    "wheel_loads": "tipguard.loads",
    "WheelLoads": "tipguard.loads",
    "WHEEL_NAMES": "tipguard.loads",
    "TERM_NAMES": "tipguard.loads",
    "TERM_GROUPS": "tipguard.loads",
    "lightest_wheel": "tipguard.loads",
    "load_margins": "tipguard.loads",
    "build_load_function": "tipguard.symbolic",
    "sigma": "tipguard.cost",
    "sigma_gradients": "tipguard.cost",
    "sigma_below": "tipguard.cost",
    "sigma_below_gradients": "tipguard.cost",
    "SigmaGradients": "tipguard.cost",
    "wheel_load_jacobians": "tipguard.loads",
    "LoadJacobians": "tipguard.loads",
    "build_sigma_function": "tipguard.symbolic",
    "gravity_row": "tipguard.orientation",
    "force_angle": "tipguard.force_angle",
    "ForceAngle": "tipguard.force_angle",
    "force_angle_for_machine": "tipguard.force_angle",
    "tipover_moments": "tipguard.moments",
    "TipoverMoments": "tipguard.moments",
    "EDGE_NAMES": "tipguard.moments",
    # model, arm and plant (issue 3)
    "default_model_path": "tipguard.model",
    "machine_from_model": "tipguard.model",
    "ArmModel": "tipguard.arm",
    "scene_path": "tipguard.model",
    "WrenchLinearisation": "tipguard.arm",
    "validate": "tipguard.validation",
    "ManoeuvreConfig": "tipguard.validation",
    "ValidationReport": "tipguard.validation",
    "Observation": "tipguard.observation",
    "Command": "tipguard.observation",
    "Plant": "tipguard.plant",
    "PlantConfig": "tipguard.plant",
    "GroundTruth": "tipguard.plant",
    "PlantDivergence": "tipguard.plant",
    "WheelGeometry": "tipguard.wheel_control",
    "WheelCommand": "tipguard.wheel_control",
    "WheelController": "tipguard.wheel_control",
    "wheel_commands": "tipguard.wheel_control",
    # supervisor (issue 4)
    "Supervisor": "tipguard.supervisor",
    "Decision": "tipguard.supervisor",
    "PlausibilityLimits": "tipguard.supervisor",
    "Controller": "tipguard.control.base",
    "ControllerConfig": "tipguard.control.base",
    "ControllerContext": "tipguard.control.base",
    "load_preset": "tipguard.control.presets",
    "PointMassArm": "tipguard.control.testing",
    # estimation and uncertainty (issue 6)
    "LoadFeedback": "tipguard.load_feedback",
    "LoadFeedbackConfig": "tipguard.load_feedback",
    "LoadResidual": "tipguard.load_feedback",
    "TrackingLimits": "tipguard.tracking",
    "TrackingMonitor": "tipguard.tracking",
    "PayloadEstimator": "tipguard.estimation",
    "PayloadEstimatorConfig": "tipguard.estimation",
    "PayloadEstimate": "tipguard.estimation",
    "RobustSupervisor": "tipguard.estimation",
    "corrected_observation": "tipguard.estimation",
    "UncertaintyBounds": "tipguard.uncertainty",
    "UncertaintyMargin": "tipguard.uncertainty",
    "margin_for_uncertainty": "tipguard.uncertainty",
    "margin_breakdown": "tipguard.uncertainty",
    "sized_margins": "tipguard.uncertainty",
    # campaign, perturbations, faults (issue 6)
    "Perturbation": "tipguard.perturbation",
    "PerturbationRanges": "tipguard.perturbation",
    "PerturbedPlant": "tipguard.perturbation",
    "Fault": "tipguard.perturbation",
    "draw_perturbation": "tipguard.perturbation",
    "CampaignConfig": "tipguard.campaign",
    "run_campaign": "tipguard.campaign",
    "clopper_pearson_upper": "tipguard.campaign",
    # scenarios, runner, engine (issue 5)
    "Scenario": "tipguard.scenario",
    "load_scenario": "tipguard.scenario",
    "run_scenario": "tipguard.runner",
    "RunResult": "tipguard.runner",
    "run_many": "tipguard.engine",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'tipguard' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
