"""The coarse raster in two passes: the first shoots every other row, the second the rows
between only where the first returned (``"returns"``), so every cell beside a return keeps its
neighbours; the rows the ``"cues"`` form wants are tested in ``test_fill_cues.py``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.coarse_fill import (
    check_second_pass,
    every_row_between,
    fill_grid,
    fill_rows,
    first_pass,
    second_pass,
)
from selscan.device_time import AxisTiming, HeadTiming, plan_time
from selscan.fine_sweeps import plan_sweeps
from selscan.sweep_plan import FineGrid
from selscan.windows import ColumnWindow, ScanWindow

RES = 185.1428 / 3600
#: A PTU's factory dynamics with its base speed (positions/s, positions/s^2).
TIMING = HeadTiming(
    AxisTiming(2900, 2000, RES, 2900, 1000), AxisTiming(2900, 2000, RES, 2900, 1000)
)
CONTINUOUS_SERPENTINE = 3


def _window(cols: int, rows: int, k: int) -> ScanWindow:
    """A coarse window of ``cols`` x ``rows`` cells of 10 positions, its rows shot every
    ``10 / k`` positions (``k`` divides 10)."""
    step = 10 * RES
    return ScanWindow(-5 * step, (cols - 6) * step, -2 * step, (rows - 3) * step, step / k, step)


def _first_samples(window: ScanWindow, hit_cells: np.ndarray, k: int):
    """The first pass's samples: a return at every shot of a row whose coarse cell (the
    column at or below it) is in ``hit_cells`` (coarse rows x columns)."""
    first = first_pass(window)
    assert first is not None
    pan, tilt = np.meshgrid(first.pan_values(), first.tilt_values())
    rows = np.rint((tilt - window.tilt_min_deg) / window.tilt_step_deg).astype(int)
    shot = np.rint((pan - window.pan_min_deg) / window.pan_step_deg).astype(int)
    hit = hit_cells[rows, shot // k]
    return pan.ravel(), tilt.ravel(), hit.ravel()


def _cells_of(windows, window: ScanWindow, k: int) -> set[tuple[int, int]]:
    """The (row, coarse column) cells the ``windows`` shoot on the coarse grid."""
    out = set()
    for w in windows:
        for t in w.tilt_values():
            for p in w.pan_values():
                shot = round((p - window.pan_min_deg) / window.pan_step_deg)
                if shot % k == 0:
                    out.add((round((t - window.tilt_min_deg) / window.tilt_step_deg), shot // k))
    return out


def test_the_first_pass_is_every_other_row_from_the_first_and_needs_three_rows():
    window = _window(8, 7, 1)
    first = first_pass(window)
    assert first is not None
    assert np.allclose(first.tilt_values(), window.tilt_values()[::2])
    assert np.allclose(first.pan_values(), window.pan_values())
    between = every_row_between(window)
    assert np.allclose(between.tilt_values(), window.tilt_values()[1::2])
    even = _window(8, 6, 1)  # the last row has a first-pass row on one side only
    assert np.allclose(first_pass(even).tilt_values(), even.tilt_values()[::2])  # type: ignore[union-attr]
    assert np.allclose(every_row_between(even).tilt_values(), even.tilt_values()[1::2])
    assert first_pass(_window(8, 2, 1)) is None
    with pytest.raises(ValueError, match="one pass"):
        every_row_between(_window(8, 2, 1))


def test_a_row_between_spans_its_neighbours_returns_plus_one_column():
    window = _window(20, 5, 2)
    hits = np.zeros((5, 20), dtype=bool)
    hits[0, 6:9] = True  # row 0: columns 6-8
    hits[2, 10:12] = True  # row 2: columns 10-11
    rows = fill_rows(window, window.tilt_step_deg, *_first_samples(window, hits, 2))
    assert len(rows) == 2  # row 1 (neighbours 0 and 2) and row 3 (neighbours 2 and 4)
    row1, row3 = rows
    col = window.tilt_step_deg
    # Row 1: the returns were shot from column 6 to 11.5 (the rows are shot every half
    # column), so from column 5 to 13: the columns round them, one more on each side, shot at
    # the rows' own pan step.
    assert row1.pan_min_deg == pytest.approx(window.pan_min_deg + 5 * col)
    assert row1.pan_max_deg == pytest.approx(window.pan_min_deg + 13 * col)
    assert row1.pan_step_deg == window.pan_step_deg
    assert row1.n_rows == 1
    assert row1.tilt_min_deg == pytest.approx(window.tilt_min_deg + col)
    assert row3.pan_min_deg == pytest.approx(window.pan_min_deg + 9 * col)
    assert row3.pan_max_deg == pytest.approx(window.pan_min_deg + 13 * col)
    # A row none of whose neighbours returned is not shot at all.
    hits[:] = False
    hits[0, 3] = True
    rows = fill_rows(window, window.tilt_step_deg, *_first_samples(window, hits, 2))
    assert [r.tilt_min_deg for r in rows] == [pytest.approx(window.tilt_min_deg + col)]


def test_bad_first_passes_are_refused():
    window = _window(10, 5, 2)
    pan, tilt, hit = _first_samples(window, np.ones((5, 10), dtype=bool), 2)
    with pytest.raises(ValueError, match="whole multiple"):
        fill_rows(window, window.pan_step_deg * 1.5, pan, tilt, hit)
    pan[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fill_rows(window, window.tilt_step_deg, pan, tilt, hit)
    hit[3] = False  # a miss's pose is not read
    assert fill_rows(window, window.tilt_step_deg, pan, tilt, hit)
    # Returns reported beyond the window's columns give no row to shoot, not an error.
    far = pan + 100.0
    assert fill_rows(window, window.tilt_step_deg, far, tilt, ~np.isnan(far)) == []


@settings(max_examples=60, deadline=None)
@given(
    cols=st.integers(3, 30),
    rows=st.integers(3, 16),
    k=st.sampled_from([1, 2, 5]),
    data=st.data(),
)
def test_every_cell_beside_a_return_stays_measured(cols: int, rows: int, k: int, data):
    window = _window(cols, rows, k)
    flat = data.draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    hits = np.array(flat, dtype=bool).reshape(rows, cols)
    samples = _first_samples(window, hits, k)
    wanted = fill_rows(window, window.tilt_step_deg, *samples)
    second = second_pass(window, wanted, TIMING, CONTINUOUS_SERPENTINE)
    first = first_pass(window)
    assert first is not None
    measured = _cells_of([first, *second], window, k)
    first_rows = set(range(0, rows, 2))
    for r, c in zip(*np.nonzero(hits), strict=True):
        if r not in first_rows:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if 0 <= r + dr < rows and 0 <= c + dc < cols:
                    assert (r + dr, c + dc) in measured
    # The second pass shoots only rows between the first's, on their grid, inside the window,
    # every wanted pose exactly once.
    grid = fill_grid(window)
    poses = {tuple(p) for p in grid.cells(list(second))}
    assert {tuple(p) for p in grid.cells(wanted)} <= poses
    assert sum(w.n_points for w in second) == len(poses)
    for w in second:
        assert window.pan_min_deg - 1e-9 <= w.pan_min_deg
        assert w.pan_max_deg <= window.pan_max_deg + 1e-9
        assert window.tilt_min_deg < w.tilt_min_deg
        assert w.tilt_max_deg <= window.tilt_max_deg + 1e-9
    assert (second == ()) == (not hits[::2].any())
    # Never dearer than every row between in full, which the estimate before the stage counts.
    end = plan_time([first], TIMING, CONTINUOUS_SERPENTINE).end
    full = plan_time([every_row_between(window)], TIMING, CONTINUOUS_SERPENTINE, end).seconds
    assert plan_time(second, TIMING, CONTINUOUS_SERPENTINE, end).seconds <= full + 1e-12


#: Returns (#) of a scattered object, one string per coarse row, found by a reviewer's random
#: search: the rows between, swept as they want, cost 5 % more than all of them in full.
SCATTERED = (
    "#......#......#.....",
    "......#..#....#..#..",
    "......#......#.....#",
    "........#....#......",
    "...#.#...#.#..#.....",
    ".........#...#......",
    "....#.............#.",
    ".#.....#....#.#.....",
    "..............#.....",
    "..#.........#...#...",
    "........#.....##..#.",
)


def test_the_second_pass_falls_back_to_every_row_between_where_that_is_cheaper():
    # Else the estimate made before the first pass would not be an upper bound.
    hits = np.array([[c == "#" for c in row] for row in SCATTERED])
    rows, cols = hits.shape
    k = 5
    window = _window(cols, rows, k)
    samples = _first_samples(window, hits, k)
    first = first_pass(window)
    assert first is not None
    end = plan_time([first], TIMING, CONTINUOUS_SERPENTINE).end
    full = plan_time([every_row_between(window)], TIMING, CONTINUOUS_SERPENTINE, end).seconds
    wanted = fill_rows(window, window.tilt_step_deg, *samples)
    swept = plan_sweeps(wanted, fill_grid(window), TIMING, CONTINUOUS_SERPENTINE, end)
    assert swept.seconds > 1.02 * full
    second = second_pass(
        window, fill_rows(window, window.tilt_step_deg, *samples), TIMING, CONTINUOUS_SERPENTINE
    )
    assert second == (every_row_between(window),)


def test_an_object_in_the_middle_costs_less_in_two_passes_than_in_one():
    window = _window(60, 40, 5)  # 30 x 20 deg
    hits = np.zeros((40, 60), dtype=bool)
    yy, xx = np.mgrid[0:40, 0:60]
    hits[(yy - 20) ** 2 / 12**2 + (xx - 30) ** 2 / 18**2 <= 1] = True  # an ellipse
    samples = _first_samples(window, hits, 5)
    second = second_pass(
        window, fill_rows(window, window.tilt_step_deg, *samples), TIMING, CONTINUOUS_SERPENTINE
    )
    first = first_pass(window)
    assert first is not None
    two = plan_time([first, *second], TIMING, CONTINUOUS_SERPENTINE).seconds
    one = plan_time([window], TIMING, CONTINUOUS_SERPENTINE).seconds
    assert two < 0.95 * one
    assert sum(w.n_points for w in second) < every_row_between(window).n_points


def test_the_fill_grid_holds_the_rows_between():
    window = _window(10, 7, 1)
    grid = fill_grid(window)
    assert isinstance(grid, FineGrid)
    between = every_row_between(window)
    assert grid.cells([between]).shape[0] == between.n_points


def test_a_stored_second_pass_must_be_one_the_planner_could_have_made():
    window = _window(20, 9, 5)
    hits = np.zeros((9, 20), dtype=bool)
    hits[2:7, 5:15] = True
    samples = _first_samples(window, hits, 5)
    second = second_pass(
        window, fill_rows(window, window.tilt_step_deg, *samples), TIMING, CONTINUOUS_SERPENTINE
    )
    fine = (window.pan_step_deg, window.tilt_step_deg / 5)
    check_second_pass(window, second, fine)  # what it planned passes
    raster = second[0]
    bad = {
        "other steps": dataclasses.replace(raster, pan_step_deg=2 * raster.pan_step_deg),
        "outside": dataclasses.replace(raster, pan_max_deg=window.pan_max_deg + 1.0),
        "off the grid": dataclasses.replace(
            raster, tilt_min_deg=raster.tilt_min_deg + 0.01, tilt_max_deg=raster.tilt_max_deg + 0.01
        ),
        "columns": ColumnWindow(*dataclasses.astuple(raster)),
        "a first-pass row": dataclasses.replace(
            raster,
            tilt_min_deg=raster.tilt_min_deg + window.tilt_step_deg,
            tilt_max_deg=raster.tilt_max_deg + window.tilt_step_deg,
        ),
    }
    reasons = {
        "other steps": "other steps",
        "outside": "outside the coarse window",
        "off the grid": "off the grid",
        "columns": "not one column swept by the tilt",
        "a first-pass row": "off the grid",
    }
    for what, raster in bad.items():
        with pytest.raises(ValueError, match=f"raster 1 of the second pass .* {reasons[what]}"):
            check_second_pass(window, [raster, *second[1:]], fine)
