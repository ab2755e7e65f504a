"""Suite-wide switches: the ``slow`` marker and the hypothesis profiles.

- ``slow`` tests run when asked (``--run-slow`` or ``SELSCAN_SLOW=1``) and in CI (``CI`` set);
  otherwise they are skipped, so the default run stays quick.
- Hypothesis: the ``ci`` profile (the default) bounds every property test's examples; pick a
  long fuzzing run by hand with ``HYPOTHESIS_PROFILE=fuzz`` (see the README, "Fuzzing").
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

#: Debian's Chromium, which the browser tests drive (``playwright install`` cannot download).
CHROMIUM = os.environ.get("SELSCAN_CHROMIUM", "/usr/bin/chromium")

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


@pytest.fixture(scope="session")
def playwright_api() -> Iterator[Any]:
    """One Playwright (sync API) for the whole run, shared by every browser test.

    Playwright's sync API runs its event loop in the calling thread, so a second
    ``sync_playwright()`` while the first is alive fails ("using Playwright Sync API inside the
    asyncio loop"); the console's and the report's browser tests therefore share this one.
    """
    if shutil.which(CHROMIUM) is None and not Path(CHROMIUM).is_file():
        pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install -y chromium (CI does)")
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason="Playwright for Python is not installed (pip install playwright)",
    )
    with sync_api.sync_playwright() as p:
        yield p
