"""From regions of interest to fine scan windows: pure planning, the controller executes it.

Every level of a session shares one angular grid origin (the coarse window's lower corner). A
region arrives as the pan/tilt angles of its points, measured by a raster of step ``source_step``;
each point stands for its raster *cell*, the square of side ``source_step`` centred on it. The
planner works in the index space of the fine grid (step ``fine_step`` from the same origin):

1. each cell becomes the block of fine grid positions inside it, widened by the margin;
2. the blocks are clipped to the device limits;
3. fine positions already claimed by a more valuable region are removed, so no position is scanned
   twice (overlapping windows are merged into the region that comes first);
4. what is left is cut into rectangles: runs of consecutive positions along each row, rows with
   identical runs stacked into one window (cell granularity merged into runs, not one bounding
   box per region);
5. windows with fewer than ``min_window_points`` rays are skipped.

The origin and steps must be those the head really scans: a head that rounds its steps to whole
motor positions scans another grid than the nominal one, and windows planned on the nominal grid
drift off their cells by up to a cell across a wide window. :mod:`selscan.device_grid` snaps a
session's origin and steps to the head's positions; planned on them, every window's corners and
steps are whole positions. Steps may differ between pan and tilt (axes of different resolution).

Planning order: regions in decreasing ``value`` (ties: smaller ``roi_id`` first). A region that
does not fit the remaining point budget is skipped whole; a later, smaller one may still fit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from selscan.windows import ScanWindow

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_EPS = 1e-9


@dataclass(frozen=True)
class AngularLimits:
    """Travel limits of the head in degrees, with slack for positions rounded by the device."""

    pan_min_deg: float
    pan_max_deg: float
    tilt_min_deg: float
    tilt_max_deg: float
    slack_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (self.pan_min_deg <= self.pan_max_deg and self.tilt_min_deg <= self.tilt_max_deg):
            raise ValueError(f"limits have a minimum above the maximum: {self}")


@dataclass(frozen=True)
class GridOrigin:
    """The lower corner of the coarse window: every level's grid starts here (degrees)."""

    pan_deg: float
    tilt_deg: float


@dataclass(frozen=True)
class RoiRequest:
    """One region to rescan: its points' angles (each standing for its raster cell) and value."""

    roi_id: int
    value: float
    pan_deg: FloatArray
    tilt_deg: FloatArray


@dataclass(frozen=True)
class PlanParams:
    """How to turn regions into windows.

    Attributes
    ----------
    source_step_deg : float
        Pan step of the raster the region points come from (the cell size).
    fine_step_deg : float
        Pan step of the fine windows; must be smaller than ``source_step_deg``.
    margin_deg : float
        Extra border around every cell, degrees (>= 0).
    min_window_points : int
        Windows with fewer rays are skipped.
    budget_points : int or None
        Rays the plan may spend in total; None for no limit.
    source_tilt_step_deg, fine_tilt_step_deg : float or None
        The same steps on the tilt axis when they differ from pan's (a head whose axes have
        different resolutions); None: as on pan.
    """

    source_step_deg: float
    fine_step_deg: float
    margin_deg: float = 0.0
    min_window_points: int = 1
    budget_points: int | None = None
    source_tilt_step_deg: float | None = None
    fine_tilt_step_deg: float | None = None

    @property
    def source_steps(self) -> tuple[float, float]:
        """(pan, tilt) step of the source raster."""
        tilt = self.source_tilt_step_deg
        return self.source_step_deg, self.source_step_deg if tilt is None else tilt

    @property
    def fine_steps(self) -> tuple[float, float]:
        """(pan, tilt) step of the fine windows."""
        tilt = self.fine_tilt_step_deg
        return self.fine_step_deg, self.fine_step_deg if tilt is None else tilt

    def __post_init__(self) -> None:
        for axis, source, fine in zip(
            ("pan", "tilt"), self.source_steps, self.fine_steps, strict=True
        ):
            if not (fine > 0 and source > 0):
                raise ValueError("steps must be positive")
            if not fine < source:
                raise ValueError(
                    f"{axis}: fine step {fine} deg must be smaller than the source step "
                    f"{source} deg"
                )
        if not (self.margin_deg >= 0 and math.isfinite(self.margin_deg)):
            raise ValueError(f"margin must be finite and >= 0, got {self.margin_deg}")
        if self.min_window_points < 1:
            raise ValueError("min_window_points must be at least 1")
        if self.budget_points is not None and self.budget_points < 0:
            raise ValueError("budget_points must be >= 0")


@dataclass(frozen=True)
class PlannedWindow:
    """A fine window and the region it belongs to."""

    roi_id: int
    window: ScanWindow


@dataclass(frozen=True)
class Plan:
    """What the planner decided, including what it left out and why."""

    windows: tuple[PlannedWindow, ...]
    order: tuple[int, ...]
    skipped_small: int = 0
    over_budget: tuple[int, ...] = ()
    empty: tuple[int, ...] = ()
    roi_points: dict[int, int] = field(default_factory=dict)

    @property
    def n_points(self) -> int:
        """Rays the plan fires."""
        return sum(w.window.n_points for w in self.windows)

    def windows_of(self, roi_id: int) -> list[ScanWindow]:
        """The windows of one region, in scan order."""
        return [w.window for w in self.windows if w.roi_id == roi_id]


def planning_order(rois: Sequence[RoiRequest]) -> list[RoiRequest]:
    """Regions in planning order: decreasing value, then increasing id."""
    return sorted(rois, key=lambda r: (-float(r.value), int(r.roi_id)))


def _fine_index_span(
    centre_idx: IntArray, source_step: float, fine_step: float, margin_deg: float
) -> tuple[IntArray, IntArray]:
    """First and last fine index in each half-open cell widened by the margin on both sides."""
    lo_deg = (centre_idx - 0.5) * source_step - margin_deg
    hi_deg = (centre_idx + 0.5) * source_step + margin_deg
    lo = np.ceil(lo_deg / fine_step - _EPS).astype(np.int64)
    hi = np.ceil(hi_deg / fine_step - _EPS).astype(np.int64) - 1
    return lo, hi


def _limit_span(origin: float, lo_deg: float, hi_deg: float, step: float) -> tuple[int, int]:
    """Fine index range whose positions lie within ``[lo_deg, hi_deg]``."""
    first = math.ceil((lo_deg - origin) / step - _EPS)
    last = math.floor((hi_deg - origin) / step + _EPS)
    return first, last


@dataclass
class _Blocks:
    """Fine-index rectangles (inclusive) of one region: pan lo/hi, tilt lo/hi."""

    p_lo: IntArray
    p_hi: IntArray
    t_lo: IntArray
    t_hi: IntArray


def _region_blocks(
    roi: RoiRequest, origin: GridOrigin, params: PlanParams, limits: AngularLimits | None
) -> _Blocks | None:
    """The fine blocks of a region's cells, clipped to the limits; None when nothing is left."""
    pan = np.asarray(roi.pan_deg, dtype=np.float64).ravel()
    tilt = np.asarray(roi.tilt_deg, dtype=np.float64).ravel()
    if pan.shape != tilt.shape:
        raise ValueError(f"ROI {roi.roi_id}: pan and tilt arrays differ in length")
    keep = np.isfinite(pan) & np.isfinite(tilt)
    if not keep.any():
        return None
    (step_p, step_t), (fine_p, fine_t) = params.source_steps, params.fine_steps
    cells = np.unique(
        np.stack(
            [
                np.rint((pan[keep] - origin.pan_deg) / step_p).astype(np.int64),
                np.rint((tilt[keep] - origin.tilt_deg) / step_t).astype(np.int64),
            ],
            axis=1,
        ),
        axis=0,
    )
    p_lo, p_hi = _fine_index_span(cells[:, 0], step_p, fine_p, params.margin_deg)
    t_lo, t_hi = _fine_index_span(cells[:, 1], step_t, fine_t, params.margin_deg)
    if limits is not None:
        lim_p = _limit_span(
            origin.pan_deg,
            limits.pan_min_deg - limits.slack_deg,
            limits.pan_max_deg + limits.slack_deg,
            fine_p,
        )
        lim_t = _limit_span(
            origin.tilt_deg,
            limits.tilt_min_deg - limits.slack_deg,
            limits.tilt_max_deg + limits.slack_deg,
            fine_t,
        )
        p_lo, p_hi = np.maximum(p_lo, lim_p[0]), np.minimum(p_hi, lim_p[1])
        t_lo, t_hi = np.maximum(t_lo, lim_t[0]), np.minimum(t_hi, lim_t[1])
    ok = (p_lo <= p_hi) & (t_lo <= t_hi)
    if not ok.any():
        return None
    return _Blocks(p_lo[ok], p_hi[ok], t_lo[ok], t_hi[ok])


def _rasterise(blocks: _Blocks, p0: int, t0: int, shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    """Union of the blocks as a boolean mask (rows = tilt) via a 2-D difference array."""
    diff = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int32)
    r0, r1 = blocks.t_lo - t0, blocks.t_hi - t0 + 1
    c0, c1 = blocks.p_lo - p0, blocks.p_hi - p0 + 1
    np.add.at(diff, (r0, c0), 1)
    np.add.at(diff, (r0, c1), -1)
    np.add.at(diff, (r1, c0), -1)
    np.add.at(diff, (r1, c1), 1)
    return np.cumsum(np.cumsum(diff, axis=0), axis=1)[: shape[0], : shape[1]] > 0


def _row_runs(row: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of each run of True in a boolean row."""
    padded = np.concatenate([[False], row, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[0::2], edges[1::2], strict=True)]


def mask_rectangles(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Cover a boolean mask exactly with rectangles: row runs, identical runs stacked.

    Returns
    -------
    list of (row_lo, row_hi, col_lo, col_hi), inclusive, disjoint, in row-major order of their
    first row.
    """
    done: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    for r in range(mask.shape[0]):
        runs = set(_row_runs(mask[r]))
        for run, start in list(open_runs.items()):
            if run not in runs:
                done.append((start, r - 1, run[0], run[1]))
                del open_runs[run]
        for run in runs:
            open_runs.setdefault(run, r)
    done.extend((start, mask.shape[0] - 1, run[0], run[1]) for run, start in open_runs.items())
    return sorted(done)


def _grid(origin: float, index: int, step: float) -> float:
    """Grid position ``origin + index * step``, rounded to 1e-12 deg to shed float noise."""
    return round(origin + index * step, 12) + 0.0


def plan_windows(
    rois: Sequence[RoiRequest],
    origin: GridOrigin,
    params: PlanParams,
    limits: AngularLimits | None = None,
) -> Plan:
    """Plan the fine windows of a set of regions; see the module docstring for the rules.

    Raises
    ------
    ValueError
        On inconsistent parameters or ROI arrays.
    """
    ordered = planning_order(rois)
    blocks = {r.roi_id: _region_blocks(r, origin, params, limits) for r in ordered}
    present = [b for b in blocks.values() if b is not None]
    if not present:
        return Plan((), tuple(r.roi_id for r in ordered), empty=tuple(blocks))
    p0 = int(min(b.p_lo.min() for b in present))
    t0 = int(min(b.t_lo.min() for b in present))
    shape = (
        int(max(b.t_hi.max() for b in present)) - t0 + 1,
        int(max(b.p_hi.max() for b in present)) - p0 + 1,
    )
    claimed = np.zeros(shape, dtype=bool)
    remaining = params.budget_points
    fine_p, fine_t = params.fine_steps
    windows: list[PlannedWindow] = []
    over_budget: list[int] = []
    empty: list[int] = []
    roi_points: dict[int, int] = {}
    skipped = 0
    for roi in ordered:
        b = blocks[roi.roi_id]
        if b is None:
            empty.append(roi.roi_id)
            continue
        mask = _rasterise(b, p0, t0, shape) & ~claimed
        own: list[tuple[PlannedWindow, tuple[int, int, int, int]]] = []
        for r_lo, r_hi, c_lo, c_hi in mask_rectangles(mask):
            n = (r_hi - r_lo + 1) * (c_hi - c_lo + 1)
            if n < params.min_window_points:
                skipped += 1
                continue
            window = ScanWindow(
                _grid(origin.pan_deg, p0 + c_lo, fine_p),
                _grid(origin.pan_deg, p0 + c_hi, fine_p),
                _grid(origin.tilt_deg, t0 + r_lo, fine_t),
                _grid(origin.tilt_deg, t0 + r_hi, fine_t),
                fine_p,
                fine_t,
            )
            own.append((PlannedWindow(roi.roi_id, window), (r_lo, r_hi, c_lo, c_hi)))
        n_points = sum(w.window.n_points for w, _ in own)
        if not own:
            empty.append(roi.roi_id)
            continue
        if remaining is not None and n_points > remaining:
            over_budget.append(roi.roi_id)
            continue
        if remaining is not None:
            remaining -= n_points
        for w, (r_lo, r_hi, c_lo, c_hi) in own:
            claimed[r_lo : r_hi + 1, c_lo : c_hi + 1] = True
            windows.append(w)
        roi_points[roi.roi_id] = n_points
    return Plan(
        tuple(windows),
        tuple(r.roi_id for r in ordered),
        skipped_small=skipped,
        over_budget=tuple(over_budget),
        empty=tuple(empty),
        roi_points=roi_points,
    )


def check_limits(windows: Sequence[ScanWindow], limits: AngularLimits) -> None:
    """Check, before the first move, that every window stays inside the device limits.

    Raises
    ------
    ValueError
        Naming the first window and the limit it crosses.
    """
    s = limits.slack_deg + _EPS
    for i, w in enumerate(windows):
        pan_hi = w.pan_min_deg + (w.n_cols - 1) * w.pan_step_deg
        tilt_hi = w.tilt_min_deg + (w.n_rows - 1) * w.tilt_step_deg
        problems = []
        if w.pan_min_deg < limits.pan_min_deg - s or pan_hi > limits.pan_max_deg + s:
            problems.append(
                f"pan {w.pan_min_deg:g}..{pan_hi:g} deg is outside the device's "
                f"{limits.pan_min_deg:g}..{limits.pan_max_deg:g}"
            )
        if w.tilt_min_deg < limits.tilt_min_deg - s or tilt_hi > limits.tilt_max_deg + s:
            problems.append(
                f"tilt {w.tilt_min_deg:g}..{tilt_hi:g} deg is outside the device's "
                f"{limits.tilt_min_deg:g}..{limits.tilt_max_deg:g}"
            )
        if problems:
            raise ValueError(
                f"window {i}: " + "; ".join(problems) + ": shrink the window to the limits"
            )
