"""The examples in the documentation do what the text says they do."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tipguard.experiments.runner import run_scenario
from tipguard.experiments.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _own_scenario(tmp_path: Path, announced: bool) -> Path:
    text = (ROOT / "scenarios" / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Writing your own"):]
    toml = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    if not announced:
        toml = re.sub(r"\nannounced = [0-9.]+", "", toml)
    path = tmp_path / "heavy_boom_pick.toml"
    path.write_text(toml, encoding="utf-8")
    return path


@pytest.mark.slow
def test_the_scenario_readme_example_is_a_hazard_the_supervisor_avoids(tmp_path: Path) -> None:
    """Announced, the log lifts a wheel for the operator alone but not under tof_mpc;
    a surprise log lifts a wheel under both (nothing a command does can save it)."""
    path = _own_scenario(tmp_path, announced=True)
    load_scenario(path)  # the file is valid as printed
    alone = run_scenario(path, "passthrough", progress=False).summary
    supervised = run_scenario(path, "tof_mpc", progress=False).summary
    assert alone["lifted"] and not supervised["lifted"]
    surprise = run_scenario(_own_scenario(tmp_path, announced=False), "tof_mpc",
                            progress=False).summary
    assert surprise["lifted"]
