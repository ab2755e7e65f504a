"""`selscan status` counts what is on disk, so an interrupted session shows its real progress."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from session_helpers import small_config

from controller.cli import main
from controller.commands.status import collect
from controller.errors import SessionAborted
from controller.job import ScanJob
from controller.session import start_session
from controller.session_keys import RasterKey
from controller.store import SessionStore
from controller.stored_counts import stored_counts


class AbortAtFineBlock:
    """Abort the session at its n-th fine block (Ctrl-C twice, as a listener)."""

    def __init__(self, nth: int) -> None:
        self.nth, self.seen, self.job = nth, 0, None

    def attach(self, job: ScanJob) -> None:
        self.job = job

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "block" and str(event["key"]).startswith("L1-"):
            self.seen += 1
            if self.seen == self.nth and self.job is not None:
                self.job.request_abort()


def test_counts_on_disk_equal_a_finished_sessions_totals(tmp_path: Path) -> None:
    out = tmp_path / "s"
    outcome = start_session(small_config(out))
    assert outcome.error is None
    counts = stored_counts(SessionStore(out))
    assert counts.points_coarse == outcome.result["points_coarse"] > 0
    assert counts.points_fine == outcome.result["points_fine"] > 0
    assert counts.rois == outcome.result["rois"] > 0
    assert counts.points_coarse < counts.rays_coarse  # the door scene misses some rays
    status = collect(out)
    for key in ("points_coarse", "points_fine", "points_total", "rois"):
        assert status[key] == outcome.result[key], key


def test_status_of_an_aborted_session_counts_the_stored_rasters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    trigger = AbortAtFineBlock(nth=3)
    outcome = start_session(small_config(out), listeners=[trigger], on_job=trigger.attach)
    assert isinstance(outcome.error, SessionAborted)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["state"] == "aborted"
    # What is on disk, counted independently of the code under test.
    store = SessionStore(out)
    keys = [p.name for p in (out / "rasters").iterdir()]
    fine = [k for k in keys if k.startswith("L1-")]
    assert fine

    def returns(name: str) -> int:
        key = RasterKey.parse(name)
        assert key is not None, name
        return int(np.isfinite(store.read_raster(key).range_m).sum())

    coarse_points = sum(returns(k) for k in keys if k.startswith("coarse"))  # both passes
    fine_points = sum(returns(k) for k in fine)
    planned = len(json.loads((out / "plans" / "level-1.json").read_text())["rois"])
    status = collect(out)
    assert status["state"] == "aborted"
    assert (status["points_coarse"], status["points_fine"], status["rois"]) == (
        coarse_points,
        fine_points,
        planned,
    )
    assert coarse_points > 0
    assert fine_points > 0
    assert status["points_total"] == coarse_points + fine_points
    # the closing summary of the aborted run counts the same (it showed the stages it finished)
    assert (outcome.result["points_coarse"], outcome.result["points_fine"]) == (
        coarse_points,
        fine_points,
    )
    assert (manifest["points_coarse"], manifest["points_fine"]) == (coarse_points, fine_points)
    assert main(["status", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"{coarse_points} coarse + {fine_points} fine, {planned} ROIs" in text
    # rasters are counted against the plan, not against the ones begun (issue 13)
    plan = json.loads((out / "plans" / "level-1.json").read_text())
    coarse = [k for k in keys if k.startswith("coarse")]  # both passes
    windows = len(coarse) + sum(len(roi["windows"]) for roi in plan["rois"])
    complete = sum(store.read_raster(RasterKey.parse(k)).complete for k in keys)  # type: ignore[arg-type]
    assert len(keys) < windows
    assert f"rasters     {complete} complete of {windows} planned ({len(keys)} begun)" in text
    assert "selscan resume" in text
