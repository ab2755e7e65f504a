"""A coarse raster shot at the fine pan step, seen on the coarse grid (every n-th column)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from selscan.geometry import points_from_polar
from selscan.scan_cloud import ScanCloud

STEP = 0.1


def _raster(pan0: float, cols: int, rows: int, pan_step: float, tilt_step: float) -> ScanCloud:
    """A serpentine raster's cloud: rows of ``cols`` shots, odd rows backwards."""
    pans, tilts = [], []
    for r in range(rows):
        row = pan0 + pan_step * np.arange(cols)
        pans.append(row[::-1] if r % 2 else row)
        tilts.append(np.full(cols, -1.0 + r * tilt_step))
    pan, tilt = np.concatenate(pans), np.concatenate(tilts)
    rng = 1.0 + 0.01 * np.sin(7 * pan) * np.cos(3 * tilt)
    return ScanCloud(pan_step, pan, tilt, rng, points_from_polar(pan, tilt, rng), tilt_step)


@given(st.integers(2, 6), st.integers(1, 8), st.integers(1, 5), st.floats(-10, 10))
def test_every_nth_column_is_the_raster_at_n_times_the_pan_step(
    n: int, coarse_cols: int, rows: int, pan0: float
) -> None:
    fine = _raster(pan0, (coarse_cols - 1) * n + 1, rows, STEP, n * STEP)
    coarse = _raster(pan0, coarse_cols, rows, n * STEP, n * STEP)
    view = fine.every_nth_column(n, pan0)
    assert view.step_deg == pytest.approx(coarse.step_deg)
    assert view.tilt_step_deg == pytest.approx(coarse.tilt_step_deg)
    np.testing.assert_allclose(view.pan_deg, coarse.pan_deg, atol=1e-9)
    np.testing.assert_allclose(view.tilt_deg, coarse.tilt_deg)
    np.testing.assert_allclose(view.points, coarse.points, atol=1e-9)


def test_a_pose_between_the_steps_is_refused() -> None:
    fine = _raster(0.0, 11, 2, STEP, 0.5)
    with pytest.raises(ValueError, match="between the scan's pan steps"):
        fine.every_nth_column(5, 0.03)
    with pytest.raises(ValueError, match="at least 1"):
        fine.every_nth_column(0, 0.0)
    assert fine.every_nth_column(1, 0.0).pan_deg.size == fine.pan_deg.size


@given(st.integers(1, 8), st.integers(2, 6), st.floats(-10, 10), st.randoms(use_true_random=False))
def test_raster_order_is_by_tilt_then_pan_and_keeps_each_sample_whole(
    cols: int, rows: int, pan0: float, shuffle
) -> None:
    cloud = _raster(pan0, cols, rows, STEP, 2 * STEP)
    order = list(range(cloud.pan_deg.size))
    shuffle.shuffle(order)
    mixed = ScanCloud(
        cloud.step_deg,
        cloud.pan_deg[order],
        cloud.tilt_deg[order],
        cloud.range_m[order],
        cloud.points[order],
        cloud.tilt_step_deg,
    )
    ordered = mixed.in_raster_order()
    keys = list(zip(ordered.tilt_deg, ordered.pan_deg, strict=True))
    assert keys == sorted(keys)
    # Each sample keeps its own range and point.
    again = points_from_polar(ordered.pan_deg, ordered.tilt_deg, ordered.range_m)
    np.testing.assert_allclose(ordered.points, again)
    assert sorted(ordered.range_m) == sorted(cloud.range_m)
