"""Assembling raster rows from SAMPLES frames, and planning a raster in device positions.

Pure bookkeeping shared by the serial driver and anything else that reads the frame stream: a
window in degrees becomes a ``$RS`` command in positions, and frames (possibly chunked,
possibly run backwards) become one :class:`~drivers.interface.SampleBlock` per whole row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from drivers import protocol as p
from drivers.errors import LimitError, ProtocolError
from drivers.interface import AxisInfo, SampleBlock, SampleFlags, strength_from_device
from selscan.windows import ScanWindow

POSITION_RANGE: Final = (-(2**31), 2**31 - 1)  # a signed 32-bit argument (docs/protocol.md 3)
MAX_ANGLE_DEG: Final = {"pan": 360.0, "tilt": 180.0}  # what a pan-tilt can travel either way
MAX_ARCSEC_PER_POS: Final = 3600.0  # one degree per position: coarser is no pan-tilt


@dataclass(frozen=True)
class AxisUnits:
    """One axis in device units: limits in positions and arc-seconds per position."""

    min_pos: int
    max_pos: int
    arcsec_per_pos: float

    @classmethod
    def checked(cls, min_pos: int, max_pos: int, arcsec_per_pos: float, axis: str) -> AxisUnits:
        """The axis as the head reported it, refused if no real head could report it.

        A reply taken for another command's (a late one) or a broken head gives limits and
        resolutions like these; scanning with them would aim every shot wrong.

        Raises
        ------
        ProtocolError
            Naming the value: a resolution not in (0, 3600] arc-s per position, limits not
            in increasing order, outside a 32-bit position or beyond +-360 deg (pan) /
            +-180 deg (tilt).
        """
        what = f"the head reported {axis}"
        if not 0.0 < arcsec_per_pos <= MAX_ARCSEC_PER_POS:
            raise ProtocolError(
                f"{what} resolution {arcsec_per_pos!r} arc-s per position; it must be above 0 "
                f"and at most {MAX_ARCSEC_PER_POS:g}: the head or the link is faulty"
            )
        if not min_pos < max_pos:
            raise ProtocolError(
                f"{what} limits {min_pos} .. {max_pos} (positions); the minimum must be below "
                "the maximum: the head or the link is faulty"
            )
        axis_units = cls(min_pos, max_pos, arcsec_per_pos)
        limit = MAX_ANGLE_DEG.get(axis, 360.0)
        lo, hi = axis_units.degree(min_pos), axis_units.degree(max_pos)
        inside = POSITION_RANGE[0] <= min_pos and max_pos <= POSITION_RANGE[1]
        if not inside or lo < -limit or hi > limit:
            raise ProtocolError(
                f"{what} limits {lo:.4f} .. {hi:.4f} deg (positions {min_pos} .. {max_pos}); "
                f"the dialect allows 32-bit positions within +-{limit:g} deg: the head or "
                "the link is faulty"
            )
        return axis_units

    @property
    def deg_per_pos(self) -> float:
        """Degrees per position."""
        return self.degree(1)

    def degrees(self, positions: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Angles in degrees of device positions: the one conversion every driver uses.

        It is :func:`drivers.protocol.degrees_from_positions`, which the emulator uses too, so
        the host's angle of a position is the emulator's to the last bit.
        """
        return p.degrees_from_positions(positions, self.arcsec_per_pos)

    def degree(self, position: int) -> float:
        """The angle in degrees of one position."""
        return float(self.degrees(position))

    def info(self) -> AxisInfo:
        """The axis in degrees, as :class:`DeviceInfo` reports it."""
        return AxisInfo(self.degree(self.min_pos), self.degree(self.max_pos), self.deg_per_pos)

    def to_pos(self, angle_deg: float, what: str) -> int:
        """The position of ``angle_deg``; raises LimitError outside the limits."""
        if not np.isfinite(angle_deg):
            raise LimitError(f"{what} {angle_deg} deg is not a finite angle")
        pos = p.positions_from_degrees(angle_deg, self.arcsec_per_pos)
        if not self.min_pos <= pos <= self.max_pos:
            lo, hi = self.degree(self.min_pos), self.degree(self.max_pos)
            raise LimitError(
                f"{what} {angle_deg:.4f} deg is outside the travel limits "
                f"{lo:.4f} .. {hi:.4f} deg; choose a pose inside them"
            )
        return pos

    def step_pos(self, step_deg: float, what: str) -> int:
        """A raster step in whole positions (at least one)."""
        step = round(step_deg / self.deg_per_pos)
        if step < 1:
            raise LimitError(
                f"{what} step {step_deg} deg is finer than the resolution "
                f"{self.deg_per_pos:.6f} deg; use a coarser step"
            )
        return step


def plan_raster(
    window: ScanWindow, pan: AxisUnits, tilt: AxisUnits, mode: p.RasterMode, start_row: int = 0
) -> p.RasterCommand:
    """The ``$RS`` command that scans ``window`` with its row and column counts kept.

    A window with ``by_columns`` is scanned in ``COLUMNS`` mode (``start_row`` then counts
    columns); the driver's other mode bits stay.

    Raises
    ------
    LimitError
        If a corner of the window lies outside the travel limits, or a step is finer than a
        position; nothing has been sent.
    ValueError
        If ``start_row`` is not a row of the window.
    """
    lines = window.n_cols if window.by_columns else window.n_rows
    if not 0 <= start_row < lines:
        raise ValueError(f"start_row {start_row} is not a line of a {lines}-line window")
    if window.by_columns:
        mode = p.RasterMode(mode | p.RasterMode.COLUMNS)
    p0 = pan.to_pos(window.pan_min_deg, "pan")
    t0 = tilt.to_pos(window.tilt_min_deg, "tilt")
    dp = pan.step_pos(window.pan_step_deg, "pan")
    dt = tilt.step_pos(window.tilt_step_deg, "tilt")
    p1 = p0 + (window.n_cols - 1) * dp
    t1 = t0 + (window.n_rows - 1) * dt
    for pos, axis, what in ((p1, pan, "pan"), (t1, tilt, "tilt")):
        if not axis.min_pos <= pos <= axis.max_pos:
            raise LimitError(
                f"the window's last {what} position {axis.degree(pos):.4f} deg (steps "
                "rounded to whole positions) is outside the travel limits; shrink the window"
            )
    return p.RasterCommand(p0, p1, dp, t0, t1, dt, mode, start_row)


class RowMismatch(Exception):
    """A frame that does not continue the row being assembled (the caller resumes)."""


class RowAssembler:
    """Collects the SAMPLES frames of one scan into whole rows, in order."""

    def __init__(
        self, command: p.RasterCommand, scan_id: int, row: int, pan: AxisUnits, tilt: AxisUnits
    ) -> None:
        self.command = command
        self.scan_id = scan_id
        self.next_row = row
        self._pan = pan
        self._tilt = tilt
        self._reset()

    def _reset(self) -> None:
        cols = self.command.per_line
        self._filled = np.zeros(cols, dtype=bool)
        self._pan_pos = np.zeros(cols, dtype=np.int64)
        self._range = np.zeros(cols, dtype=np.uint32)
        self._strength = np.zeros(cols, dtype=np.uint16)
        self._flags = np.zeros(cols, dtype=np.uint16)
        self._tilt_pos: int | None = None

    def add(self, frame: p.SampleFrame) -> SampleBlock | None:
        """Take one frame; returns the row's block when the frame completes it.

        Raises
        ------
        RowMismatch
            The frame belongs to another scan or row, or repeats or overruns columns.
        """
        if frame.scan_id != self.scan_id or frame.row != self.next_row:
            raise RowMismatch(
                f"frame of scan {frame.scan_id} row {frame.row}, expected scan "
                f"{self.scan_id} row {self.next_row}"
            )
        cols = frame.columns()
        if frame.count and (cols.min() < 0 or cols.max() >= self.command.per_line):
            raise RowMismatch(f"frame columns {cols.min()}..{cols.max()} outside the window")
        if self._filled[cols].any():
            raise RowMismatch(f"frame repeats columns of row {frame.row}")
        if self._tilt_pos is not None and frame.tilt_pos != self._tilt_pos:
            raise RowMismatch(f"row {frame.row} changed its tilt position")
        self._tilt_pos = frame.tilt_pos
        self._filled[cols] = True
        self._pan_pos[cols] = frame.pan_positions()
        self._range[cols] = frame.range_units
        self._strength[cols] = frame.strength
        self._flags[cols] = frame.flags
        if not self._filled.all():
            return None
        block = self._block()
        self.next_row += 1
        self._reset()
        return block

    def _block(self) -> SampleBlock:
        """The line as a block; in ``COLUMNS`` mode the frame's swept axis is the tilt."""
        n = self.command.per_line
        no_return = (self._range == 0) | ((self._flags & int(SampleFlags.NO_RETURN)) != 0)
        range_m: npt.NDArray[np.float64] = self._range.astype(np.float64) * p.RANGE_UNIT_M
        range_m[no_return] = np.nan
        fixed = np.full(n, self._tilt_pos or 0, dtype=np.int64)
        line = np.full(n, self.next_row, dtype=np.int32)
        along = np.arange(n, dtype=np.int32)
        pan_pos, tilt_pos, row, col = self._pan_pos, fixed, line, along
        if self.command.by_columns:
            pan_pos, tilt_pos, row, col = fixed, self._pan_pos, along, line
        return SampleBlock(
            row=row,
            col=col,
            pan_deg=self._pan.degrees(pan_pos),
            tilt_deg=self._tilt.degrees(tilt_pos),
            range_m=range_m,
            strength=strength_from_device(self._strength, p.WIRE_STRENGTH_FULL_SCALE),
            flags=self._flags.copy(),
        )
