"""A raster scan in progress on the emulated head: one row (or column) of shots per step.

Each row is shot as one batch of rays through the world's :class:`Rangefinder` and leaves as
SAMPLES frames of :mod:`drivers.protocol` (a row longer than a frame holds is split). The job
also keeps the head's clock honest: a row costs the move to its first point, then per point a
step move (stop-and-shoot) or the sweep at the pan speed (continuous), the settling time and
the measurement time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from drivers.interface import SampleFlags
from drivers.protocol import (
    MAX_RANGE_UNITS,
    MAX_SAMPLES_PER_FRAME,
    RANGE_UNIT_M,
    EndFrame,
    EndStatus,
    Frame,
    RasterCommand,
    RasterMode,
    SampleFrame,
)
from sim_device.axis import Axis
from sim_device.rangefinder import Shots


class ShotSource(Protocol):
    """What the head needs of its laser: :class:`sim_device.rangefinder.Rangefinder` is one."""

    def measure(
        self,
        pan_pos: npt.ArrayLike,
        tilt_pos: npt.ArrayLike,
        pan_res_arcsec: float,
        tilt_res_arcsec: float,
        shot: npt.ArrayLike = 0,
    ) -> Shots:
        """Shots at integer axis positions, one ray per element, in one batch."""
        ...


STRENGTH_SCALE = 257.0
"""The rangefinder's u16 strength over the wire's u8 (65535 / 255)."""


def wire_ranges(range_m: npt.NDArray[np.float64]) -> npt.NDArray[np.uint32]:
    """Ranges in metres -> wire units of 0.1 mm (0 for no return), clipped to u24."""
    units = np.where(np.isfinite(range_m), np.rint(range_m / RANGE_UNIT_M), 0.0)
    return np.clip(units, 0, MAX_RANGE_UNITS).astype(np.uint32)


def wire_shots(
    shots: Shots,
) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
    """Shots -> (range units, u8 strength, u8 flags) as SAMPLES records carry them.

    A range that rounds to 0 units cannot be told from "no return" on the wire, so it is one.
    """
    ranges = wire_ranges(shots.range_m)
    strength = np.clip(np.rint(shots.strength / STRENGTH_SCALE), 0, 255).astype(np.uint8)
    flags = shots.flags.astype(np.uint16)
    zero = ranges == 0
    flags = np.where(zero, int(SampleFlags.NO_RETURN), flags)
    strength = np.where(zero, 0, strength).astype(np.uint8)
    return ranges, strength, (flags & 0xFF).astype(np.uint8)


@dataclass(frozen=True)
class Timing:
    """Per-shot timing of the head: settling after a step move, the measurement itself."""

    settle_s: float
    measure_s: float


class RasterJob:
    """The state of one ``$RS`` stream: which row is next, what was sent, the frame counter.

    Parameters
    ----------
    command : RasterCommand
        The window in device positions, the mode bits and the start row.
    scan_id : int
        The id the ``$RS`` acknowledgement announced.
    rangefinder : ShotSource
        Shoots the rays (a :class:`sim_device.rangefinder.Rangefinder`).
    pan, tilt : Axis
        The head's axes: the job moves them (and so times the scan).
    timing : Timing
        Settling and measurement times.
    """

    def __init__(
        self,
        command: RasterCommand,
        scan_id: int,
        rangefinder: ShotSource,
        pan: Axis,
        tilt: Axis,
        timing: Timing,
    ) -> None:
        self.command = command
        self.scan_id = scan_id
        self.rangefinder = rangefinder
        self.pan = pan
        self.tilt = tilt
        self.timing = timing
        self.next_row = command.start_row
        self.samples_sent = 0
        self.seq = 0
        self.state = "RUNNING"

    @property
    def done(self) -> bool:
        """Whether every line (row, or column in ``COLUMNS`` mode) has been shot."""
        return self.next_row >= self.command.lines

    def next_seq(self) -> int:
        """The sequence number for the next frame of this stream (u16, wrapping)."""
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        return seq

    def row_positions(self, row: int) -> tuple[int, npt.NDArray[np.int64], int, int]:
        """(line position, swept positions in shooting order, first index, step) of a line.

        A line is a row (the tilt fixed, the pan swept) or, in ``COLUMNS`` mode, a column (the
        pan fixed, the tilt swept), as the SAMPLES frame carries it (docs/protocol.md 6.2).
        """
        c = self.command
        if c.by_columns:
            fixed, start, step, count = (
                c.pan_start + row * c.pan_step,
                c.tilt_start,
                c.tilt_step,
                c.rows,
            )
        else:
            fixed, start, step, count = (
                c.tilt_start + row * c.tilt_step,
                c.pan_start,
                c.pan_step,
                c.cols,
            )
        swept = start + step * np.arange(count, dtype=np.int64)
        backwards = bool(c.mode & RasterMode.SERPENTINE) and row % 2 == 1
        if backwards:
            return fixed, swept[::-1].copy(), count - 1, -step
        return fixed, swept, 0, step

    def shoot_row(self, now_s: float) -> tuple[list[Frame], float]:
        """Shoot the next line; returns its SAMPLES frames and the device time it took."""
        row = self.next_row
        fixed, swept, first_col, step = self.row_positions(row)
        if self.command.by_columns:
            pans, tilts = np.full_like(swept, fixed), swept
        else:
            pans, tilts = swept, np.full_like(swept, fixed)
        elapsed = self._row_seconds(now_s, int(pans[0]), int(tilts[0]), len(swept))
        shots = self.rangefinder.measure(
            pans, tilts, self.pan.config.resolution_arcsec, self.tilt.config.resolution_arcsec
        )
        ranges, strength, flags = wire_shots(shots)
        flags = self._mark_limits(flags, pans, tilts)
        frames: list[Frame] = []
        for start in range(0, len(swept), MAX_SAMPLES_PER_FRAME):
            stop = min(start + MAX_SAMPLES_PER_FRAME, len(swept))
            col = first_col + (start if step > 0 else -start)
            frames.append(
                SampleFrame(
                    self.next_seq(),
                    self.scan_id,
                    row,
                    col,
                    fixed,
                    int(swept[start]),
                    step,
                    ranges[start:stop],
                    strength[start:stop],
                    flags[start:stop],
                )
            )
        self.pan.place(int(pans[-1]), now_s + elapsed)
        self.tilt.place(int(tilts[-1]), now_s + elapsed)
        self.samples_sent += len(swept)
        self.next_row += 1
        if self.done:
            self.state = "COMPLETE"
        return frames, elapsed

    def _mark_limits(
        self,
        flags: npt.NDArray[np.uint8],
        pans: npt.NDArray[np.int64],
        tilts: npt.NDArray[np.int64],
    ) -> npt.NDArray[np.uint8]:
        """Set ``LIMIT`` on shots taken at (or, limits disabled, beyond) a soft limit."""
        pan_cfg, tilt_cfg = self.pan.config, self.tilt.config
        at_limit = (pans <= pan_cfg.min_pos) | (pans >= pan_cfg.max_pos)
        at_limit |= (tilts <= tilt_cfg.min_pos) | (tilts >= tilt_cfg.max_pos)
        return np.where(at_limit, flags | int(SampleFlags.LIMIT), flags).astype(np.uint8)

    def _row_seconds(self, now_s: float, pan0: int, tilt0: int, count: int) -> float:
        """Device time of one line: reach its first point, then shoot along it."""
        reach = max(
            self.pan.move_s(pan0 - self.pan.position_at(now_s)),
            self.tilt.move_s(tilt0 - self.tilt.position_at(now_s)),
        )
        shot = self.timing.settle_s + self.timing.measure_s
        if self.command.by_columns:
            axis, step_pos = self.tilt, abs(self.command.tilt_step)
        else:
            axis, step_pos = self.pan, abs(self.command.pan_step)
        if self.command.mode & RasterMode.CONTINUOUS:
            # One rest-to-rest sweep over the line, ramps included; shots trigger as the axis
            # passes each grid position, so the reported positions are where they were taken.
            # The cruise speed drops where shots would come faster than the rangefinder's rate.
            cruise = min(float(axis.speed), step_pos / self.timing.measure_s)
            sweep = axis.move_s((count - 1) * step_pos, cruise)
            return reach + sweep + self.timing.measure_s
        step = axis.move_s(step_pos)
        return reach + count * shot + (count - 1) * step

    def end_frame(self, status: EndStatus) -> EndFrame:
        """The END frame closing this stream with ``status``."""
        return EndFrame(
            self.next_seq(), self.scan_id, self.samples_sent, self.next_row, int(status)
        )
