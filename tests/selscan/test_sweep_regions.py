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
