"""Thin parts between the coarse grid's columns, found in coarse rows shot at the fine pan
step (``selscan.strategies.thin_parts``), and what ``refine_edges`` rescans for them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from shot_rows import COARSE, FINE, RATIO, no_map, rows_of

from selscan.planning import GridOrigin
from selscan.selection import make_strategy
from selscan.strategies.base import SelectionRequest
from selscan.strategies.range_image import range_image
from selscan.strategies.thin_parts import thin_cells, thin_runs

JUMP = 3.0


def bar_between_columns(h: int = 7, w: int = 41, col: int = 17) -> np.ndarray:
    """A vertical bar two fine steps wide at 0.6 m that no grid column (every fifth) crosses."""
    range_m = np.full((h, w), np.nan)
    range_m[:, col : col + 2] = 0.6
    return range_m


def test_a_bar_between_the_grid_columns_flags_the_cells_it_lies_in() -> None:
    rows = rows_of(bar_between_columns())
    image = range_image(rows.every_nth_column(RATIO, 0.0))
    assert not image.hit.any()  # the grid saw nothing there
    cells = thin_cells(image, rows, JUMP)
    # pan 1.7 and 1.8 deg: nearest grid columns 1.5 (3) and 2.0 (4), on every row
    assert cells[:, 3].all()
    assert cells[:, 4].all()
    assert cells.sum() == 2 * image.shape[0]


def test_a_bar_before_a_wall_is_found_too() -> None:
    range_m = np.full((5, 41), 1.2)  # a wall the grid sees everywhere
    range_m[:, 17:19] = 0.6  # the bar, 0.6 m nearer: depth steps on both sides
    rows = rows_of(range_m)
    image = range_image(rows.every_nth_column(RATIO, 0.0))
    cells = thin_cells(image, rows, JUMP)
    assert cells[:, 3].all()
    assert cells[:, 4].all()
    assert cells.sum() == 2 * image.shape[0]


def test_a_surface_the_grid_saw_adds_no_cell() -> None:
    range_m = np.full((7, 41), np.nan)
    range_m[:, 8:33] = 0.6  # a block across grid columns 2..6: its ends are grid silhouettes
    rows = rows_of(range_m)
    image = range_image(rows.every_nth_column(RATIO, 0.0))
    assert not thin_cells(image, rows, JUMP).any()


@given(
    st.integers(6, 30),
    st.integers(0, RATIO - 1),
    st.lists(st.lists(st.booleans(), min_size=30, max_size=30), min_size=1, max_size=6),
)
def test_thin_runs_are_the_runs_no_grid_shot_lies_in(
    width: int, offset: int, pattern: list[list[bool]]
) -> None:
    """Against a plain loop over each row, with the grid's columns at any offset (so a run
    that leaked from one row's end into the next row's start would show)."""
    hit = np.array([row[:width] for row in pattern], dtype=bool)
    rows = rows_of(np.where(hit, 0.6, np.nan))
    thin = np.zeros(hit.shape, dtype=bool)
    runs = thin_runs(rows, offset * FINE, COARSE, JUMP)
    cols = np.rint(rows.pan_deg / FINE).astype(int)
    thin[np.rint(rows.tilt_deg / COARSE).astype(int), cols] = runs
    for r, row in enumerate(hit):
        c = 0
        while c < row.size:
            if not row[c]:
                assert not thin[r, c]
                c += 1
                continue
            end = c
            while end + 1 < row.size and row[end + 1]:
                end += 1
            holds_grid_shot = any((k - offset) % RATIO == 0 for k in range(c, end + 1))
            assert (thin[r, c : end + 1] == (not holds_grid_shot)).all()
            c = end + 1


def test_rows_off_the_grid_are_refused() -> None:
    rows = rows_of(bar_between_columns())
    with pytest.raises(ValueError, match="whole number"):
        thin_runs(rows, 0.0, 0.25, JUMP)
    shifted = rows_of(bar_between_columns(), pan0=0.03)
    with pytest.raises(ValueError, match="no shot of the rows lies on a grid column"):
        thin_runs(shifted, 0.0, COARSE, JUMP)


def test_refine_edges_rescans_the_bar_when_it_has_the_rows() -> None:
    rows = rows_of(bar_between_columns())
    grid = rows.every_nth_column(RATIO, 0.0)
    origin = GridOrigin(0.0, 0.0)
    with_rows = SelectionRequest(origin, None, FINE, margin_deg=COARSE / 2, row_shots=rows)
    without = SelectionRequest(origin, None, FINE, margin_deg=COARSE / 2)
    rule = make_strategy("refine_edges")
    chosen = rule.select(grid, no_map(), with_rows)
    assert chosen.info["cues"]["thin"] == 2 * int(np.unique(grid.tilt_deg).size)
    for pan in (1.7, 1.8):
        assert any(
            w.window.pan_min_deg - 1e-9 <= pan <= w.window.pan_max_deg + 1e-9
            for w in chosen.plan.windows
        )
    unaided = rule.select(grid, no_map(), without)
    assert not unaided.plan.windows
    assert unaided.info["cues"]["thin"] == 0
    off = make_strategy("refine_edges", {"thin_parts": False})
    assert not off.select(grid, no_map(), with_rows).plan.windows
    for name in ("refine_curvature", "gng_curvature", "refine_bands"):
        assert make_strategy(name).select(grid, no_map(), with_rows).plan.windows, name
