"""Whole sessions in-process on the emulator: stages, levels, abort, pause, retry, resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError, SessionAborted
from controller.exit_codes import ExitCode
from controller.session import driver_from_config, resume_session, start_session
from controller.store import SessionStore
from drivers.errors import DeviceFault, DeviceTimeoutError
from selscan.cloud_io import read_cloud
from selscan.device_grid import SessionGrid

from session_helpers import WrappedDriver, assert_same_model, small_config  # isort: skip

STATES = ["connecting", "coarse_scanning", "modelling", "selecting_rois", "fine_scanning"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "session"
    outcome = start_session(small_config(out))
    assert outcome.error is None, outcome.error
    return out


class OnEvent:
    """A job listener that calls ``action(job)`` at the n-th event matching ``match``."""

    def __init__(self, match, action, nth: int = 1) -> None:
        self.match, self.action, self.nth, self.seen, self.job = match, action, nth, 0, None

    def attach(self, job) -> None:
        self.job = job

    def on_job_event(self, event) -> None:
        if self.match(event):
            self.seen += 1
            if self.seen == self.nth:
                self.action(self.job)


def coarse_rays(session: Path, rows_only: bool = False) -> int:
    """Rays the coarse stage fired, both passes (``rows_only``: less its probe columns),
    counted from the stored rasters."""
    store = SessionStore.open(session)
    rasters = [store.read_raster(key) for key in store.coarse_rasters()]
    return sum(len(r) for r in rasters if not (rows_only and r.window.by_columns))


def is_fine_block(event) -> bool:
    return event["kind"] == "block" and event["key"].startswith("L1-")


def test_complete_session_writes_everything(reference: Path):
    manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["state"] == "done"
    visited = [h["to"] for h in manifest["history"]]
    assert visited[: len(STATES)] == STATES
    assert visited[-2:] == ["merging", "done"]
    assert manifest["device"]["model"]
    assert manifest["versions"]["numpy"] == np.__version__
    # 2.0 deg is 39 positions (2.00571 deg); [-24, 24] starts at position -467 (-24.017 deg),
    # so 24 columns fit in the window; tilt [-21, 21] from -408 (-20.983 deg): 21 rows. In two
    # passes the rows between are shot only where the first pass's rows show a cue, then probe
    # columns through the window opening's gap.
    grid = SessionGrid.from_dict(manifest["grid"]).coarse_window
    assert (grid.n_cols, grid.n_rows) == (24, 21)
    assert manifest["stages"]["coarse"]["rays"] == coarse_rays(reference)
    assert coarse_rays(reference, rows_only=True) <= 24 * 21
    assert manifest["points_coarse"] > 100
    assert manifest["points_fine"] > manifest["points_coarse"]
    assert manifest["device_seconds"] > 0
    plan = json.loads((reference / "plans" / "level-1.json").read_text())
    assert manifest["rois"] == len(plan["rois"]) > 0
    merged = read_cloud(reference / "merged.ply")
    assert len(merged) == manifest["points_merged"]
    level = merged.attributes["level"]
    assert set(np.unique(level)) == {0, 1}
    fine_ids = set(np.unique(merged.attributes["roi_id"][level == 1]))
    assert fine_ids <= {r["roi_id"] for r in plan["rois"]}
    res = 185.1428 / 3600
    assert sorted(np.unique(merged.attributes["step"])) == pytest.approx([10 * res, 39 * res])
    assert (reference / "clouds" / "coarse.ply").exists()
    assert (reference / "clouds" / "level-1.ply").exists()
    events = [json.loads(line) for line in (reference / "events.jsonl").read_text().splitlines()]
    kinds = {e["kind"] for e in events}
    assert {"run_started", "transition", "block", "stage_summary", "run_finished"} <= kinds


def test_two_levels_rescan_each_roi_finer(tmp_path: Path):
    out = tmp_path / "s"
    outcome = start_session(small_config(out, levels=2, fine={"step_deg": 1.0}))
    assert outcome.state == "done", outcome.error
    level1 = json.loads((out / "plans" / "level-1.json").read_text())
    level2 = json.loads((out / "plans" / "level-2.json").read_text())
    ids1 = {r["roi_id"] for r in level1["rois"]}
    res = 185.1428 / 3600  # 1.0 deg is 19 positions, 0.5 deg 10 (0.514 deg)
    assert level1["step_deg"] == pytest.approx(19 * res)
    assert level2["step_deg"] == pytest.approx(10 * res)
    assert level2["nominal_step_deg"] == 0.5
    assert level2["rois"], "level 2 found no ROI inside the level-1 ROIs"
    assert {r["parent"] for r in level2["rois"]} <= ids1
    assert not ({r["roi_id"] for r in level2["rois"]} & ids1)
    history = [h["to"] for h in json.loads((out / "manifest.json").read_text())["history"]]
    assert history.count("modelling") == 2
    merged = read_cloud(out / "merged.ply")
    assert set(np.unique(merged.attributes["level"])) == {0, 1, 2}
    assert outcome.result["levels"] == 2


def test_abort_mid_fine_scan_keeps_data_then_resume_matches(tmp_path: Path, reference: Path):
    out = tmp_path / "s"
    trigger = OnEvent(is_fine_block, lambda job: job.request_abort(), nth=3)
    wrapped: list[WrappedDriver] = []

    def factory(config):
        wrapped.append(WrappedDriver(driver_from_config(config)))
        return wrapped[-1]

    outcome = start_session(
        small_config(out), listeners=[trigger], on_job=trigger.attach, driver_factory=factory
    )
    assert isinstance(outcome.error, SessionAborted)
    assert outcome.exit_code == ExitCode.ABORTED
    assert outcome.state == "aborted"
    assert wrapped[0].safe_stops >= 1
    store = SessionStore.open(out)
    assert store.read_manifest()["state"] == "aborted"
    fine = [k for k in store.rasters() if k.level == 1]
    assert fine, "the fine data acquired before the abort is gone"
    assert sum(len(store.read_raster(k)) for k in fine) >= 3
    assert not (out / "merged.ply").exists()
    again = resume_session(out)
    assert again.state == "done", again.error
    assert_same_model(out, reference)
    runs = store.read_manifest()["runs"]
    assert [r["final_state"] for r in runs] == ["aborted", "done"]


def test_pause_then_continue_gives_the_same_model(tmp_path: Path, reference: Path):
    out = tmp_path / "s"
    trigger = OnEvent(lambda e: e["kind"] == "block", lambda job: job.request_pause(), nth=2)
    prompts: list[str] = []

    def prompt() -> bool:
        prompts.append("asked")
        return True

    outcome = start_session(
        small_config(out), listeners=[trigger], on_job=trigger.attach, pause_prompt=prompt
    )
    assert outcome.state == "done", outcome.error
    assert prompts == ["asked"]
    kinds = [e["kind"] for e in SessionStore(out).read_events()]
    assert kinds.index("paused") < kinds.index("resumed")
    assert_same_model(out, reference)


def test_abort_at_the_pause_prompt(tmp_path: Path):
    out = tmp_path / "s"
    trigger = OnEvent(lambda e: e["kind"] == "block", lambda job: job.request_pause())
    outcome = start_session(
        small_config(out), listeners=[trigger], on_job=trigger.attach, pause_prompt=lambda: False
    )
    assert outcome.state == "aborted"
    assert isinstance(outcome.error, SessionAborted)


def test_recoverable_fault_is_retried(tmp_path: Path, reference: Path):
    out = tmp_path / "s"
    drivers: list[WrappedDriver] = []

    def factory(config):
        drivers.append(
            WrappedDriver(driver_from_config(config), [DeviceTimeoutError("injected timeout")])
        )
        return drivers[-1]

    outcome = start_session(small_config(out), driver_factory=factory)
    assert outcome.state == "done", outcome.error
    retries = [e for e in SessionStore(out).read_events() if e["kind"] == "retry"]
    assert len(retries) == 1
    assert "injected timeout" in retries[0]["error"]
    assert_same_model(out, reference)


def test_persistent_fault_fails_safely_and_resumes(tmp_path: Path, reference: Path):
    out = tmp_path / "s"
    faults = [DeviceFault("laser fault", code=42) for _ in range(10)]
    drivers: list[WrappedDriver] = []

    def factory(config):
        drivers.append(WrappedDriver(driver_from_config(config), faults, fail_at_block=0))
        return drivers[-1]

    outcome = start_session(small_config(out, retry={"max_attempts": 3}), driver_factory=factory)
    assert outcome.state == "failed"
    assert outcome.exit_code == ExitCode.DEVICE
    assert drivers[0].safe_stops >= 1
    assert drivers[0].rasters == 3
    assert "E042" in SessionStore(out).read_manifest()["runs"][-1]["error"]
    again = resume_session(out)
    assert again.state == "done", again.error
    assert_same_model(out, reference)


def test_window_outside_the_device_limits_fails_before_moving(tmp_path: Path):
    out = tmp_path / "s"
    drivers: list[WrappedDriver] = []

    def factory(config):
        drivers.append(WrappedDriver(driver_from_config(config)))
        return drivers[-1]

    config = small_config(out, coarse={"pan_deg": [-179, 179], "tilt_deg": [-10, 10]})
    outcome = start_session(config, driver_factory=factory)
    assert outcome.state == "failed"
    assert isinstance(outcome.error, ConfigError)
    assert "outside the travel limits" in str(outcome.error)
    assert outcome.exit_code == ExitCode.USAGE
    assert drivers[0].rasters == 0
    assert not (out / "rasters").exists()


def test_resume_of_a_done_session_changes_nothing(reference: Path):
    before = (reference / "manifest.json").read_text()
    outcome = resume_session(reference)
    assert outcome.state == "done"
    assert (reference / "manifest.json").read_text() == before


def test_point_budget_is_honoured_most_valuable_first(tmp_path: Path, reference: Path):
    full = json.loads((reference / "plans" / "level-1.json").read_text())
    best = max(full["rois"], key=lambda r: (r["value"], -r["roi_id"]))
    # Exactly enough for the most valuable ROI: it is planned first, so it is the one scanned.
    budget = coarse_rays(reference) + best["points"]
    out = tmp_path / "s"
    outcome = start_session(small_config(out, budget={"points": budget}))
    assert outcome.state == "done", outcome.error
    plan = json.loads((out / "plans" / "level-1.json").read_text())
    assert [r["roi_id"] for r in plan["rois"]] == [best["roi_id"]]
    assert len(plan["over_budget"]) == len(full["rois"]) - 1
    values = {r["roi_id"]: r["value"] for r in full["rois"]}
    ordered = [values[i] for i in plan["order"] if i in values]
    assert ordered == sorted(ordered, reverse=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["rays"] == budget


@pytest.fixture(scope="module")
def strategy_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference session with the strategy's own windows (``[fine] planner``)."""
    out = tmp_path_factory.mktemp("ref-strategy") / "session"
    outcome = start_session(small_config(out, fine__planner="strategy"))
    assert outcome.error is None, outcome.error
    return out


@pytest.mark.parametrize("slack", [1.01, 0.99])
def test_device_time_budget_admits_an_roi_only_if_it_fits(
    tmp_path: Path, strategy_reference: Path, slack: float
):
    """The strategy's rule: a device-time budget is rays at the coarse scan's time per ray."""
    reference = strategy_reference
    ref = json.loads((reference / "manifest.json").read_text())
    best = json.loads((reference / "plans" / "level-1.json").read_text())["rois"][0]
    coarse_s = ref["stages"]["coarse"]["device_seconds"]
    per_ray = coarse_s / coarse_rays(reference)  # the planner's estimate: coarse time per ray
    budget_s = coarse_s + per_ray * best["points"] * slack
    out = tmp_path / "s"
    config = small_config(out, budget={"device_seconds": budget_s}, fine__planner="strategy")
    outcome = start_session(config)
    assert outcome.state == "done", outcome.error
    plan = json.loads((out / "plans" / "level-1.json").read_text())
    scanned = {r["roi_id"] for r in plan["rois"]}
    assert (best["roi_id"] in scanned) == (slack > 1)
    assert (best["roi_id"] in plan["over_budget"]) == (slack < 1)


def test_a_full_disk_fails_safely_and_resume_completes(
    tmp_path: Path, reference: Path, monkeypatch: pytest.MonkeyPatch
):
    import errno

    from controller.errors import SessionStorageError
    from controller.store import SessionStore as Store

    real = Store.write_chunk
    calls = {"n": 0}

    def write_chunk(self, key, block):
        calls["n"] += 1
        if calls["n"] == 30:
            err = OSError(errno.ENOSPC, "No space left on device")
            raise SessionStorageError(f"{key}: cannot write: {err.strerror}") from err
        return real(self, key, block)

    monkeypatch.setattr(Store, "write_chunk", write_chunk)
    out = tmp_path / "s"
    drivers: list[WrappedDriver] = []

    def factory(config):
        drivers.append(WrappedDriver(driver_from_config(config)))
        return drivers[-1]

    outcome = start_session(small_config(out), driver_factory=factory)
    assert outcome.state == "failed"
    assert outcome.exit_code == ExitCode.STORAGE
    assert "No space left" in str(outcome.error)
    assert drivers[0].safe_stops >= 1
    monkeypatch.setattr(Store, "write_chunk", real)
    again = resume_session(out)
    assert again.state == "done", again.error
    assert_same_model(out, reference)
