"""A level plan scanned by its fastest sweeps: every wanted pose, owned by a region wanting it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.device_time import AxisTiming, HeadTiming, plan_time
from selscan.fine_sweeps import sweep_regions, window_owners
from selscan.planning import Plan, PlannedWindow
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow

RES = 185.1428 / 3600
FACTORY = HeadTiming(AxisTiming(1000, 2000, RES, 2900), AxisTiming(1000, 2000, RES, 2900))
GRID = FineGrid(-3 * RES, 5 * RES, 2 * RES, 2 * RES)


def _box(p_lo: int, p_hi: int, t_lo: int, t_hi: int) -> ScanWindow:
    return GRID.window((p_lo, p_hi, t_lo, t_hi))


def _plan(windows: list[tuple[int, ScanWindow]]) -> Plan:
    points: dict[int, int] = {}
    for rid, w in windows:
        points[rid] = points.get(rid, 0) + w.n_points
    order = tuple(dict.fromkeys(rid for rid, _ in windows))
    return Plan(tuple(PlannedWindow(r, w) for r, w in windows), order, roi_points=points)


def _poses(windows: list[ScanWindow] | tuple[ScanWindow, ...]) -> set[tuple[int, int]]:
    return {(int(p), int(t)) for p, t in GRID.cells(list(windows))}


def test_two_regions_on_one_row_become_one_sweep_owned_by_the_larger() -> None:
    # Two runs 10 cells apart: one sweep through the gap is cheaper than two ramps at 2000/s^2.
    plan = _plan([(7, _box(0, 9, 0, 0)), (3, _box(20, 39, 0, 0))])
    swept = sweep_regions(plan, GRID, FACTORY, 3)
    assert [(w.window.n_cols, w.roi_id) for w in swept.plan.windows] == [(40, 3)]
    assert swept.plan.roi_points == {3: 40}
    assert swept.plan.order == plan.order  # the strategy's decisions are kept
    assert swept.sweep.extra_poses == 10
    assert swept.sweep.seconds < swept.sweep.given_seconds


def test_a_points_budget_keeps_the_strategys_windows() -> None:
    plan = _plan([(7, _box(0, 9, 0, 0)), (3, _box(20, 39, 0, 0))])
    swept = sweep_regions(plan, GRID, FACTORY, 3, max_rays=30)  # the sweep fires 40
    assert swept.plan == plan
    assert swept.sweep.shape == "given"
    assert swept.sweep.seconds == swept.sweep.given_seconds


def test_a_pose_two_regions_want_counts_for_the_first() -> None:
    plan = _plan([(1, _box(0, 4, 0, 0)), (2, _box(3, 6, 0, 0))])
    # Poses 0..6: region 1 wants 0..4, region 2 only 5..6 (3 and 4 are region 1's).
    assert window_owners(plan, [_box(0, 6, 0, 0)], GRID) == [1]
    assert window_owners(plan, [_box(4, 6, 0, 0)], GRID) == [2]


def test_a_window_with_no_wanted_pose_is_refused() -> None:
    plan = _plan([(1, _box(0, 4, 0, 0))])
    with pytest.raises(ValueError, match="holds no wanted pose"):
        window_owners(plan, [_box(10, 12, 0, 0)], GRID)


rects = st.tuples(
    st.integers(-20, 60), st.integers(0, 25), st.integers(-10, 30), st.integers(0, 6)
).map(lambda r: _box(r[0], r[0] + r[1], r[2], r[2] + r[3]))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 4), rects), min_size=1, max_size=8),
    st.sampled_from([0, 1, 3]),
)
def test_every_wanted_pose_is_scanned_by_a_region_that_wanted_poses_there(
    windows: list[tuple[int, ScanWindow]], mode: int
) -> None:
    plan = _plan(windows)
    swept = sweep_regions(plan, GRID, FACTORY, mode)
    chosen = [pw.window for pw in swept.plan.windows]
    assert _poses(chosen) >= _poses([w for _, w in windows])
    for pw in swept.plan.windows:  # each owner wanted a pose of its window
        wanted = _poses([w for r, w in windows if r == pw.roi_id])
        assert wanted & _poses([pw.window])
    assert sum(swept.plan.roi_points.values()) == sum(w.n_points for w in chosen)
    seconds = plan_time(chosen, FACTORY, mode).seconds
    assert seconds == pytest.approx(swept.sweep.seconds)
    assert seconds <= plan_time([w for _, w in windows], FACTORY, mode).seconds + 1e-9
    assert np.isfinite(seconds)


#: Coarse rows every 5 grid rows, shot at the grid's own pan step (as a continuous coarse raster
#: shoots them when that is free), over the whole area the tests plan in.
COARSE_ROWS = ScanWindow(
    GRID.pan_origin_deg - 20 * GRID.pan_step_deg,
    GRID.pan_origin_deg + 100 * GRID.pan_step_deg,
    GRID.tilt_origin_deg - 10 * GRID.tilt_step_deg,
    GRID.tilt_origin_deg + 30 * GRID.tilt_step_deg,
    GRID.pan_step_deg,
    5 * GRID.tilt_step_deg,
)


def test_the_poses_of_a_coarser_raster_are_grid_indices() -> None:
    poses = GRID.poses_of(COARSE_ROWS)
    assert poses.shape == (121 * 9, 2)
    assert set(np.unique(poses[:, 1])) == set(range(-10, 31, 5))
    assert (poses[:, 0].min(), poses[:, 0].max()) == (-20, 100)
    with pytest.raises(ValueError, match="whole multiple"):
        GRID.poses_of(ScanWindow(0.0, 1.0, 0.0, 1.0, 1.5 * GRID.pan_step_deg, 0.2))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 4), rects), min_size=1, max_size=8),
    st.sampled_from([0, 1, 3]),
)
def test_measured_poses_are_left_out_and_every_other_wanted_pose_is_scanned(
    windows: list[tuple[int, ScanWindow]], mode: int
) -> None:
    plan = _plan(windows)
    measured = GRID.poses_of(COARSE_ROWS)
    swept = sweep_regions(plan, GRID, FACTORY, mode, measured=measured)
    chosen = [pw.window for pw in swept.plan.windows]
    shot = {(int(p), int(t)) for p, t in measured}
    wanted = _poses([w for _, w in windows])
    assert _poses(chosen) >= wanted - shot
    if swept.sweep.shape == "given":  # the strategy's own windows keep every pose
        assert chosen == [w for _, w in windows]
    elif swept.sweep.shape == "measured":  # every wanted pose was shot already
        assert chosen == []
        assert wanted <= shot
    else:  # poses a sweep passes through (measured ones too) are its extra poses
        assert swept.sweep.extra_poses == sum(w.n_points for w in chosen) - len(wanted - shot)
    seconds = plan_time(chosen, FACTORY, mode).seconds
    assert seconds <= plan_time([w for _, w in windows], FACTORY, mode).seconds + 1e-9


def test_a_band_between_coarse_rows_skips_the_rows_the_coarse_scan_shot() -> None:
    # A band over grid rows 3..12 crosses coarse rows 5 and 10; rows (not columns: the head
    # cannot scan by columns here) sweep only the eight rows between.
    plan = _plan([(0, _box(0, 39, 3, 12))])
    swept = sweep_regions(plan, GRID, FACTORY, 3, measured=GRID.poses_of(COARSE_ROWS))
    rows = {t for w in swept.plan.windows for _, t in GRID.cells([w.window])}
    assert rows == {3, 4, 6, 7, 8, 9, 11, 12}
    assert swept.sweep.seconds < swept.sweep.given_seconds
