"""Progress bars report points (rays with a return), their rate and the ETA, not only rays."""

from __future__ import annotations

import io
from pathlib import Path

from rich.console import Console
from session_helpers import small_config

from controller.progress import ProgressReporter
from controller.session import start_session


def _reporter() -> tuple[ProgressReporter, io.StringIO]:
    buffer = io.StringIO()
    return ProgressReporter(Console(file=buffer, force_terminal=True, width=160)), buffer


def test_bars_count_points_and_rays_separately() -> None:
    reporter, buffer = _reporter()
    with reporter:
        reporter.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 100,
                               "done_rays": 20, "done_points": 5})  # fmt: skip
        for points in (10, 0, 7, 3):
            reporter.on_job_event({"kind": "block", "rays": 20, "points": points})
    (task,) = reporter.progress.tasks
    assert task.completed == 100
    assert task.fields["points"] == 25  # 5 stored before a resume + 20 streamed now
    assert task.fields["fresh_points"] == 20
    assert task.fields["fresh_rays"] == 80
    text = buffer.getvalue()
    assert "25 points  100/100 rays" in text
    assert "points/s" in text


def test_a_bar_with_no_returns_shows_zero_points() -> None:
    reporter, buffer = _reporter()
    with reporter:
        reporter.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 40})
        reporter.on_job_event({"kind": "block", "rays": 40, "points": 0})
    assert "0 points  40/40 rays" in buffer.getvalue()


def test_fine_rasters_of_a_level_add_up_on_one_bar() -> None:
    reporter, buffer = _reporter()
    with reporter:
        reporter.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                               "rays": 60})  # fmt: skip
        for roi in (0, 1):
            reporter.on_job_event({"kind": "raster_begin", "stage": f"fine L1 ROI {roi}",
                                   "rays": 30})  # fmt: skip
            reporter.on_job_event({"kind": "block", "rays": 30, "points": 12 + roi})
    (task,) = reporter.progress.tasks
    assert task.description == "fine scan L1"
    assert (task.completed, task.total, task.fields["points"]) == (60, 60, 25)
    assert "25 points  60/60 rays" in buffer.getvalue()


def test_a_session_bar_ends_at_the_session_point_counts(tmp_path: Path) -> None:
    reporter, _ = _reporter()
    with reporter:
        outcome = start_session(small_config(tmp_path / "s"), listeners=[reporter])
    assert outcome.error is None
    tasks = {t.description: t for t in reporter.progress.tasks}
    coarse, fine = tasks["coarse scan"], tasks["fine scan L1"]
    assert coarse.fields["points"] == outcome.result["points_coarse"] > 0
    assert coarse.fields["points"] < coarse.completed  # the door scene misses some rays
    assert fine.fields["points"] == outcome.result["points_fine"] > 0
