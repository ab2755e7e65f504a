"""The console in a real headless Chromium, over live sessions on the in-process emulator.

Each test watches a small door session through the page: the state and the point counts
advance, the 3D canvas draws the cloud, and the buttons pause, resume and abort the session
with the same result on disk as Ctrl-C (the merged model equal to an uninterrupted run's).
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import LiveSession, session_config, shot
from session_helpers import assert_same_model

from controller.machine import ACTIVE_STATES
from controller.session import resume_session, start_session

pytest.importorskip("viser")


def manifest(out: Path) -> dict[str, Any]:
    return json.loads((out / "manifest.json").read_text())


def shown_state(page: Any) -> str:
    return str(page.locator("#selscan-state").get_attribute("data-state"))


def shown_points(page: Any) -> int:
    """Points of every stage, as the progress rows on the page show them."""
    rows = page.locator(".stage")
    return sum(int(rows.nth(i).get_attribute("data-points")) for i in range(rows.count()))


def stored_chunks(out: Path) -> list[Path]:
    return sorted((out / "rasters").glob("*/rows-*.npz"))


def wait_for(predicate: Callable[[], bool], timeout: float = 60, what: str = "") -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def canvas_pixels(page: Any) -> np.ndarray:
    """The 3D canvas as an (h, w, 3) array, from a screenshot of the canvas alone."""
    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def coloured_share(pixels: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> float:
    """Share of pixels within ``tol`` of ``rgb`` in every channel."""
    return float((np.abs(pixels - np.array(rgb)) <= tol).all(axis=2).mean())


def open_console(page: Any, url: str) -> None:
    page.goto(url, wait_until="networkidle")
    page.locator("#selscan-state").wait_for(timeout=30_000)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same session without a console, run straight through."""
    out = tmp_path_factory.mktemp("reference") / "session"
    assert start_session(session_config(out)).state == "done"
    return out


def test_page_follows_the_scan_pause_resume_gives_the_same_model(
    live_session: Callable[..., LiveSession], page: Any, reference: Path, tmp_path: Path
):
    from controller.console.view import level_colour

    live = live_session()
    open_console(page, live.url)
    wait_for(lambda: shown_points(page) > 0, what="coarse points on the page")
    first = shown_points(page)
    wait_for(lambda: shown_points(page) > first, what="the point count to advance")
    assert shown_state(page) in ACTIVE_STATES

    # the canvas draws the coarse cloud in its colour (not a blank or one-colour canvas)
    wait_for(lambda: coloured_share(canvas_pixels(page), level_colour(0)) > 0.0005,
             what="coarse points drawn on the canvas")  # fmt: skip
    pixels = canvas_pixels(page)
    assert pixels.reshape(-1, 3).std(axis=0).max() > 5
    shot(page, tmp_path, "console-mid-scan")

    page.get_by_role("button", name="Pause").click()
    wait_for(lambda: manifest(live.out).get("paused") is True, what="the manifest to say paused")
    assert manifest(live.out)["state"] in ACTIVE_STATES
    wait_for(lambda: page.locator("#selscan-state").get_attribute("data-paused") == "true",
             what="the page to show the pause")  # fmt: skip
    rows = stored_chunks(live.out)
    time.sleep(1.0)
    assert stored_chunks(live.out) == rows  # the head is halted: no new rows

    page.get_by_role("button", name="Resume").click()
    outcome = live.wait()
    assert outcome.state == "done"
    assert manifest(live.out).get("paused") is None
    wait_for(lambda: shown_state(page) == "done", what="the page to show done")
    wait_for(lambda: page.get_by_text("merged model").count() > 0, what="the merged model's link")
    wait_for(lambda: coloured_share(canvas_pixels(page), level_colour(1)) > 0.0005,
             what="fine points drawn on the canvas")  # fmt: skip
    shot(page, tmp_path, "console-after-scan")
    assert_same_model(live.out, reference)


def test_abort_asks_then_leaves_the_session_aborted_and_resumable(
    live_session: Callable[..., LiveSession], page: Any, reference: Path
):
    live = live_session("aborted")
    open_console(page, live.url)
    wait_for(lambda: shown_points(page) > 0, what="coarse points on the page")
    page.get_by_role("button", name="Abort").click()
    confirm = page.get_by_role("button", name="Abort session")
    confirm.wait_for(timeout=10_000)
    assert live.thread.is_alive()  # nothing happens before the operator confirms
    confirm.click()
    outcome = live.wait()
    assert outcome.state == "aborted"
    assert manifest(live.out)["state"] == "aborted"
    assert "console" in manifest(live.out)["runs"][-1]["error"]
    wait_for(lambda: shown_state(page) == "aborted", what="the page to show aborted")
    resumed = resume_session(live.out)
    assert resumed.state == "done"
    assert_same_model(live.out, reference)


def test_stored_session_page_draws_it_and_toggles_the_gng_map(
    reference: Path, page: Any, tmp_path: Path
):
    from controller.console.address import ListenAddress
    from controller.console.app import StoredConsole
    from controller.console.view import MAP_COLOUR, level_colour

    with StoredConsole(reference, ListenAddress("127.0.0.1", 0)) as console:
        open_console(page, console.start())
        wait_for(lambda: shown_state(page) == "done", what="the stored state")
        wait_for(lambda: coloured_share(canvas_pixels(page), level_colour(0)) > 0.0005,
                 what="the coarse cloud drawn")  # fmt: skip
        assert coloured_share(canvas_pixels(page), MAP_COLOUR) < 0.0001  # the map starts hidden
        page.get_by_text("GNG map").click()
        wait_for(lambda: coloured_share(canvas_pixels(page), MAP_COLOUR) > 0.0005,
                 what="the GNG map drawn after the toggle")  # fmt: skip
        shot(page, tmp_path, "console-stored-gng")


def test_a_remote_console_opens_with_its_token_and_only_with_it(reference: Path, browser: Any):
    from controller.console.address import ListenAddress
    from controller.console.app import StoredConsole

    with StoredConsole(reference, ListenAddress("0.0.0.0", 0), token="t0ken-for-the-test") as c:
        url = c.start().replace("0.0.0.0", "127.0.0.1")
        assert url.endswith("/?token=t0ken-for-the-test")
        context = browser.new_context()
        page = context.new_page()
        open_console(page, url)  # the page, its assets and its websocket (cookie) all pass
        assert shown_state(page) == "done"
        stranger = browser.new_context().new_page()
        assert stranger.goto(url.split("?")[0]).status == 403
        context.close()
