"""The session grid: steps and windows snapped to the head's positions, and windows planned on it.

The driver (``drivers.raster_rows.plan_raster``) rounds a window's first pose and its steps to
whole positions and keeps the counts; these tests run planned windows through it and check, in
integer positions, that the head visits exactly the poses the planner meant, and that those
cover every flagged coarse cell as the head really scanned it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import protocol as p
from drivers.raster_rows import AxisUnits, plan_raster
from selscan.device_grid import SessionGrid, session_grid, snap_step, step_notes
from selscan.planning import GridOrigin, PlanParams, RoiRequest, plan_windows
from selscan.windows import ScanWindow

PTU_ARCSEC = 185.1428
PTU_RES = PTU_ARCSEC / 3600


def axis(arcsec: float) -> AxisUnits:
    return AxisUnits(-100_000, 100_000, arcsec)


def driver_positions(window: ScanWindow, pan: AxisUnits, tilt: AxisUnits):
    """(pan positions, tilt positions) the driver's ``$RS`` command visits."""
    cmd = plan_raster(window, pan, tilt, p.RasterMode.STOP_AND_SHOOT)
    pans = cmd.pan_start + cmd.pan_step * np.arange(cmd.cols)
    tilts = cmd.tilt_start + cmd.tilt_step * np.arange(cmd.rows)
    return pans, tilts, cmd


def fine_positions_in_cell(centre: int, step: int, origin: int, fine: int) -> set[int]:
    """Fine grid positions ``origin + j * fine`` in the half-open cell ``centre +- step/2``."""
    lo, hi = 2 * centre - step, 2 * centre + step  # doubled: exact for odd steps
    first = -((-(lo - 2 * origin)) // (2 * fine))  # ceil
    out = set()
    j = first
    while 2 * (origin + j * fine) < hi:
        out.add(origin + j * fine)
        j += 1
    return out


@st.composite
def sessions(draw):
    res = (draw(st.floats(20.0, 400.0)), draw(st.floats(20.0, 400.0)))  # arc-s per position
    deg = (res[0] / 3600, res[1] / 3600)
    coarse = draw(st.floats(3.0, 25.0)) * max(deg)
    fine = coarse * draw(st.floats(0.05, 0.7))
    if fine < 1.0 * max(deg):
        fine = 1.0 * max(deg)
    lo = (draw(st.floats(-30.0, 10.0)), draw(st.floats(-30.0, 10.0)))
    span = (draw(st.floats(0.0, 25.0)) * coarse, draw(st.floats(0.0, 25.0)) * coarse)
    margin = draw(st.floats(0.0, 1.5)) * coarse
    return res, coarse, fine, lo, span, margin


@settings(max_examples=150, deadline=None)
@given(sessions(), st.data())
def test_planned_fine_poses_are_where_the_driver_goes_and_cover_the_cells(session, data):
    res, coarse, fine, lo, span, margin = session
    pan_ax, tilt_ax = axis(res[0]), axis(res[1])
    try:
        grid = session_grid(
            (lo[0], lo[0] + span[0]),
            (lo[1], lo[1] + span[1]),
            coarse,
            [fine],
            pan_ax.deg_per_pos,
            tilt_ax.deg_per_pos,
        )
    except ValueError:
        return  # coarse and fine collapse to one position count: a config error upstream
    # The coarse raster as the head scans it: exactly the grid's window, pose for pose.
    c_pan, c_tilt, c_cmd = driver_positions(grid.coarse_window, pan_ax, tilt_ax)
    np.testing.assert_allclose(
        c_pan * pan_ax.deg_per_pos, grid.coarse_window.pan_values(), atol=0.5 * pan_ax.deg_per_pos
    )
    assert grid.coarse_window.pan_max_deg <= lo[0] + span[0] + 0.5 * pan_ax.deg_per_pos
    cells = data.draw(
        st.sets(
            st.tuples(st.integers(0, c_cmd.cols - 1), st.integers(0, c_cmd.rows - 1)),
            min_size=1,
            max_size=12,
        )
    )
    cells |= {(c_cmd.cols - 1, c_cmd.rows - 1)}  # the far corner, where drift was worst
    cell_pan = np.array([c_pan[c] for c, _ in sorted(cells)]) * pan_ax.deg_per_pos
    cell_tilt = np.array([c_tilt[r] for _, r in sorted(cells)]) * tilt_ax.deg_per_pos
    step = grid.fine_step(1)
    params = PlanParams(
        grid.coarse_step.pan_deg,
        step.pan_deg,
        margin,
        source_tilt_step_deg=grid.coarse_step.tilt_deg,
        fine_tilt_step_deg=step.tilt_deg,
    )
    plan = plan_windows([RoiRequest(0, 1.0, cell_pan, cell_tilt)], grid.origin, params)
    visited: set[tuple[int, int]] = set()
    for planned in plan.windows:
        w = planned.window
        pans, tilts, _cmd = driver_positions(w, pan_ax, tilt_ax)
        # Every pose the driver visits is the planner's pose, to half a position (in fact exact).
        np.testing.assert_allclose(
            pans * pan_ax.deg_per_pos, w.pan_values(), rtol=0, atol=0.5 * pan_ax.deg_per_pos
        )
        np.testing.assert_allclose(
            tilts * tilt_ax.deg_per_pos, w.tilt_values(), rtol=0, atol=0.5 * tilt_ax.deg_per_pos
        )
        visited |= {(int(a), int(b)) for a in pans for b in tilts}
    dp, dt = c_cmd.pan_step, c_cmd.tilt_step
    fp = round(step.pan_deg / pan_ax.deg_per_pos)
    ft = round(step.tilt_deg / tilt_ax.deg_per_pos)
    for c, r in cells:
        want_p = fine_positions_in_cell(int(c_pan[c]), dp, c_cmd.pan_start, fp)
        want_t = fine_positions_in_cell(int(c_tilt[r]), dt, c_cmd.tilt_start, ft)
        missing = {(a, b) for a in want_p for b in want_t} - visited
        assert not missing, f"cell {(c, r)}: fine positions {sorted(missing)[:4]} not visited"
    # ... and nothing beyond the flagged cells widened by the margin.
    half = (0.5 * dp * pan_ax.deg_per_pos + margin, 0.5 * dt * tilt_ax.deg_per_pos + margin)
    for a, b in visited:
        pa, tb = a * pan_ax.deg_per_pos, b * tilt_ax.deg_per_pos
        assert any(
            abs(pa - c_pan[c] * pan_ax.deg_per_pos) <= half[0] + 1e-9
            and abs(tb - c_tilt[r] * tilt_ax.deg_per_pos) <= half[1] + 1e-9
            for c, r in cells
        )


def test_nominal_planning_misses_the_far_cell_and_the_grid_does_not():
    """The bug this module fixes: 1.0 deg is 19 positions, so the far column drifts."""
    pan_ax = tilt_ax = axis(PTU_ARCSEC)
    nominal = ScanWindow.square((-20.0, 20.0), (-1.0, 1.0), 1.0)
    c_pan, c_tilt, c_cmd = driver_positions(nominal, pan_ax, tilt_ax)
    assert c_cmd.pan_step == 19
    assert c_cmd.cols == 41
    far = (c_pan[-1], c_tilt[1])  # position 371: 19.08 deg, not 20
    request = RoiRequest(0, 1.0, np.array([far[0] * PTU_RES]), np.array([far[1] * PTU_RES]))

    def visits(origin: GridOrigin, params: PlanParams) -> set[int]:
        plan = plan_windows([request], origin, params)
        return {
            int(a) for w in plan.windows for a in driver_positions(w.window, pan_ax, tilt_ax)[0]
        }

    bad = visits(GridOrigin(-20.0, -1.0), PlanParams(1.0, 0.25))
    grid = session_grid((-20.0, 20.0), (-1.0, 1.0), 1.0, [0.25], PTU_RES, PTU_RES)
    good = visits(grid.origin, PlanParams(grid.coarse_step.pan_deg, grid.fine_step(1).pan_deg))
    want = fine_positions_in_cell(int(far[0]), 19, c_cmd.pan_start, 5)
    assert not want <= bad  # nominal: part of the real cell is never visited
    assert good == want


def test_snapping_rounds_to_whole_positions_and_keeps_at_least_one():
    assert snap_step(1.0, PTU_RES) == pytest.approx(19 * PTU_RES)
    assert snap_step(0.5, PTU_RES) == pytest.approx(10 * PTU_RES)
    assert snap_step(0.01, PTU_RES) == pytest.approx(PTU_RES)
    assert snap_step(0.3, 0.0) == 0.3  # no grid: unchanged
    with pytest.raises(ValueError, match="positive"):
        snap_step(0.0, PTU_RES)


def test_the_coarse_window_keeps_its_poses_inside_the_configured_window():
    grid = session_grid((-24.0, 24.0), (-21.0, 21.0), 2.0, [0.5], PTU_RES, PTU_RES)
    w = grid.coarse_window
    assert (w.pan_min_deg, w.tilt_min_deg) == pytest.approx((-467 * PTU_RES, -408 * PTU_RES))
    assert w.pan_max_deg <= 24.0
    assert w.tilt_max_deg <= 21.0
    assert (w.n_cols, w.n_rows) == (24, 21)
    assert grid.origin == GridOrigin(w.pan_min_deg, w.tilt_min_deg)


def test_axes_of_different_resolution_get_their_own_steps():
    grid = session_grid((0.0, 10.0), (0.0, 10.0), 1.0, [0.25, 0.125], 0.05, 0.03)
    assert grid.coarse_step.pan_deg == pytest.approx(1.0)
    assert grid.coarse_step.tilt_deg == pytest.approx(33 * 0.03)
    assert grid.fine_step(2).pan_deg == pytest.approx(0.1)  # 2.5 -> 2 positions (round half even)
    assert grid.fine_step(2).tilt_deg == pytest.approx(4 * 0.03)


def test_steps_that_collapse_to_one_position_count_are_an_error():
    with pytest.raises(ValueError, match=r"level-1 fine step 0\.26 deg and the coarse step 0\.28"):
        session_grid((-5.0, 5.0), (-5.0, 5.0), 0.28, [0.26], PTU_RES, PTU_RES)
    with pytest.raises(ValueError, match="level-2 fine step"):
        session_grid((-5.0, 5.0), (-5.0, 5.0), 1.0, [0.1, 0.08], PTU_RES, PTU_RES)


def test_notes_name_steps_moved_by_more_than_five_percent():
    grid = session_grid((-5.0, 5.0), (-5.0, 5.0), 1.0, [0.25, 0.125], PTU_RES, PTU_RES)
    notes = step_notes(grid, 1.0, [0.25, 0.125])
    # 1.0 -> 0.977 (-2.3 %) and 0.25 -> 0.257 (+2.9 %) pass; 0.125 -> 0.103 (-17.7 %) is noted.
    assert len(notes) == 2
    assert all("level-2 fine step 0.125" in n for n in notes)
    assert "-17.7%" in notes[0]


def test_the_grid_round_trips_through_json_exactly():
    grid = session_grid((-20.0, 20.0), (-15.0, 15.0), 1.0, [0.25, 0.125], PTU_RES, 0.04)
    again = SessionGrid.from_dict(json.loads(json.dumps(grid.to_dict())))
    assert again == grid
    assert again.same_as(grid)
    other = session_grid((-20.0, 20.0), (-15.0, 15.0), 1.0, [0.25, 0.125], PTU_RES, 0.05)
    assert not other.same_as(grid)
