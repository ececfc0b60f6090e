"""Test-suite options.

Tests marked ``slow`` (full closed-loop scenarios, the full validation, campaign runs)
are skipped unless ``--runslow`` is given or ``TIPGUARD_SLOW=1`` is set; CI runs them.
"""

from __future__ import annotations

import os

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="run slow tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow") or os.environ.get("TIPGUARD_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow or TIPGUARD_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
