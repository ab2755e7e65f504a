"""The merged model keeps provenance and replaces superseded lower-level points."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from selscan.geometry import points_from_polar
from selscan.merge import merge_clouds
from selscan.scan_cloud import ScanCloud
from selscan.windows import ScanWindow


def raster(window: ScanWindow, level: int, roi_id: int, range_m: float = 1.0) -> ScanCloud:
    pan, tilt = np.meshgrid(window.pan_values(), window.tilt_values())
    pan, tilt = pan.ravel(), tilt.ravel()
    rng = np.full(pan.shape, range_m)
    cloud = ScanCloud(window.pan_step_deg, pan, tilt, rng, points_from_polar(pan, tilt, rng))
    return cloud.at_level(level, roi_id, (window,))


COARSE = ScanWindow.square((-5, 5), (-5, 5), 1.0)
FINE = ScanWindow.square((-0.5, 1.25), (-0.5, 0.25), 0.25)


def test_replace_drops_coarse_points_inside_fine_windows():
    coarse, fine = raster(COARSE, 0, -1), raster(FINE, 1, 3)
    merged = merge_clouds([coarse, fine])
    # Coarse poses (0,0) and (1,0) lie inside the fine window's area; nothing else does.
    assert merged.counts_by_level() == {0: 121 - 2, 1: FINE.n_points}
    assert set(merged.roi_id[merged.level == 1]) == {3}
    assert (merged.roi_id[merged.level == 0] == -1).all()
    assert set(merged.step_deg) == {1.0, 0.25}
    is_coarse = merged.level == 0
    coarse_poses = set(zip(merged.pan_deg[is_coarse], merged.tilt_deg[is_coarse], strict=True))
    assert (0.0, 0.0) not in coarse_poses
    assert (-1.0, 0.0) in coarse_poses


def test_keep_keeps_everything_and_drops_no_returns():
    coarse = raster(COARSE, 0, -1)
    pts = coarse.points.copy()
    pts[:5] = np.nan
    coarse = replace(coarse, points=pts)
    merged = merge_clouds([coarse, raster(FINE, 1, 0)], rule="keep")
    assert len(merged) == 121 - 5 + FINE.n_points
    assert np.isfinite(merged.points).all()


def test_merge_of_one_cloud_is_itself():
    coarse = raster(COARSE, 0, -1)
    merged = merge_clouds([coarse])
    np.testing.assert_array_equal(merged.points, coarse.points)


def test_unknown_rule_named():
    with pytest.raises(ValueError, match="unknown merge rule 'drop'"):
        merge_clouds([], rule="drop")  # type: ignore[arg-type]
