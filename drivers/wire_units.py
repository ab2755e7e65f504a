"""Device units, defaults, timing and error codes of the selscan head (docs/protocol.md 2, 7, 8).

Part of the wire codec re-exported by :mod:`drivers.protocol`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

PROTOCOL_VERSION: Final = "1.0"

# --------------------------------------------------------------------------------------------
# Device units and defaults
# --------------------------------------------------------------------------------------------

ARCSEC_PER_DEGREE: Final = 3600.0
RANGE_UNIT_M: Final = 1e-4  # ranges travel in 0.1 mm
MAX_RANGE_UNITS: Final = 0xFFFFFF  # u24 in SAMPLE records: 1677.7215 m
BAUD_RATES: Final = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


@dataclass(frozen=True)
class DeviceDefaults:
    """Power-up (and ``DF`` factory) values of the head, in device units."""

    pan_resolution_arcsec: float = 185.1428
    tilt_resolution_arcsec: float = 185.1428
    pan_min_pos: int = -3090
    pan_max_pos: int = 3090
    tilt_min_pos: int = -907
    tilt_max_pos: int = 604
    pan_hard_min_pos: int = -3200
    pan_hard_max_pos: int = 3200
    tilt_hard_min_pos: int = -1000
    tilt_hard_max_pos: int = 700
    speed_pos_s: int = 1000
    accel_pos_s2: int = 2000
    speed_upper_pos_s: int = 2900
    speed_lower_pos_s: int = 10
    speed_bound_max_pos_s: int = 10000
    accel_max_pos_s2: int = 100000
    baud: int = 115200
    measure_s: float = 0.001
    settle_s: float = 0.005
    homing_s: float = 1.0
    max_line: int = 64


DEFAULTS: Final = DeviceDefaults()


def degrees_from_positions(
    positions: npt.ArrayLike, arcsec_per_pos: float
) -> npt.NDArray[np.float64]:
    """Axis angles in degrees for device positions (``PR``/``TR`` give ``arcsec_per_pos``)."""
    return np.asarray(positions, dtype=np.float64) * (arcsec_per_pos / ARCSEC_PER_DEGREE)


def positions_from_degrees(angle_deg: float, arcsec_per_pos: float) -> int:
    """The nearest device position to ``angle_deg``."""
    if not math.isfinite(angle_deg):
        raise ValueError(f"angle must be finite, got {angle_deg}")
    return round(angle_deg * ARCSEC_PER_DEGREE / arcsec_per_pos)


def move_time_s(distance_pos: int, speed_pos_s: float, accel_pos_s2: float) -> float:
    """Duration of a trapezoidal (or triangular) move profile, as the device times moves."""
    d = abs(distance_pos)
    if d == 0:
        return 0.0
    ramp = speed_pos_s * speed_pos_s / accel_pos_s2
    if d >= ramp:
        return d / speed_pos_s + speed_pos_s / accel_pos_s2
    return 2.0 * math.sqrt(d / accel_pos_s2)


# --------------------------------------------------------------------------------------------
# Error codes
# --------------------------------------------------------------------------------------------


class ErrorCode(enum.IntEnum):
    """Numeric codes of ``! E<nnn> <text>`` error replies (see docs/protocol.md)."""

    UNKNOWN_COMMAND = 1
    MALFORMED_ARGUMENT = 2
    POSITION_OUT_OF_RANGE = 3
    SPEED_OUT_OF_RANGE = 4
    ACCEL_OUT_OF_RANGE = 5
    BAD_WINDOW = 6
    BAD_BAUD = 7
    LINE_TOO_LONG = 8
    NO_ARGUMENT_ALLOWED = 9
    BUSY_HOMING = 101
    SCAN_RUNNING = 102
    LASER_OFF = 104
    LASER_FAULT = 201
    AXIS_FAULT = 202
    STORAGE_FAULT = 203
