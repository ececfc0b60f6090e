"""Small input files shared by the CLI and engine tests."""

from __future__ import annotations


def tiny_scenario(duration: float = 0.5, *, arm_motion: bool = True) -> str:
    """A minimal valid scenario TOML ("tiny"): drive at 0.5 m/s from 0.1 s, optionally
    extending the telescope at 0.1 m/s, 100 kg payload, arm slewed 45° and half out."""
    text = f"""[scenario]
name = "tiny"
description = "test"
stands_for = "test"
duration = {duration}
[machine]
payload_mass = 100.0
[arm]
slew_deg = 45.0
extend_m = 0.5
[[timeline]]
t = 0.1
twist = [0.5, 0.0, 0.0]
"""
    return text + ("arm_qd = [0.0, 0.0, 0.0, 0.1]\n" if arm_motion else "")
