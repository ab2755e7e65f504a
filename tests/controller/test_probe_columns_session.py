"""Sessions on the emulator with a wire frame whose rungs lie between two coarse rows: the
second pass's probe columns find them, the fine level rescans them, a resume keeps them
(``[coarse] probe_gaps``, :mod:`selscan.gap_probes`)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.commands.status import collect
from controller.errors import SessionAborted
from controller.records import window_from_dict
from controller.report.data import load_session
from controller.report.figures import coarse_figure
from controller.session import resume_session, start_session
from controller.session_keys import RasterKey
from controller.store import SessionStore
from selscan.cloud_io import read_cloud
from selscan.evaluation import GroundTruth, evaluate_cloud
from selscan.geometry import points_from_polar, polar_from_points
from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_image import range_image
from sim_device.scenes import build_scene

from session_helpers import assert_same_model, coarse_samples, small_config  # isort: skip

SCENE = "wire:2"  # a frame whose rungs the coarse rows of this grid all miss
RES = 185.1428 / 3600
COARSE, FINE = 10 * RES, 2 * RES


def _window() -> dict[str, list[float]]:
    pan, tilt, _ = polar_from_points(np.asarray(build_scene(SCENE).vertices, dtype=np.float64))

    def around(a: np.ndarray) -> list[float]:
        return [
            COARSE * (math.floor(a.min() / COARSE) - 2),
            COARSE * (math.ceil(a.max() / COARSE) + 2),
        ]

    return {"pan_deg": around(pan), "tilt_deg": around(tilt)}


def config(out: Path, probe_gaps: bool = True, **overrides: Any) -> Any:
    coarse = {**_window(), "step_deg": COARSE, "probe_gaps": probe_gaps}
    return small_config(
        out,
        driver={"url": f"scansim://?scene={SCENE}&seed=7&noise=0.2,0"},
        coarse=coarse,
        fine={"step_deg": FINE},
        roi={"margin_deg": COARSE / 2},
        **overrides,
    )


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> dict[bool, Path]:
    out = {}
    for probes in (True, False):
        path = tmp_path_factory.mktemp("probes") / f"probes-{probes}"
        outcome = start_session(config(path, probes))
        assert outcome.error is None, outcome.error
        out[probes] = path
    return out


def _hidden_returns(store: SessionStore) -> np.ndarray:
    """(pan, tilt) of the probe columns' returns between two coarse rows at a grid column where
    neither row returned: what no row saw."""
    pan, tilt, rng = coarse_samples(store)
    rows = ScanCloud(FINE, pan, tilt, rng, points_from_polar(pan, tilt, rng), COARSE)
    image = range_image(rows.every_nth_column(5, float(pan.min())))
    found = []
    for key in store.coarse_rasters():
        data = store.read_raster(key)
        if not data.window.by_columns:
            continue
        u = (data.tilt_deg - image.tilt0_deg) / image.tilt_step_deg
        c = np.rint((data.pan_deg - image.pan0_deg) / image.pan_step_deg).astype(int)
        for k in np.flatnonzero(np.isfinite(data.range_m) & (np.abs(u - np.rint(u)) > 0.15)):
            r = int(np.floor(u[k]))
            if not (image.hit[r, c[k]] or image.hit[r + 1, c[k]]):
                found.append((data.pan_deg[k], data.tilt_deg[k]))
    return np.asarray(found, dtype=np.float64).reshape(-1, 2)


def _covered(session: Path, poses: np.ndarray) -> np.ndarray:
    plan = json.loads((session / "plans" / "level-1.json").read_text())
    windows = [window_from_dict(w) for roi in plan["rois"] for w in roi["windows"]]
    inside = np.zeros(len(poses), dtype=bool)
    for w in windows:
        inside |= (
            (poses[:, 0] >= w.pan_min_deg - 1e-6)
            & (poses[:, 0] <= w.pan_max_deg + 1e-6)
            & (poses[:, 1] >= w.tilt_min_deg - 1e-6)
            & (poses[:, 1] <= w.tilt_max_deg + 1e-6)
        )
    return inside


def test_the_second_pass_holds_probe_columns_and_the_fine_level_rescans_what_they_found(
    sessions: dict[bool, Path],
) -> None:
    store = SessionStore.open(sessions[True])
    plan = store.read_second_pass()
    assert plan is not None
    columns = [w for w in plan if w.by_columns]
    assert columns
    assert all(w.n_cols == 1 and math.isclose(w.tilt_step_deg, FINE, rel_tol=1e-3) for w in columns)
    assert [store.read_window(k) for k in store.coarse_rasters()[1:]] == list(plan)
    hidden = _hidden_returns(store)
    assert len(hidden) > 0
    # Along the rungs, three fine steps either side of the columns (their own poses are
    # measured, so the fine level leaves them out): only the probes saw the rungs there.
    beside = np.concatenate([hidden + np.array([d * FINE, 0.0]) for d in (-3, 3)])
    with_probes, without_probes = (_covered(sessions[p], beside).mean() for p in (True, False))
    assert with_probes >= 0.9  # measured: 1.00
    assert without_probes <= 0.1  # measured: 0.00
    # The report's caption and `selscan status` name them.
    caption = coarse_figure(load_session(sessions[True])).caption
    assert f"and {len(columns)} probe column(s) through the gaps of its rows" in caption
    status = collect(sessions[True])
    assert (status["coarse_probes"], status["coarse_fill_rows"]) == (
        len(columns),
        len(plan) - len(columns),
    )
    without = SessionStore.open(sessions[False]).read_second_pass()
    assert without is not None
    assert not any(w.by_columns for w in without)
    # The probe shots are in the coarse stage's cloud, less those where a column crosses a row
    # (the row shot that pose), and counted in the stage's points.
    coarse = read_cloud(sessions[True] / "clouds" / "coarse.ply").points
    rows = np.isfinite(coarse_samples(store)[2]).sum()
    _, _, with_probes = coarse_samples(store, probes=True)
    assert rows < len(coarse) < np.isfinite(with_probes).sum()
    manifest = json.loads((sessions[True] / "manifest.json").read_text())
    assert manifest["stages"]["coarse"]["points"] == manifest["points_coarse"] == len(coarse)
    # No probe pose is shot twice, and none is in the merged model twice.
    probe_poses = [
        (round(p, 9), round(t, 9))
        for w in columns
        for p, t in zip(np.full(w.n_rows, w.pan_min_deg), w.tilt_values(), strict=True)
    ]
    assert len(set(probe_poses)) == len(probe_poses)
    merged = read_cloud(sessions[True] / "merged.ply")
    pan, tilt, _ = polar_from_points(np.asarray(merged.points, dtype=np.float64))
    poses = np.rint(np.column_stack([pan, tilt]) / (RES / 10))
    assert len(np.unique(poses, axis=0)) == len(poses)


def test_the_rescanned_rungs_raise_the_feature_completeness(sessions: dict[bool, Path]) -> None:
    mesh = build_scene(SCENE)
    truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=200_000)
    scores = {
        probes: evaluate_cloud(read_cloud(path / "merged.ply").points, truth).at(0.0025)
        for probes, path in sessions.items()
    }
    assert scores[True].feature_completeness > scores[False].feature_completeness + 0.03


class _AbortAt:
    """Asks the job to stop at the ``nth`` block of a raster whose window ``wanted`` accepts."""

    def __init__(self, wanted: Any, nth: int = 1) -> None:
        self.wanted, self.nth, self.blocks = wanted, nth, 0
        self.job: Any = None

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] != "block" or self.job is None:
            return
        key = RasterKey.parse(event["key"])
        if key is not None and self.wanted(key, self.job.store.read_window(key)):
            self.blocks += 1
            if self.blocks == self.nth:
                self.job.request_abort()


def _stopped(out: Path, listener: _AbortAt) -> SessionStore:
    """A session on the wire frame stopped by ``listener``, and its store."""
    outcome = start_session(
        config(out), listeners=[listener], on_job=lambda job: setattr(listener, "job", job)
    )
    assert isinstance(outcome.error, SessionAborted)
    return SessionStore.open(out)


def test_a_session_stopped_in_its_second_pass_resumes_to_the_same_model(
    tmp_path: Path, sessions: dict[bool, Path]
) -> None:
    out = tmp_path / "s"
    store = _stopped(out, _AbortAt(lambda key, window: window.by_columns))
    begun = [k for k in store.coarse_rasters() if store.read_window(k).by_columns]
    assert begun  # stopped among the probe columns
    assert not store.read_raster(begun[-1]).complete
    again = resume_session(out)
    assert again.state == "done", again.error
    assert_same_model(out, sessions[True])


def test_columns_that_would_take_the_stage_over_the_budget_are_left_out_with_a_note(
    tmp_path: Path, sessions: dict[bool, Path]
) -> None:
    estimates = [
        e["device_seconds_estimate"]
        for e in SessionStore.open(sessions[True]).read_events()
        if e["kind"] == "estimate" and e["stage"] == "coarse"
    ]
    rows_at_most, with_columns = estimates
    assert rows_at_most < with_columns  # the columns come on top of the first estimate
    out = tmp_path / "s"
    budget = (rows_at_most + with_columns) / 2
    outcome = start_session(config(out, budget={"device_seconds": budget}))
    # What is left of the budget may not hold the fine stage: then that stage is refused.
    assert outcome.error is None or "fine stage" in str(outcome.error)
    events = SessionStore.open(out).read_events()
    notes = [e["message"] for e in events if e["kind"] == "note"]
    assert any("probe column(s) are left out" in n for n in notes)
    plan = SessionStore.open(out).read_second_pass()
    assert plan is not None
    assert not any(w.by_columns for w in plan)
    coarse = [e for e in events if e["kind"] == "stage_summary" and e["stage"] == "coarse"]
    assert coarse  # the coarse stage ran to its end within the budget
    assert coarse[0]["device_seconds"] <= budget


def test_a_resumed_stage_counts_the_seconds_its_earlier_runs_spent(tmp_path: Path) -> None:
    from controller.resume_checks import config_digests

    out = tmp_path / "s"
    store = _stopped(out, _AbortAt(lambda key, window: key.name == "coarse-W001", nth=2))
    spent = sum(store.read_raster(k).device_seconds for k in store.coarse_rasters())
    estimates = [e for e in store.read_events() if e["kind"] == "estimate"]
    whole = estimates[-1]["device_seconds_estimate"]  # the stage with its second pass planned
    assert 1.0 < spent < whole - 1.0
    # A budget the rest of the stage fits in, but not with what its first run spent.
    manifest = store.read_manifest()
    manifest["config"]["budget"]["device_seconds"] = whole - 0.5
    manifest["config_digests"] = config_digests(manifest["config"])
    store.write_manifest(manifest)
    again = resume_session(out)
    assert again.error is not None
    assert "left of the device-time budget" in str(again.error)
    assert "coarse stage" in str(again.error)
