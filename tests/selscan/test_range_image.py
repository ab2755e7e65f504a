"""The range image of a raster whose tilt step differs from its pan step."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from selscan.geometry import points_from_polar
from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_image import neighbour, range_image


@given(st.integers(2, 12), st.integers(2, 9), st.integers(2, 8), st.floats(0.02, 0.5))
def test_rows_far_apart_in_tilt_are_neighbours_in_the_image(
    ratio: int, cols: int, rows: int, pan_step: float
) -> None:
    """Coarse rows shot at the fine pan step (tilt step ``ratio`` x the pan step) are laid out
    row next to row, every cell measured: the tilt axis is read at its own step, not at the
    pan step (which would leave ``ratio - 1`` empty rows between them)."""
    tilt_step = ratio * pan_step
    pan = np.tile(np.arange(cols) * pan_step, rows)
    tilt = np.repeat(-1.0 + np.arange(rows) * tilt_step, cols)
    range_m = np.full(pan.size, 2.0)
    points = points_from_polar(pan, tilt, range_m)
    scan = ScanCloud(pan_step, pan, tilt, range_m, points, tilt_step)
    image = range_image(scan)
    assert image.shape == (rows, cols)
    assert image.measured.all()
    assert image.tilt_step_deg == pytest.approx(tilt_step)
    assert image.pan_step_deg == pytest.approx(pan_step)


@pytest.mark.parametrize("tilt_step", [0.0, -0.5, float("nan")])
def test_a_bad_tilt_step_is_named(tilt_step: float) -> None:
    pan = np.array([0.0, 0.1])
    tilt = np.zeros(2)
    range_m = np.ones(2)
    scan = ScanCloud(0.1, pan, tilt, range_m, points_from_polar(pan, tilt, range_m), tilt_step)
    with pytest.raises(ValueError, match="tilt step"):
        range_image(scan)


def test_a_neighbour_farther_than_the_grid_is_the_fill_everywhere():
    # A crease baseline longer than a small image: before, the slices wrapped and failed.
    values = np.arange(6.0).reshape(2, 3)
    for d_row, d_col in ((0, 3), (0, -4), (2, 0), (-3, 1)):
        np.testing.assert_array_equal(neighbour(values, d_row, d_col, -1.0), np.full((2, 3), -1.0))
    np.testing.assert_array_equal(neighbour(values, 0, 2, -1.0), [[2.0, -1, -1], [5.0, -1, -1]])
