"""How many device seconds a window or a plan costs the head, before anything moves.

An operator pays for head time, not for points, so a planner needs the time of a plan in the
head's own units. This model predicts it from what the head reports at connect (``PS``/``TS``
speeds, ``PA``/``TA`` accelerations, ``PB``/``TB`` base speeds, ``PR``/``TR`` resolution,
``PU``/``TU`` speed bounds) and the two figures no command reports (settle and measurement
time), with the timing rules of docs/protocol.md section 7:

* a move of ``d`` positions at speed ``v``, acceleration ``a`` and base speed ``b`` (the axis
  jumps to ``min(b, v)`` at once and ramps only above it) takes ``d/v + (v - b)^2/(a v)`` when
  ``d >= (v^2 - b^2)/a`` (trapezoid), else ``2 (sqrt(b^2 + a d) - b)/a`` (triangle); with
  ``b = 0`` these are ``d/v + v/a`` and ``2 sqrt(d/a)``; pan and tilt move at once and a move
  ends when the slower axis stands;
* stop-and-shoot, per point: the move of one step, the settle time, one measurement; between
  rows, the move to the next row's first point;
* continuous: a row is one rest-to-rest sweep over its ``(cols - 1) * dp`` positions at the
  cruise speed ``min(PS, dp / measure)`` (slowed to the rangefinder's rate), ramps included,
  plus one measurement for the last shot, then the move to the next row;
* serpentine (mode bit 2): rows of odd absolute index run from the last column back;
* a window ``by_columns`` (``$RS`` mode value 4) follows the same rules with the axes exchanged:
  each column is one sweep of the tilt at ``TS``/``TA``, then the pan steps to the next.

A raster starts with the move from wherever the head stands to its first point, so the moves
between the windows of a plan are part of the plan's time. Windows are in degrees and become
positions as the driver rounds them (nearest position for a corner, whole positions for a step,
counts kept). Pure numpy, no device I/O.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from selscan.windows import ScanWindow

FloatArray = npt.NDArray[np.float64]
_ARCSEC_PER_DEGREE = 3600.0
#: The queries whose replies give a head's timing (docs/protocol.md 4): resolution (arc-s per
#: position), speed, acceleration, upper speed bound and base speed of each axis.
TIMING_QUERIES = ("PR", "TR", "PS", "TS", "PA", "TA", "PU", "TU", "PB", "TB")


class ScanMode(enum.IntFlag):
    """The raster mode bits of ``$RS`` (docs/protocol.md 6.1); 0 is stop-and-shoot."""

    STOP_AND_SHOOT = 0
    CONTINUOUS = 1
    SERPENTINE = 2


@dataclass(frozen=True)
class AxisTiming:
    """One axis as the head reports it: speed ``PS``, acceleration ``PA``, resolution, bound
    ``PU``, base speed ``PB``.

    ``top_speed_pos_s`` is the fastest speed the head accepts (its upper speed bound); it only
    enters the lower bound of a plan, never the prediction, which uses the speed in force.
    ``base_speed_pos_s`` is the speed the axis starts and stops at without a ramp (a PTU's
    start-up speed); 0, for a head that reports none, ramps from rest (the slower assumption).
    """

    speed_pos_s: float
    accel_pos_s2: float
    deg_per_pos: float
    top_speed_pos_s: float | None = None
    base_speed_pos_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_pos_s", "accel_pos_s2", "deg_per_pos"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"axis {name} must be a positive number, got {value}")
        base = self.base_speed_pos_s
        if not (math.isfinite(base) and base >= 0):
            raise ValueError(f"axis base speed must be a number >= 0, got {base}")
        top = self.top_speed_pos_s
        if top is not None and not (math.isfinite(top) and top >= self.speed_pos_s):
            raise ValueError(
                f"axis top speed {top} must be at least the speed in force {self.speed_pos_s}"
            )

    @property
    def top_speed(self) -> float:
        """The top speed in positions/s (the speed in force when no bound was read)."""
        return self.speed_pos_s if self.top_speed_pos_s is None else self.top_speed_pos_s

    def to_pos(self, angle_deg: float) -> int:
        """The nearest position to ``angle_deg``, as the driver rounds a window corner."""
        return round(angle_deg / self.deg_per_pos)

    def step_pos(self, step_deg: float) -> int:
        """A raster step in whole positions; a step below one position is refused."""
        step = round(step_deg / self.deg_per_pos)
        if step < 1:
            raise ValueError(
                f"step {step_deg} deg is finer than the resolution {self.deg_per_pos:.6f} deg; "
                "the head cannot scan it: use a coarser step"
            )
        return step

    def move_s(self, distance_pos: npt.ArrayLike, cruise_pos_s: float | None = None) -> FloatArray:
        """Seconds of trapezoidal (or triangular) moves of ``distance_pos`` positions.

        ``cruise_pos_s`` caps the cruise speed (a continuous sweep slowed to the shot rate);
        by default the axis moves at the speed in force.
        """
        d = np.abs(np.asarray(distance_pos, dtype=np.float64))
        v = self.speed_pos_s if cruise_pos_s is None else min(self.speed_pos_s, cruise_pos_s)
        a = self.accel_pos_s2
        b = min(self.base_speed_pos_s, v)
        trapezoid = d / v + (v - b) ** 2 / (a * v)
        # 2 (sqrt(b^2 + a d) - b) / a, written so that it keeps its digits for small d
        peak = np.sqrt(b * b + a * d)
        triangle = np.divide(2.0 * d, peak + b, out=np.zeros_like(d), where=peak + b > 0)
        return np.where(d >= (v * v - b * b) / a, trapezoid, triangle)


@dataclass(frozen=True)
class HeadTiming:
    """The head's timing parameters, read at connect (docs/protocol.md sections 2 and 10).

    ``settle_s`` and ``measure_s`` are reported by no command; their defaults are the figures
    docs/protocol.md lets a host assume (5 ms settle after each stop-and-shoot step, a 1 kHz
    rangefinder).
    """

    pan: AxisTiming
    tilt: AxisTiming
    settle_s: float = 0.005
    measure_s: float = 0.001

    def __post_init__(self) -> None:
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ValueError(f"settle time must be >= 0 s, got {self.settle_s}")
        if not (math.isfinite(self.measure_s) and self.measure_s > 0):
            raise ValueError(f"measurement time must be > 0 s, got {self.measure_s}")

    @classmethod
    def from_queries(
        cls, values: Mapping[str, float], settle_s: float = 0.005, measure_s: float = 0.001
    ) -> HeadTiming:
        """The timing of a head from its replies to :data:`TIMING_QUERIES` (``{"PS": 1000, ...}``).

        ``PU``/``TU`` may be missing (then the speed in force is the top speed), and ``PB``/``TB``
        (then the axes ramp from rest).

        Raises
        ------
        ValueError
            If a query other than ``PU``/``TU``/``PB``/``TB`` is missing, or a value is out of
            range.
        """
        missing = [op for op in TIMING_QUERIES[:6] if op not in values]
        if missing:
            raise ValueError(f"the head's timing needs the replies to {', '.join(missing)}")

        def axis(prefix: str) -> AxisTiming:
            top = values.get(f"{prefix}U")
            return AxisTiming(
                float(values[f"{prefix}S"]),
                float(values[f"{prefix}A"]),
                float(values[f"{prefix}R"]) / _ARCSEC_PER_DEGREE,
                None if top is None else float(top),
                float(values.get(f"{prefix}B", 0.0)),
            )

        return cls(axis("P"), axis("T"), settle_s, measure_s)

    @property
    def shot_rate_hz(self) -> float:
        """Shots per second the rangefinder can fire."""
        return 1.0 / self.measure_s

    def move_s(self, d_pan: npt.ArrayLike, d_tilt: npt.ArrayLike) -> FloatArray:
        """Seconds of moves by ``d_pan``/``d_tilt`` positions, both axes at once."""
        return np.maximum(self.pan.move_s(d_pan), self.tilt.move_s(d_tilt))


#: Where the head stands, in positions (pan, tilt).
Pose = tuple[int, int]


@dataclass(frozen=True)
class WindowTime:
    """The predicted device seconds of one raster, split by what they pay for.

    ``approach_s``: the move from the start pose to the first point; ``turns_s``: the moves
    from each row's last point to the next row's first; ``rows_s``: the rows themselves
    (steps, settles and shots, or the continuous sweep).
    """

    window: ScanWindow
    approach_s: float
    turns_s: float
    rows_s: float
    rays: int
    end: Pose

    @property
    def seconds(self) -> float:
        """The whole raster, as the head's clock (``$CK``) counts it."""
        return self.approach_s + self.turns_s + self.rows_s


@dataclass(frozen=True)
class Bound:
    """What no plan over the same rays and path can beat.

    ``shots_s``: the rays at the rangefinder's rate; ``travel_s``: the path of the plan's rows
    (serpentine order) at each axis's top speed, without ramps, settles or shots.
    """

    shots_s: float
    travel_s: float

    @property
    def seconds(self) -> float:
        """The larger of the two."""
        return max(self.shots_s, self.travel_s)


@dataclass(frozen=True)
class PlanTime:
    """The predicted device seconds of windows scanned one after another."""

    windows: tuple[WindowTime, ...]
    start: Pose
    bound: Bound = field(repr=False)

    @property
    def seconds(self) -> float:
        """All the windows, moves between them included."""
        return float(sum(w.seconds for w in self.windows))

    @property
    def rays(self) -> int:
        """Rays of every window."""
        return sum(w.rays for w in self.windows)

    @property
    def end(self) -> Pose:
        """Where the head stands after the last window."""
        return self.windows[-1].end if self.windows else self.start


@dataclass(frozen=True)
class _Grid:
    """A window in positions, as ``$RS`` carries it."""

    p0: int
    dp: int
    t0: int
    dt: int
    cols: int
    rows: int

    @property
    def p1(self) -> int:
        return self.p0 + (self.cols - 1) * self.dp


def _grid(window: ScanWindow, timing: HeadTiming) -> _Grid:
    return _Grid(
        timing.pan.to_pos(window.pan_min_deg),
        timing.pan.step_pos(window.pan_step_deg),
        timing.tilt.to_pos(window.tilt_min_deg),
        timing.tilt.step_pos(window.tilt_step_deg),
        window.n_cols,
        window.n_rows,
    )


def _row_ends(grid: _Grid, mode: ScanMode) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Pan position of every row's first and last shot, in acquisition order."""
    backwards = (np.arange(grid.rows) % 2 == 1) & bool(mode & ScanMode.SERPENTINE)
    first = np.where(backwards, grid.p1, grid.p0).astype(np.int64)
    last = np.where(backwards, grid.p0, grid.p1).astype(np.int64)
    return first, last


def _row_s(grid: _Grid, timing: HeadTiming, mode: ScanMode) -> float:
    """Seconds of one row from its first shot to its last (docs/protocol.md 7)."""
    return row_seconds(grid.cols, grid.dp, timing, mode)


def row_seconds(cols: int, dp: int, timing: HeadTiming, mode: int) -> float:
    """Seconds of one row of ``cols`` shots ``dp`` positions apart, first shot to last.

    Continuous: one ramped sweep over the row's span, slowed to the shot rate, then the last
    shot; stop-and-shoot: a step, a settle and a shot per point (docs/protocol.md 7). A planner
    prices a row with it before it builds a window.
    """
    if int(mode) & ScanMode.CONTINUOUS:
        sweep = timing.pan.move_s((cols - 1) * dp, dp / timing.measure_s)
        return float(sweep) + timing.measure_s
    step = float(timing.pan.move_s(dp))
    return (cols - 1) * step + cols * (timing.settle_s + timing.measure_s)


def window_time(
    window: ScanWindow, timing: HeadTiming, mode: int, start: Pose = (0, 0)
) -> WindowTime:
    """Predict the device seconds of one raster of ``window`` begun at pose ``start``.

    Parameters
    ----------
    window
        The window in degrees, as the driver receives it.
    timing
        The head's parameters.
    mode
        The ``$RS`` mode bits (:class:`ScanMode`: continuous 1, serpentine 2).
    start
        Where the head stands (positions) when the raster begins.

    Raises
    ------
    ValueError
        If ``mode`` is not 0..3 or a step is finer than one position.
    """
    scan_mode = _mode(mode)
    if window.by_columns:  # the same rules with the axes' roles exchanged
        swapped = window_time(_transposed(window), _swapped(timing), mode, (start[1], start[0]))
        end = (swapped.end[1], swapped.end[0])
        return dataclasses.replace(swapped, window=window, end=end)
    grid = _grid(window, timing)
    first, last = _row_ends(grid, scan_mode)
    tilts = grid.t0 + grid.dt * np.arange(grid.rows, dtype=np.int64)
    approach = float(timing.move_s(first[0] - start[0], tilts[0] - start[1]))
    turns = float(np.sum(timing.move_s(first[1:] - last[:-1], grid.dt)))
    rows = grid.rows * _row_s(grid, timing, scan_mode)
    end = (int(last[-1]), int(tilts[-1]))
    return WindowTime(window, approach, turns, rows, window.n_points, end)


def plan_time(
    windows: Iterable[ScanWindow], timing: HeadTiming, mode: int, start: Pose = (0, 0)
) -> PlanTime:
    """Predict the device seconds of scanning ``windows`` in order, from pose ``start``.

    Each raster begins where the previous one ended, so the moves between windows are counted
    (in each window's ``approach_s``).
    """
    scan_mode = _mode(mode)
    done: list[WindowTime] = []
    pose = start
    for window in windows:
        done.append(window_time(window, timing, scan_mode, pose))
        pose = done[-1].end
    listed = [w.window for w in done]
    return PlanTime(tuple(done), start, lower_bound(listed, timing, scan_mode, start))


def lower_bound(
    windows: Sequence[ScanWindow], timing: HeadTiming, mode: int = 3, start: Pose = (0, 0)
) -> Bound:
    """The plan's rays at the rangefinder's rate, and its path at each axis's top speed.

    The path visits every row's ends in the order ``mode`` scans them (serpentine: back and
    forth), each segment as long as its slower axis needs at top speed with no ramps.
    """
    scan_mode = _mode(mode)
    rays = sum(w.n_points for w in windows)
    pans: list[npt.NDArray[np.int64]] = [np.array([start[0]], dtype=np.int64)]
    tilts: list[npt.NDArray[np.int64]] = [np.array([start[1]], dtype=np.int64)]
    for window in windows:
        columns = window.by_columns
        grid = _grid(_transposed(window), _swapped(timing)) if columns else _grid(window, timing)
        first, last = _row_ends(grid, scan_mode)
        row_tilt = grid.t0 + grid.dt * np.arange(grid.rows, dtype=np.int64)
        ends, lines = np.column_stack([first, last]).ravel(), np.repeat(row_tilt, 2)
        pans.append(lines if columns else ends)
        tilts.append(ends if columns else lines)
    pan, tilt = np.concatenate(pans), np.concatenate(tilts)
    travel = np.maximum(
        np.abs(np.diff(pan)) / timing.pan.top_speed, np.abs(np.diff(tilt)) / timing.tilt.top_speed
    )
    return Bound(rays * timing.measure_s, float(np.sum(travel)))


def _transposed(window: ScanWindow) -> ScanWindow:
    """The window with pan and tilt exchanged, swept by rows: a column raster's twin."""
    return ScanWindow(
        window.tilt_min_deg,
        window.tilt_max_deg,
        window.pan_min_deg,
        window.pan_max_deg,
        window.tilt_step_deg,
        window.pan_step_deg,
    )


def _swapped(timing: HeadTiming) -> HeadTiming:
    """The head with its axes exchanged (for a column raster priced as rows)."""
    return HeadTiming(timing.tilt, timing.pan, timing.settle_s, timing.measure_s)


def _mode(mode: int) -> ScanMode:
    if not 0 <= int(mode) <= 3:
        raise ValueError(
            f"raster mode {mode} is not one of 0..3 (bit 0 continuous, bit 1 serpentine)"
        )
    return ScanMode(int(mode))
