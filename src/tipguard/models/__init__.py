"""Model files → data: the shipped MJCF files and their readers.

The robot MJCF (``tipguard_machine.xml`` in this package, robot only) and the scenes that
include it are the single source of every physical parameter. This layer reads them with
MuJoCo's and pinocchio's own parsers into the data the supervisor takes:

- :func:`load_machine`: the shipped (or any) machine as (``Machine``, ``ArmModel``);
- :func:`tipguard.models.mjcf.machine_from_model`: the chassis parameters alone;
- :func:`tipguard.models.arm.load_arm`: the pinocchio arm alone.

Example::

    machine, arm = tipguard.models.load_machine()
    supervisor = Supervisor.from_preset("tof_mpc", machine, arm)
"""

from __future__ import annotations

from pathlib import Path

from tipguard.models.arm import load_arm
from tipguard.models.machine_file import MachineDescription
from tipguard.models.mjcf import default_model_path, machine_from_model, scene_path
from tipguard.physics.arm import ArmModel
from tipguard.physics.machine import Machine

__all__ = ["default_model_path", "load_arm", "load_machine", "machine_from_model",
           "scene_path"]


def load_machine(path: str | Path | None = None, *,
                 description: MachineDescription | None = None) -> tuple[Machine, ArmModel]:
    """(chassis parameters, arm model) of a robot MJCF (None = the shipped machine).

    ``description`` names the arm's parts and limits (default: the machine file next to
    ``path``, or the naming contract; :func:`tipguard.models.machine_file.describe`).
    """
    return machine_from_model(path), load_arm(path, description=description)
