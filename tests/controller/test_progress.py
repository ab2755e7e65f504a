"""Progress bars report points (rays with a return), their rate and the ETA, not only rays."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from rich.console import Console
from session_helpers import small_config

from controller.progress import ProgressReporter, compact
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
    assert "25 pts 100/100 rays" in text
    assert "pts/s" in text


def test_a_bar_with_no_returns_shows_zero_points() -> None:
    reporter, buffer = _reporter()
    with reporter:
        reporter.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 40})
        reporter.on_job_event({"kind": "block", "rays": 40, "points": 0})
    assert "0 pts 40/40 rays" in buffer.getvalue()


def test_fine_rasters_of_a_level_add_up_on_one_bar() -> None:
    reporter, buffer = _reporter()
    with reporter:
        reporter.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                               "rays": 60})  # fmt: skip
        for roi in (0, 1):
            reporter.on_job_event({"kind": "raster_begin", "stage": f"fine L1 ROI {roi}",
                                   "rays": 30})  # fmt: skip
            reporter.on_job_event({"kind": "block", "rays": 30, "points": 12 + roi})
    selecting, task = reporter.progress.tasks
    assert selecting.description == "selecting L1"
    assert task.description == "fine scan L1"
    assert (task.completed, task.total, task.fields["points"]) == (60, 60, 25)
    assert "25 pts 60/60 rays" in buffer.getvalue()


def test_a_session_bar_ends_at_the_session_point_counts(tmp_path: Path) -> None:
    reporter, _ = _reporter()
    with reporter:
        outcome = start_session(
            small_config(tmp_path / "s"), listeners=[reporter], on_job=reporter.follow
        )
    assert outcome.error is None
    tasks = {t.description: t for t in reporter.progress.tasks}
    assert list(tasks) == ["coarse scan", "modelling L1", "selecting L1", "fine scan L1"]
    coarse, fine = tasks["coarse scan"], tasks["fine scan L1"]
    model, select = tasks["modelling L1"], tasks["selecting L1"]
    assert (model.completed, model.total) == (1, 1)
    assert model.fields["nodes"] > 3
    assert select.finished
    assert select.fields["rois"] == outcome.result["rois"] > 0
    assert coarse.fields["points"] == outcome.result["points_coarse"] > 0
    assert coarse.fields["points"] < coarse.completed  # the door scene misses some rays
    assert fine.fields["points"] == outcome.result["points_fine"] > 0
    # Both coarse passes on one bar.
    stage = json.loads((tmp_path / "s" / "manifest.json").read_text())["stages"]["coarse"]
    assert coarse.completed == coarse.total == stage["rays"]


def test_the_coarse_bar_ends_at_both_passes_rays_not_at_the_first_estimate(tmp_path: Path) -> None:
    res = 185.1428 / 3600  # the figurine's rows between hold background: fewer rays than at most
    steps = {"coarse__step_deg": 20 * res, "fine__step_deg": 5 * res}
    reporter, _ = _reporter()
    with reporter:
        config = small_config(tmp_path / "s", "figurine", **steps)
        outcome = start_session(config, listeners=[reporter], on_job=reporter.follow)
    assert outcome.error is None
    events = [json.loads(x) for x in (tmp_path / "s" / "events.jsonl").read_text().splitlines()]
    estimates = [e["rays"] for e in events if e["kind"] == "estimate" and e["stage"] == "coarse"]
    stage = json.loads((tmp_path / "s" / "manifest.json").read_text())["stages"]["coarse"]
    coarse = next(t for t in reporter.progress.tasks if t.description == "coarse scan")
    assert estimates[0] > estimates[-1] == stage["rays"]
    assert coarse.completed == coarse.total == stage["rays"]


class _State:
    def __init__(self, state_id: str) -> None:
        self.id = state_id


def _go(reporter: ProgressReporter, event: str, source: str, target: str) -> None:
    reporter.after_transition(event, _State(source), _State(target))


def test_modelling_and_selection_bars_per_level() -> None:
    reporter, buffer = _reporter()
    with reporter:
        _go(reporter, "coarse_done", "coarse_scanning", "modelling")
        reporter.on_job_event({"kind": "stage_summary", "stage": "modelling", "level": 1,
                               "nodes": 40})  # fmt: skip
        _go(reporter, "modelled", "modelling", "selecting_rois")
        reporter.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                               "rois": 3, "rays": 90})  # fmt: skip
        _go(reporter, "rois_selected", "selecting_rois", "fine_scanning")
        for _ in range(3):
            _go(reporter, "roi_done", "fine_scanning", "fine_scanning")
        _go(reporter, "next_level", "fine_scanning", "modelling")
        reporter.on_job_event({"kind": "stage_summary", "stage": "modelling", "level": 2,
                               "nodes": 10})  # fmt: skip
        reporter.on_job_event({"kind": "model_skipped", "points": 2})
    tasks = {t.description: t for t in reporter.progress.tasks}
    assert (tasks["modelling L1"].completed, tasks["modelling L1"].total) == (1, 1)
    assert tasks["selecting L1"].fields["rois"] == 3
    level2 = tasks["modelling L2"]  # one map per ROI of level 1: 2 of the 3 so far
    assert (level2.completed, level2.total, level2.fields["nodes"]) == (2, 3, 10)
    text = buffer.getvalue()
    assert "40 nodes 1/1 maps" in text
    assert "3 ROIs" in text


def test_a_stored_plan_fills_the_bars_it_skipped() -> None:
    """On a resume the model and the plan are loaded: no event reports them."""
    reporter, buffer = _reporter()
    with reporter:
        _go(reporter, "coarse_done", "coarse_scanning", "modelling")
        _go(reporter, "modelled", "modelling", "selecting_rois")
        _go(reporter, "rois_selected", "selecting_rois", "fine_scanning")
    tasks = {t.description: t for t in reporter.progress.tasks}
    assert tasks["modelling L1"].finished
    assert tasks["selecting L1"].finished
    assert "plan loaded" in buffer.getvalue()


def test_every_bar_fits_one_line_of_80_columns() -> None:
    buffer = io.StringIO()
    reporter = ProgressReporter(Console(file=buffer, width=80, force_terminal=False))
    with reporter:
        reporter.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 999_999})
        reporter.on_job_event({"kind": "block", "rays": 999_900, "points": 999_000})
        reporter.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 3,
                               "rois": 1234, "rays": 9_999_999})  # fmt: skip
        reporter.on_job_event({"kind": "raster_begin", "stage": "fine L3 ROI 7", "rays": 10})
        reporter.on_job_event({"kind": "block", "rays": 9_999_000, "points": 9_998_000})
        _go(reporter, "next_level", "fine_scanning", "modelling")
        _go(reporter, "modelled", "modelling", "selecting_rois")
    reporter.console.print(reporter.progress.make_tasks_table(reporter.progress.tasks))
    names = [t.description for t in reporter.progress.tasks]
    table = buffer.getvalue().splitlines()[-len(names) :]
    # one line per bar: a wrapped bar would push another bar's name off its line's start
    assert [line[:12].strip() for line in table] == names
    assert all(len(line) <= 80 for line in table), table
    assert "999.0k pts 999.9k/1.00M rays" in table[0]
    assert "1234 ROIs" in table[1]
    assert "10.00M pts 10.00M/10.00M rays" in table[2]


@pytest.mark.parametrize(
    ("n", "text"),
    [(0, "0"), (9_999, "9,999"), (12_345, "12.3k"), (999_999, "1.00M"), (1_234_567, "1.23M")],
)
def test_compact_counts(n: int, text: str) -> None:
    assert compact(n) == text
