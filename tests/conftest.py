"""Suite-wide switches: the ``slow`` marker and the hypothesis profiles.

- ``slow`` tests run when asked (``--run-slow`` or ``SELSCAN_SLOW=1``) and in CI (``CI`` set);
  otherwise they are skipped, so the default run stays quick.
- Hypothesis: the ``ci`` profile (the default) bounds every property test's examples; pick a
  long fuzzing run by hand with ``HYPOTHESIS_PROFILE=fuzz`` (see the README, "Fuzzing").
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=100, deadline=None)
settings.register_profile(
    "fuzz",
    max_examples=int(os.environ.get("SELSCAN_FUZZ_EXAMPLES", "20000")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")


def _slow_enabled(config: pytest.Config) -> bool:
    flag = os.environ.get("SELSCAN_SLOW", "")
    return bool(config.getoption("--run-slow")) or flag == "1" or bool(os.environ.get("CI"))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if _slow_enabled(config):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow or SELSCAN_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
