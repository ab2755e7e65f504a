"""Which sweep shape pays, by the model: rows, columns (tilt swept at constant pan), or
segmented rows (fast over gaps, shot-rate speed over the wanted spans).

Issue 11 section 3 asks for a segmented row command or something that beats it, shown side by
side. Both need a raster command the head does not have yet, so before building one this
module prices them with :mod:`selscan.device_time` on a level's wanted poses:

* **rows**: :func:`selscan.sweep_plan.shape_boxes`, what today's ``$RS`` can scan;
* **columns**: each connected group of poses is planned as rows and as columns (the same
  planner on the transposed grid, tilt timing as the sweep axis: a column raster priced as
  docs/protocol.md 7 prices a row, with ``TS``/``TA``), and takes the cheaper; the two parts
  are planned jointly and scanned one after the other;
* **segmented rows**: the row plan, with each run of unwanted poses inside a row swept at the
  top speed ``PU`` with ramps at ``PA`` from and back to the shot speed, not shooting
  (``estimate``), and with every such gap free (``bound``: no segmented command beats it on
  those windows).

Pure numpy (scipy for the grouping), no device I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from selscan.device_time import HeadTiming, Pose, plan_time
from selscan.sweep_plan import BRIDGES, Box, FineGrid, IntArray, shape_boxes
from selscan.windows import ColumnWindow, ScanWindow


@dataclass(frozen=True)
class ShapeTimes:
    """Device seconds of one level's poses in each shape (from ``start``)."""

    rows_s: float
    columns_s: float
    column_share: float  # share of the poses the columns plan sweeps as columns
    segmented_s: float
    segmented_bound_s: float


def _swap(timing: HeadTiming) -> HeadTiming:
    return HeadTiming(timing.tilt, timing.pan, timing.settle_s, timing.measure_s)


def _swap_grid(grid: FineGrid) -> FineGrid:
    return FineGrid(
        grid.tilt_origin_deg, grid.pan_origin_deg, grid.tilt_step_deg, grid.pan_step_deg
    )


class _Level:
    """One level's grid and head: row plans, and column plans on the transposed grid."""

    def __init__(self, grid: FineGrid, timing: HeadTiming, mode: int) -> None:
        self.grid, self.timing, self.mode = grid, timing, mode
        self.steps = (
            timing.pan.step_pos(grid.pan_step_deg),
            timing.tilt.step_pos(grid.tilt_step_deg),
        )
        self.origin = (
            timing.pan.to_pos(grid.pan_origin_deg),
            timing.tilt.to_pos(grid.tilt_origin_deg),
        )

    def index(self, pose: Pose) -> Pose:
        """The grid index nearest below a head pose."""
        return (
            (pose[0] - self.origin[0]) // self.steps[0],
            (pose[1] - self.origin[1]) // self.steps[1],
        )

    def rows(self, cells: IntArray, start: Pose) -> list[ScanWindow]:
        """The cheapest row windows of ``cells``, from head pose ``start``."""
        boxes = self._best(cells, self.timing, self.steps, self.index(start), self.grid)
        return [self.grid.window(b) for b in boxes]

    def columns(self, cells: IntArray, start: Pose) -> list[ScanWindow]:
        """The cheapest column windows of ``cells``: row plans of the transposed grid."""
        i = self.index(start)
        steps = (self.steps[1], self.steps[0])
        swapped = _swap_grid(self.grid)
        boxes = self._best(cells[:, ::-1], _swap(self.timing), steps, (i[1], i[0]), swapped)
        pan_step, tilt_step = self.grid.pan_step_deg, self.grid.tilt_step_deg
        return [
            ColumnWindow(b[2], b[3], b[0], b[1], pan_step, tilt_step)
            for b in map(_degrees(swapped), boxes)
        ]

    def _best(
        self, cells: IntArray, timing: HeadTiming, steps: Pose, start: Pose, grid: FineGrid
    ) -> list[Box]:
        """The cheapest boxes of the three bridging rules."""
        start_pos = grid_pos(grid, timing, start)
        best: tuple[float, list[Box]] | None = None
        for bridge in BRIDGES:
            boxes = shape_boxes(
                cells, timing.pan, timing.tilt, timing, self.mode, steps, start, bridge
            )
            s = plan_time([grid.window(b) for b in boxes], timing, self.mode, start_pos).seconds
            if best is None or s < best[0]:
                best = (s, boxes)
        return [] if best is None else best[1]

    def seconds(self, windows: Sequence[ScanWindow], start: Pose) -> float:
        """The model's seconds of ``windows`` in order from ``start``."""
        return plan_time(windows, self.timing, self.mode, start).seconds


def _degrees(grid: FineGrid) -> Callable[[Box], tuple[float, float, float, float]]:
    """A box of ``grid`` as (pan lo, pan hi, tilt lo, tilt hi) degrees, steps as the grid's."""

    def convert(box: Box) -> tuple[float, float, float, float]:
        w = grid.window(box)
        return (w.pan_min_deg, w.pan_max_deg, w.tilt_min_deg, w.tilt_max_deg)

    return convert


def grid_pos(grid: FineGrid, timing: HeadTiming, index: Pose) -> Pose:
    """The head position of a grid index."""
    return (
        timing.pan.to_pos(grid.pan_origin_deg + index[0] * grid.pan_step_deg),
        timing.tilt.to_pos(grid.tilt_origin_deg + index[1] * grid.tilt_step_deg),
    )


def _gap_seconds(
    windows: list[ScanWindow], wanted: set[tuple[int, int]], grid: FineGrid, timing: HeadTiming
) -> tuple[float, float]:
    """Cruise seconds of the unwanted runs inside the rows, and what the top speed saves."""
    dp = timing.pan.step_pos(grid.pan_step_deg)
    v_s = min(timing.pan.speed_pos_s, dp / timing.measure_s)
    v_f, a = timing.pan.top_speed, timing.pan.accel_pos_s2
    cruise = saved = 0.0
    for w in windows:
        cells = grid.cells([w])
        hit = np.array([(int(p), int(t)) in wanted for p, t in cells]).reshape(w.n_rows, w.n_cols)
        for row in ~hit:
            padded = np.concatenate([[0], row.astype(np.int8), [0]])
            edges = np.flatnonzero(np.diff(padded))
            for g in (edges[1::2] - edges[0::2]) * dp:
                at_shot_speed = g / v_s
                if g >= (v_f**2 - v_s**2) / a:
                    fast = 2 * (v_f - v_s) / a + (g - (v_f**2 - v_s**2) / a) / v_f
                else:
                    fast = 2 * (math.sqrt(v_s**2 + a * g) - v_s) / a
                cruise += at_shot_speed
                saved += max(0.0, at_shot_speed - fast)
    return cruise, saved


def mixed_plans(
    cells: IntArray, grid: FineGrid, timing: HeadTiming, mode: int, start: Pose = (0, 0)
) -> dict[str, list[ScanWindow]]:
    """Plans that sweep some poses by columns (:class:`ColumnWindow`), the rest by rows.

    ``by-run``: a pose is swept by columns where its run along the tilt is longer than along
    the pan; ``by-group``: each 8-connected group goes the way the model prices lower. Each
    plan scans its rows first, then its columns from where the rows ended.
    """
    if cells.shape[0] == 0:
        return {}
    level = _Level(grid, timing, mode)
    plans = {}
    for name, as_column in (
        ("by-group", _by_group(level, cells, start)),
        ("by-run", _by_run(cells)),
    ):
        rows = level.rows(cells[~as_column], start)
        mid = plan_time(rows, timing, mode, start).end
        plans[f"columns-{name}"] = rows + level.columns(cells[as_column], mid)
    return plans


def shape_times(
    cells: IntArray, grid: FineGrid, timing: HeadTiming, mode: int, start: Pose = (0, 0)
) -> ShapeTimes:
    """Price one level's wanted poses (grid indices (n, 2): pan, tilt) in each shape."""
    level = _Level(grid, timing, mode)
    rows = level.rows(cells, start)
    rows_s = level.seconds(rows, start)
    best = (rows_s, 0.0)
    for windows in mixed_plans(cells, grid, timing, mode, start).values():
        s = level.seconds(windows, start)
        if s < best[0]:
            share = sum(w.n_points for w in windows if w.by_columns)
            best = (s, share / sum(w.n_points for w in windows))
    wanted = {(int(p), int(t)) for p, t in cells}
    cruise, saved = _gap_seconds(rows, wanted, grid, timing)
    return ShapeTimes(rows_s, best[0], best[1], rows_s - saved, rows_s - cruise)


def _by_group(level: _Level, cells: IntArray, start: Pose) -> npt.NDArray[np.bool_]:
    """Each connected group as columns where columns price lower than rows."""
    out = np.zeros(cells.shape[0], dtype=bool)
    lo = cells.min(axis=0)
    shape = cells.max(axis=0) - lo + 1
    grid = np.zeros((int(shape[0]), int(shape[1])), dtype=bool)
    grid[cells[:, 0] - lo[0], cells[:, 1] - lo[1]] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3)))
    of = labels[cells[:, 0] - lo[0], cells[:, 1] - lo[1]]
    for k in range(1, n + 1):
        group = cells[of == k]
        r = level.seconds(level.rows(group, start), start)
        c = level.seconds(level.columns(group, start), start)
        out[of == k] = c < r
    return out


def _by_run(cells: IntArray) -> npt.NDArray[np.bool_]:
    """Each pose as a column where its run along tilt is longer than its run along pan."""
    return _run_lengths(cells, 1) > _run_lengths(cells, 0)


def _run_lengths(cells: IntArray, axis: int) -> IntArray:
    """Length of the run of consecutive grid cells along ``axis`` through each pose."""
    other = 1 - axis
    order = np.lexsort((cells[:, axis], cells[:, other]))
    line, pos = cells[order, other], cells[order, axis]
    new_run = np.ones(order.size, dtype=bool)
    new_run[1:] = (line[1:] != line[:-1]) | (pos[1:] != pos[:-1] + 1)
    run_id = np.cumsum(new_run) - 1
    lengths = np.bincount(run_id)[run_id]
    out = np.zeros(order.size, dtype=np.int64)
    out[order] = lengths
    return out
