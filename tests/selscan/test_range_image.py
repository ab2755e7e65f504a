"""The range image of a raster whose tilt step differs from its pan step."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from selscan.geometry import points_from_polar
from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_image import range_image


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
    rng = np.full(pan.size, 2.0)
    scan = ScanCloud(pan_step, pan, tilt, rng, points_from_polar(pan, tilt, rng), tilt_step)
    image = range_image(scan)
    assert image.shape == (rows, cols)
    assert image.measured.all()
    assert image.tilt_step_deg == pytest.approx(tilt_step)
    assert image.pan_step_deg == pytest.approx(pan_step)
