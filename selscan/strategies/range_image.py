"""A raster scan as a pan/tilt grid of cells: the range image the cue detectors work on.

Every sample of a :class:`~selscan.scan_cloud.ScanCloud` was taken on a regular grid (a coarse
raster, or the union of the fine windows of one level, which share a grid origin), so its
pan/tilt pose rounds to a (row, column) cell. Cells no sample was taken at are *unmeasured*;
measured cells without a return are *misses*.

The grid's step on each axis is the spacing the poses actually have, when that is within 20 %
of the nominal ``step_deg``: a head rounds a step to whole motor positions (0.5 deg on a
0.0514 deg axis is 10 positions, 0.514 deg), and the poses reported are the positions reached,
so rounding them with the nominal step would leave a skipped column every few dozen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Offsets (row, column) of the four line directions: along a row, along a column and the two
#: diagonals. With their opposites they give the eight neighbours of a cell.
DIRECTIONS: tuple[tuple[int, int], ...] = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class RangeImage:
    """The samples of a scan laid out on their grid (rows = tilt, columns = pan).

    Attributes
    ----------
    pan_step_deg, tilt_step_deg : float
        Grid step on each axis (the poses' own spacing).
    pan0_deg, tilt0_deg : float
        Pose of cell (0, 0): the lowest pan and tilt of the scan.
    sample_id : (h, w) int64
        Index of the scan sample in each cell, -1 where none was taken.
    points : (h, w, 3) float
        Scanner-frame points, NaN where there is no return or no sample.
    rows, cols : (n,) int64
        Cell of every scan sample.
    """

    pan_step_deg: float
    tilt_step_deg: float
    pan0_deg: float
    tilt0_deg: float
    sample_id: IntArray
    points: FloatArray
    rows: IntArray
    cols: IntArray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the grid."""
        return (int(self.sample_id.shape[0]), int(self.sample_id.shape[1]))

    @property
    def measured(self) -> BoolArray:
        """Cells a sample was taken at."""
        return np.asarray(self.sample_id >= 0, dtype=bool)

    @property
    def hit(self) -> BoolArray:
        """Cells with a return."""
        return np.asarray(np.isfinite(self.points).all(axis=2), dtype=bool)

    @property
    def range_m(self) -> FloatArray:
        """Distance of each cell's point from the scanner origin (NaN without a return)."""
        return np.asarray(np.linalg.norm(self.points, axis=2), dtype=np.float64)

    def offset_rad(self, d_row: int, d_col: int) -> float:
        """Angle between the rays of a cell and its neighbour ``(+d_row, +d_col)``, radians."""
        return math.radians(math.hypot(d_row * self.tilt_step_deg, d_col * self.pan_step_deg))

    def cells_of(
        self, pan_deg: npt.ArrayLike, tilt_deg: npt.ArrayLike
    ) -> tuple[IntArray, IntArray, BoolArray]:
        """(row, column) of poses, and whether each falls on the grid."""
        pan = np.asarray(pan_deg, dtype=np.float64)
        tilt = np.asarray(tilt_deg, dtype=np.float64)
        cols = np.rint((pan - self.pan0_deg) / self.pan_step_deg)
        rows = np.rint((tilt - self.tilt0_deg) / self.tilt_step_deg)
        h, w = self.shape
        inside = np.isfinite(cols) & np.isfinite(rows)
        inside &= (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        rows = np.where(inside, rows, 0).astype(np.int64)
        cols = np.where(inside, cols, 0).astype(np.int64)
        return rows, cols, np.asarray(inside, dtype=bool)

    def samples_of(self, cells: BoolArray) -> IntArray:
        """Scan sample ids of the flagged, measured cells, in row-major order."""
        ids = self.sample_id[cells]
        return np.asarray(ids[ids >= 0], dtype=np.int64)


def pose_spacing(angles: FloatArray, nominal: float) -> float:
    """The spacing of the distinct pose values: their most common gap when it is within 20 %
    of ``nominal``, else ``nominal``."""
    values = np.unique(np.round(angles, 9))
    if values.size < 2:
        return nominal
    gaps = np.diff(values)
    near = gaps[(gaps > 0.8 * nominal) & (gaps < 1.25 * nominal)]
    if near.size == 0:
        return nominal
    return float(np.median(near))


def range_image(scan: ScanCloud) -> RangeImage:
    """Lay the samples of ``scan`` out on their grid.

    Raises
    ------
    ValueError
        For a non-positive step (pan, or tilt when given), NaN poses, or a scan whose extent
        would make a grid of more than 50 million cells (poses not on one grid of that step).
    """
    step = float(scan.step_deg)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"the scan step must be a positive number of degrees, got {step}")
    pan = np.asarray(scan.pan_deg, dtype=np.float64)
    tilt = np.asarray(scan.tilt_deg, dtype=np.float64)
    if pan.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        none = np.full((0, 0), -1, np.int64)
        return RangeImage(step, step, 0.0, 0.0, none, np.zeros((0, 0, 3)), empty, empty)
    if not (np.isfinite(pan).all() and np.isfinite(tilt).all()):
        raise ValueError("the scan has NaN or infinite poses; every sample needs its pan/tilt")
    tilt_nominal = step if scan.tilt_step_deg is None else float(scan.tilt_step_deg)
    if not (math.isfinite(tilt_nominal) and tilt_nominal > 0):
        raise ValueError(f"the scan's tilt step must be a positive number, got {tilt_nominal}")
    pan_step, tilt_step = pose_spacing(pan, step), pose_spacing(tilt, tilt_nominal)
    cols = np.rint((pan - pan.min()) / pan_step).astype(np.int64)
    rows = np.rint((tilt - tilt.min()) / tilt_step).astype(np.int64)
    h, w = int(rows.max()) + 1, int(cols.max()) + 1
    if h * w > 50_000_000:
        raise ValueError(
            f"the scan's poses span {h} x {w} cells of {pan_step:g} x {tilt_step:g} deg: are "
            "they on one grid of that step?"
        )
    sample_id = np.full((h, w), -1, dtype=np.int64)
    sample_id[rows, cols] = np.arange(pan.size, dtype=np.int64)
    points = np.full((h, w, 3), np.nan)
    points[rows, cols] = np.asarray(scan.points, dtype=np.float64).reshape(-1, 3)
    return RangeImage(
        pan_step, tilt_step, float(pan.min()), float(tilt.min()), sample_id, points, rows, cols
    )


def neighbour(values: npt.NDArray[Any], d_row: int, d_col: int, fill: Any) -> npt.NDArray[Any]:
    """``values`` shifted so that cell ``(i, j)`` holds its neighbour ``(i + d_row, j + d_col)``.

    Cells whose neighbour falls off the grid get ``fill``.
    """
    h, w = values.shape[:2]
    out = np.full_like(values, fill)
    if abs(d_row) >= h or abs(d_col) >= w:
        return out  # every neighbour is off the grid (slices would wrap)
    rs = slice(max(0, -d_row), h - max(0, d_row))
    cs = slice(max(0, -d_col), w - max(0, d_col))
    rn = slice(max(0, d_row), h - max(0, -d_row))
    cn = slice(max(0, d_col), w - max(0, -d_col))
    out[rs, cs] = values[rn, cn]
    return out
