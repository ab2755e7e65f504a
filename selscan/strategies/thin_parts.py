"""Thin parts the coarse grid misses and its rows see: a cue from rows shot at the fine pan step.

With ``[coarse] dense_rows`` each coarse row is shot at the fine pan step and the rules read
every ``k``-th shot: the coarse grid. A bar, a horn or a rail thinner than a coarse step can
lie between two of the grid's columns: the grid sees misses there (or the wall behind), none
of its cues fires, and the part is never rescanned. The row shot across it did hit it. A
**thin run** is a run of consecutive returns along a row, cut where two neighbours lie a depth
step apart, that holds none of the grid's own shots: the row saw a surface that no ray of the
grid did. A step is what the grid's depth-step cue calls one: farther apart than
``jump_factor`` times the *grid's* ray spacing at that range. The rows' own spacing would cut a
surface seen at a grazing angle into fragments between the grid's columns (measured: 0.4-1.2 %
more of the dense raster's seconds on six solid objects, no point of feature completeness
gained); the grid's spacing cuts a bar off the wall behind it and little else (at most 0.5 %
on ten solid objects, ``docs/experiments.md``). The cells a thin run's returns fall in (the
nearest grid column) are flagged and rescanned like a silhouette's.

A run that holds a grid shot is part of what the grid saw, and its ends are the grid's own
silhouettes and steps: on solid objects, whose outlines cross many grid columns, the cue adds
next to nothing; on frames of thin bars it finds the bars between the columns. A single stray
return (dust, a mixed pixel cut off from an edge) is a run too and costs one cell's rescan;
the emulator models none, so the benchmark cannot say how often a real rangefinder gives one.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_cues import depth_steps
from selscan.strategies.range_image import RangeImage, neighbour, range_image

BoolArray = npt.NDArray[np.bool_]


def _grid_columns(rows: ScanCloud, grid_pan0_deg: float, grid_step_deg: float) -> BoolArray:
    """Per shot of ``rows``: whether it lies on a grid column.

    Raises
    ------
    ValueError
        If the grid step is not a whole number of the rows' pan steps, or no shot lies on a
        grid column: the rows are not the grid's.
    """
    ratio = grid_step_deg / rows.step_deg
    if not (math.isfinite(ratio) and ratio >= 1 and abs(ratio - round(ratio)) < 1e-6):
        raise ValueError(
            f"the coarse grid's pan step {grid_step_deg:g} deg is not a whole number of the "
            f"rows' {rows.step_deg:g} deg: these rows were not shot on that grid"
        )
    index = (rows.pan_deg - grid_pan0_deg) / grid_step_deg
    on_grid = np.abs(index - np.rint(index)) < 1e-6
    if rows.pan_deg.size and not on_grid.any():
        raise ValueError(
            f"no shot of the rows lies on a grid column (pan {grid_pan0_deg:g} + k x "
            f"{grid_step_deg:g} deg): these rows were not shot on that grid"
        )
    return np.asarray(on_grid, dtype=bool)


def thin_runs(
    rows: ScanCloud, grid_pan0_deg: float, grid_step_deg: float, jump_factor: float
) -> BoolArray:
    """Whether each shot of ``rows`` is a return of a thin run (see the module docstring).

    Parameters
    ----------
    rows
        The coarse rows as shot, at a pan step that divides the grid's.
    grid_pan0_deg, grid_step_deg
        The grid's columns: ``grid_pan0_deg + k x grid_step_deg``.
    jump_factor
        Neighbours farther apart than this many of the grid's ray spacings end a run.

    Returns
    -------
    (n,) bool, one per shot of ``rows``.

    Raises
    ------
    ValueError
        If the rows are not on the grid (:func:`_grid_columns`), or from
        :func:`~selscan.strategies.range_image.range_image`.
    """
    out = np.zeros(rows.pan_deg.shape, dtype=bool)
    on_grid = _grid_columns(rows, grid_pan0_deg, grid_step_deg)
    image = range_image(rows)
    if 0 in image.shape:
        return out
    hit = image.hit
    h, w = image.shape
    step_apart = depth_steps(image, 0, 1, jump_factor, math.radians(grid_step_deg))
    starts = hit & ~(neighbour(hit, 0, -1, False) & ~neighbour(step_apart, 0, -1, False))
    labels = np.where(hit, np.cumsum(starts.ravel()).reshape(h, w), 0)
    grid_shot = np.zeros((h, w), dtype=bool)
    grid_shot[image.rows, image.cols] = on_grid
    seen = np.unique(labels[hit & grid_shot])
    thin = hit & ~np.isin(labels, seen)
    out[image.sample_id[image.measured & thin]] = True
    return out


def thin_cells(image: RangeImage, rows: ScanCloud, jump_factor: float) -> BoolArray:
    """The measured cells of ``image`` (the coarse grid, ``(h, w)``) that hold a return of a
    thin run of ``rows`` (the same rows shot at a finer pan step), as an ``(h, w)`` bool grid.

    Raises
    ------
    ValueError
        As :func:`thin_runs`.
    """
    out = np.zeros(image.shape, dtype=bool)
    if 0 in image.shape or rows.pan_deg.size == 0:
        return out
    thin = thin_runs(rows, image.pan0_deg, image.pan_step_deg, jump_factor)
    r, c, inside = image.cells_of(rows.pan_deg[thin], rows.tilt_deg[thin])
    out[r[inside], c[inside]] = True
    return np.asarray(out & image.measured, dtype=bool)
