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
    # foundation
    "Machine": "tipguard.physics.machine",
    "ChassisState": "tipguard.physics.state",
    "rotation_ground_from_chassis": "tipguard.physics.orientation",
    "slope_angles_from_rotation": "tipguard.physics.orientation",
    "wheel_loads": "tipguard.physics.loads",
    "WheelLoads": "tipguard.physics.loads",
    "WHEEL_NAMES": "tipguard.physics.loads",
    "TERM_NAMES": "tipguard.physics.loads",
    "TERM_GROUPS": "tipguard.physics.loads",
    "lightest_wheel": "tipguard.physics.loads",
    "load_margins": "tipguard.physics.loads",
    "build_load_function": "tipguard.physics.symbolic",
    "sigma": "tipguard.physics.cost",
    "sigma_gradients": "tipguard.physics.cost",
    "sigma_below": "tipguard.physics.cost",
    "sigma_below_gradients": "tipguard.physics.cost",
    "SigmaGradients": "tipguard.physics.cost",
    "wheel_load_jacobians": "tipguard.physics.loads",
    "LoadJacobians": "tipguard.physics.loads",
    "build_sigma_function": "tipguard.physics.symbolic",
    "gravity_row": "tipguard.physics.orientation",
    "force_angle": "tipguard.physics.force_angle",
    "ForceAngle": "tipguard.physics.force_angle",
    "force_angle_for_machine": "tipguard.physics.force_angle",
    "tipover_moments": "tipguard.physics.moments",
    "TipoverMoments": "tipguard.physics.moments",
    "EDGE_NAMES": "tipguard.physics.moments",
    # model, arm and plant
    "default_model_path": "tipguard.models.mjcf",
    "machine_from_model": "tipguard.models.mjcf",
    "ArmModel": "tipguard.physics.arm",
    "load_machine": "tipguard.models",
    "load_arm": "tipguard.models.arm",
    "scene_path": "tipguard.models.mjcf",
    "WrenchLinearisation": "tipguard.physics.arm",
    "validate": "tipguard.experiments.validation",
    "ManoeuvreConfig": "tipguard.experiments.validation_cases",
    "ValidationReport": "tipguard.experiments.validation_report",
    "Observation": "tipguard.observation",
    "Command": "tipguard.observation",
    "Plant": "tipguard.simulation.plant",
    "PlantConfig": "tipguard.simulation.plant_config",
    "GroundTruth": "tipguard.simulation.plant_config",
    "PlantDivergence": "tipguard.simulation.plant_config",
    "WheelGeometry": "tipguard.simulation.wheel_control",
    "WheelCommand": "tipguard.simulation.wheel_control",
    "WheelController": "tipguard.simulation.wheel_control",
    "wheel_commands": "tipguard.simulation.wheel_control",
    # supervisor
    "Supervisor": "tipguard.supervision.supervisor",
    "Decision": "tipguard.supervision.decision",
    "PlausibilityLimits": "tipguard.supervision.plausibility",
    "Controller": "tipguard.control.base",
    "ControllerConfig": "tipguard.control.base",
    "ControllerContext": "tipguard.control.base",
    "load_preset": "tipguard.control.presets",
    "PointMassArm": "tipguard.control.testing",
    # estimation and uncertainty
    "LoadFeedback": "tipguard.supervision.load_feedback",
    "LoadFeedbackConfig": "tipguard.supervision.load_feedback",
    "LoadResidual": "tipguard.supervision.load_feedback",
    "TrackingLimits": "tipguard.supervision.tracking",
    "TrackingMonitor": "tipguard.supervision.tracking",
    "PayloadEstimator": "tipguard.supervision.estimation",
    "PayloadEstimatorConfig": "tipguard.supervision.estimation",
    "PayloadEstimate": "tipguard.supervision.estimation",
    "RobustSupervisor": "tipguard.supervision.robust",
    "corrected_observation": "tipguard.supervision.estimation",
    "UncertaintyBounds": "tipguard.supervision.uncertainty",
    "UncertaintyMargin": "tipguard.supervision.uncertainty",
    "margin_for_uncertainty": "tipguard.supervision.uncertainty",
    "margin_breakdown": "tipguard.supervision.uncertainty",
    "sized_margins": "tipguard.supervision.uncertainty",
    # campaign, perturbations, faults
    "Perturbation": "tipguard.experiments.perturbation",
    "PerturbationRanges": "tipguard.experiments.perturbation",
    "PerturbedPlant": "tipguard.experiments.perturbation",
    "Fault": "tipguard.experiments.perturbation",
    "draw_perturbation": "tipguard.experiments.perturbation",
    "CampaignConfig": "tipguard.experiments.campaign_config",
    "run_campaign": "tipguard.experiments.campaign",
    "clopper_pearson_upper": "tipguard.experiments.campaign_summary",
    # scenarios, runner, engine
    "Scenario": "tipguard.experiments.scenario",
    "load_scenario": "tipguard.experiments.scenario_file",
    "run_scenario": "tipguard.experiments.runner",
    "RunResult": "tipguard.experiments.metrics",
    "run_many": "tipguard.experiments.engine",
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
