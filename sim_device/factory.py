"""The emulated head's factory settings: what power-up and ``DF`` restore, in device units.

These belong to the device, as a firmware's constants do, and are kept apart from the driver's
:data:`drivers.protocol.HOST_ASSUMES` on purpose: if both came from one place, a wrong value
would move driver and emulator together and no test would notice. Both are checked against the
table of docs/protocol.md section 2 (``tests/sim_device/test_factory_matches_protocol_doc.py``).
The values are those of a PTU-D46-17 with a 1 kHz rangefinder.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True)
class FactorySettings:
    """Power-up (and ``DF``) values of the head, in device units (positions, seconds)."""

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
    #: The base (start-up) speed: an axis starts, stops and changes speed below it at once,
    #: and ramps only above it (PTU-D46 User's Manual v2.14, 4.4.4-4.4.5: 1000 positions/s).
    base_speed_pos_s: int = 1000
    speed_upper_pos_s: int = 2900
    speed_lower_pos_s: int = 10
    speed_bound_max_pos_s: int = 10000
    accel_max_pos_s2: int = 100000
    baud: int = 115200
    measure_s: float = 0.001
    settle_s: float = 0.005
    homing_s: float = 1.0


FACTORY: Final = FactorySettings()
