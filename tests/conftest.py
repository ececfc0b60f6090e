"""Test-suite options.

Tests marked ``slow`` (full closed-loop scenarios, the full validation, small campaign
runs) are skipped unless ``--runslow`` is given or ``TIPGUARD_SLOW=1`` is set; CI runs
them. Tests marked ``campaign`` (a CI-sized campaign of 30 full-length variants, about
8 CPU-minutes) run only with ``--runcampaign`` or ``TIPGUARD_CAMPAIGN=1``: the same
figures come from ``tipguard campaign``.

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
    parser.addoption("--runcampaign", action="store_true", default=False,
                     help="run the CI-sized campaign tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    gates = (("slow", "--runslow", "TIPGUARD_SLOW"),
             ("campaign", "--runcampaign", "TIPGUARD_CAMPAIGN"))
    for marker, option, variable in gates:
        if config.getoption(option) or os.environ.get(variable) == "1":
            continue
        skip = pytest.mark.skip(reason=f"{marker}: run with {option} or {variable}=1")
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)
