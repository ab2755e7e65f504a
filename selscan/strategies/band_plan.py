"""Fine windows drawn on the fine grid itself: sub-cell bands and cells, cut into rectangles.

The planner of :mod:`selscan.planning` rescans whole source cells plus a margin. A silhouette
or a depth step lies *between* two adjacent coarse samples, so both cells plus a margin spend
most of their rays where the surface is already known. :class:`FineMask` marks fine grid
positions (same origin and steps as the planner's grid) from boxes in degrees, and
:func:`plan_mask` cuts each 8-connected part of the mask into windows the way the planner
does (row runs, identical runs stacked; :func:`selscan.planning.mask_rectangles`), clipped to
the head's limits, largest part first under the point budget.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from selscan.planning import Plan, PlannedWindow, mask_rectangles
from selscan.strategies.base import SelectedRoi, SelectionRequest
from selscan.strategies.range_image import RangeImage
from selscan.windows import ScanWindow, grid_angle

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_EPS = 1e-9
_EIGHT = np.ones((3, 3), dtype=bool)


class FineMask:
    """Fine grid positions to rescan, as a boolean grid over a span of fine indices."""

    def __init__(self, request: SelectionRequest, pan_deg: FloatArray, tilt_deg: FloatArray):
        """A mask over the fine positions spanned by the poses ``pan_deg``, ``tilt_deg`` plus a
        coarse cell's worth of room (the poses of the scan the cues come from)."""
        self.origin = request.origin
        self.fine_pan = request.fine_step_deg
        self.fine_tilt = request.fine_tilt_step_deg or request.fine_step_deg
        room = 8.0  # fine steps of room beyond the poses for the boxes' widening
        self.p0 = math.floor((float(pan_deg.min()) - self.origin.pan_deg) / self.fine_pan - room)
        self.t0 = math.floor((float(tilt_deg.min()) - self.origin.tilt_deg) / self.fine_tilt - room)
        cols = math.ceil((float(pan_deg.max()) - self.origin.pan_deg) / self.fine_pan + room)
        rows = math.ceil((float(tilt_deg.max()) - self.origin.tilt_deg) / self.fine_tilt + room)
        self.shape = (rows - self.t0 + 1, cols - self.p0 + 1)
        self._diff = np.zeros((self.shape[0] + 1, self.shape[1] + 1), dtype=np.int32)

    def _span(
        self, lo: FloatArray, hi: FloatArray, origin: float, step: float, first: int
    ) -> tuple[IntArray, IntArray]:
        a = np.ceil((lo - origin) / step - _EPS).astype(np.int64) - first
        b = np.floor((hi - origin) / step + _EPS).astype(np.int64) - first + 1
        return a, b

    def add_boxes(
        self, pan_lo: FloatArray, pan_hi: FloatArray, tilt_lo: FloatArray, tilt_hi: FloatArray
    ) -> None:
        """Mark every fine position inside each box (degrees, inclusive)."""
        c0, c1 = self._span(pan_lo, pan_hi, self.origin.pan_deg, self.fine_pan, self.p0)
        r0, r1 = self._span(tilt_lo, tilt_hi, self.origin.tilt_deg, self.fine_tilt, self.t0)
        h, w = self.shape
        c0, c1 = np.clip(c0, 0, w), np.clip(c1, 0, w)
        r0, r1 = np.clip(r0, 0, h), np.clip(r1, 0, h)
        ok = (c0 < c1) & (r0 < r1)
        for rr, cc, sign in ((r0, c0, 1), (r0, c1, -1), (r1, c0, -1), (r1, c1, 1)):
            np.add.at(self._diff, (rr[ok], cc[ok]), sign)

    @property
    def mask(self) -> npt.NDArray[np.bool_]:
        """The marked positions (rows = tilt)."""
        h, w = self.shape
        return np.cumsum(np.cumsum(self._diff, axis=0), axis=1)[:h, :w] > 0

    def pose_index(self, pan_deg: FloatArray, tilt_deg: FloatArray) -> tuple[IntArray, IntArray]:
        """(row, column) in the mask of the fine positions nearest some poses."""
        col = np.rint((pan_deg - self.origin.pan_deg) / self.fine_pan).astype(np.int64) - self.p0
        row = np.rint((tilt_deg - self.origin.tilt_deg) / self.fine_tilt).astype(np.int64)
        return row - self.t0, col

    def clip_to(self, request: SelectionRequest) -> npt.NDArray[np.bool_]:
        """The mask with the positions outside the head's limits removed."""
        mask = self.mask
        lim = request.limits
        if lim is None:
            return mask
        pan = self.origin.pan_deg + (self.p0 + np.arange(self.shape[1])) * self.fine_pan
        tilt = self.origin.tilt_deg + (self.t0 + np.arange(self.shape[0])) * self.fine_tilt
        s = lim.slack_deg + _EPS
        ok_p = (pan >= lim.pan_min_deg - s) & (pan <= lim.pan_max_deg + s)
        ok_t = (tilt >= lim.tilt_min_deg - s) & (tilt <= lim.tilt_max_deg + s)
        return np.asarray(mask & ok_t[:, None] & ok_p[None, :], dtype=bool)

    def window(self, r_lo: int, r_hi: int, c_lo: int, c_hi: int) -> ScanWindow:
        """The fine window of an inclusive rectangle of the mask."""
        return ScanWindow(
            grid_angle(self.origin.pan_deg, self.p0 + c_lo, self.fine_pan),
            grid_angle(self.origin.pan_deg, self.p0 + c_hi, self.fine_pan),
            grid_angle(self.origin.tilt_deg, self.t0 + r_lo, self.fine_tilt),
            grid_angle(self.origin.tilt_deg, self.t0 + r_hi, self.fine_tilt),
            self.fine_pan,
            self.fine_tilt,
        )


def mask_parts(mask: npt.NDArray[np.bool_]) -> tuple[IntArray, int]:
    """8-connected labels of the mask (0 = unmarked) and their count."""
    labels, count = ndimage.label(mask, structure=_EIGHT)
    return np.asarray(labels, dtype=np.int64), int(count)


def cell_poses(image: RangeImage) -> tuple[FloatArray, FloatArray]:
    """Pan and tilt (degrees) of every cell of the grid."""
    h, w = image.shape
    pan = image.pan0_deg + np.arange(w) * image.pan_step_deg
    tilt = image.tilt0_deg + np.arange(h) * image.tilt_step_deg
    return (
        np.asarray(np.broadcast_to(pan[None, :], (h, w)), dtype=np.float64),
        np.asarray(np.broadcast_to(tilt[:, None], (h, w)), dtype=np.float64),
    )


def mask_rois(
    image: RangeImage, fine: FineMask, labels: IntArray, count: int, first_roi_id: int
) -> tuple[SelectedRoi, ...]:
    """One region per part of the mask, largest first, with the coarse samples inside."""
    if count == 0:
        return ()
    pan, tilt = cell_poses(image)
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
    measured = image.measured
    rows, cols = fine.pose_index(pan[measured], tilt[measured])
    h, w = labels.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    owner = np.zeros(rows.shape, dtype=np.int64)
    owner[inside] = labels[rows[inside], cols[inside]]
    ids = image.sample_id[measured]
    rois: list[SelectedRoi] = []
    for part in sorted(range(1, count + 1), key=lambda p: (-sizes[p - 1], p)):
        rois.append(
            SelectedRoi(
                roi_id=first_roi_id + len(rois),
                value=float(sizes[part - 1]),
                sample_ids=np.asarray(ids[owner == part], dtype=np.int64),
                info={"part": part, "fine_positions": int(sizes[part - 1])},
            )
        )
    return tuple(rois)


def plan_mask(
    fine: FineMask,
    labels: IntArray,
    order: list[tuple[int, int]],
    request: SelectionRequest,
) -> Plan:
    """Windows of the labelled parts, in ``order`` ((roi_id, label) pairs, most valuable first).

    A part that does not fit the remaining budget is skipped whole, as the planner does.
    """
    remaining = request.budget_points
    windows: list[PlannedWindow] = []
    over: list[int] = []
    empty: list[int] = []
    roi_points: dict[int, int] = {}
    skipped = 0
    slices = ndimage.find_objects(labels)
    for roi_id, label in order:
        box = slices[label - 1]
        if box is None:
            empty.append(roi_id)
            continue
        own: list[PlannedWindow] = []
        for r_lo, r_hi, c_lo, c_hi in mask_rectangles(labels[box] == label):
            if (r_hi - r_lo + 1) * (c_hi - c_lo + 1) < request.min_window_points:
                skipped += 1
                continue
            r, c = box[0].start, box[1].start
            own.append(PlannedWindow(roi_id, fine.window(r + r_lo, r + r_hi, c + c_lo, c + c_hi)))
        n = sum(w.window.n_points for w in own)
        if not own:
            empty.append(roi_id)
        elif remaining is not None and n > remaining:
            over.append(roi_id)
        else:
            remaining = None if remaining is None else remaining - n
            windows += own
            roi_points[roi_id] = n
    return Plan(
        tuple(windows),
        tuple(r for r, _ in order),
        skipped_small=skipped,
        over_budget=tuple(over),
        empty=tuple(empty),
        roi_points=roi_points,
    )
