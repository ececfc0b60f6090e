"""Test-suite options.

Tests marked ``slow`` (full closed-loop scenarios, the full validation, campaign runs)
are skipped unless ``--runslow`` is given or ``TIPGUARD_SLOW=1`` is set; CI runs them.

Hypothesis profiles: ``repeatable`` (the default) draws the same examples in every run
(``derandomize``), so the suite passes or fails the same way on every machine and in
every CI run; ``explore`` draws fresh random examples each run — the way to look for new
counterexamples (``python -m pytest --hypothesis-profile explore``; a find is pinned with
``@example`` before it is fixed).
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="run slow tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow") or os.environ.get("TIPGUARD_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow or TIPGUARD_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
