"""The console's picture of a session stopped twice and resumed, replayed from its events.jsonl.

A resumed run's ``raster_begin`` reports the rays the raster already holds; the blocks of the
earlier runs are in the same file, so the feed must count each raster's rays once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.console.feed import SessionFeed
from controller.errors import SessionAborted
from controller.session import resume_session, start_session
from controller.store import SessionStore

from session_helpers import small_config  # isort: skip

SETTINGS = {
    "coarse": {"pan_deg": [-14.0, 14.0], "tilt_deg": [-10.0, 10.0], "step_deg": 1.0},
    "fine": {"step_deg": 0.5},
    "roi": {"margin_deg": 0.3, "min_window_points": 1},
}


class _AbortAtBlock:
    """Asks the job to stop at the second block of the first raster whose key starts so."""

    def __init__(self, prefix: str) -> None:
        self.prefix, self.blocks = prefix, 0
        self.job: Any = None

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "block" and event["key"].startswith(self.prefix):
            self.blocks += 1
            if self.blocks == 2 and self.job is not None:
                self.job.request_abort()


def test_a_twice_resumed_session_replays_with_each_ray_counted_once(tmp_path: Path) -> None:
    out = tmp_path / "s"
    first = _AbortAtBlock("coarse-W")  # inside the coarse stage's second pass
    outcome = start_session(
        small_config(out, scene="figurine", **SETTINGS),
        listeners=[first],
        on_job=lambda job: setattr(first, "job", job),
    )
    assert isinstance(outcome.error, SessionAborted)
    second = _AbortAtBlock("L1-")  # inside the fine level
    again = resume_session(out, listeners=[second], on_job=lambda job: setattr(second, "job", job))
    assert isinstance(again.error, SessionAborted)
    assert resume_session(out).state == "done"

    store = SessionStore.open(out)
    rays = {"coarse": 0, "fine L1": 0}
    points = dict(rays)
    for key in store.rasters():
        data = store.read_raster(key)
        group = "coarse" if key.level == 0 else f"fine L{key.level}"
        rays[group] += len(data)
        points[group] += int(np.isfinite(data.range_m).sum())
    feed = SessionFeed()
    feed.replay(store.read_events())
    stages = {s.name: s for s in feed.snapshot().stages}
    assert sum(e["kind"] == "run_started" for e in store.read_events()) == 3
    for name in rays:
        stage = stages[name]
        assert (stage.rays, stage.points) == (rays[name], points[name]), name
        assert (stage.planned_rays, stage.finished) == (rays[name], True), name
