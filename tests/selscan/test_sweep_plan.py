"""The time-aware fine planner: it covers the wanted poses once and wins by the model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.device_time import AxisTiming, HeadTiming, plan_time, row_seconds, window_time
from selscan.fine_sweeps import plan_sweeps
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow

RES = 185.1428 / 3600
FACTORY = HeadTiming(AxisTiming(1000, 2000, RES, 2900), AxisTiming(1000, 2000, RES, 2900))
FAST = HeadTiming(AxisTiming(2900, 100000, RES, 2900), AxisTiming(2900, 100000, RES, 2900))
GRID = FineGrid(-3 * RES, 5 * RES, 2 * RES, 2 * RES)


def _box(p_lo: int, p_hi: int, t_lo: int, t_hi: int) -> ScanWindow:
    return GRID.window((p_lo, p_hi, t_lo, t_hi))


def _cells(windows: tuple[ScanWindow, ...] | list[ScanWindow]) -> list[tuple[int, int]]:
    """Every pose of the windows, duplicates kept."""
    return [tuple(c) for w in windows for c in GRID.cells([w]).tolist()]  # type: ignore[misc]


def test_row_seconds_is_the_model_of_a_one_row_window() -> None:
    w = _box(0, 40, 0, 0)
    for mode in (0, 1, 3):
        assert row_seconds(41, 2, FACTORY, mode) + window_time(w, FACTORY, mode).approach_s == (
            pytest.approx(window_time(w, FACTORY, mode).seconds)
        )


def test_a_short_gap_is_swept_through_at_the_factory_acceleration() -> None:
    # Two runs 10 cells apart on one row: stopping costs two ramps, the gap 20 positions.
    windows = [_box(0, 9, 0, 0), _box(20, 29, 0, 0)]
    plan = plan_sweeps(windows, GRID, FACTORY, 3)
    assert [(w.n_cols, w.n_rows) for w in plan.windows] == [(30, 1)]
    assert plan.extra_poses == 10
    assert plan.seconds < plan.given_seconds


def test_a_wide_gap_is_not_swept_when_ramps_are_cheap() -> None:
    windows = [_box(0, 9, 0, 0), _box(400, 409, 0, 0)]
    plan = plan_sweeps(windows, GRID, FAST, 3)
    assert plan.extra_poses == 0
    assert sorted(_cells(plan.windows)) == sorted(_cells(windows))


def test_rows_of_a_ragged_band_share_one_serpentine_window() -> None:
    # Rows whose runs alternate by one cell: the level planner's rectangles are one row each,
    # each run forwards after a move back across it; their union turns by a tilt step.
    windows = [_box(r % 2, 20 + r % 2, r, r) for r in range(12)]
    plan = plan_sweeps(windows, GRID, FACTORY, 3)
    assert [(w.n_cols, w.n_rows) for w in plan.windows] == [(22, 12)]
    assert plan.extra_poses == 12
    assert plan.seconds < plan_time(windows, FACTORY, 3).seconds


def test_stop_and_shoot_adds_no_pose_it_pays_a_step_for() -> None:
    windows = [_box(0, 9, 0, 3), _box(14, 20, 0, 3)]
    plan = plan_sweeps(windows, GRID, FACTORY, 0)
    assert plan.extra_poses == 0
    assert plan.seconds <= plan.given_seconds


def test_a_tall_edge_is_swept_by_columns_where_the_head_can() -> None:
    # A silhouette edge, 4 cells wide and 120 tall: 120 ramp-bound rows or 4 long columns.
    windows = [_box(0, 3, 0, 119)]
    rows_only = plan_sweeps(windows, GRID, FACTORY, 3)
    assert not any(w.by_columns for w in rows_only.windows)
    plan = plan_sweeps(windows, GRID, FACTORY, 3, columns=True)
    assert plan.shape.startswith("columns")
    assert all(w.by_columns for w in plan.windows)
    assert plan.seconds < 0.5 * rows_only.seconds
    assert sorted(_cells(plan.windows)) == sorted(_cells(windows))


def test_off_grid_windows_are_refused() -> None:
    w = ScanWindow(0.5 * RES, 10 * RES, 0, 0, 2 * RES, 2 * RES)
    with pytest.raises(ValueError, match="not on the level's grid"):
        plan_sweeps([w], GRID, FACTORY, 3)
    with pytest.raises(ValueError, match="steps other than"):
        plan_sweeps([ScanWindow(-3 * RES, 0, 5 * RES, 5 * RES, RES, RES)], GRID, FACTORY, 3)


def test_no_windows_no_plan() -> None:
    plan = plan_sweeps([], GRID, FACTORY, 3)
    assert plan.windows == ()
    assert plan.seconds == 0.0


_rect = st.tuples(
    st.integers(0, 60), st.integers(0, 12), st.integers(0, 30), st.integers(0, 6)
).map(lambda t: (t[0], t[0] + t[1], t[2], t[2] + t[3]))


@settings(max_examples=30, deadline=None)
@given(
    rects=st.lists(_rect, min_size=1, max_size=8),
    timing=st.sampled_from([FACTORY, FAST]),
    mode=st.sampled_from([0, 3]),
    columns=st.booleans(),
)
def test_every_wanted_pose_once_and_never_slower(
    rects: list[tuple[int, int, int, int]], timing: HeadTiming, mode: int, columns: bool
) -> None:
    # Disjoint input windows, as the level planner makes them: row runs of the union.
    mask = np.zeros((40, 80), dtype=bool)
    for p_lo, p_hi, t_lo, t_hi in rects:
        mask[t_lo : t_hi + 1, p_lo : p_hi + 1] = True
    windows = [_box(p, p, t, t) for t, p in zip(*np.nonzero(mask), strict=True)]
    wanted = set(_cells(windows))
    plan = plan_sweeps(windows, GRID, timing, mode, start=(-40, 17), columns=columns)
    got = _cells(plan.windows)
    assert len(got) == len(set(got)), "a pose is scanned twice"
    assert wanted <= set(got)
    assert plan.extra_poses == len(got) - len(wanted)
    assert plan.seconds == pytest.approx(plan_time(plan.windows, timing, mode, (-40, 17)).seconds)
    assert plan.seconds <= plan.given_seconds + 1e-9
