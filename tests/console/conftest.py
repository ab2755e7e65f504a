"""Fixtures of the console tests: small in-process sessions and a headless Chromium.

The browser tests need Debian's ``chromium`` and Playwright for Python (``.ci/run`` installs
both); without them they skip and say which is missing. Playwright drives the system browser
(``executable_path``): ``playwright install`` cannot download browsers on these machines.
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "controller"))

from session_helpers import scansim_url, small_config

from controller.console.address import ListenAddress
from controller.console.app import LiveConsole
from controller.session import SessionOutcome, start_session

CHROMIUM = os.environ.get("SELSCAN_CHROMIUM", "/usr/bin/chromium")
BROWSER_ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--no-sandbox"]
SHOTS = (
    Path(os.environ.get("SELSCAN_CONSOLE_SHOTS", ""))
    if os.environ.get("SELSCAN_CONSOLE_SHOTS")
    else None
)


def session_config(out: Path) -> Any:
    """A small door session (2 deg coarse, 1 deg fine) on the in-process emulator."""
    return small_config(out, driver={"url": scansim_url("door")}, fine={"step_deg": 1.0})


class SlowBlocks:
    """A job listener that holds each block a little, so a browser can watch the scan."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "block":
            time.sleep(self.seconds)


class LiveSession:
    """A session running in a thread with the live console beside it (as ``run --ui``)."""

    def __init__(self, out: Path, block_s: float = 0.25) -> None:
        self.out = out
        self.console = LiveConsole(ListenAddress("127.0.0.1", 0))
        self.url = self.console.start()
        self.outcome: SessionOutcome | None = None
        self.attached = threading.Event()

        def on_job(job: Any) -> None:
            self.console.attach(job)
            self.attached.set()

        def run() -> None:
            self.outcome = start_session(
                session_config(out),
                listeners=[SlowBlocks(block_s), self.console],
                pause_prompt=self.console.prompt,
                on_job=on_job,
            )

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        assert self.attached.wait(30)

    def wait(self, timeout: float = 120) -> SessionOutcome:
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "the session did not end"
        assert self.outcome is not None
        return self.outcome

    def close(self) -> None:
        if self.thread.is_alive():
            self.console.abort()
            self.console.resume()  # a pause prompt still waiting gets an answer
            self.thread.join(30)
        self.console.close()


@pytest.fixture
def live_session(tmp_path: Path) -> Iterator[Callable[..., LiveSession]]:
    made: list[LiveSession] = []

    def make(name: str = "live", **kwargs: Any) -> LiveSession:
        made.append(LiveSession(tmp_path / name, **kwargs))
        return made[-1]

    yield make
    for s in made:
        s.close()


@pytest.fixture(scope="session")
def browser(playwright_api: Any) -> Iterator[Any]:
    b = playwright_api.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)
    yield b
    b.close()


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    pg = context.new_page()
    yield pg
    context.close()


def shot(page: Any, tmp_path: Path, name: str) -> Path:
    """Save a screenshot beside the test (and in $SELSCAN_CONSOLE_SHOTS when set)."""
    path = tmp_path / f"{name}.png"
    page.screenshot(path=str(path))
    if SHOTS is not None:
        SHOTS.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, SHOTS / path.name)
    return path
