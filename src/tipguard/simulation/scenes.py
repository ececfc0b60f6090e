"""The plant's scenes with a given robot: a shipped scene's ``<include>`` pointed at the
machine's model (in the contract's names)."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError
from tipguard.models.contract_model import contract_model_path
from tipguard.models.machine_file import MachineDescription
from tipguard.models.mjcf import SCENES
from tipguard.simulation.plant_config import scene_file

FloatArray = NDArray[np.float64]


def scene_with_robot(scene: Path, robot: Path, folder: Path, name: str | None = None
                     ) -> Path:
    """A copy of ``scene`` in ``folder`` (file ``name``, default ``<scene>_<robot>.xml``)
    whose ``<include>`` names ``robot`` instead of the shipped robot file.

    Raises:
        ValidationError: the scene includes no robot file.
    """
    text = scene.read_text(encoding="utf-8")
    text, n = re.subn(r'<include\s+file="[^"]*"\s*/>', f'<include file="{robot}"/>', text,
                      count=1)
    if n != 1:
        raise ValidationError("scene include", str(scene), "a scene that <include>s the robot")
    out = folder / (name or f"{scene.stem}_{robot.stem}.xml")
    out.write_text(text, encoding="utf-8")
    return out


def _load_scene(scene: str, machine: str | None, desc: MachineDescription) -> Any:
    """The compiled scene: a scene path as it is; a shipped scene with the shipped robot
    as it is, or with the machine's model (in the contract's names) included instead."""
    path = scene_file(scene)
    if machine is None or scene not in SCENES:
        return mujoco.MjModel.from_xml_path(str(path))
    with tempfile.TemporaryDirectory(prefix="tipguard-plant-") as tmp:
        robot = contract_model_path(desc, tmp)
        return mujoco.MjModel.from_xml_path(str(scene_with_robot(path, robot, Path(tmp))))
