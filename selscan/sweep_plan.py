"""Fine windows shaped by their device seconds, not by the cells they came from.

A level's strategy says which fine poses it wants (its windows, cut from cells); the head pays
for ramps, turnarounds and moves between windows, so the windows that cover those poses
fastest are rarely the strategy's rectangles. This planner prices every choice with
:mod:`selscan.device_time`:

1. **rows**: on each fine row the wanted runs are joined into one sweep across a gap when
   sweeping through the gap costs less than stopping and starting again (on a head without a
   base speed a ramp at the factory acceleration is worth hundreds of positions of cruise;
   with the PTU's 1000 positions/s base speed a stop and a start cost little, and gaps are
   rarely bridged); the gap's poses are scanned too,
   fine-level poses at the same step;
2. **bands**: a row's sweep is linked to the overlapping sweep of the row below, and each such
   chain is cut, by dynamic programming over its rows, into windows whose rows share the union
   of their spans (serpentine turnarounds are then a tilt step), wherever that beats a window
   per row or per run; no window reaches over a pose another window scans;
3. **neighbours**: two windows become their bounding box when that covers no other window and
   costs less than both plus the move between them;
4. **order**: windows in nearest-neighbour order from where the head stands.

:mod:`selscan.fine_sweeps` keeps the strategy's own windows (as given and reordered) beside
these as candidates and takes the plan the model prices lowest, so the result is never slower
than today's plan by the model, in either mode. Poses are never dropped: rows that run through
background (coarse misses) are already cut off by step 1, which only bridges a gap when
bridging is cheaper. Pure numpy, no device I/O.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan.device_time import (
    AxisTiming,
    HeadTiming,
    Pose,
    ScanMode,
    row_seconds,
)
from selscan.windows import ScanWindow, grid_angle

IntArray = npt.NDArray[np.int64]
#: A window in grid indices, inclusive: (sweep lo, sweep hi, step lo, step hi); for row sweeps
#: sweep is pan and step is tilt.
Box = tuple[int, int, int, int]
_SNAP = 1e-6


@dataclass(frozen=True)
class FineGrid:
    """A level's grid: the session origin and the level's steps, in degrees."""

    pan_origin_deg: float
    tilt_origin_deg: float
    pan_step_deg: float
    tilt_step_deg: float

    def __post_init__(self) -> None:
        if not (self.pan_step_deg > 0 and self.tilt_step_deg > 0):
            raise ValueError("grid steps must be positive")

    def cells(self, windows: Sequence[ScanWindow]) -> IntArray:
        """The (pan, tilt) grid indices of every pose of ``windows``, unique, shape (n, 2).

        Raises
        ------
        ValueError
            If a window is not on this grid (another step, or a corner between grid lines).
        """
        parts: list[IntArray] = []
        for w in windows:
            if not (
                np.isclose(w.pan_step_deg, self.pan_step_deg)
                and np.isclose(w.tilt_step_deg, self.tilt_step_deg)
            ):
                raise ValueError(
                    f"window {w} has steps other than the level's {self.pan_step_deg:g}/"
                    f"{self.tilt_step_deg:g} deg: plan each level on its own grid"
                )
            p0 = self._index(w.pan_min_deg, self.pan_origin_deg, self.pan_step_deg)
            t0 = self._index(w.tilt_min_deg, self.tilt_origin_deg, self.tilt_step_deg)
            pp, tt = np.meshgrid(
                np.arange(p0, p0 + w.n_cols), np.arange(t0, t0 + w.n_rows), indexing="xy"
            )
            parts.append(np.column_stack([pp.ravel(), tt.ravel()]).astype(np.int64))
        if not parts:
            return np.zeros((0, 2), dtype=np.int64)
        return np.unique(np.concatenate(parts), axis=0)

    def poses_of(self, window: ScanWindow) -> IntArray:
        """The (pan, tilt) grid indices of every pose of a window whose steps are whole
        multiples of the grid's (a coarse raster shot at this level's pan step), shape (n, 2).

        Raises
        ------
        ValueError
            If a step is not a whole multiple of the grid's, or a corner is off the grid.
        """
        ratios = []
        for step, grid_step in (
            (window.pan_step_deg, self.pan_step_deg),
            (window.tilt_step_deg, self.tilt_step_deg),
        ):
            ratio = step / grid_step
            if round(ratio) < 1 or abs(ratio - round(ratio)) > _SNAP:
                raise ValueError(
                    f"step {step:g} deg is not a whole multiple of the grid's {grid_step:g} deg"
                )
            ratios.append(round(ratio))
        p0 = self._index(window.pan_min_deg, self.pan_origin_deg, self.pan_step_deg)
        t0 = self._index(window.tilt_min_deg, self.tilt_origin_deg, self.tilt_step_deg)
        pp, tt = np.meshgrid(
            p0 + ratios[0] * np.arange(window.n_cols),
            t0 + ratios[1] * np.arange(window.n_rows),
            indexing="xy",
        )
        return np.column_stack([pp.ravel(), tt.ravel()]).astype(np.int64)

    def window(self, box: Box) -> ScanWindow:
        """The row-sweep window of a box (pan lo, pan hi, tilt lo, tilt hi in indices)."""
        p_lo, p_hi, t_lo, t_hi = box
        return ScanWindow(
            grid_angle(self.pan_origin_deg, p_lo, self.pan_step_deg),
            grid_angle(self.pan_origin_deg, p_hi, self.pan_step_deg),
            grid_angle(self.tilt_origin_deg, t_lo, self.tilt_step_deg),
            grid_angle(self.tilt_origin_deg, t_hi, self.tilt_step_deg),
            self.pan_step_deg,
            self.tilt_step_deg,
        )

    @staticmethod
    def _index(deg: float, origin: float, step: float) -> int:
        x = (deg - origin) / step
        i = round(x)
        if abs(x - i) > _SNAP:
            raise ValueError(
                f"{deg:g} deg is not on the level's grid (origin {origin:g}, step {step:g} deg)"
            )
        return int(i)


@functools.lru_cache(maxsize=1 << 20)
def _axis_move_s(axis: AxisTiming, distance_pos: int) -> float:
    """:meth:`AxisTiming.move_s` of one distance, kept: a large level prices millions of moves
    over a few thousand distances."""
    return float(axis.move_s(distance_pos))


class _Pricer:
    """Device seconds of boxes in grid indices, for one sweep axis (the model's formulas)."""

    def __init__(
        self, sweep: AxisTiming, step: AxisTiming, timing: HeadTiming, mode: ScanMode, d: Pose
    ) -> None:
        self.sweep, self.step, self.timing, self.mode = sweep, step, timing, mode
        self.d_sweep, self.d_step = d
        self.serpentine = bool(mode & ScanMode.SERPENTINE)
        self.turn_step = float(step.move_s(self.d_step))
        self._rows: dict[int, float] = {}
        self._sweep_moves: dict[int, float] = {}  # by distance in grid steps
        self._step_moves: dict[int, float] = {}

    def row(self, cols: int) -> float:
        """Seconds of one row of ``cols`` shots (cached: a plan prices few widths often)."""
        if cols not in self._rows:
            t = HeadTiming(self.sweep, self.step, self.timing.settle_s, self.timing.measure_s)
            self._rows[cols] = row_seconds(cols, self.d_sweep, t, self.mode)
        return self._rows[cols]

    def move(self, a: Pose, b: Pose) -> float:
        """A move between two grid poses (sweep index, step index), both axes at once.

        Priced millions of times by a large level, so each axis's time per distance is kept
        (the same floats :meth:`AxisTiming.move_s` gives).
        """
        d_sweep, d_step = abs(b[0] - a[0]), abs(b[1] - a[1])
        along = self._sweep_moves.get(d_sweep)
        if along is None:
            along = self._sweep_moves[d_sweep] = _axis_move_s(self.sweep, d_sweep * self.d_sweep)
        across = self._step_moves.get(d_step)
        if across is None:
            across = self._step_moves[d_step] = _axis_move_s(self.step, d_step * self.d_step)
        return max(along, across)

    def box(self, lo: int, hi: int, rows: int) -> float:
        """Rows and turnarounds of a box, its approach left out."""
        cols = hi - lo + 1
        if self.serpentine:
            turn = self.turn_step
        else:
            turn = max(float(self.sweep.move_s((cols - 1) * self.d_sweep)), self.turn_step)
        return rows * self.row(cols) + (rows - 1) * turn

    def end(self, box: Box) -> Pose:
        """Where a box's last shot is taken."""
        lo, hi, s_lo, s_hi = box
        backwards = self.serpentine and (s_hi - s_lo) % 2 == 1
        return (lo if backwards else hi, s_hi)


#: How a row's runs are joined across gaps: never; where one sweep beats two sweeps and the
#: move between (a row scanned alone); where it beats two sweeps (a row inside a band, whose
#: move between bands is paid once per band, not per row).
BRIDGES = ("never", "alone", "banded")


def _row_segments(
    mask: npt.NDArray[np.bool_], pricer: _Pricer, bridge: str
) -> list[list[tuple[int, int]]]:
    """Per row (mask row = step index), its sweeps: runs joined across gaps by ``bridge``."""
    out: list[list[tuple[int, int]]] = []
    for row in mask:
        padded = np.concatenate([[False], row, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(padded))
        runs = [(int(a), int(b) - 1) for a, b in zip(edges[0::2], edges[1::2], strict=True)]
        segs: list[tuple[int, int]] = []
        for c, d in runs:
            if segs and bridge != "never":
                a, b = segs[-1]
                apart = pricer.row(b - a + 1) + pricer.row(d - c + 1)
                if bridge == "alone":
                    apart += pricer.move((b, 0), (c, 0))
                if pricer.row(d - a + 1) <= apart:
                    segs[-1] = (a, d)
                    continue
            segs.append((c, d))
        out.append(segs)
    return out


def _chains(segments: list[list[tuple[int, int]]]) -> list[tuple[int, list[int]]]:
    """Link each row's sweeps to the most overlapping sweep of the row below.

    Returns (first row, segment index in each row) per chain.
    """
    chains: list[tuple[int, list[int]]] = []
    open_: dict[int, int] = {}  # segment index in the previous row -> chain
    for r, segs in enumerate(segments):
        prev = segments[r - 1] if r else []
        taken: dict[int, int] = {}
        for s, (lo, hi) in enumerate(segs):
            best, best_overlap = -1, 0
            for q, (plo, phi) in enumerate(prev):
                overlap = min(hi, phi) - max(lo, plo) + 1
                if overlap > best_overlap and q in open_ and open_[q] not in taken.values():
                    best, best_overlap = q, overlap
            if best >= 0:
                chain = open_[best]
                chains[chain][1].append(s)
            else:
                chain = len(chains)
                chains.append((r, [s]))
            taken[s] = chain
        open_ = taken
    return chains


def _free_span(segs: list[tuple[int, int]], s: int, width: int) -> tuple[int, int]:
    """How far a box may widen on a row without reaching another sweep of that row."""
    lo = segs[s - 1][1] + 1 if s > 0 else 0
    hi = segs[s + 1][0] - 1 if s + 1 < len(segs) else width - 1
    return lo, hi


def _band_boxes(
    segments: list[list[tuple[int, int]]], chain: tuple[int, list[int]], pricer: _Pricer, width: int
) -> list[Box]:
    """Cut one chain into boxes by dynamic programming over its rows (union spans)."""
    r0, idx = chain
    n = len(idx)
    spans = [segments[r0 + k][s] for k, s in enumerate(idx)]
    free = [_free_span(segments[r0 + k], s, width) for k, s in enumerate(idx)]
    best = [0.0] + [float("inf")] * n
    cut: list[int] = [0] * (n + 1)
    ends: list[Pose | None] = [None] * (n + 1)
    for k in range(1, n + 1):
        lo, hi = spans[k - 1]
        f_lo, f_hi = free[k - 1]
        for i in range(k - 1, -1, -1):
            lo, hi = min(lo, spans[i][0]), max(hi, spans[i][1])
            f_lo, f_hi = max(f_lo, free[i][0]), min(f_hi, free[i][1])
            if lo < f_lo or hi > f_hi:
                break
            prev_end = ends[i]
            approach = 0.0 if prev_end is None else pricer.move(prev_end, (lo, r0 + i))
            cost = best[i] + approach + pricer.box(lo, hi, k - i)
            if cost <= best[k] + 1e-12:  # ties: the longer window (fewer commands)
                best[k], cut[k] = cost, i
                ends[k] = pricer.end((lo, hi, r0 + i, r0 + k - 1))
    boxes: list[Box] = []
    k = n
    while k > 0:
        i = cut[k]
        lo = min(s[0] for s in spans[i:k])
        hi = max(s[1] for s in spans[i:k])
        boxes.append((lo, hi, r0 + i, r0 + k - 1))
        k = i
    return boxes[::-1]


def _intersects(a: Box, b: Box) -> bool:
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


def _merge_neighbours(boxes: list[Box], pricer: _Pricer, neighbours: int = 6) -> list[Box]:
    """Replace pairs of boxes by their bounding box where that is cheaper and covers no third.

    Each pass joins the best disjoint pairs among each box's nearest ``neighbours``; passes
    repeat until no pair gains.
    """
    boxes = list(boxes)
    while len(boxes) > 1:
        centres = np.array([((b[0] + b[1]) / 2, (b[2] + b[3]) / 2) for b in boxes])
        pairs = {
            (min(i, int(j)), max(i, int(j)))
            for i in range(len(boxes))
            for j in np.argsort(np.hypot(*(centres - centres[i]).T))[1 : neighbours + 1]
        }
        gains: list[tuple[float, int, int, Box]] = []
        for i, j in pairs:
            gain, union = _merge_gain(boxes[i], boxes[j], pricer)
            if gain > 0:
                gains.append((gain, i, j, union))
        used: set[int] = set()
        joined: list[Box] = []
        for _, i, j, union in sorted(gains, reverse=True):
            if i in used or j in used:
                continue
            if any(_intersects(union, c) for k, c in enumerate(boxes) if k not in (i, j)):
                continue
            if any(_intersects(union, c) for c in joined):
                continue
            used.update((i, j))
            joined.append(union)
        if not joined:
            break
        boxes = [c for k, c in enumerate(boxes) if k not in used] + joined
    return boxes


def _merge_gain(a: Box, b: Box, pricer: _Pricer) -> tuple[float, Box]:
    """Seconds saved by scanning the bounding box of ``a`` and ``b`` instead of both."""
    union = (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))
    between = min(
        pricer.move(pricer.end(a), (b[0], b[2])), pricer.move(pricer.end(b), (a[0], a[2]))
    )
    apart = (
        pricer.box(a[0], a[1], a[3] - a[2] + 1) + pricer.box(b[0], b[1], b[3] - b[2] + 1) + between
    )
    return apart - pricer.box(union[0], union[1], union[3] - union[2] + 1), union


def _nearest_order(boxes: list[Box], pricer: _Pricer, start: Pose) -> list[Box]:
    """Boxes in greedy nearest-neighbour order of the move to each box's first shot."""
    left = list(boxes)
    done: list[Box] = []
    pose = start
    while left:
        k = min(range(len(left)), key=lambda i: pricer.move(pose, (left[i][0], left[i][2])))
        done.append(left.pop(k))
        pose = pricer.end(done[-1])
    return done


def shape_boxes(
    cells: IntArray,
    sweep: AxisTiming,
    step: AxisTiming,
    timing: HeadTiming,
    mode: int,
    steps_pos: Pose,
    start: Pose = (0, 0),
    bridge: str = "alone",
) -> list[Box]:
    """Boxes covering ``cells`` (n, 2) grid indices (sweep, step), in scan order.

    ``steps_pos`` are the grid steps in positions (sweep, step); ``start`` the head's pose in
    grid indices. The boxes cover every cell and may cover cells between them (see the module
    docstring); no two overlap.
    """
    if cells.shape[0] == 0:
        return []
    lo = cells.min(axis=0)
    shape = cells.max(axis=0) - lo + 1
    mask = np.zeros((int(shape[1]), int(shape[0])), dtype=bool)
    mask[cells[:, 1] - lo[1], cells[:, 0] - lo[0]] = True
    pricer = _Pricer(sweep, step, timing, ScanMode(int(mode)), steps_pos)
    segments = _row_segments(mask, pricer, bridge)
    boxes = [
        box
        for chain in _chains(segments)
        for box in _band_boxes(segments, chain, pricer, int(shape[0]))
    ]
    boxes = _merge_neighbours(boxes, pricer)
    shift = (int(lo[0]), int(lo[0]), int(lo[1]), int(lo[1]))
    placed = [(b[0] + shift[0], b[1] + shift[1], b[2] + shift[2], b[3] + shift[3]) for b in boxes]
    return _nearest_order(placed, pricer, start)
