"""One emulated PTU axis: travel limits, resolution, speed, acceleration and its motion timing.

Positions are PTU "positions" (integer steps of ``resolution_arcsec``). Motion follows a
trapezoidal velocity profile from rest to rest, which is what a stepper controller with a
constant acceleration does: the axis jumps to its base (start-up) speed at once and ramps at
its acceleration only above it, as a PTU does; the emulator's clock (see
:mod:`sim_device.device`) adds the time this profile takes, so ``device_seconds`` is what a
real head would need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_device.factory import FACTORY

ARCSEC_PER_DEG = 3600.0


@dataclass(frozen=True)
class AxisConfig:
    """Factory settings of one axis; the defaults are the pan axis of ``docs/protocol.md``.

    Those follow the PTU-D46-17: 185.1428 arc-seconds per position, pan +-3090 positions
    (about +-159 deg), tilt -907..+604 positions (about -47..+31 deg). The mechanical end stops
    (``hard_min``/``hard_max``) lie a little beyond the soft limits and are reached only with
    the limits disabled (``LD``).
    """

    name: str = "pan"
    min_pos: int = FACTORY.pan_min_pos
    max_pos: int = FACTORY.pan_max_pos
    hard_min: int = FACTORY.pan_hard_min_pos
    hard_max: int = FACTORY.pan_hard_max_pos
    resolution_arcsec: float = FACTORY.pan_resolution_arcsec
    speed: int = FACTORY.speed_pos_s
    acceleration: int = FACTORY.accel_pos_s2
    base_speed: int = FACTORY.base_speed_pos_s
    upper_speed: int = FACTORY.speed_upper_pos_s
    lower_speed: int = FACTORY.speed_lower_pos_s

    def __post_init__(self) -> None:
        if not self.hard_min <= self.min_pos < self.max_pos <= self.hard_max:
            raise ValueError(
                f"{self.name} axis: need hard_min <= min < max <= hard_max, got "
                f"{self.hard_min}, {self.min_pos}, {self.max_pos}, {self.hard_max}"
            )
        if not self.resolution_arcsec > 0:
            raise ValueError(f"{self.name} axis: resolution must be > 0 arc-seconds")

    @property
    def letter(self) -> str:
        """``P`` or ``T``: the prefix of this axis' PTU commands."""
        return self.name[0].upper()

    @property
    def resolution_deg(self) -> float:
        """Degrees per position."""
        return self.resolution_arcsec / ARCSEC_PER_DEG


PAN_D46 = AxisConfig()
TILT_D46 = AxisConfig(
    name="tilt",
    min_pos=FACTORY.tilt_min_pos,
    max_pos=FACTORY.tilt_max_pos,
    hard_min=FACTORY.tilt_hard_min_pos,
    hard_max=FACTORY.tilt_hard_max_pos,
    resolution_arcsec=FACTORY.tilt_resolution_arcsec,
)


def move_seconds(distance: float, speed: float, acceleration: float, base: float = 0.0) -> float:
    """Time of a rest-to-rest move of ``distance`` positions (trapezoidal profile).

    ``speed`` is the cruise speed (positions/s), ``acceleration`` in positions/s^2, ``base``
    the base (start-up) speed: the axis jumps to ``min(base, speed)`` at once and ramps only
    above it. Below the distance needed to reach cruise speed the profile is a triangle.
    """
    d = abs(distance)
    if d == 0:
        return 0.0
    vb = min(max(base, 0.0), speed)
    if acceleration <= 0 or vb >= speed:
        return d / speed
    ramps = (speed * speed - vb * vb) / acceleration
    if d >= ramps:
        return d / speed + (speed - vb) ** 2 / (acceleration * speed)
    peak = math.sqrt(vb * vb + acceleration * d)
    return 2.0 * d / (peak + vb)  # = 2 (peak - vb) / acceleration, without the cancellation


class Axis:
    """The live state of one axis: position, target, speed settings, limit enable.

    Moves are scheduled, not simulated step by step: :meth:`start_move` records where the axis
    goes and when it arrives on the device clock, and :meth:`position_at` interpolates.
    """

    def __init__(self, config: AxisConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Factory state: at position 0, at rest, default speed and acceleration."""
        self.position = 0
        self.target = 0
        self.speed = self.config.speed
        self.acceleration = self.config.acceleration
        self.base_speed = self.config.base_speed
        self.upper_speed = self.config.upper_speed
        self.lower_speed = self.config.lower_speed
        self.pending: int | None = None
        self._start_pos = 0
        self._start_s = 0.0
        self._end_s = 0.0

    def start_move(self, target: int, now_s: float) -> bool:
        """Start moving to ``target`` at device time ``now_s``.

        Returns True if the target lies beyond a mechanical end stop, in which case the axis
        stops there (the caller raises the asynchronous ``!P``/``!T`` limit event).
        """
        lo, hi = self.config.hard_min, self.config.hard_max
        hit = not lo <= target <= hi
        target = min(max(target, lo), hi)
        start = self.position_at(now_s)
        self._start_pos = start
        self._start_s = now_s
        self._end_s = now_s + move_seconds(
            target - start, self.speed, self.acceleration, self.base_speed
        )
        self.target = target
        return hit

    def end_s(self) -> float:
        """Device time at which the current move ends."""
        return self._end_s

    def settle(self, now_s: float) -> None:
        """Record the position reached at ``now_s`` (the end of the move if it has ended)."""
        self.position = self.position_at(now_s)

    def halt(self, now_s: float) -> None:
        """Stop where the axis is at ``now_s``."""
        self.position = self.position_at(now_s)
        self.target = self.position
        self._start_pos = self.position
        self._start_s = self._end_s = now_s

    def place(self, position: int, now_s: float) -> None:
        """Put the axis at rest at ``position`` at ``now_s`` (after a move timed elsewhere)."""
        self.position = self.target = self._start_pos = position
        self._start_s = self._end_s = now_s

    def move_s(self, distance: float, speed: float | None = None) -> float:
        """Time of a move of ``distance`` positions under this axis' settings (``speed``: a
        lower cruise speed, as a continuous sweep slowed to the shot rate)."""
        cruise = self.speed if speed is None else speed
        return move_seconds(distance, cruise, self.acceleration, self.base_speed)

    def position_at(self, now_s: float) -> int:
        """Position at device time ``now_s`` (linear between start and end: good enough)."""
        if now_s >= self._end_s or self._end_s <= self._start_s:
            return self.target
        frac = (now_s - self._start_s) / (self._end_s - self._start_s)
        return round(self._start_pos + frac * (self.target - self._start_pos))

    def to_deg(self, position: float) -> float:
        """Degrees of a position."""
        return position * self.config.resolution_deg

    def to_pos(self, angle_deg: float) -> int:
        """The nearest position to an angle."""
        return round(angle_deg / self.config.resolution_deg)
