"""Reports a person reads: the run summary's limiting wheel, the plots' channel choice,
the video's load panel, the tune command's advice and the plural of a count."""

from __future__ import annotations

import numpy as np
import pytest

from tipguard.cli.commands.tune import check_param, field_unit, recommendation_text
from tipguard.errors import ValidationError
from tipguard.experiments.metrics import limiting_moment
from tipguard.experiments.plots import IDLE_CHANNEL, channels_in_use, preset_label
from tipguard.experiments.report import plural
from tipguard.experiments.video import (
    BAR_HEIGHT,
    PANEL_ORIGIN,
    WARN_BAND_N,
    annotate_frame,
    margin_colour,
)
from tipguard.physics.loads import N_TERMS, TERM_NAMES, WHEEL_NAMES


def _log(loads: np.ndarray, limiting: np.ndarray, terms: np.ndarray) -> dict[str, np.ndarray]:
    return {"loads": loads, "limiting_wheel": limiting, "terms": terms,
            "time": 0.01 * np.arange(loads.shape[0])}


def test_the_limiting_wheel_is_the_lightest_and_its_dominant_term_the_most_negative() -> None:
    rng = np.random.default_rng(3)
    loads = rng.uniform(2000.0, 9000.0, size=(50, 4))
    loads[31, 2] = 640.0  # RR at t = 0.31 s: the run's lowest load
    terms = rng.uniform(-500.0, 500.0, size=(50, N_TERMS))
    terms[31, 4] = -4200.0  # arm_mx pulls it down most
    limiting = np.full(50, 2)
    found = limiting_moment(_log(loads, limiting, terms))
    assert found["limiting_wheel"] == WHEEL_NAMES[2] == "RR"
    assert found["limiting_time_s"] == pytest.approx(0.31)
    assert found["dominant_term"] == TERM_NAMES[4] == "arm_mx"
    assert found["dominant_term_n"] == pytest.approx(-4200.0)
    # the breakdown at that step was of another wheel: no dominant term is claimed
    limiting[31] = 0
    found = limiting_moment(_log(loads, limiting, terms))
    assert found["limiting_wheel"] == "RR" and found["dominant_term"] is None
    empty = limiting_moment(_log(np.zeros((0, 4)), np.zeros(0, int), np.zeros((0, N_TERMS))))
    assert empty["limiting_wheel"] is None


def test_only_the_command_channels_in_use_get_a_panel() -> None:
    t = np.linspace(0.0, 1.0, 101)
    nominal = np.zeros((101, 7))
    supervised = np.zeros((101, 7))
    nominal[:, 0] = 1.5 * t  # v_x ramps
    supervised[:, 3] = 0.2 * np.sin(t)  # the supervisor moves the slew
    supervised[:, 4] = 0.1 * IDLE_CHANNEL  # numerical noise on the lift
    assert channels_in_use(nominal, supervised) == [0, 3]
    assert channels_in_use(np.zeros((101, 7)), np.zeros((101, 7))) == [0]


def test_a_preset_with_overrides_is_labelled_by_its_name() -> None:
    assert preset_label("tof_mpc") == "tof_mpc"
    assert preset_label("/tmp/x/tof_mpc_robust.toml") == "tof_mpc_robust"
    assert preset_label("/tmp/x/tof_mpc-deadline_fraction=0.0-time_limit_ms=10000.0-"
                        "cold_time_limit_ms=100000.0.toml") == "tof_mpc (repeatable)"
    assert preset_label("/tmp/x/tof_mpc-tof_min=2000.0.toml") == "tof_mpc (with overrides)"


@pytest.mark.parametrize(("load", "expected"), [
    (0.0, (110, 0, 0)), (900.0, (220, 40, 30)), (1600.0, (240, 170, 20)),
    (1500.0 + WARN_BAND_N + 1.0, (40, 170, 60)),
])
def test_a_bar_is_coloured_by_its_margin(load: float, expected: tuple[int, int, int]) -> None:
    assert margin_colour(load, 1500.0) == expected


def test_the_load_panel_draws_each_bar_to_scale() -> None:
    frame = np.full((480, 640, 3), 17, dtype=np.uint8)
    loads = (16000.0, 8000.0, 900.0, 4000.0)
    out = annotate_frame(frame, loads, 1500.0, 16000.0, 3.2, "limit", "RR")
    assert out.shape == frame.shape and out.dtype == np.uint8
    # away from the panel the picture is untouched
    np.testing.assert_array_equal(out[300:, 300:], frame[300:, 300:])
    x0, _ = PANEL_ORIGIN
    for j, load in enumerate(loads):
        colour = np.array(margin_colour(load, 1500.0))
        column = x0 + 44 + j * (26 + 10) + 13  # the middle of bar j
        height = int(np.all(out[:, column] == colour, axis=1).sum())
        assert height == pytest.approx(BAR_HEIGHT * load / 16000.0, abs=2.0), WHEEL_NAMES[j]


def test_a_bad_param_names_the_flag_and_suggests_a_field() -> None:
    with pytest.raises(ValidationError) as info:
        check_param("tof_mpc", "tof_minn", "tof_minn=500:3000:500")
    message = str(info.value)
    assert info.value.field == "--param" and "tof_min" in message
    assert "w_arm_accel" not in message  # not the whole list of keys
    check_param("tof_mpc", "tof_min", "tof_min=500:3000:500")  # a real field passes
    with pytest.raises(ValidationError):
        check_param("tof_mpc", "solver", "solver=0:1:1")  # not a number


def test_the_units_come_from_the_preset_comments() -> None:
    assert field_unit("tof_mpc", "tof_min") == "N"
    assert field_unit("tof_mpc_robust", "tof_min") == "N"  # from its base preset
    assert field_unit("tof_mpc", "selective") == ""


def test_the_recommendation_says_when_it_is_an_edge_of_the_sweep() -> None:
    rows = [{"m": v, "completion": c} for v, c in ((500.0, 0.9), (1000.0, 0.8),
                                                   (1500.0, 0.7))]
    low = recommendation_text(rows, rows[0], "m", "N")
    assert "recommended m = 500 N" in low and "lowest value swept" in low
    high = recommendation_text(rows, rows[-1], "m", "N")
    assert "highest value swept" in high
    inside = recommendation_text(rows, rows[1], "m", "N")
    assert "swept:" not in inside and "extend" not in inside
    assert "extend the sweep above 1500 N" in recommendation_text(rows, None, "m", "N")


def test_counts_take_the_plural_only_when_they_should() -> None:
    assert plural(1, "scenario") == "1 scenario"
    assert plural(7, "scenario") == "7 scenarios"
    assert plural(0, "run") == "0 runs"
