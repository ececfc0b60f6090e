"""Off-screen rendering set-up for MuJoCo (videos of runs on a headless machine)."""

from __future__ import annotations

import os


def prepare_offscreen_gl() -> str:
    """Select EGL for headless MuJoCo rendering unless the user chose a backend.

    Must run before ``mujoco`` is first imported; returns the backend in effect.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    return os.environ["MUJOCO_GL"]


def gl_available() -> bool:
    """Whether offscreen rendering is configured (MUJOCO_GL set to egl or osmesa)."""
    return os.environ.get("MUJOCO_GL", "").lower() in ("egl", "osmesa")
