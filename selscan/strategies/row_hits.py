"""Thin parts the coarse grid misses and its rows see: a cue from rows shot at the fine pan step.

With ``[coarse] dense_rows`` each coarse row is shot at the fine pan step and the rules read
every fifth shot: the coarse grid. A bar, a horn or a rail thinner than a coarse step can lie
between two of the grid's columns: the grid sees misses there, none of its cues fires, and
the part is never rescanned. The row shot across it did hit it. A **thin run** is a run of
consecutive returns along a row that holds none of the grid's own shots: the row saw a surface
that no ray of the grid did. The cells its returns fall in (nearest grid column) are flagged
and rescanned like a silhouette's.

A run that holds a grid shot is part of what the grid saw, and its ends are the grid's own
silhouettes and steps: on solid objects, whose outlines cross many grid columns, the cue adds
nothing; on frames of thin bars it finds the bars between the columns.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_image import RangeImage, neighbour, range_image

BoolArray = npt.NDArray[np.bool_]


def thin_runs(rows: ScanCloud, grid_pan0_deg: float, grid_step_deg: float) -> BoolArray:
    """Per shot of ``rows``: whether it is a return of a run holding no grid column's shot
    (grid columns: ``grid_pan0_deg`` + k x ``grid_step_deg``)."""
    out = np.zeros(rows.pan_deg.shape, dtype=bool)
    image = range_image(rows)
    if 0 in image.shape:
        return out
    hit = image.hit
    h, w = image.shape
    pan = image.pan0_deg + np.arange(w) * image.pan_step_deg
    index = (pan - grid_pan0_deg) / grid_step_deg
    on_grid = np.abs(index - np.rint(index)) < 1e-6
    starts = hit & ~neighbour(hit, 0, -1, False)
    labels = np.where(hit, np.cumsum(starts.ravel()).reshape(h, w), 0)
    seen = np.unique(labels[hit & on_grid[None, :]])
    thin = hit & ~np.isin(labels, seen)
    measured = image.measured
    out[image.sample_id[measured & thin]] = True
    return out


def thin_cells(image: RangeImage, rows: ScanCloud) -> BoolArray:
    """Measured cells of ``image`` (the coarse grid) that hold a return of a thin run of
    ``rows`` (the same rows shot at a finer pan step; see the module docstring)."""
    out = np.zeros(image.shape, dtype=bool)
    if 0 in image.shape or rows.pan_deg.size == 0:
        return out
    thin = thin_runs(rows, image.pan0_deg, image.pan_step_deg)
    r, c, inside = image.cells_of(rows.pan_deg[thin], rows.tilt_deg[thin])
    out[r[inside], c[inside]] = True
    return np.asarray(out & image.measured, dtype=bool)
