"""Silhouettes and depth steps placed to the fine step by the coarse rows shot at it.

With ``[coarse] dense_rows`` every coarse row is shot at the fine pan step and a rule reads
every ``k``-th shot: the coarse grid. The grid's silhouette and depth-step cues flag the coarse
cells beside an edge, and a cell rescanned with its margin spans a coarse cell each side
of its ray, wherever in the cell the edge lies: on a silhouette half of that is background,
which returns nothing and costs the head as much as the surface does.

The rows know better. Where an edge crosses a row, two neighbouring shots of the row disagree
(a return beside a miss, or two returns a depth step apart at the grid's spacing, as
:mod:`selscan.strategies.thin_parts` calls a step). Where an edge runs between two rows, the
two rows disagree at each fine column it runs along. A **row band** is the box round such a
pair:

- a pair along a row: the fine rows of the gaps either side of the row (an edge that crosses
  a row crosses the gaps next to it), from ``inward_cells`` coarse cells inside the surface
  (never past the run of returns: a bar thinner than that ends at its other edge) to
  ``outward_steps`` fine steps past the first miss (a depth step has surface on both sides:
  the inward reach each way);
- a pair across the rows (same column, neighbouring rows): every fine row between them, plus
  the inward reach on the surface's side of the returning row (both sides for a depth step),
  and ``along_steps`` fine steps each way along the edge.

A slanted edge makes pairs of both kinds, so its bands join. The inward reach is a cell and a
half: what a cell's box reached past the edge on average (the cell's ray lies 0 to 1 cell from
the edge, its box a cell beyond the ray). A feature's own surface lies there, and shorter
reaches lost it on rounded ends whose features lie two cells in: at one cell the sofa lost 2.6
points of feature completeness and ``dome:1`` 1.4, at 0.6-0.8 cells up to 5.1
(``docs/experiments.md``, "Row bands"). What the bands save is the background beyond a
silhouette and the placing of the edge within its cell.

:func:`row_band_mask` marks the bands on a :class:`~selscan.strategies.band_plan.FineMask`;
:class:`~selscan.strategies.refine_edges.RefineEdgesStrategy` keeps, of the poses its cells
want, those in a band and those any other cue wants (creases, thin parts, hidden parts,
curvature): the bands only ever take poses away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.band_plan import FineMask, cell_poses, trim_plan
from selscan.strategies.base import Selection, SelectionRequest
from selscan.strategies.range_cues import RangeCueParams, depth_steps, miss_pairs
from selscan.strategies.range_image import RangeImage, neighbour, range_image

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class RowBands:
    """How a rule bands its edges: what its cues call a depth step and whether they flag
    silhouettes (``cues``: the rule's own thresholds), and how far a band reaches from its
    pair (see the module docstring)."""

    cues: RangeCueParams = field(default_factory=RangeCueParams)
    inward_cells: float = 1.5
    outward_steps: int = 1
    along_steps: int = 2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.inward_cells) and self.inward_cells >= 0):
            raise ValueError(f"inward_cells must be >= 0, got {self.inward_cells}")
        if self.outward_steps < 0 or self.along_steps < 0:
            raise ValueError("outward_steps and along_steps must be >= 0 fine steps")


def _pair_kinds(
    rows: RangeImage,
    d_row: int,
    d_col: int,
    jump_factor: float,
    spacing_rad: float,
    silhouettes: bool,
) -> tuple[BoolArray, BoolArray, BoolArray]:
    """Per cell and its neighbour ``(+d_row, +d_col)``: a depth step, a silhouette with the
    return here, a silhouette with the return there."""
    step = depth_steps(rows, d_row, d_col, jump_factor, spacing_rad)
    none = np.zeros(rows.shape, dtype=bool)
    if not silhouettes:
        return step, none, none
    here = miss_pairs(rows, d_row, d_col)
    there = rows.measured & ~rows.hit & neighbour(rows.hit, d_row, d_col, False)
    return step, here, np.asarray(there, dtype=bool)


def _runs(hit: BoolArray, apart: BoolArray) -> tuple[IntArray, IntArray]:
    """Along each row of ``hit``: the first and last column of the run every marked cell lies
    in (a run ends at an unmarked cell or where ``apart`` marks a step to the next cell); -1
    for unmarked cells."""
    h, w = hit.shape
    cols = np.broadcast_to(np.arange(w), (h, w))
    joined = hit & neighbour(hit, 0, 1, False) & ~apart  # the cell runs on into the next one
    starts = hit & ~neighbour(joined, 0, -1, False)
    ends = hit & ~joined
    first = np.maximum.accumulate(np.where(starts, cols, -1), axis=1)
    last = np.flip(np.minimum.accumulate(np.flip(np.where(ends, cols, w), axis=1), axis=1), axis=1)
    return np.where(hit, first, -1), np.where(hit, last, -1)


def row_band_mask(
    row_shots: ScanCloud, grid: RangeImage, fine: FineMask, rule: RowBands | None = None
) -> BoolArray:
    """The fine positions of ``fine`` inside a row band of ``row_shots`` (module docstring).

    A band reaches inside the surface by ``rule.inward_cells`` coarse cells, but never past
    the run of returns it starts in (a bar thinner than a cell ends at its other edge).

    Parameters
    ----------
    row_shots
        The coarse rows as shot, at the fine pan step (``SelectionRequest.row_shots``).
    grid
        The coarse grid the rule read (its steps set the inward reach and what a step is).
    fine
        The level's fine grid (its steps and extent); the result has its shape.
    rule
        The rule's cue thresholds (its depth-step factor, whether it flags silhouettes) and
        the reaches (default: :class:`RowBands`' defaults).
    """
    w = rule or RowBands()
    # The rows' tilt spacing is the grid's: say so, in case the cloud does not.
    rows = range_image(replace(row_shots, tilt_step_deg=grid.tilt_step_deg))
    band = fine.empty_like()
    if 0 in rows.shape or 0 in grid.shape:
        return band.mask
    h, wd = rows.shape
    pan: FloatArray = rows.pan0_deg + np.arange(wd, dtype=np.float64) * rows.pan_step_deg
    tilt: FloatArray = rows.tilt0_deg + np.arange(h, dtype=np.float64) * rows.tilt_step_deg
    out_pan = w.outward_steps * fine.fine_pan
    along = w.along_steps * fine.fine_pan
    gap = rows.tilt_step_deg  # the next coarse row, either way

    # Along a row: the pair (j, j + 1) at the grid's spacing.
    step, here, there = _pair_kinds(
        rows, 0, 1, w.cues.jump_factor, math.radians(grid.pan_step_deg), w.cues.silhouettes
    )
    open_ = rows.hit | ~rows.measured  # an unshot cell may hold surface: no run ends there
    first, last = _runs(open_, step)
    reach = w.inward_cells * grid.pan_step_deg
    r, c = np.nonzero((step | here)[:, :-1])
    inner = np.maximum(pan[c] - reach, pan[first[r, c]])  # into the run the return at j ends
    # a step: into the run the return at j + 1 starts; a silhouette: a step past the miss
    # (``last`` is -1 at a miss: its pan is read and not used)
    outer = np.where(
        step[r, c], np.minimum(pan[c + 1] + reach, pan[last[r, c + 1]]), pan[c + 1] + out_pan
    )
    band.add_boxes(inner, outer, tilt[r] - gap, tilt[r] + gap)
    r, c = np.nonzero(there[:, :-1])
    band.add_boxes(
        pan[c] - out_pan,
        np.minimum(pan[c + 1] + reach, pan[last[r, c + 1]]),
        tilt[r] - gap,
        tilt[r] + gap,
    )
    # Across the rows: the pair (i, i + 1) at one column, at the rows' own spacing.
    step, here, there = _pair_kinds(
        rows, 1, 0, w.cues.jump_factor, math.radians(rows.tilt_step_deg), w.cues.silhouettes
    )
    below, above = _runs(open_.T, step.T)
    below, above = below.T, above.T
    reach = w.inward_cells * grid.tilt_step_deg
    r, c = np.nonzero((step | here)[:-1])
    inner = np.maximum(tilt[r] - reach, tilt[below[r, c]])  # into the run row i ends
    outer = np.where(
        step[r, c], np.minimum(tilt[r + 1] + reach, tilt[above[r + 1, c]]), tilt[r + 1]
    )
    band.add_boxes(pan[c] - along, pan[c] + along, inner, outer)
    r, c = np.nonzero(there[:-1])
    band.add_boxes(
        pan[c] - along,
        pan[c] + along,
        tilt[r],
        np.minimum(tilt[r + 1] + reach, tilt[above[r + 1, c]]),
    )
    return band.mask


def banded_selection(
    selection: Selection,
    grid: RangeImage,
    whole: BoolArray,
    banded: BoolArray,
    request: SelectionRequest,
    rule: RowBands | None = None,
    *,
    reach_deg: float | None = None,
) -> Selection:
    """``selection`` (planned on the cells of ``grid``) less the poses only ``banded`` cells
    wanted outside every row band of ``request.row_shots``.

    ``whole``: the cells to keep whole (every planned cell another cue flagged); each keeps
    its box, the cell plus ``reach_deg`` (how far the plan reaches past a cell: by default the
    request's margin; a directed margin's slack may reach farther). A banded cell whose box
    holds no band, its own or a neighbour's (an edge the rows do not place: a slope the grid
    calls a step that no two neighbouring shots do), is kept whole too. Regions, their order
    and ids stay those of ``selection``; a rectangle left smaller than the request's
    ``min_window_points`` is dropped, as the planner drops one (``skipped_small``).
    """
    rows = request.row_shots
    if rows is None or not banded.any() or not selection.plan.windows:
        return selection
    pan, tilt = cell_poses(grid)
    fine = FineMask(request, pan[grid.measured], tilt[grid.measured])
    bands = row_band_mask(rows, grid, fine, rule)
    reach = request.margin_deg if reach_deg is None else reach_deg
    half_p = grid.pan_step_deg / 2 + reach + fine.fine_pan / 2
    half_t = grid.tilt_step_deg / 2 + reach + fine.fine_tilt / 2
    p, t = pan[banded], tilt[banded]
    unplaced = ~fine.boxes_holding(bands, p - half_p, p + half_p, t - half_t, t + half_t)
    keep = fine.empty_like()
    cells = whole | (banded & _scatter(banded, unplaced))
    keep.add_boxes(
        pan[cells] - half_p, pan[cells] + half_p, tilt[cells] - half_t, tilt[cells] + half_t
    )
    plan = trim_plan(selection.plan, fine, bands | keep.mask, request.min_window_points)
    info = {
        **selection.info,
        "row_bands": {
            "banded_cells": int(banded.sum()),
            "unplaced_cells": int(unplaced.sum()),
            "poses_before": selection.plan.n_points,
            "poses_after": plan.n_points,
        },
    }
    return Selection(selection.rois, plan, info)


def _scatter(cells: BoolArray, values: BoolArray) -> BoolArray:
    """A grid that holds ``values`` (one per true cell of ``cells``, row-major) at ``cells``."""
    out = np.zeros(cells.shape, dtype=bool)
    out[cells] = values
    return out
