"""Probe columns: parts that lie wholly between two coarse rows, looked for where rows have gaps.

A coarse row shot at the fine pan step sees anything that crosses it. A part thinner than the
coarse tilt step that lies between two rows and along them (the rung or rail of a frame, a
wire) crosses none: every shot near it misses, no cue fires, and it is never rescanned
(measured on generated wire frames: 3-8.5 points of feature completeness below the dense
raster, ``docs/experiments.md``). Such a part spans a **gap**: misses along a row with
returns on both sides of them (the inside of a frame). A **probe column** sweeps the tilt at
the fine step through each gap of the coarse stage's first pass (one column at its middle, or
one every ``spacing`` coarse columns of a wide gap), over the rows of the gap and one row
beyond each end. A probe return between two rows, where neither row returned at that column,
is a **hidden part**: the run of missed cells along the nearer row is rescanned
(:mod:`selscan.strategies.hidden_parts`), so the fine level sweeps along the part. An object
without gaps (a solid seen against empty space) gets no column and pays nothing.

What it cannot see: a gap that shows a wall behind (returns, not misses), and a hidden part
shorter than ``spacing`` coarse columns in a gap wider than that. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from selscan.windows import ColumnWindow, ScanWindow, grid_angle

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]

SPACING_CELLS = 8
"""Coarse columns between two probe columns of a wide gap."""
MIN_GAP_CELLS = 2
"""Narrower gaps are not probed: what could hide in them is shorter than two coarse steps."""
SWEEP_SHARE = 0.25
"""The probe columns' sweep at most, as a share of the rows' they are planned from (in degrees
swept: a continuous sweep's time goes with its length)."""


def interior_misses(hit: BoolArray, measured: BoolArray) -> BoolArray:
    """Cells measured without a return that have a return on both sides along their row."""
    left = np.maximum.accumulate(hit, axis=1)
    right = np.maximum.accumulate(hit[:, ::-1], axis=1)[:, ::-1]
    return np.asarray(measured & ~hit & left & right, dtype=bool)


def _cell_grid(
    grid: ScanWindow, pan: FloatArray, tilt: FloatArray, hit: BoolArray
) -> tuple[BoolArray, BoolArray, npt.NDArray[np.int64]]:
    """The shots on ``grid``'s cells as (measured, hit) over the rows that hold any, and those
    rows' indices on the grid."""
    col = (pan - grid.pan_min_deg) / grid.pan_step_deg
    row = (tilt - grid.tilt_min_deg) / grid.tilt_step_deg
    on = (np.abs(col - np.rint(col)) < 1e-6) & (np.abs(row - np.rint(row)) < 1e-6)
    c, r = np.rint(col[on]).astype(np.int64), np.rint(row[on]).astype(np.int64)
    inside = (c >= 0) & (c < grid.n_cols) & (r >= 0) & (r < grid.n_rows)
    c, r, h = c[inside], r[inside], hit[on][inside]
    rows = np.unique(r)
    k = np.searchsorted(rows, r)
    measured = np.zeros((rows.size, grid.n_cols), dtype=bool)
    hits = np.zeros_like(measured)
    measured[k, c] = True
    hits[k[h], c[h]] = True
    return measured, hits, rows


def _merged(spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Row spans of one column joined where they meet or overlap, so no pose is shot twice."""
    out: list[tuple[int, int]] = []
    for top, bottom in sorted(spans):
        if out and top <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], bottom))
        else:
            out.append((top, bottom))
    return out


def probe_columns(
    grid: ScanWindow,
    shots: tuple[FloatArray, FloatArray, BoolArray],
    pan_step_deg: float,
    tilt_step_deg: float,
    spacing: int = SPACING_CELLS,
    sweep_share: float = SWEEP_SHARE,
) -> tuple[ColumnWindow, ...]:
    """The probe columns through the gaps of the rows ``shots`` holds, in pan order.

    ``grid`` is the coarse grid (its columns and rows at the coarse steps); ``shots`` the pan,
    tilt and whether each returned, of rows on that grid (the first pass: every other row);
    shots off the grid's columns are ignored. Each column runs from one of the given rows above
    a gap's run of missed rows to one below, on the fine grid of ``pan_step_deg`` and
    ``tilt_step_deg`` from the coarse grid's origin (the first fine level's, so that it skips
    the columns' poses): at the fine column nearest the coarse one, its ends rounded inward.
    Gaps narrower than :data:`MIN_GAP_CELLS` get none. The columns sweep at most
    ``sweep_share`` of the degrees the rows of ``shots`` swept across the grid (a fence of thin
    bars is all gaps): those through the widest gaps are kept.
    """
    if spacing < 1:
        raise ValueError(f"probe spacing must be at least 1 coarse column, got {spacing}")
    pan = np.asarray(shots[0], dtype=np.float64)
    tilt = np.asarray(shots[1], dtype=np.float64)
    hit = np.asarray(shots[2], dtype=bool)
    measured, hits, rows = _cell_grid(grid, pan, tilt, hit)
    if rows.size == 0:
        return ()
    gaps = interior_misses(hits, measured)
    labels, count = ndimage.label(gaps, structure=np.ones((3, 3), dtype=bool))
    spans: dict[int, list[tuple[int, int]]] = {}  # grid column -> (top, bottom) grid rows
    widest: dict[int, int] = {}  # grid column -> the widest gap it probes
    for k in range(1, count + 1):
        cols = np.flatnonzero((labels == k).any(axis=0))
        lo, hi = int(cols.min()), int(cols.max())
        width = hi - lo + 1
        if width < MIN_GAP_CELLS:
            continue
        picks = [lo + width // 2] if width <= spacing else range(lo + spacing // 2, hi + 1, spacing)
        for c in picks:
            at = np.flatnonzero(labels[:, c] == k)  # never empty: the label spans column c
            for run in np.split(at, np.flatnonzero(np.diff(at) > 1) + 1):
                top = int(rows[max(int(run.min()) - 1, 0)])  # the given row above the run
                bottom = int(rows[min(int(run.max()) + 1, rows.size - 1)])  # and below it
                spans.setdefault(int(c), []).append((top, bottom))
            widest[int(c)] = max(widest.get(int(c), 0), width)
    budget = sweep_share * rows.size * (grid.pan_max_deg - grid.pan_min_deg)  # degrees
    kept: list[ColumnWindow] = []
    for c in sorted(spans, key=lambda c: (-widest[c], c)):
        p = grid_angle(grid.pan_min_deg, round(c * grid.pan_step_deg / pan_step_deg), pan_step_deg)
        for top, bottom in _merged(spans[c]):
            i0 = math.ceil(top * grid.tilt_step_deg / tilt_step_deg - 1e-6)
            i1 = math.floor(bottom * grid.tilt_step_deg / tilt_step_deg + 1e-6)
            if i1 <= i0 or budget < (i1 - i0) * tilt_step_deg:
                continue
            budget -= (i1 - i0) * tilt_step_deg
            t0 = grid_angle(grid.tilt_min_deg, i0, tilt_step_deg)
            t1 = grid_angle(grid.tilt_min_deg, i1, tilt_step_deg)
            kept.append(ColumnWindow(p, p, t0, t1, pan_step_deg, tilt_step_deg))
    return tuple(sorted(kept, key=lambda w: (w.pan_min_deg, w.tilt_min_deg)))


def unseen(
    pan_deg: FloatArray, tilt_deg: FloatArray, seen_pan_deg: FloatArray, seen_tilt_deg: FloatArray
) -> BoolArray:
    """Which poses ``(pan_deg, tilt_deg)`` are not among the ``seen`` ones (to a micro-degree):
    a probe column crosses the coarse rows, and the shots where it does are theirs already."""

    def keys(pan: FloatArray, tilt: FloatArray) -> npt.NDArray[np.int64]:
        p = np.rint(np.asarray(pan, dtype=np.float64) * 1e6).astype(np.int64)
        t = np.rint(np.asarray(tilt, dtype=np.float64) * 1e6).astype(np.int64)
        return p * 1_000_000_000 + t  # |tilt| <= 90 deg: 9e7 micro-degrees

    return np.asarray(~np.isin(keys(pan_deg, tilt_deg), keys(seen_pan_deg, seen_tilt_deg)))


def check_probe(
    column: ScanWindow, window: ScanWindow, pan_step_deg: float, tilt_step_deg: float
) -> str | None:
    """Why ``column`` is not a probe column :func:`probe_columns` could have planned in the
    coarse raster ``window`` with the fine steps given (None: it could): one column swept by
    the tilt at those steps, on their grid from the window's origin, inside the window."""
    if not column.by_columns or column.pan_max_deg != column.pan_min_deg:
        return "is not one column swept by the tilt"
    if not (
        math.isclose(column.pan_step_deg, pan_step_deg)
        and math.isclose(column.tilt_step_deg, tilt_step_deg)
    ):
        return "has other steps than the first fine level's"
    slack = 1e-6
    pan = (column.pan_min_deg - window.pan_min_deg) / pan_step_deg
    ends = [(t - window.tilt_min_deg) / tilt_step_deg for t in column.tilt_values()[[0, -1]]]
    if abs(pan - round(pan)) > slack or any(abs(e - round(e)) > slack for e in ends):
        return "lies off the first fine level's grid"
    if not (
        window.pan_min_deg - slack <= column.pan_min_deg <= window.pan_max_deg + slack
        and window.tilt_min_deg - slack <= column.tilt_min_deg
        and column.tilt_max_deg <= window.tilt_max_deg + slack
    ):
        return "reaches outside the coarse window"
    return None
