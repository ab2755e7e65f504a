"""Sessions scan their regions' poses by the fastest sweeps (``[fine] planner``), emulated."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.records import plan_from_json, plan_to_json, window_from_dict
from controller.session import resume_session, start_session
from selscan.cloud_io import read_cloud
from selscan.geometry import polar_from_points
from selscan.merge import inside_windows
from selscan.sweep_plan import FineGrid
from tests.controller.session_helpers import AbortAfterCoarse, assert_same_model, small_config


def _session(out: Path, planner: str) -> dict[str, Any]:
    config = small_config(out, coarse__step_deg=1.0, fine__planner=planner)
    outcome = start_session(config)
    assert outcome.state == "done", outcome.error
    return json.loads((out / "manifest.json").read_text())


def _plan(out: Path) -> dict[str, Any]:
    return json.loads((out / "plans" / "level-1.json").read_text())


def _fine_seconds(manifest: dict[str, Any]) -> float:
    return float(manifest["device_seconds"] - manifest["stages"]["coarse"]["device_seconds"])


def _grid_poses(session: Path, windows: list[Any]) -> set[tuple[int, int]]:
    """The poses of ``windows`` on the session's level-1 grid, as grid indices."""
    grid = json.loads((session / "manifest.json").read_text())["grid"]
    plan = _plan(session)
    fine = FineGrid(
        grid["coarse"]["pan_deg"][0],
        grid["coarse"]["tilt_deg"][0],
        plan["step_deg"],
        plan["tilt_step_deg"],
    )
    return {(int(p), int(t)) for p, t in fine.cells(windows)} if windows else set()


def _poses(session: Path) -> set[tuple[int, int]]:
    """Every fine pose the session's level-1 plan scans, as grid indices."""
    plan = _plan(session)
    return _grid_poses(session, [window_from_dict(w) for r in plan["rois"] for w in r["windows"]])


def _probe_poses(session: Path) -> set[tuple[int, int]]:
    """The level-1 grid poses of the coarse stage's probe columns, as grid indices."""
    second = json.loads((session / "plans" / "coarse-second-pass.json").read_text())
    return _grid_poses(
        session, [window_from_dict(w) for w in second["windows"] if w.get("by_columns")]
    )


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("planners")
    for planner in ("time_aware", "strategy"):
        _session(root / planner, planner)
    return {p: root / p for p in ("time_aware", "strategy")}


def test_the_time_aware_plan_scans_every_wanted_pose_in_fewer_device_seconds(
    sessions: dict[str, Path],
) -> None:
    timed, given = _plan(sessions["time_aware"]), _plan(sessions["strategy"])
    assert "sweep" not in given
    assert "scan_order" not in given
    sweep = timed["sweep"]
    assert sweep["shape"] != "given"
    assert sweep["model_seconds"] < sweep["strategy_model_seconds"]
    assert _poses(sessions["time_aware"]) >= _poses(sessions["strategy"])
    # The time-aware plan leaves out the poses the coarse stage's probe columns shot.
    probed = _poses(sessions["strategy"]) & _probe_poses(sessions["time_aware"])
    assert timed["rays"] == given["rays"] + sweep["extra_poses"] - len(probed)
    m_timed = json.loads((sessions["time_aware"] / "manifest.json").read_text())
    m_given = json.loads((sessions["strategy"] / "manifest.json").read_text())
    assert m_timed["stages"]["coarse"] == m_given["stages"]["coarse"]  # the same coarse scan
    # What the head measured is what the model priced (within 5 %), and less than today's.
    assert _fine_seconds(m_timed) == pytest.approx(sweep["model_seconds"], rel=0.05)
    assert _fine_seconds(m_given) == pytest.approx(sweep["strategy_model_seconds"], rel=0.05)
    assert _fine_seconds(m_timed) < _fine_seconds(m_given)


def test_regions_keep_their_ids_and_the_scan_order_names_each_window_once(
    sessions: dict[str, Path],
) -> None:
    timed, given = _plan(sessions["time_aware"]), _plan(sessions["strategy"])
    assert {r["roi_id"] for r in timed["rois"]} <= {r["roi_id"] for r in given["rois"]}
    pairs = [tuple(p) for p in timed["scan_order"]]
    assert sorted(pairs) == sorted(
        (r["roi_id"], i) for r in timed["rois"] for i in range(len(r["windows"]))
    )
    assert plan_to_json(plan_from_json(timed)) == timed  # stored and read back unchanged
    rasters = sorted(p.name for p in (sessions["time_aware"] / "rasters").iterdir())
    fine = [name for name in rasters if not name.startswith("coarse")]
    assert fine == sorted(f"L1-R{r:04d}-W{i:03d}" for r, i in pairs)


class _AbortInColumnWindow:
    """Aborts the job at the second block of the first column window of level 1."""

    def __init__(self) -> None:
        self.job: Any = None
        self.blocks = 0

    def attach(self, job: Any) -> None:
        self.job = job

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] != "block" or not event["key"].startswith("L1-"):
            return
        store = self.job.store
        window = json.loads((store.root / "rasters" / event["key"] / "window.json").read_text())
        if window.get("by_columns"):
            self.blocks += 1
            if self.blocks == 2:
                self.job.request_abort()


def test_a_session_aborted_inside_a_column_window_resumes_to_the_same_model(
    tmp_path: Path,
) -> None:
    # Without probe columns: with them the figurine's fine plan, its probed poses left out,
    # holds no column window for the test to stop in.
    config = {"coarse__step_deg": 1.0, "coarse__probe_gaps": False}
    whole = tmp_path / "whole"
    assert start_session(small_config(whole, "figurine", **config)).state == "done"
    plan = _plan(whole)
    assert any(w.get("by_columns") for r in plan["rois"] for w in r["windows"])
    cut = tmp_path / "cut"
    trigger = _AbortInColumnWindow()
    outcome = start_session(
        small_config(cut, "figurine", **config), listeners=[trigger], on_job=trigger.attach
    )
    assert outcome.state == "aborted"
    assert trigger.blocks == 2
    again = resume_session(cut)
    assert again.state == "done", again.error
    assert_same_model(cut, whole)
    assert _plan(cut) == plan
    # Merged by `replace`: no coarse point is left inside a fine window, columns included.
    merged = read_cloud(whole / "merged.ply")
    pan, tilt, _ = polar_from_points(np.asarray(merged.points, dtype=np.float64))
    windows = [window_from_dict(w) for r in plan["rois"] for w in r["windows"]]
    coarse = merged.attributes["level"] == 0
    assert not (inside_windows(pan, tilt, windows) & coarse).any()


def test_a_session_stored_before_the_new_settings_resumes_as_it_began(tmp_path: Path) -> None:
    """An older manifest lacks [gng] adapt_epochs and [fine] planner/columns: its remaining
    levels are modelled and planned as its first were (grown map, the rule's own windows)."""
    from controller.resume_checks import config_digests
    from controller.store import SessionStore

    old_ways = {"gng__adapt_epochs": 0, "fine__planner": "strategy", "fine__columns": False}
    whole = tmp_path / "whole"
    assert start_session(small_config(whole, coarse__step_deg=1.0, **old_ways)).state == "done"
    cut = tmp_path / "cut"

    trigger = AbortAfterCoarse()
    config = small_config(cut, coarse__step_deg=1.0)  # today's defaults
    assert start_session(config, listeners=[trigger], on_job=trigger.attach).state == "aborted"
    store = SessionStore.open(cut)
    manifest = store.read_manifest()
    assert not (cut / "plans" / "level-1.json").exists()
    old_keys = (("gng", "adapt_epochs"), ("fine", "planner"), ("fine", "columns"))
    for section, key in (*old_keys, ("coarse", "dense_rows")):
        del manifest["config"][section][key]  # as a selscan without these keys stored it
    manifest["config_digests"] = config_digests(manifest["config"])
    store.write_manifest(manifest)
    again = resume_session(cut)
    assert again.state == "done", again.error
    assert "sweep" not in _plan(cut)
    assert _plan(cut) == _plan(whole)
    assert_same_model(cut, whole)


def test_two_levels_aborted_in_the_second_resume_to_the_same_model(tmp_path: Path) -> None:
    """Level 2 plans several regions' clouds together and sweeps them in an interleaved scan
    order; cut inside it, a resume continues that order and gives the same model."""
    config = {"levels": 2, "fine": {"step_deg": 1.0}}
    whole = tmp_path / "whole"
    assert start_session(small_config(whole, **config)).state == "done"
    assert "sweep" in json.loads((whole / "plans" / "level-2.json").read_text())

    class AbortInLevelTwo:
        job: Any = None
        blocks = 0

        def attach(self, job: Any) -> None:
            self.job = job

        def on_job_event(self, event: dict[str, Any]) -> None:
            if event["kind"] == "block" and event["key"].startswith("L2-"):
                self.blocks += 1
                if self.blocks == 3:
                    self.job.request_abort()

    cut = tmp_path / "cut"
    trigger = AbortInLevelTwo()
    outcome = start_session(small_config(cut, **config), listeners=[trigger], on_job=trigger.attach)
    assert outcome.state == "aborted"
    assert resume_session(cut).state == "done"
    assert_same_model(cut, whole)
