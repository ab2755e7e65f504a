"""Planning: cells -> fine windows, limits, overlap, budget, order."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.planning import (
    AngularLimits,
    GridOrigin,
    PlanParams,
    RoiRequest,
    check_limits,
    mask_rectangles,
    plan_windows,
)
from selscan.windows import ScanWindow

ORIGIN = GridOrigin(-10.0, -5.0)


def roi(roi_id: int, cells: list[tuple[int, int]], value: float = 1.0, step: float = 1.0):
    pan = np.array([ORIGIN.pan_deg + c[0] * step for c in cells], dtype=float)
    tilt = np.array([ORIGIN.tilt_deg + c[1] * step for c in cells], dtype=float)
    return RoiRequest(roi_id, value, pan, tilt)


def fine_poses(windows):
    poses = []
    for w in windows:
        for t in w.tilt_values():
            for p in w.pan_values():
                poses.append((round(p, 6), round(t, 6)))
    return poses


def test_single_cell_becomes_its_fine_block():
    plan = plan_windows([roi(0, [(3, 2)])], ORIGIN, PlanParams(1.0, 0.25))
    assert len(plan.windows) == 1
    w = plan.windows[0].window
    # Cell centred on pan -7 covers [-7.5, -7.0) -> -7.5, -7.25, -7.0, -6.75.
    assert w.pan_min_deg == pytest.approx(-7.5)
    assert w.pan_max_deg == pytest.approx(-6.75)
    assert w.n_points == 16


def test_runs_not_bounding_box():
    # An L shape: the bounding box would be 3x3 cells, the runs cover only 5 cells.
    cells = [(0, 0), (1, 0), (2, 0), (0, 1), (0, 2)]
    plan = plan_windows([roi(0, cells)], ORIGIN, PlanParams(1.0, 0.5))
    assert plan.n_points == 5 * 4
    assert len(set(fine_poses(w.window for w in plan.windows))) == plan.n_points


def test_margin_widens_and_limits_clip():
    limits = AngularLimits(-10.0, 10.0, -5.0, 5.0)
    plan = plan_windows([roi(0, [(0, 0)])], ORIGIN, PlanParams(1.0, 0.5, margin_deg=1.0), limits)
    (w,) = [p.window for p in plan.windows]
    assert w.pan_min_deg == pytest.approx(-10.0)  # clipped at the limit, not -11.5
    assert w.tilt_min_deg == pytest.approx(-5.0)
    assert w.pan_max_deg == pytest.approx(-9.0)  # cell [-10.5, -9.5) widened to [-11.5, -8.5)
    check_limits([w], limits)


def test_overlap_goes_to_the_more_valuable_roi():
    a = roi(1, [(0, 0), (1, 0)], value=1.0)
    b = roi(2, [(1, 0), (2, 0)], value=5.0)
    plan = plan_windows([a, b], ORIGIN, PlanParams(1.0, 0.5))
    assert plan.order == (2, 1)
    poses = fine_poses(w.window for w in plan.windows)
    assert len(poses) == len(set(poses)) == 3 * 4
    assert plan.roi_points == {2: 8, 1: 4}


def test_budget_skips_whole_rois_in_value_order():
    big = roi(0, [(0, 0), (1, 0), (2, 0)], value=9.0)  # 12 points at 0.5
    small = roi(1, [(5, 5)], value=1.0)  # 4 points
    plan = plan_windows([small, big], ORIGIN, PlanParams(1.0, 0.5, budget_points=10))
    assert plan.over_budget == (0,)
    assert [w.roi_id for w in plan.windows] == [1]
    assert plan.n_points <= 10


def test_small_windows_skipped():
    plan = plan_windows([roi(0, [(0, 0)])], ORIGIN, PlanParams(1.0, 0.5, min_window_points=5))
    assert plan.windows == ()
    assert plan.skipped_small == 1
    assert plan.empty == (0,)


def test_roi_outside_limits_is_empty():
    limits = AngularLimits(20.0, 30.0, 20.0, 30.0)
    plan = plan_windows([roi(0, [(0, 0)])], ORIGIN, PlanParams(1.0, 0.5), limits)
    assert plan.windows == ()
    assert plan.empty == (0,)


def test_check_limits_names_the_window():
    limits = AngularLimits(-10, 10, -5, 5)
    ok = ScanWindow.square((-10, 10), (-5, 5), 1.0)
    bad = ScanWindow.square((0, 12), (0, 1), 1.0)
    check_limits([ok], limits)
    with pytest.raises(ValueError, match=r"window 1: pan 0\.\.12"):
        check_limits([ok, bad], limits)


def test_fine_step_must_be_smaller():
    with pytest.raises(ValueError, match="smaller"):
        PlanParams(0.5, 0.5)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.lists(st.tuples(st.integers(0, 12), st.integers(0, 8)), min_size=1, max_size=12),
        min_size=1,
        max_size=4,
    ),
    st.sampled_from([0.5, 0.25, 0.4, 0.3]),
    st.sampled_from([0.0, 0.3, 1.0]),
)
def test_windows_cover_exactly_the_wanted_positions(cell_sets, fine, margin):
    rois = [roi(i, cells, value=float(len(cells))) for i, cells in enumerate(cell_sets)]
    limits = AngularLimits(-10, 0, -5, 2)
    plan = plan_windows(rois, ORIGIN, PlanParams(1.0, fine, margin_deg=margin), limits)
    poses = fine_poses(w.window for w in plan.windows)
    assert len(poses) == len(set(poses)), "a pose is scanned twice"
    check_limits([w.window for w in plan.windows], limits)
    # Every wanted fine pose (within a cell or its margin, within limits) is covered.
    wanted = set()
    pans = [ORIGIN.pan_deg + i * fine for i in range(round(10 / fine) + 1)]
    tilts = [ORIGIN.tilt_deg + j * fine for j in range(round(7 / fine) + 1)]
    m = margin + 0.5
    centres = {
        (ORIGIN.pan_deg + cp, ORIGIN.tilt_deg + ct) for cells in cell_sets for cp, ct in cells
    }
    for p in pans:
        for t in tilts:
            if p > 1e-9 or t > 2 + 1e-9:
                continue
            if any(
                cx - m - 1e-9 <= p < cx + m - 1e-9 and cy - m - 1e-9 <= t < cy + m - 1e-9
                for cx, cy in centres
            ):
                wanted.add((round(p, 6), round(t, 6)))
    assert set(poses) == wanted


def test_mask_rectangles_cover_mask():
    rng = np.random.default_rng(3)
    mask = rng.random((20, 30)) > 0.6
    rebuilt = np.zeros_like(mask)
    for r0, r1, c0, c1 in mask_rectangles(mask):
        assert not rebuilt[r0 : r1 + 1, c0 : c1 + 1].any()
        rebuilt[r0 : r1 + 1, c0 : c1 + 1] = True
    assert (rebuilt == mask).all()
