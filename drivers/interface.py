"""The scanner driver interface that the controller programs against.

Any object with these methods is a driver; the serial protocol driver is one, the composite
PTU + rangefinder driver another. Angles are degrees, ranges metres, "no return" is NaN, and
strength is uint16 counts where :data:`STRENGTH_FULL_SCALE` (65535) is the rangefinder's
full-scale return (:func:`strength_from_device`).
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import TracebackType
from typing import Final, Protocol, Self, runtime_checkable

import numpy as np
import numpy.typing as npt

from selscan.device_time import HeadTiming
from selscan.windows import ScanWindow

STOP_AND_SHOOT: Final = "stop_and_shoot"
CONTINUOUS: Final = "continuous"


class SampleFlags(enum.IntFlag):
    """Per-sample status bits, as carried in the wire protocol's SAMPLE frames."""

    VALID = 0x01
    NO_RETURN = 0x02
    WEAK = 0x04
    SATURATED = 0x08
    LIMIT = 0x10


STRENGTH_FULL_SCALE: Final = 65535
"""The strength of a full-scale (saturating) return; 0 is no return. Every driver reports this."""


def strength_from_device(counts: npt.ArrayLike, device_full_scale: float) -> npt.NDArray[np.uint16]:
    """A device's strength readings, whose full scale is ``device_full_scale``, as uint16 counts.

    The selscan wire carries 0..255 (``device_full_scale=255``: a reading ``v`` becomes
    ``257 v``), an LW20 a percentage (100). Readings are clipped to ``0..device_full_scale``
    and rounded to the nearest count, so full scale on any device is 65535 here.

    Raises
    ------
    ValueError
        If ``device_full_scale`` is not positive.
    """
    if not device_full_scale > 0:
        raise ValueError(
            f"a device's full-scale strength must be positive, not {device_full_scale}"
        )
    values = np.clip(np.asarray(counts, dtype=np.float64), 0.0, device_full_scale)
    return np.rint(values * (STRENGTH_FULL_SCALE / device_full_scale)).astype(np.uint16)


@dataclass(frozen=True)
class AxisInfo:
    """Travel limits and resolution of one axis, in degrees."""

    min_deg: float
    max_deg: float
    resolution_deg: float

    def contains(self, angle_deg: float) -> bool:
        """Whether ``angle_deg`` lies within the travel limits (half a position of slack)."""
        slack = 0.5 * self.resolution_deg
        return self.min_deg - slack <= angle_deg <= self.max_deg + slack


@dataclass(frozen=True)
class AxisMotionBounds:
    """What one axis accepts: speeds (deg/s) and accelerations (deg/s^2), inclusive.

    ``speed_names`` are the head's words for the speed bounds (``PL``/``PU``), so a refusal
    can name the bound the operator would look up.
    """

    min_speed_deg_s: float
    max_speed_deg_s: float
    min_accel_deg_s2: float
    max_accel_deg_s2: float
    speed_names: tuple[str, str] = ("lower speed bound", "upper speed bound")


@dataclass(frozen=True)
class MotionBounds:
    """The speed and acceleration bounds of both axes, as the head reported them at connect."""

    pan: AxisMotionBounds
    tilt: AxisMotionBounds

    @property
    def top_speed_deg_s(self) -> float:
        """The fastest speed both axes accept: the default sweep speed."""
        return min(self.pan.max_speed_deg_s, self.tilt.max_speed_deg_s)

    @property
    def max_accel_deg_s2(self) -> float:
        """The highest acceleration both axes accept."""
        return min(self.pan.max_accel_deg_s2, self.tilt.max_accel_deg_s2)


@dataclass(frozen=True)
class ScanSettings:
    """How rasters run: the mode, and the speed and acceleration of both axes.

    ``speed_deg_s`` and ``accel_deg_s2`` apply to pan and tilt alike (the sweep runs along pan,
    the tilt steps between rows); None leaves the axis's setting as it is.
    """

    mode: str = STOP_AND_SHOOT
    serpentine: bool = False
    speed_deg_s: float | None = None
    accel_deg_s2: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in (STOP_AND_SHOOT, CONTINUOUS):
            raise ValueError(f"scan mode {self.mode!r} is not {STOP_AND_SHOOT!r} or {CONTINUOUS!r}")

    @property
    def mode_bits(self) -> int:
        """The ``$RS`` mode bits (docs/protocol.md 6.1): 1 continuous, 2 serpentine."""
        return (1 if self.mode == CONTINUOUS else 0) | (2 if self.serpentine else 0)

    def to_dict(self) -> dict[str, object]:
        """JSON form, as the manifest records it."""
        return {
            "mode": self.mode,
            "serpentine": self.serpentine,
            "speed_deg_s": self.speed_deg_s,
            "accel_deg_s2": self.accel_deg_s2,
        }


@dataclass(frozen=True)
class DeviceInfo:
    """What :meth:`ScannerDriver.identify` reports.

    ``beam_offset_m`` is where the beam leaves the head, in the head frame, relative to the
    crossing of the pan and tilt axes (metres); it belongs to the device description because
    every conversion of (pan, tilt, range) to a point needs it
    (:func:`selscan.geometry.points_from_polar`).

    ``timing`` is the head's timing in force (speeds, accelerations, top speeds, resolution),
    what :mod:`selscan.device_time` predicts device seconds from; None for a head that cannot
    report it. ``motion_bounds`` is what :meth:`ScannerDriver.set_scan` accepts (None: the
    driver changes no speed), ``scan_modes`` the modes its rasters can run in.
    ``scans_columns``: its rasters can sweep a :class:`~selscan.windows.ColumnWindow` by
    columns (each a sweep of the tilt; ``$RS`` mode bit 2), streaming each column as one
    line (a block's ``col`` is the line), so a planner may use column windows.
    """

    model: str
    serial: str
    firmware: str
    protocol_version: str
    pan: AxisInfo
    tilt: AxisInfo
    extra: dict[str, str] = field(default_factory=dict)
    beam_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    timing: HeadTiming | None = None
    motion_bounds: MotionBounds | None = None
    scan_modes: tuple[str, ...] = (STOP_AND_SHOOT,)
    scans_columns: bool = False

    @property
    def supports_continuous(self) -> bool:
        """Whether rasters can sweep continuously (shots triggered by position)."""
        return CONTINUOUS in self.scan_modes


@dataclass(frozen=True)
class Measurement:
    """One laser shot: range in metres (NaN for no return), strength and :class:`SampleFlags`.

    ``strength`` is 0..:data:`STRENGTH_FULL_SCALE` (uint16 counts, 65535 a full-scale return).
    """

    range_m: float
    strength: int
    flags: int


@dataclass(frozen=True)
class SampleBlock:
    """A block of raster samples, all arrays of shape (n,).

    ``row`` and ``col`` index the sample in its window; ``range_m`` is NaN where there was no
    return; ``strength`` is uint16 counts, :data:`STRENGTH_FULL_SCALE` for a full-scale return.
    Blocks arrive in row order and never split a row across a resume.
    """

    row: npt.NDArray[np.int32]
    col: npt.NDArray[np.int32]
    pan_deg: npt.NDArray[np.float64]
    tilt_deg: npt.NDArray[np.float64]
    range_m: npt.NDArray[np.float64]
    strength: npt.NDArray[np.uint16]
    flags: npt.NDArray[np.uint16]

    def __len__(self) -> int:
        return int(self.range_m.shape[0])


@runtime_checkable
class ScannerDriver(Protocol):
    """A pan-tilt head with a rangefinder.

    The driver is a context manager: ``with driver: ...`` opens the link, and leaving the block
    makes the head safe and closes it.
    """

    def open(self) -> DeviceInfo:
        """Open the link, bring the head into a known state and identify it."""
        ...

    def close(self) -> None:
        """Close the link; closing twice is harmless."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def identify(self) -> DeviceInfo:
        """Model, firmware, protocol version, limits and resolution."""
        ...

    def move_to(self, pan_deg: float, tilt_deg: float) -> None:
        """Move both axes and wait until they stand; raises LimitError before sending."""
        ...

    def measure(self) -> Measurement:
        """One measurement at the current pose."""
        ...

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        """Scan ``window`` from row ``start_row`` on, yielding blocks of whole rows."""
        ...

    def abort(self) -> None:
        """Stop a running raster stream."""
        ...

    def safe_stop(self) -> None:
        """Halt the axes and switch the laser off; best effort, never raises."""
        ...

    def device_seconds(self) -> float:
        """The device clock: motion and measurement time since power-up, in seconds."""
        ...

    def set_scan(self, settings: ScanSettings) -> DeviceInfo:
        """Run the next rasters as ``settings`` says; returns the description now in force.

        Raises
        ------
        LimitError
            Before anything is sent, for a mode the head lacks (not in ``scan_modes``) or a
            speed or acceleration outside ``motion_bounds``, naming the bound.
        """
        ...
