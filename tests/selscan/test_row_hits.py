"""Thin parts between the coarse grid's columns, found in coarse rows shot at the fine pan
step (``selscan.strategies.row_hits``), and what ``refine_edges`` rescans for them."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from selscan.geometry import points_from_polar
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.strategies.range_image import range_image
from selscan.strategies.row_hits import thin_cells, thin_runs

FINE = 0.1
RATIO = 5
COARSE = RATIO * FINE


def rows_of(hit: np.ndarray, range_m: float = 0.6) -> ScanCloud:
    """Rows (tilt ``COARSE`` apart) shot every ``FINE`` deg from pan 0: ``hit[row, col]`` says
    where a surface at ``range_m`` returns."""
    h, w = hit.shape
    pan = np.tile(np.arange(w) * FINE, h)
    tilt = np.repeat(np.arange(h) * COARSE, w)
    rng = np.where(hit.ravel(), range_m, np.nan)
    return ScanCloud(FINE, pan, tilt, rng, points_from_polar(pan, tilt, rng), COARSE)


def bar_between_columns(h: int = 7, w: int = 41, col: int = 17) -> np.ndarray:
    """A vertical bar two fine steps wide that no grid column (every fifth) crosses."""
    hit = np.zeros((h, w), dtype=bool)
    hit[:, col : col + 2] = True
    return hit


def no_map() -> MapModel:
    nm = NeuralMap(np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, np.int64),
                   np.zeros(0), 0, 0.0, 0.0, "none")  # fmt: skip
    return MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.zeros(0, np.int64))


def test_a_bar_between_the_grid_columns_flags_the_cells_it_lies_in() -> None:
    rows = rows_of(bar_between_columns())
    grid = rows.every_nth_column(RATIO, 0.0)
    image = range_image(grid)
    assert not image.hit.any()  # the grid saw nothing there
    cells = thin_cells(image, rows)
    # pan 1.7 and 1.8 deg: nearest grid columns 1.5 (3) and 2.0 (4), on every row
    assert cells[:, 3].all()
    assert cells[:, 4].all()
    assert cells.sum() == 2 * image.shape[0]


def test_a_surface_the_grid_saw_adds_no_cell() -> None:
    hit = np.zeros((7, 41), dtype=bool)
    hit[:, 8:33] = True  # a block across grid columns 2..6: its ends are grid silhouettes
    rows = rows_of(hit)
    image = range_image(rows.every_nth_column(RATIO, 0.0))
    assert not thin_cells(image, rows).any()


@given(st.lists(st.lists(st.booleans(), min_size=21, max_size=21), min_size=1, max_size=6))
def test_thin_runs_are_the_runs_no_grid_shot_lies_in(pattern: list[list[bool]]) -> None:
    hit = np.array(pattern, dtype=bool)
    rows = rows_of(hit)
    thin = thin_runs(rows, 0.0, COARSE).reshape(hit.shape)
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
            holds_grid_shot = any(k % RATIO == 0 for k in range(c, end + 1))
            assert (thin[r, c : end + 1] == (not holds_grid_shot)).all()
            c = end + 1


def test_refine_edges_rescans_the_bar_when_it_has_the_rows() -> None:
    rows = rows_of(bar_between_columns())
    grid = rows.every_nth_column(RATIO, 0.0)
    origin = GridOrigin(0.0, 0.0)
    with_rows = SelectionRequest(origin, None, FINE, margin_deg=COARSE / 2, rows=rows)
    without = SelectionRequest(origin, None, FINE, margin_deg=COARSE / 2)
    rule = make_strategy("refine_edges")
    chosen = rule.select(grid, no_map(), with_rows)
    assert chosen.info["cues"]["thin"] == 2 * grid_rows(grid)
    bar_pans = (1.7, 1.8)
    for pan in bar_pans:
        assert any(
            w.window.pan_min_deg - 1e-9 <= pan <= w.window.pan_max_deg + 1e-9
            for w in chosen.plan.windows
        )
    assert not rule.select(grid, no_map(), without).plan.windows
    off = make_strategy("refine_edges", {"thin_parts": False})
    assert not off.select(grid, no_map(), with_rows).plan.windows


def grid_rows(grid: ScanCloud) -> int:
    return int(np.unique(grid.tilt_deg).size)
