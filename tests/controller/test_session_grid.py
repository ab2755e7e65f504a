"""A session on the emulator with steps that are not whole positions (1.0 deg = 19 positions).

The fine windows must cover the flagged coarse cells where the head really measured them, at
the far side of the window too, and a resumed session must keep the recorded grid.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError, SessionAborted
from controller.session import resume_session, start_session
from controller.session_keys import ModelKey, RasterKey
from controller.store import SessionStore
from selscan.coarse_fill import first_pass
from selscan.device_grid import SessionGrid
from selscan.geometry import points_from_polar
from selscan.planning import AngularLimits
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel, SelectionRequest

from session_helpers import assert_same_model, coarse_samples, small_config  # isort: skip

RES = 185.1428 / 3600
SETTINGS = {
    "coarse": {"pan_deg": [-14.0, 14.0], "tilt_deg": [-10.0, 10.0], "step_deg": 1.0},
    "fine": {"step_deg": 0.5},
    "roi": {"margin_deg": 0.3, "min_window_points": 1},
}


def config(out: Path):
    return small_config(out, scene="figurine", **SETTINGS)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("grid") / "session"
    outcome = start_session(config(out))
    assert outcome.error is None, outcome.error
    return out


def positions(angles: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(angles) / RES).astype(np.int64)


def test_the_manifest_records_the_effective_grid_beside_the_config(session: Path):
    manifest = json.loads((session / "manifest.json").read_text())
    assert manifest["config"]["coarse"]["step_deg"] == 1.0  # as the operator gave it
    assert manifest["config"]["fine"]["step_deg"] == 0.5
    grid = SessionGrid.from_dict(manifest["grid"])
    assert grid.coarse_step.pan_deg == pytest.approx(19 * RES)
    assert grid.coarse_step.tilt_deg == pytest.approx(19 * RES)
    assert grid.fine_step(1).pan_deg == pytest.approx(10 * RES)
    store = SessionStore.open(session)
    # In two passes: the first is every other row of the grid's coarse window.
    assert store.read_window(RasterKey.COARSE) == first_pass(grid.coarse_window)
    pan, tilt, _ = coarse_samples(store)
    # The poses the head reported are the grid's, pose for pose.
    np.testing.assert_allclose(np.unique(pan), grid.coarse_window.pan_values())
    rows = grid.coarse_window.tilt_values()
    assert all(np.isclose(rows, t, atol=1e-9).any() for t in np.unique(tilt))
    plan = json.loads((session / "plans" / "level-1.json").read_text())
    assert plan["step_deg"] == pytest.approx(10 * RES)
    assert plan["nominal_step_deg"] == 0.5


def _selected_cells(session: Path, grid: SessionGrid) -> list[tuple[int, int]]:
    """Re-run the session's strategy on its stored coarse scan: the flagged cells' poses."""
    store = SessionStore.open(session)
    manifest = store.read_manifest()
    pan, tilt, rng = coarse_samples(store)  # both passes
    points = points_from_polar(pan, tilt, rng).reshape(-1, 3)
    scan = ScanCloud(grid.coarse_step.pan_deg, pan, tilt, rng, points, grid.coarse_step.tilt_deg)
    model = MapModel(*store.read_model(ModelKey.COARSE))
    dev = manifest["device"]
    limits = AngularLimits(
        dev["pan"]["min_deg"], dev["pan"]["max_deg"], dev["tilt"]["min_deg"], dev["tilt"]["max_deg"]
    )
    cfg = manifest["config"]
    request = SelectionRequest(
        grid.origin,
        limits,
        grid.fine_step(1).pan_deg,
        cfg["roi"]["margin_deg"],
        1,
        fine_tilt_step_deg=grid.fine_step(1).tilt_deg,
    )
    selection = make_strategy(cfg["roi"]["strategy"], cfg["roi"]["options"]).select(
        scan, model, request
    )
    ids = np.concatenate([r.sample_ids for r in selection.rois])
    return sorted(zip(positions(pan[ids]), positions(tilt[ids]), strict=True))


def test_fine_poses_cover_every_flagged_coarse_cell_to_the_far_side(session: Path):
    grid = SessionGrid.from_dict(json.loads((session / "manifest.json").read_text())["grid"])
    cells = _selected_cells(session, grid)
    assert cells, "the figurine should have flagged cells"
    far_pan = max(c[0] for c in cells) * RES
    assert far_pan > 9.0, "no flagged cell on the far side: the test would not see the drift"
    store = SessionStore.open(session)
    visited: set[tuple[int, int]] = set()
    # The fine level's rasters, and the coarse stage's probe columns (at the fine step: the
    # fine level leaves their poses out).
    probes = [k for k in store.coarse_rasters() if store.read_window(k).by_columns]
    for key in [*(k for k in store.rasters() if k.level == 1), *probes]:
        data = store.read_raster(key)
        visited |= set(zip(positions(data.pan_deg), positions(data.tilt_deg), strict=True))
    origin = tuple(positions(np.array([grid.origin.pan_deg, grid.origin.tilt_deg])))
    coarse, fine = 19, 10
    for pan_c, tilt_c in cells:
        # Fine grid positions inside the half-open cell centred on the coarse pose.
        want = _cell_positions(pan_c, tilt_c, origin, coarse, fine)
        assert want, (pan_c, tilt_c)
        missing = want - visited
        assert not missing, f"cell at {pan_c * RES:.3f}, {tilt_c * RES:.3f} deg: {sorted(missing)}"


def _cell_positions(pan_c, tilt_c, origin, coarse, fine) -> set[tuple[int, int]]:
    """Fine grid positions in the cell, in integer positions (doubled: the half step is exact)."""

    def axis(centre: int, o: int) -> list[int]:
        lo = -(-(2 * centre - coarse - 2 * o) // (2 * fine))  # ceil
        out = []
        j = lo
        while 2 * (o + j * fine) < 2 * centre + coarse:
            out.append(o + j * fine)
            j += 1
        return out

    return {(a, b) for a in axis(pan_c, origin[0]) for b in axis(tilt_c, origin[1])}


def test_abort_then_resume_keeps_the_grid_and_the_model(tmp_path: Path, session: Path):
    out = tmp_path / "s"
    state = {"blocks": 0}

    class AbortInFine:
        job = None

        def on_job_event(self, event) -> None:
            if event["kind"] == "block" and event["key"].startswith("L1-"):
                state["blocks"] += 1
                if state["blocks"] == 2:
                    self.job.request_abort()

    listener = AbortInFine()
    outcome = start_session(
        config(out), listeners=[listener], on_job=lambda job: setattr(listener, "job", job)
    )
    assert isinstance(outcome.error, SessionAborted)
    grid_before = json.loads((out / "manifest.json").read_text())["grid"]
    again = resume_session(out)
    assert again.state == "done", again.error
    assert json.loads((out / "manifest.json").read_text())["grid"] == grid_before
    assert_same_model(out, session)


def test_resume_refuses_a_grid_it_would_snap_differently(tmp_path: Path):
    out = tmp_path / "s"
    outcome = start_session(
        config(out),
        listeners=[],
        on_job=lambda job: job.listeners.append(_AbortAfterCoarse(job)),
    )
    assert isinstance(outcome.error, SessionAborted)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["grid"]["fine_steps"][0]["pan_deg"] = 0.5  # the nominal step: not this head's
    (out / "manifest.json").write_text(json.dumps(manifest))
    again = resume_session(out)
    assert isinstance(again.error, ConfigError)
    assert "would be" in str(again.error)
    assert "original head" in str(again.error)


class _AbortAfterCoarse:
    def __init__(self, job) -> None:
        self.job = job

    def on_job_event(self, event) -> None:
        if event["kind"] == "stage_summary" and event["stage"] == "coarse":
            self.job.request_abort()


def test_status_shows_the_effective_steps_beside_the_config(session: Path, capsys):
    from controller.cli import main

    assert main(["status", str(session)]) == 0
    out = capsys.readouterr().out
    assert f"coarse      {19 * RES:.6g} deg step (config 1.0)" in out
    assert f"fine L1     {10 * RES:.6g} deg step (config 0.5)" in out
    assert main(["status", str(session), "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["grid"]["coarse"]["pan_step_deg"] == pytest.approx(19 * RES)
