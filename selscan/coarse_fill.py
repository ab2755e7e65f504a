"""A coarse raster in two passes: every other row over the whole window, then the rows between
only where the object is (:func:`fill_rows`) or only where the first pass's cues fire
(:mod:`selscan.fill_cues`, ``[coarse] second_pass = "cues"``, a session's default).

A coarse row costs its span, background included, and a coarse raster is a fifth of a dense
raster's head time (its rows are as ramp-bound as dense ones). The first pass shoots every
other coarse row; each row between two of them is then shot only across the pan span where
either neighbour returned (``"returns"``), widened by one coarse column on each side, so every
cell beside a first-pass return keeps its eight neighbours measured and the cue detectors see
the same outline; or only across the columns where either neighbour holds a cue cell
(``"cues"``), so the smooth parts of the surface are read at the first pass's spacing. The
cells left out are *unmeasured* (:mod:`selscan.strategies.range_image`), never misses.

What it cannot see: a part lying wholly between two first-pass rows and more than one coarse
column beyond their returns (a horizontal bar sticking out sideways between two rows). A part
between two rows inside a gap of the first pass's rows (a frame's rung) is what the probe
columns of :mod:`selscan.gap_probes` look for; the job appends them to this pass.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import astuple

import numpy as np
import numpy.typing as npt

from selscan.device_time import HeadTiming, plan_time
from selscan.fine_sweeps import plan_sweeps
from selscan.gap_probes import check_probe
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow, grid_angle

FloatArray = npt.NDArray[np.float64]

#: Fewest rows a window needs for two passes to leave a row out (1 and 2 rows: nothing between).
MIN_ROWS = 3


def first_pass(window: ScanWindow) -> ScanWindow | None:
    """Every other row of ``window``, from its first (None: fewer than :data:`MIN_ROWS`)."""
    if window.n_rows < MIN_ROWS:
        return None
    last = (window.n_rows - 1) // 2 * 2
    return dataclasses.replace(
        window,
        tilt_max_deg=grid_angle(window.tilt_min_deg, last, window.tilt_step_deg),
        tilt_step_deg=2 * window.tilt_step_deg,
    )


def every_row_between(window: ScanWindow) -> ScanWindow:
    """The rows the first pass leaves out, each in full: what the second pass costs at most
    (an object filling the window), for estimates made before the first pass."""
    if window.n_rows < MIN_ROWS:
        raise _one_pass(window)
    last = (window.n_rows - 2) // 2 * 2 + 1
    return dataclasses.replace(
        window,
        tilt_min_deg=grid_angle(window.tilt_min_deg, 1, window.tilt_step_deg),
        tilt_max_deg=grid_angle(window.tilt_min_deg, last, window.tilt_step_deg),
        tilt_step_deg=2 * window.tilt_step_deg,
    )


def second_pass(
    window: ScanWindow,
    rows: Sequence[ScanWindow],
    timing: HeadTiming,
    mode: int,
) -> tuple[ScanWindow, ...]:
    """The second pass's rasters: the wanted ``rows`` between the first pass's (from
    :func:`fill_rows` or :func:`selscan.fill_cues.cue_rows`), swept as the device-time model
    finds fastest from where the first pass of ``window`` ends
    (:func:`selscan.fine_sweeps.plan_sweeps`), or :func:`every_row_between` where that is no
    slower, so the second pass never costs more than the estimate made before the first; the
    same rows always give the same rasters, so a resumed or rebuilt session plans them again
    identically."""
    if not rows:
        return ()
    pass_one = first_pass(window)
    if pass_one is None:
        raise _one_pass(window)
    start = plan_time([pass_one], timing, mode).end
    swept = plan_sweeps(rows, fill_grid(window), timing, mode, start)
    every = every_row_between(window)
    if plan_time([every], timing, mode, start).seconds <= swept.seconds:
        return (every,)
    return swept.windows


def check_second_pass(
    window: ScanWindow, rasters: Sequence[ScanWindow], fine_steps: tuple[float, float]
) -> None:
    """Refuse a second pass that :func:`second_pass` could not have planned for ``window``
    (a plan read back from a file): each raster a row window on the grid of the rows between,
    at the rows' pan step, inside the window, or a probe column at the first fine level's
    ``fine_steps`` (pan, tilt; :func:`selscan.gap_probes.check_probe`).

    Raises
    ------
    ValueError
        Naming the first raster that is not one.
    """
    grid = fill_grid(window)
    for i, raster in enumerate(rasters, start=1):
        why = (
            check_probe(raster, window, *fine_steps)
            if raster.by_columns
            else _unplannable(raster, window, grid)
        )
        if why is not None:
            raise ValueError(f"raster {i} of the second pass ({raster}) {why}")
    columns = sorted((w for w in rasters if w.by_columns), key=lambda w: astuple(w))
    for a, b in itertools.pairwise(columns):
        if math.isclose(a.pan_min_deg, b.pan_min_deg, abs_tol=1e-9) and (
            b.tilt_min_deg <= a.tilt_max_deg + 1e-9
        ):
            raise ValueError(f"probe columns {a} and {b} of the second pass shoot the same poses")


def _unplannable(raster: ScanWindow, window: ScanWindow, grid: FineGrid) -> str | None:
    """Why :func:`second_pass` could not have planned ``raster`` (None: it could)."""
    if not (
        math.isclose(raster.pan_step_deg, grid.pan_step_deg)
        and math.isclose(raster.tilt_step_deg, grid.tilt_step_deg)
    ):
        return "has other steps than the rows between"
    slack = 1e-9 * max(1.0, abs(window.pan_step_deg))
    if not (
        window.pan_min_deg - slack <= raster.pan_min_deg
        and raster.pan_max_deg <= window.pan_max_deg + slack
        and window.tilt_min_deg < raster.tilt_min_deg
        and raster.tilt_max_deg <= window.tilt_max_deg + slack
    ):
        return "reaches outside the coarse window"
    try:
        grid.cells([raster])
    except ValueError:
        return "lies off the grid of the rows between"
    return None


def fill_grid(window: ScanWindow) -> FineGrid:
    """The grid of the rows the first pass leaves out (origin on the window's second row)."""
    return FineGrid(
        window.pan_min_deg,
        window.tilt_min_deg + window.tilt_step_deg,
        window.pan_step_deg,
        2 * window.tilt_step_deg,
    )


def fill_rows(
    window: ScanWindow,
    column_step_deg: float,
    pan_deg: FloatArray,
    tilt_deg: FloatArray,
    hit: npt.NDArray[np.bool_],
) -> list[ScanWindow]:
    """The second pass: one single-row window for each row between two first-pass rows, over
    the pan span of their returns widened by one column of ``column_step_deg`` on each side
    and rounded outward to those columns (the coarse grid the rules read).

    ``pan_deg``, ``tilt_deg`` and ``hit`` are the first pass's samples (its reported poses).
    A row none of whose neighbours returned anything inside the window is left out.

    Raises
    ------
    ValueError
        If ``column_step_deg`` is not a whole multiple of the window's pan step, or a return's
        pose is not finite.
    """
    k = column_ratio(window, column_step_deg)
    hits = np.asarray(hit, dtype=bool)
    pan = np.asarray(pan_deg, dtype=np.float64)[hits]
    tilt = np.asarray(tilt_deg, dtype=np.float64)[hits]
    if not (np.isfinite(pan).all() and np.isfinite(tilt).all()):
        raise ValueError("the first pass has returns with NaN or infinite poses")
    rows = np.rint((tilt - window.tilt_min_deg) / window.tilt_step_deg).astype(np.int64)
    last_col = (window.n_cols - 1) // k  # the last whole column inside the window
    lo_by_row: dict[int, float] = {}
    hi_by_row: dict[int, float] = {}
    exact = (pan - window.pan_min_deg) / column_step_deg
    for r in np.unique(rows):
        on = rows == r
        lo_by_row[int(r)] = float(np.floor(exact[on].min() + 1e-6))
        hi_by_row[int(r)] = float(np.ceil(exact[on].max() - 1e-6))
    out: list[ScanWindow] = []
    for r in range(1, window.n_rows, 2):
        near = [n for n in (r - 1, r + 1) if n in lo_by_row]
        if not near:
            continue
        lo = max(0, int(min(lo_by_row[n] for n in near)) - 1)
        hi = min(last_col, int(max(hi_by_row[n] for n in near)) + 1)
        if lo > hi:  # returns reported beyond the window's columns: nothing of it to shoot
            continue
        out.append(row_between(window, r, lo, hi, column_step_deg))
    return out


def column_ratio(window: ScanWindow, column_step_deg: float) -> int:
    """How many of the window's pan steps make a coarse column of ``column_step_deg``.

    Raises
    ------
    ValueError
        If that is not a whole number.
    """
    ratio = column_step_deg / window.pan_step_deg
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-6:
        raise ValueError(
            f"the column step {column_step_deg:g} deg is not a whole multiple of the window's "
            f"pan step {window.pan_step_deg:g} deg"
        )
    return k


def row_between(
    window: ScanWindow, row: int, lo: int, hi: int, column_step_deg: float
) -> ScanWindow:
    """A wanted row of the second pass: ``window``'s row ``row`` (one between two first-pass
    rows) from coarse column ``lo`` to ``hi`` (inclusive, every ``column_step_deg``), at the
    window's pan step, on the grid of the rows between (:func:`fill_grid`)."""
    tilt = grid_angle(window.tilt_min_deg, row, window.tilt_step_deg)
    return ScanWindow(
        grid_angle(window.pan_min_deg, lo, column_step_deg),
        grid_angle(window.pan_min_deg, hi, column_step_deg),
        tilt,
        tilt,
        window.pan_step_deg,
        2 * window.tilt_step_deg,
    )


def _one_pass(window: ScanWindow) -> ValueError:
    return ValueError(
        f"a window of {window.n_rows} rows is shot in one pass (two need {MIN_ROWS} rows or more)"
    )
