"""The slide no command prevents (eq. S5 of docs/PHYSICS.md): on ice steeper than atan μ the
machine accelerates down the fall line at no less than g (sin θ − μ cos θ), whatever its
wheels are commanded to do — Coulomb's law against the MuJoCo plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tipguard.observation import Command
from tipguard.simulation.plant import Plant
from tipguard.simulation.plant_config import PlantConfig

ICE_TIME = 1.0  # [s]

#: chassis twists commanded on the ice, the fall line along +x of the chassis [m/s, m/s, rad/s]
LOCKED = (0.0, 0.0, 0.0)
COMMANDS = (LOCKED, (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.5, 0.0))


def _fall_line_speed(theta: float, mu: float, twist: tuple[float, float, float]
                     ) -> tuple[float, float]:
    """(v_x [m/s] after ``ICE_TIME``, the scene's gravity g [m/s²]) on a slope pitched by
    ``theta`` [rad] whose friction drops to ``mu`` once the machine has settled at rest,
    ``twist`` commanded throughout."""
    with Plant(PlantConfig(scene="slope", slope_theta=theta)) as plant:
        g = float(np.linalg.norm(plant.model.opt.gravity))
        plant.reset()
        plant.set_friction(mu)
        command = Command(np.asarray(twist, dtype=float), np.zeros(plant.n_arm))
        obs = plant.observation()
        for _ in range(round(ICE_TIME / plant.config.control_dt)):
            obs = plant.step(command)
        return float(obs.twist[0]), g


@pytest.mark.parametrize(("slope_deg", "mu"), [(13.0, 0.08), (8.0, 0.104)])
def test_on_ice_steeper_than_atan_mu_no_command_keeps_the_machine_from_sliding_downhill(
        slope_deg, mu):
    theta = math.radians(slope_deg)
    assert math.tan(theta) > mu
    runs = {twist: _fall_line_speed(theta, mu, twist) for twist in COMMANDS}
    speeds = {twist: v for twist, (v, _) in runs.items()}
    g = runs[LOCKED][1]
    bound = g * (math.sin(theta) - mu * math.cos(theta)) * ICE_TIME  # eq. S5, from rest
    # locked wheels slide: the whole of μ N brakes, Coulomb's law gives the speed itself
    assert speeds[LOCKED] == pytest.approx(bound, rel=0.03), speeds
    # |friction| <= μ N whatever the wheels do: no command brakes harder than sliding
    # friction, none drives harder either
    upper = g * (math.sin(theta) + mu * math.cos(theta)) * ICE_TIME
    for twist, v in speeds.items():
        assert 0.97 * bound <= v <= 1.03 * upper, (twist, v, bound, upper)
