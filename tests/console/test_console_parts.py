"""The console's parts without a browser: addresses, the feed, the store watcher, the gateway."""

from __future__ import annotations

import asyncio
import json
import shutil
import threading
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import LiveSession, session_config
from session_helpers import assert_same_model

from controller.console.address import ListenAddress, check_exposure, parse_address
from controller.console.cloud import StoreWatcher, decimate, window_outline
from controller.console.feed import SessionFeed
from controller.session import start_session
from selscan.geometry import polar_from_points
from selscan.windows import ScanWindow

pytest.importorskip("viser")


@pytest.mark.parametrize(
    ("text", "host", "port"),
    [("8765", "127.0.0.1", 8765), ("0", "127.0.0.1", 0), ("0.0.0.0:80", "0.0.0.0", 80),
     ("[::1]:9000", "::1", 9000), ("localhost:1", "localhost", 1)],
)  # fmt: skip
def test_addresses_parse(text: str, host: str, port: int):
    assert parse_address(text) == ListenAddress(host, port)


@pytest.mark.parametrize(("text", "message"), [("x", "not a number"), (":80", "no host"),
                                               ("70000", "outside")])  # fmt: skip
def test_bad_addresses_say_what_is_wrong(text: str, message: str):
    with pytest.raises(ValueError, match=message):
        parse_address(text)


def test_only_loopback_goes_without_a_token():
    assert check_exposure(ListenAddress("127.0.0.1", 0), False) is None
    assert check_exposure(ListenAddress("::1", 0), False) is None
    with pytest.raises(ValueError, match="--ui-remote"):
        check_exposure(ListenAddress("0.0.0.0", 0), False)
    a, b = (check_exposure(ListenAddress("0.0.0.0", 0), True) for _ in range(2))
    assert a
    assert b
    assert a != b
    assert len(a) >= 20


def test_feed_counts_rays_points_and_the_pace():
    clock = iter([10.0, 11.0, 12.0])
    feed = SessionFeed(clock=lambda: next(clock))
    feed.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 100, "done_rays": 10,
                       "done_points": 8})  # fmt: skip
    for _ in range(3):
        feed.on_job_event({"kind": "block", "rays": 20, "points": 10})
    (coarse,) = feed.snapshot().stages
    assert (coarse.rays, coarse.points, coarse.planned_rays) == (70, 38, 100)
    assert coarse.points_per_s() == pytest.approx(20 / 2.0)  # the first block starts the clock
    assert coarse.seconds_left() == pytest.approx(30 / (40 / 2.0))
    feed.on_job_event({"kind": "paused"})
    assert feed.snapshot().paused
    feed.on_job_event({"kind": "resumed"})
    assert not feed.snapshot().paused


def test_time_left_comes_from_the_device_time_estimate_when_the_head_reports_timing():
    feed = SessionFeed(clock=lambda: 0.0)
    feed.on_job_event({"kind": "estimate", "stage": "coarse", "rays": 100,
                       "device_seconds_estimate": 50.0})  # fmt: skip
    feed.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 100})
    feed.on_job_event({"kind": "block", "rays": 40, "points": 30})
    (coarse,) = feed.snapshot().stages
    assert coarse.seconds_left() == pytest.approx(50.0 * 60 / 100)
    # a fine level's estimate belongs to the level planned just before it
    feed.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                       "rays": 20, "rois": 1, "candidates": 1})  # fmt: skip
    feed.on_job_event({"kind": "estimate", "stage": "fine", "rays": 20,
                       "device_seconds_estimate": 8.0})  # fmt: skip
    fine = next(s for s in feed.snapshot().stages if s.name == "fine L1")
    assert fine.seconds_left() == pytest.approx(8.0)


def test_a_coarse_stage_in_two_passes_is_one_stage_until_its_second_pass_ends():
    feed = SessionFeed(clock=lambda: 0.0)
    # At most: the first pass (100 rays) and every row between in full (100 more).
    feed.on_job_event({"kind": "estimate", "stage": "coarse", "rays": 200,
                       "device_seconds_estimate": 40.0})  # fmt: skip
    feed.on_job_event({"kind": "raster_begin", "key": "coarse", "stage": "coarse", "rays": 100})
    feed.on_job_event({"kind": "block", "rays": 100, "points": 60})
    (coarse,) = feed.snapshot().stages
    assert (coarse.planned_rays, coarse.finished) == (200, False)
    # The second pass is planned at 30 rays: the whole stage is now 130.
    feed.on_job_event({"kind": "estimate", "stage": "coarse", "rays": 130,
                       "device_seconds_estimate": 26.0})  # fmt: skip
    (coarse,) = feed.snapshot().stages
    assert (coarse.planned_rays, coarse.finished) == (130, False)
    assert coarse.seconds_left() == pytest.approx(26.0 * 30 / 130)
    feed.on_job_event({"kind": "raster_begin", "key": "coarse-W001", "stage": "coarse",
                       "rays": 30})  # fmt: skip
    feed.on_job_event({"kind": "block", "rays": 30, "points": 20})
    (coarse,) = feed.snapshot().stages
    assert (coarse.rays, coarse.planned_rays, coarse.finished) == (130, 130, True)


def test_feed_groups_fine_rasters_by_level():
    feed = SessionFeed(clock=lambda: 0.0)
    feed.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                       "rays": 50, "rois": 2, "candidates": 3})  # fmt: skip
    for roi in (0, 1):
        feed.on_job_event({"kind": "raster_begin", "stage": f"fine L1 ROI {roi}", "rays": 25})
        feed.on_job_event({"kind": "block", "rays": 25, "points": 20})
    (fine,) = feed.snapshot().stages
    assert (fine.name, fine.rays, fine.planned_rays, fine.finished) == ("fine L1", 50, 50, True)
    assert feed.snapshot().results == ["ROIs L1: 2 of 3 candidates, 50 rays planned"]


def test_feed_says_what_the_map_converged_to_and_how_the_level_was_swept():
    feed = SessionFeed(clock=lambda: 0.0)
    feed.on_job_event({"kind": "stage_summary", "stage": "modelling", "key": "coarse",
                       "nodes": 344, "edges": 700, "stop_reason": "max_nodes+adapted",
                       "qe_grown_m": 0.0269, "qe_converged_m": 0.0194,
                       "adapt_epochs": 6})  # fmt: skip
    feed.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                       "rays": 9396, "rois": 4, "candidates": 5,
                       "sweep": {"shape": "columns-by-run-reordered", "model_seconds": 135.5,
                                 "strategy_model_seconds": 199.1,
                                 "extra_poses": 775}})  # fmt: skip
    assert feed.snapshot().results == [
        "map coarse: 344 nodes, 700 edges (max_nodes+adapted), QE 26.9 -> 19.4 mm in 6 epochs",
        "ROIs L1: 4 of 5 candidates, 9396 rays planned, swept as columns-by-run-reordered "
        "in 136 s (the rule's windows 199 s)",
    ]


def test_decimate_keeps_at_most_the_limit_evenly():
    pts = np.arange(30_000, dtype=float).reshape(-1, 3)
    kept = decimate(pts, 4000)
    assert len(kept) <= 4000
    assert len(kept) > 3000
    np.testing.assert_array_equal(kept[1] - kept[0], pts[3] - pts[0])
    assert decimate(pts[:10], 4000) is not None
    assert len(decimate(pts[:10], 4000)) == 10


def test_window_outline_lies_on_the_window_border():
    w = ScanWindow(-5.0, 5.0, -2.0, 3.0, 1.0, 1.0)
    segments = window_outline(w, 2.0)
    ends = segments.reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(ends, axis=1), 2.0)
    pan, tilt, _ = polar_from_points(ends)
    on_pan_edge = np.isclose(pan, -5.0) | np.isclose(pan, 5.0)
    on_tilt_edge = np.isclose(tilt, -2.0) | np.isclose(tilt, 3.0)
    assert (on_pan_edge | on_tilt_edge).all()
    assert pan.min() == pytest.approx(-5.0)
    assert tilt.max() == pytest.approx(3.0)


def test_watcher_reads_each_chunk_once_and_finds_plans_and_map(tmp_path: Path):
    out = tmp_path / "s"
    outcome = start_session(session_config(out))
    watcher = StoreWatcher(out)
    found = watcher.poll()
    stored = sum(b.stored for b in found.batches)
    assert stored == outcome.result["points_total"]
    assert {b.level for b in found.batches} == {0, 1}
    assert found.plans
    assert 1 in found.plans
    assert found.map_segments is not None
    assert found.map_segments.shape[1:] == (2, 3)
    again = watcher.poll()
    assert again.batches == []
    assert again.plans is None
    assert again.map_segments is None
    assert watcher.outlines(found.plans)[1].shape[1:] == (2, 3)


async def _stall_and_churn(port: int) -> Any:
    """One client that connects and never reads; others that come and go."""
    from websockets.asyncio.client import connect

    url = f"ws://127.0.0.1:{port}"
    stalled = await connect(url, subprotocols=["viser-v1.1.1"], max_size=None)  # type: ignore[list-item]
    stalled.transport.pause_reading()  # a browser tab that stopped reading
    for _ in range(5):
        async with connect(url, subprotocols=["viser-v1.1.1"]) as c:  # type: ignore[list-item]
            await asyncio.sleep(0.05)
            await c.close()
    return stalled


def test_browsers_that_stall_or_come_and_go_change_nothing(tmp_path: Path):
    reference = tmp_path / "reference"
    assert start_session(session_config(reference)).state == "done"
    live = LiveSession(tmp_path / "live", block_s=0.02)
    try:

        async def watch() -> None:
            stalled = await _stall_and_churn(live.console.gateway.port)
            while live.thread.is_alive():  # the stalled client stays connected to the end
                await asyncio.sleep(0.1)
            stalled.transport.abort()

        # in a thread of its own: Playwright's sync API may own this thread's event loop
        client = threading.Thread(target=lambda: asyncio.run(watch()))
        client.start()
        client.join(150)
        outcome = live.wait(120)
    finally:
        live.close()
    assert outcome.state == "done"
    assert_same_model(live.out, reference)


def test_websockets_from_another_site_are_refused(tmp_path: Path):
    out = tmp_path / "s"
    assert start_session(session_config(out)).state == "done"
    from controller.console.app import StoredConsole

    with StoredConsole(out, ListenAddress("127.0.0.1", 0)) as console:
        console.start()
        request = urllib.request.Request(
            f"http://127.0.0.1:{console.gateway.port}/",
            headers={
                "Upgrade": "websocket",
                "Connection": "Upgrade",
                "Origin": "http://evil.test",
                "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                "Sec-WebSocket-Version": "13",
            },
        )
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(request, timeout=10)
        assert err.value.code == 403
        with urllib.request.urlopen(
            f"http://127.0.0.1:{console.gateway.port}/api/console", timeout=10
        ) as reply:
            body: dict[str, Any] = json.loads(reply.read())
        assert body["state"] == "done"
    shutil.rmtree(out)
