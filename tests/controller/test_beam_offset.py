"""The beam offset comes from the identified device, in the session and in its report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.report.data import load_session
from controller.session import start_session
from controller.store import SessionStore
from selscan.cloud_io import read_cloud
from selscan.geometry import points_from_polar

from session_helpers import coarse_samples, scansim_url, small_config  # isort: skip

OFFSET = [0.0, 0.02, 0.05]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("offset") / "s"
    driver = {"url": scansim_url("door"), "options": {"beam_offset_m": OFFSET}}
    outcome = start_session(small_config(out, driver=driver))
    assert outcome.error is None, outcome.error
    return out


def _coarse_points(session: Path, offset: list[float]) -> np.ndarray:
    pan, tilt, rng = coarse_samples(SessionStore.open(session), probes=True)  # as coarse.ply
    pts = points_from_polar(pan, tilt, rng, offset)
    return pts[np.isfinite(pts).all(axis=1)]


def test_the_device_entry_records_the_offset_the_points_were_made_with(session: Path):
    manifest = json.loads((session / "manifest.json").read_text())
    assert manifest["device"]["beam_offset_m"] == OFFSET
    stored = read_cloud(session / "clouds" / "coarse.ply").points
    np.testing.assert_array_equal(stored, _coarse_points(session, OFFSET))
    assert not np.allclose(stored, _coarse_points(session, [0.0, 0.0, 0.0]))


def _edited(session: Path, tmp_path: Path, device_offset, option_offset) -> Path:
    """The session's coarse scan under a manifest whose offsets are changed (nothing else)."""
    copy = tmp_path / "copy"
    (copy / "rasters").mkdir(parents=True)
    for raster in (session / "rasters").glob("coarse*"):  # both passes
        (copy / "rasters" / raster.name).symlink_to(raster)
    manifest = json.loads((session / "manifest.json").read_text())
    if device_offset is None:
        del manifest["device"]["beam_offset_m"]  # as a session recorded before the field
    else:
        manifest["device"]["beam_offset_m"] = device_offset
    manifest["config"]["driver"]["options"]["beam_offset_m"] = option_offset
    (copy / "manifest.json").write_text(json.dumps(manifest))
    return copy


def test_the_report_uses_the_device_offset(session: Path, tmp_path: Path):
    view = load_session(_edited(session, tmp_path, OFFSET, [0.0, 0.0, 0.9]))
    np.testing.assert_array_equal(view.coarse, _coarse_points(session, OFFSET))


def test_an_older_session_falls_back_to_the_driver_option(session: Path, tmp_path: Path):
    view = load_session(_edited(session, tmp_path, None, OFFSET))
    np.testing.assert_array_equal(view.coarse, _coarse_points(session, OFFSET))
