"""Device units, host timing assumptions and error codes of the head (docs/protocol.md 2, 7, 8).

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
# Device units and what a host may assume
# --------------------------------------------------------------------------------------------

ARCSEC_PER_DEGREE: Final = 3600.0
RANGE_UNIT_M: Final = 1e-4  # ranges travel in 0.1 mm
MAX_RANGE_UNITS: Final = 0xFFFFFF  # u24 in SAMPLE records: 1677.7215 m
WIRE_STRENGTH_FULL_SCALE: Final = 255  # u8 in $LM and SAMPLE records
BAUD_RATES: Final = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


MAX_TOKEN_CHARS: Final = 64  # a longer command token is discarded with E008 (section 3)


@dataclass(frozen=True)
class HostAssumptions:
    """What docs/protocol.md lets a host assume before it has asked the head (sections 1, 2, 7).

    Only these: the power-up baud rate, the factory pan/tilt speed (until ``PS``/``TS`` are
    read), and the rangefinder's measurement and settle times, which no command reports and
    which the driver's stream timeouts rest on. Everything else (limits, resolutions, speed
    bounds) the host reads from the head. The emulator keeps its own factory settings
    (:mod:`sim_device.factory`); a test ties both to the table of docs/protocol.md section 2.
    """

    baud: int = 115200
    speed_pos_s: int = 1000
    measure_s: float = 0.001
    settle_s: float = 0.005


HOST_ASSUMES: Final = HostAssumptions()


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


def move_time_s(
    distance_pos: int, speed_pos_s: float, accel_pos_s2: float, base_pos_s: float = 0.0
) -> float:
    """Duration of a trapezoidal (or triangular) move profile, as the device times moves.

    ``base_pos_s`` is the base (start-up) speed ``PB``/``TB``: the axis jumps to it at once and
    ramps only above it (docs/protocol.md section 7); 0 ramps from rest.
    """
    d = abs(distance_pos)
    if d == 0:
        return 0.0
    vb = min(max(base_pos_s, 0.0), speed_pos_s)
    if vb >= speed_pos_s:
        return d / speed_pos_s
    ramps = (speed_pos_s * speed_pos_s - vb * vb) / accel_pos_s2
    if d >= ramps:
        return d / speed_pos_s + (speed_pos_s - vb) ** 2 / (accel_pos_s2 * speed_pos_s)
    peak = math.sqrt(vb * vb + accel_pos_s2 * d)
    return 2.0 * d / (peak + vb)  # = 2 (peak - vb) / accel, without the cancellation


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
