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

import copy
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

    def empty_like(self) -> FineMask:
        """A mask over the same positions with nothing marked."""
        other = copy.copy(self)
        other._diff = np.zeros_like(self._diff)
        return other

    def _span(
        self, lo: FloatArray, hi: FloatArray, origin: float, step: float, first: int
    ) -> tuple[IntArray, IntArray]:
        a = np.ceil((lo - origin) / step - _EPS).astype(np.int64) - first
        b = np.floor((hi - origin) / step + _EPS).astype(np.int64) - first + 1
        return a, b

    def box_spans(
        self, pan_lo: FloatArray, pan_hi: FloatArray, tilt_lo: FloatArray, tilt_hi: FloatArray
    ) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """Per box (degrees, inclusive): the mask's rows ``[r0, r1)`` and columns ``[c0, c1)``
        it covers, clipped to the mask (empty where ``r0 >= r1`` or ``c0 >= c1``)."""
        c0, c1 = self._span(pan_lo, pan_hi, self.origin.pan_deg, self.fine_pan, self.p0)
        r0, r1 = self._span(tilt_lo, tilt_hi, self.origin.tilt_deg, self.fine_tilt, self.t0)
        h, w = self.shape
        return np.clip(r0, 0, h), np.clip(r1, 0, h), np.clip(c0, 0, w), np.clip(c1, 0, w)

    def add_boxes(
        self, pan_lo: FloatArray, pan_hi: FloatArray, tilt_lo: FloatArray, tilt_hi: FloatArray
    ) -> None:
        """Mark every fine position inside each box (degrees, inclusive)."""
        r0, r1, c0, c1 = self.box_spans(pan_lo, pan_hi, tilt_lo, tilt_hi)
        ok = (c0 < c1) & (r0 < r1)
        for rr, cc, sign in ((r0, c0, 1), (r0, c1, -1), (r1, c0, -1), (r1, c1, 1)):
            np.add.at(self._diff, (rr[ok], cc[ok]), sign)

    def boxes_holding(
        self,
        mask: npt.NDArray[np.bool_],
        pan_lo: FloatArray,
        pan_hi: FloatArray,
        tilt_lo: FloatArray,
        tilt_hi: FloatArray,
    ) -> npt.NDArray[np.bool_]:
        """Per box (degrees, inclusive): whether ``mask`` (this grid's shape) marks a position
        inside it."""
        table = np.zeros((self.shape[0] + 1, self.shape[1] + 1), dtype=np.int64)
        table[1:, 1:] = np.cumsum(np.cumsum(mask, axis=0), axis=1)
        r0, r1, c0, c1 = self.box_spans(pan_lo, pan_hi, tilt_lo, tilt_hi)
        total = table[r1, c1] - table[r0, c1] - table[r1, c0] + table[r0, c0]
        return np.asarray((total > 0) & (r0 < r1) & (c0 < c1), dtype=bool)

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


def window_span(fine: FineMask, window: ScanWindow) -> tuple[int, int, int, int]:
    """(row_lo, row_hi, col_lo, col_hi) of a window of the fine grid, inclusive, in the mask's
    indices (they may fall outside it)."""
    rows, cols = fine.pose_index(
        np.array([window.pan_min_deg, window.pan_max_deg]),
        np.array([window.tilt_min_deg, window.tilt_max_deg]),
    )
    return int(rows[0]), int(rows[1]), int(cols[0]), int(cols[1])


def mask_windows(
    fine: FineMask,
    mask: npt.NDArray[np.bool_],
    row0: int,
    col0: int,
    roi_id: int,
    min_window_points: int,
) -> tuple[list[PlannedWindow], int]:
    """The windows of region ``roi_id`` that cover ``mask`` (a part of ``fine``'s grid whose
    cell (0, 0) is ``fine``'s (``row0``, ``col0``)), cut into rectangles, and how many were
    left out for holding fewer than ``min_window_points`` poses (as the planner leaves them)."""
    own: list[PlannedWindow] = []
    skipped = 0
    for r_lo, r_hi, c_lo, c_hi in mask_rectangles(mask):
        if (r_hi - r_lo + 1) * (c_hi - c_lo + 1) < min_window_points:
            skipped += 1
            continue
        window = fine.window(row0 + r_lo, row0 + r_hi, col0 + c_lo, col0 + c_hi)
        own.append(PlannedWindow(roi_id, window))
    return own, skipped


def trim_plan(
    plan: Plan, fine: FineMask, keep: npt.NDArray[np.bool_], min_window_points: int = 1
) -> Plan:
    """``plan`` with only the poses ``keep`` marks (positions outside the mask are kept), each
    region's rest cut into rectangles again, those under ``min_window_points`` left out (and
    counted in ``skipped_small``, as the planner does); a region left with none is ``empty``.

    Raises
    ------
    ValueError
        If a window is not on ``fine``'s grid (another step).
    """
    h, w = fine.shape
    windows: list[PlannedWindow] = []
    roi_points: dict[int, int] = {}
    empty = list(plan.empty)
    skipped = plan.skipped_small
    rois = list(dict.fromkeys(pw.roi_id for pw in plan.windows))
    for roi in rois:
        spans = []
        for win in plan.windows_of(roi):
            if not (
                math.isclose(win.pan_step_deg, fine.fine_pan, rel_tol=1e-6)
                and math.isclose(win.tilt_step_deg, fine.fine_tilt, rel_tol=1e-6)
            ):
                raise ValueError(f"window {win} is not on the fine grid being trimmed")
            spans.append(window_span(fine, win))
        r0 = min(s[0] for s in spans)
        c0 = min(s[2] for s in spans)
        local = np.zeros(
            (max(s[1] for s in spans) - r0 + 1, max(s[3] for s in spans) - c0 + 1), bool
        )
        for r_lo, r_hi, c_lo, c_hi in spans:
            local[r_lo - r0 : r_hi - r0 + 1, c_lo - c0 : c_hi - c0 + 1] = True
        rr = np.arange(r0, r0 + local.shape[0])
        cc = np.arange(c0, c0 + local.shape[1])
        inside = ((rr >= 0) & (rr < h))[:, None] & ((cc >= 0) & (cc < w))[None, :]
        allowed = np.ones(local.shape, dtype=bool)
        allowed[inside] = keep[np.clip(rr, 0, h - 1)[:, None], np.clip(cc, 0, w - 1)[None, :]][
            inside
        ]
        local &= allowed
        own, small = mask_windows(fine, local, r0, c0, roi, min_window_points)
        skipped += small
        if not own:
            empty.append(roi)
            continue
        windows += own
        roi_points[roi] = sum(pw.window.n_points for pw in own)
    return Plan(
        tuple(windows),
        plan.order,
        skipped_small=skipped,
        over_budget=plan.over_budget,
        empty=tuple(empty),
        roi_points=roi_points,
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
        part = labels[box] == label
        own, small = mask_windows(
            fine, part, box[0].start, box[1].start, roi_id, request.min_window_points
        )
        skipped += small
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
