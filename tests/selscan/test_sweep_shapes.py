"""Rows, columns and segmented rows priced by the model on shapes whose answer is known."""

from __future__ import annotations

import numpy as np

from selscan.device_time import AxisTiming, HeadTiming
from selscan.sweep_plan import FineGrid
from selscan.sweep_shapes import shape_times

RES = 185.1428 / 3600
FACTORY = HeadTiming(AxisTiming(1000, 2000, RES, 2900), AxisTiming(1000, 2000, RES, 2900))
FAST = HeadTiming(AxisTiming(2900, 100000, RES, 2900), AxisTiming(2900, 100000, RES, 2900))
GRID = FineGrid(0.0, 0.0, 2 * RES, 2 * RES)


def _cells(p: range, t: range) -> np.ndarray:
    pp, tt = np.meshgrid(np.array(p), np.array(t))
    return np.column_stack([pp.ravel(), tt.ravel()]).astype(np.int64)


def test_a_tall_narrow_band_is_swept_along_its_length() -> None:
    # A silhouette edge: 6 cells wide, 200 tall; 200 ramp-bound rows or 6 long columns.
    times = shape_times(_cells(range(6), range(200)), GRID, FACTORY, 3)
    assert times.columns_s < 0.3 * times.rows_s
    assert times.column_share == 1.0


def test_a_wide_band_stays_rows() -> None:
    times = shape_times(_cells(range(200), range(6)), GRID, FACTORY, 3)
    assert times.columns_s == times.rows_s
    assert times.column_share == 0.0


def test_segmented_rows_save_only_on_gaps_the_row_plan_sweeps() -> None:
    def blocks(gap: int) -> np.ndarray:
        return np.concatenate(
            [_cells(range(10), range(20)), _cells(range(10 + gap, 20 + gap), range(20))]
        )

    # A gap of 10 cells is swept through at the factory ramps: the segmented estimate lies
    # between the bound (gaps free) and the rows.
    factory = shape_times(blocks(10), GRID, FACTORY, 3)
    assert factory.segmented_bound_s < factory.segmented_s < factory.rows_s
    # With ramps cheap, a gap of 100 cells is not swept at all: nothing to save.
    fast = shape_times(blocks(100), GRID, FAST, 3)
    assert fast.segmented_s == fast.rows_s
    assert fast.segmented_bound_s == fast.rows_s
