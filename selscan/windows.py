"""Pan/tilt scan windows: what a planner returns and a driver executes.

A window is a raster of rows of constant tilt, from ``tilt_min_deg`` upwards in steps of
``tilt_step_deg``; each row runs from ``pan_min_deg`` in steps of ``pan_step_deg``. Both ends are
inclusive when the span is a whole number of steps (to 1e-9 of a step), so a window of span 0 is
a single row or column. A :class:`ColumnWindow` has the same poses but is swept by columns of
constant pan, each running along the tilt (``$RS`` mode bit ``4``, docs/protocol.md 6.1).
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

_STEP_SLACK = 1e-9


def grid_angle(origin_deg: float, index: float, step_deg: float) -> float:
    """``origin + index * step`` without the float dust of the sum, so that a window computed
    on a grid equals the same window read back from JSON or planned another way."""
    value = round(origin_deg + index * step_deg, 12) + 0.0
    return value if math.isfinite(value) else origin_deg + index * step_deg


def axis_values(min_deg: float, max_deg: float, step_deg: float) -> npt.NDArray[np.float64]:
    """Inclusive raster positions ``min, min + step, ...`` not beyond ``max`` (degrees)."""
    count = axis_count(min_deg, max_deg, step_deg)
    return min_deg + step_deg * np.arange(count, dtype=np.float64)


def axis_count(min_deg: float, max_deg: float, step_deg: float) -> int:
    """Number of raster positions on one axis of a window."""
    if not step_deg > 0:
        raise ValueError(f"step must be positive, got {step_deg}")
    if max_deg < min_deg:
        raise ValueError(f"window max {max_deg} is below its min {min_deg}")
    return math.floor((max_deg - min_deg) / step_deg + _STEP_SLACK) + 1


@dataclass(frozen=True)
class ScanWindow:
    """A raster window in degrees; rows are tilt values, columns pan values."""

    pan_min_deg: float
    pan_max_deg: float
    tilt_min_deg: float
    tilt_max_deg: float
    pan_step_deg: float
    tilt_step_deg: float
    #: Swept by columns (tilt at constant pan): :class:`ColumnWindow`.
    by_columns: ClassVar[bool] = False

    def __post_init__(self) -> None:
        values = (
            self.pan_min_deg,
            self.pan_max_deg,
            self.tilt_min_deg,
            self.tilt_max_deg,
            self.pan_step_deg,
            self.tilt_step_deg,
        )
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"window values must be finite, got {values}")
        axis_count(self.pan_min_deg, self.pan_max_deg, self.pan_step_deg)
        axis_count(self.tilt_min_deg, self.tilt_max_deg, self.tilt_step_deg)

    @classmethod
    def square(
        cls, pan: tuple[float, float], tilt: tuple[float, float], step_deg: float
    ) -> ScanWindow:
        """A window with the same step on both axes."""
        return cls(pan[0], pan[1], tilt[0], tilt[1], step_deg, step_deg)

    def pan_values(self) -> npt.NDArray[np.float64]:
        """Pan positions of one row (degrees)."""
        return axis_values(self.pan_min_deg, self.pan_max_deg, self.pan_step_deg)

    def tilt_values(self) -> npt.NDArray[np.float64]:
        """Tilt of each row (degrees)."""
        return axis_values(self.tilt_min_deg, self.tilt_max_deg, self.tilt_step_deg)

    @property
    def n_cols(self) -> int:
        """Points per row."""
        return axis_count(self.pan_min_deg, self.pan_max_deg, self.pan_step_deg)

    @property
    def n_rows(self) -> int:
        """Rows (tilt values)."""
        return axis_count(self.tilt_min_deg, self.tilt_max_deg, self.tilt_step_deg)

    @property
    def n_points(self) -> int:
        """Rays the window fires."""
        return self.n_rows * self.n_cols

    @property
    def n_lines(self) -> int:
        """Sweeps it is scanned in: its rows, or its columns for a :class:`ColumnWindow`.

        A resume continues at a line, and a stored chunk holds whole lines.
        """
        return self.n_cols if self.by_columns else self.n_rows

    def line_of(
        self, row: npt.NDArray[np.integer[Any]], col: npt.NDArray[np.integer[Any]]
    ) -> npt.NDArray[np.integer[Any]]:
        """The line (sweep) each sample of a block belongs to, from its row and column."""
        return col if self.by_columns else row


@dataclass(frozen=True)
class ColumnWindow(ScanWindow):
    """A window swept by columns: each column one sweep of the tilt at constant pan.

    Same poses as the :class:`ScanWindow` of the same fields (and never equal to it); an edge
    running along the tilt is then a few long sweeps, not many short ramp-bound rows.
    """

    by_columns: ClassVar[bool] = True

    def as_rows(self) -> ScanWindow:
        """The same poses, swept by rows."""
        return ScanWindow(*astuple(self))
