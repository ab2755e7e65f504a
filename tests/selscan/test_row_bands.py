"""Row bands: silhouettes and depth steps placed by the coarse rows shot at the fine pan step
(``selscan.strategies.row_bands``), and what ``refine_edges`` rescans with them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shot_rows import COARSE, FINE, RATIO, no_map, rows_of

from selscan.planning import GridOrigin, Plan, PlannedWindow
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.band_plan import FineMask, cell_poses, trim_plan
from selscan.strategies.base import Selection, SelectionRequest
from selscan.strategies.range_cues import RangeCueParams
from selscan.strategies.range_image import range_image
from selscan.strategies.row_bands import RowBands, row_band_mask
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow

JUMP = 3.0
ORIGIN = GridOrigin(0.0, 0.0)
MARGIN = COARSE / 2
GRID = FineGrid(0.0, 0.0, FINE, FINE)


def band_of(range_m: np.ndarray, rule: RowBands | None = None) -> tuple[FineMask, np.ndarray]:
    """The fine mask and the row bands of rows shot over ``range_m``."""
    rows = rows_of(range_m)
    grid = range_image(rows.every_nth_column(RATIO, 0.0))
    pan, tilt = cell_poses(grid)
    request = SelectionRequest(ORIGIN, None, FINE, MARGIN)
    fine = FineMask(request, pan[grid.measured], tilt[grid.measured])
    return fine, row_band_mask(rows, grid, fine, rule or RowBands(RangeCueParams(jump_factor=JUMP)))


def marked(fine: FineMask, mask: np.ndarray, tilt_index: int) -> list[int]:
    """Fine pan indices marked on one fine row (its tilt index from the origin)."""
    row = mask[tilt_index - fine.t0]
    return [int(c) + fine.p0 for c in np.flatnonzero(row)]


def plan_poses(selection: Selection) -> set[tuple[int, int]]:
    return {tuple(c) for c in GRID.cells([pw.window for pw in selection.plan.windows]).tolist()}


def test_a_silhouette_crossing_the_rows_is_banded_a_cell_inside_and_a_step_outside() -> None:
    range_m = np.full((5, 41), np.nan)
    range_m[:, :18] = 0.6  # returns up to fine column 17, misses from 18 on
    fine, mask = band_of(range_m)
    for between in (6, 7, 8, 9):  # the fine rows between coarse rows 1 and 2
        # inside: a cell and a half (7.5 fine steps) from 17; outside: a fine step past 18
        assert marked(fine, mask, between) == list(range(10, 20))


def test_a_silhouette_between_two_rows_bands_the_gap_and_the_surface_side() -> None:
    range_m = np.full((6, 41), np.nan)
    range_m[:3] = 0.6  # coarse rows 0..2 return, 3..5 miss: the edge lies between rows 2 and 3
    fine, mask = band_of(range_m)
    for t in range(3, 16):  # a cell and a half inside row 2 (fine row 10), on to row 3
        assert marked(fine, mask, t) == list(range(-2, 43)), t
    for t in (*range(0, 3), *range(16, 20)):  # deeper inside, and beyond row 3: nothing
        assert marked(fine, mask, t) == [], t


def test_a_bar_thinner_than_a_cell_is_banded_to_its_own_width() -> None:
    range_m = np.full((5, 41), np.nan)
    range_m[:, 17:20] = 0.6  # three fine columns: its two silhouettes bound one run
    fine, mask = band_of(range_m)
    assert marked(fine, mask, 7) == list(range(15, 22))  # the bar, the misses, a step past


def test_a_bar_along_a_row_is_banded_to_its_own_rows_at_any_reach() -> None:
    range_m = np.full((9, 41), np.nan)
    range_m[4] = 0.6  # a rail that only coarse row 4 (fine row 20) hits
    fine, mask = band_of(range_m, RowBands(RangeCueParams(jump_factor=JUMP), inward_cells=2.0))
    rows = [t + fine.t0 for t in range(mask.shape[0]) if mask[t].any()]
    assert rows == list(range(15, 26))  # the gaps either side of the rail, not two cells


def test_the_inward_reach_stops_at_a_step_but_not_at_an_unshot_cell() -> None:
    range_m = np.full((5, 41), 1.2)
    range_m[:, 20:] = np.nan  # a silhouette between fine columns 19 and 20 ...
    range_m[:, 17:20] = 0.6  # ... on a ledge three shots wide, a step off the wall behind
    fine, mask = band_of(range_m)
    # the step's band: a cell and a half each side, clipped to the ledge on its far side
    # (9..19); the silhouette's: from the ledge's step (17) to a step past the first miss (21)
    assert marked(fine, mask, 7) == list(range(9, 22))
    # Only coarse row 1 sees the edge, and it was not shot at fine columns 12..16: an unshot
    # cell may hold surface, so the band still reaches a cell and a half in (12), not 17.
    range_m = np.full((5, 41), 0.6)
    range_m[1, 20:] = np.nan
    rows = rows_of(range_m)
    row_1 = np.rint(rows.tilt_deg / COARSE) == 1
    col = np.rint(rows.pan_deg / FINE)
    rows = rows.subset(~(row_1 & (col >= 12) & (col <= 16)))
    grid = range_image(rows.every_nth_column(RATIO, 0.0))
    pan, tilt = cell_poses(grid)
    fine = FineMask(SelectionRequest(ORIGIN, None, FINE, MARGIN), pan[grid.measured],
                    tilt[grid.measured])  # fmt: skip
    mask = row_band_mask(rows, grid, fine, RowBands(RangeCueParams(jump_factor=JUMP)))
    assert marked(fine, mask, 2) == list(range(12, 43))


def test_a_depth_step_is_banded_a_cell_to_each_side() -> None:
    range_m = np.full((5, 41), 1.2)
    range_m[:, :20] = 0.6  # a step between fine columns 19 and 20
    fine, mask = band_of(range_m)
    assert marked(fine, mask, 7) == list(range(12, 28))


def test_a_smooth_surface_has_no_band() -> None:
    range_m = np.full((5, 41), 0.8)
    _, mask = band_of(range_m)
    assert not mask.any()


def test_the_band_rule_is_checked() -> None:
    with pytest.raises(ValueError, match="inward_cells"):
        RowBands(inward_cells=-1.0)
    with pytest.raises(ValueError, match="outward_steps"):
        RowBands(outward_steps=-1)
    with pytest.raises(ValueError, match="jump_factor"):
        RowBands(RangeCueParams(jump_factor=1.0))


def select(range_m: np.ndarray, **options: object) -> tuple[Selection, Selection, ScanCloud]:
    """refine_edges with and without row bands on rows shot over ``range_m``, and the grid."""
    rows = rows_of(range_m)
    grid = rows.every_nth_column(RATIO, 0.0)
    request = SelectionRequest(ORIGIN, None, FINE, MARGIN, row_shots=rows)
    banded = make_strategy("refine_edges", dict(options)).select(grid, no_map(), request)
    whole = make_strategy("refine_edges", {**options, "row_bands": False}).select(
        grid, no_map(), request
    )
    return banded, whole, grid


def test_refine_edges_spends_fewer_rays_on_a_silhouette_and_keeps_the_edge() -> None:
    range_m = np.full((9, 61), np.nan)
    range_m[:, :26] = 0.6  # edge between fine columns 25 (a grid column) and 26
    banded, whole, _ = select(range_m)
    kept, full = plan_poses(banded), plan_poses(whole)
    assert {p for p, _ in full} == set(range(20, 30))  # the hit cell 25 and its margin
    assert kept < full
    assert banded.info["row_bands"]["poses_after"] < banded.info["row_bands"]["poses_before"]
    for t in range(5, 35):  # every fine row between the first and the last coarse row
        for p in range(20, 28):  # inside, as far as the cell's box; a step past the miss
            assert (p, t) in kept, (p, t)
    assert not any(p >= 28 for p, _ in kept)  # nothing farther out than that step
    assert [r.roi_id for r in banded.rois] == [r.roi_id for r in whole.rois]


def test_without_the_rows_nothing_changes() -> None:
    range_m = np.full((9, 61), np.nan)
    range_m[:, :28] = 0.6
    rows = rows_of(range_m)
    grid = rows.every_nth_column(RATIO, 0.0)
    request = SelectionRequest(ORIGIN, None, FINE, MARGIN)
    on = make_strategy("refine_edges").select(grid, no_map(), request)
    off = make_strategy("refine_edges", {"row_bands": False}).select(grid, no_map(), request)
    assert on.plan == off.plan
    assert "row_bands" not in on.info


def test_a_slope_the_rows_cannot_place_keeps_its_cells() -> None:
    """A steep ramp, 10 mm of range a fine shot: the grid calls it a depth step (50 mm over
    a 5 mm ray spacing), no two neighbouring shots do (10 mm over 1 mm, under the jump factor
    times the grid's spacing), so its cells stay whole."""
    ramp = np.clip(np.arange(61) - 15.0, 0.0, 30.0) * 0.01
    range_m = np.repeat((0.6 + ramp)[None, :], 9, axis=0)
    banded, whole, _ = select(range_m)
    assert banded.info["cues"]["depth_step"] > 0
    assert banded.info["row_bands"]["unplaced_cells"] == banded.info["row_bands"]["banded_cells"]
    assert plan_poses(banded) == plan_poses(whole)


def test_crease_cells_are_kept_whole() -> None:
    """A roof ridge along the tilt: the crease cue flags it, the row bands take nothing."""
    pan = np.arange(61) * FINE
    range_m = 0.6 + 0.002 * np.abs(pan - 3.0)[None, :].repeat(9, axis=0)
    banded, whole, _ = select(range_m, crease_deg=10.0)
    assert banded.info["cues"]["crease"] > 0
    assert plan_poses(banded) == plan_poses(whole)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(0, 60), min_size=9, max_size=9),
    st.sampled_from([np.nan, 1.2]),
    st.booleans(),
)
def test_row_bands_only_take_poses_away_and_keep_every_edge_pose(
    edges: list[int], behind: float, directed: bool
) -> None:
    """Each coarse row returns up to its own fine column, then background (a miss, or a wall
    behind: a depth step). The banded plan is a subset of the whole-cell plan and keeps the
    fine poses right beside the edge on the rows between."""
    range_m = np.full((9, 61), behind)
    for r, e in enumerate(edges):
        range_m[r, :e] = 0.6
    banded, whole, _ = select(range_m, directed_margin=directed)
    kept, full = plan_poses(banded), plan_poses(whole)
    assert kept <= full
    for r in range(8):
        lo, hi = sorted((edges[r], edges[r + 1]))
        for t in range(RATIO * r + 1, RATIO * (r + 1)):
            for p in range(max(lo - 1, 0), min(hi + 1, 60)):
                if (p, t) in full:
                    assert (p, t) in kept, (p, t, edges)


def test_trim_plan_keeps_order_ids_and_empties_what_it_takes_whole() -> None:
    a = ScanWindow(0.0, 1.0, 0.0, 0.4, FINE, FINE)
    b = ScanWindow(2.0, 2.4, 0.0, 0.4, FINE, FINE)
    plan = Plan((PlannedWindow(3, a), PlannedWindow(5, b)), (3, 5))
    request = SelectionRequest(ORIGIN, None, FINE)
    fine = FineMask(request, np.array([0.0, 2.4]), np.array([0.0, 0.4]))
    everything = np.ones(fine.shape, dtype=bool)
    assert trim_plan(plan, fine, everything).windows == plan.windows
    keep = fine.empty_like()
    keep.add_boxes(np.array([0.3]), np.array([0.5]), np.array([0.0]), np.array([0.4]))
    trimmed = trim_plan(plan, fine, keep.mask)
    assert [pw.roi_id for pw in trimmed.windows] == [3]
    assert trimmed.windows[0].window == ScanWindow(0.3, 0.5, 0.0, 0.4, FINE, FINE)
    assert trimmed.empty == (5,)
    assert trimmed.order == (3, 5)
    assert trimmed.roi_points == {3: 15}
    coarse = Plan((PlannedWindow(0, ScanWindow(0.0, 1.0, 0.0, 1.0, 0.5, 0.5)),), (0,))
    with pytest.raises(ValueError, match="not on the fine grid"):
        trim_plan(coarse, fine, everything)


def test_the_curvature_rules_band_too_and_refine_bands_refuses_the_option() -> None:
    range_m = np.full((9, 61), np.nan)
    range_m[:, :26] = 0.6
    rows = rows_of(range_m)
    grid = rows.every_nth_column(RATIO, 0.0)
    request = SelectionRequest(ORIGIN, None, FINE, MARGIN, row_shots=rows)
    for name in ("refine_curvature", "gng_curvature"):
        on = make_strategy(name).select(grid, no_map(), request)
        off = make_strategy(name, {"row_bands": False}).select(grid, no_map(), request)
        assert plan_poses(on) < plan_poses(off), name
        assert on.info["row_bands"]["poses_after"] < on.info["row_bands"]["poses_before"]
    with pytest.raises(ValueError, match="row_bands is an option of refine_edges"):
        make_strategy("refine_bands", {"row_bands": True})


@pytest.mark.parametrize(("margin", "slack"), [(MARGIN, 3), (0.0, 1), (0.0, 3)])
def test_a_directed_margins_slack_keeps_a_crease_whole(margin: float, slack: int) -> None:
    """A roof ridge (a crease: never banded) and a silhouette far from it: with
    ``directed_margin`` every edge cell gets ``slack_steps`` fine steps all round, which can
    reach past the margin, and the ridge keeps all of them."""
    pan = np.arange(101) * FINE
    range_m = 0.6 + 0.002 * np.abs(pan - 3.0)[None, :].repeat(9, axis=0)
    range_m[:, 85:] = np.nan  # the silhouette, so that the bands run
    rows = rows_of(range_m)
    grid = rows.every_nth_column(RATIO, 0.0)
    request = SelectionRequest(ORIGIN, None, FINE, margin, row_shots=rows)
    options = {"crease_deg": 10.0, "directed_margin": True, "slack_steps": slack}
    banded = make_strategy("refine_edges", options).select(grid, no_map(), request)
    whole = make_strategy("refine_edges", {**options, "row_bands": False}).select(
        grid, no_map(), request
    )
    assert banded.info["row_bands"]["banded_cells"] > 0
    ridge = {(p, t) for p, t in plan_poses(whole) if p < 60}
    assert ridge
    assert ridge <= plan_poses(banded)


def test_trim_plan_leaves_out_rectangles_under_the_minimum_and_counts_them() -> None:
    a = ScanWindow(0.0, 1.0, 0.0, 0.4, FINE, FINE)
    plan = Plan((PlannedWindow(3, a),), (3,), skipped_small=2)
    fine = FineMask(SelectionRequest(ORIGIN, None, FINE), np.array([0.0, 1.0]),
                    np.array([0.0, 0.4]))  # fmt: skip
    keep = fine.empty_like()
    keep.add_boxes(
        np.array([0.0, 0.5]), np.array([0.1, 1.0]), np.array([0.0, 0.0]), np.array([0.0, 0.4])
    )  # fmt: skip  (2 poses, then 6 x 5)
    trimmed = trim_plan(plan, fine, keep.mask, min_window_points=4)
    assert [pw.window for pw in trimmed.windows] == [ScanWindow(0.5, 1.0, 0.0, 0.4, FINE, FINE)]
    assert trimmed.skipped_small == 3
