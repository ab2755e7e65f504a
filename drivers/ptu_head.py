"""The pan-tilt half of any head that speaks the PTU dialect, written once for every driver.

The selscan head (:mod:`drivers.serial_driver`) and a plain FLIR PTU (:mod:`drivers.composite`)
share the PTU commands of docs/protocol.md section 4. :class:`PtuHead` owns what both do with
them: the handshake (echo off, terse), the axis queries (limits, resolutions, speeds,
accelerations, positions), motion timing, moves, the event queue, reopening a lost link and the
safe stop, all through the codec. The ``$`` extensions stay with the driver that has them.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import serial

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    LimitError,
    ProtocolError,
    ScannerError,
)
from drivers.interface import AxisMotionBounds, MotionBounds
from drivers.raster_rows import AxisUnits
from drivers.serial_link import DeviceEvent, SerialLink
from selscan.device_time import AxisTiming, HeadTiming

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Motion:
    """Speeds (positions/s) and accelerations (positions/s^2) read at connect, to time moves."""

    pan_speed: int
    tilt_speed: int
    pan_accel: int
    tilt_accel: int

    def move_s(self, d_pan: int, d_tilt: int) -> float:
        """Time of a move by ``d_pan``/``d_tilt`` positions (both axes at once)."""
        return max(
            p.move_time_s(d_pan, self.pan_speed, self.pan_accel),
            p.move_time_s(d_tilt, self.tilt_speed, self.tilt_accel),
        )


# What a host may assume until it has read PS/TS/PA/TA (docs/protocol.md section 2).
ASSUMED_MOTION = Motion(p.HOST_ASSUMES.speed_pos_s, p.HOST_ASSUMES.speed_pos_s, 2000, 2000)
#: The accelerations ``PA``/``TA`` accept (positions/s^2, docs/protocol.md section 2). No
#: command reports this bound, so it is the dialect's documented range; a head that holds
#: less answers E005, which :meth:`PtuHead.set_motion` reports as a LimitError as well.
ACCEL_BOUNDS_POS_S2 = (1, 100000)


@dataclass(frozen=True)
class SpeedBounds:
    """``PL``/``PU`` and ``TL``/``TU`` as read at connect (positions/s)."""

    pan: tuple[int, int]
    tilt: tuple[int, int]


class PtuHead:
    """A PTU-dialect pan-tilt on a :class:`SerialLink`: axes, timing, moves, events, halt.

    ``name`` says what the head is in log messages (``"the head"``, ``"the pan-tilt"``).
    """

    def __init__(self, link: SerialLink, name: str = "the pan-tilt") -> None:
        self._link = link
        self.name = name
        self.motion = ASSUMED_MOTION
        self.pos = (0, 0)
        self._axes: tuple[AxisUnits, AxisUnits] | None = None
        self.speed_bounds: SpeedBounds | None = None
        #: ``PB``/``TB`` (positions/s); 0 for a head that has no base speed command.
        self.base_speeds = (0, 0)

    @property
    def link(self) -> SerialLink:
        """The link the head is reached on now (a reconnect replaces it)."""
        return self._link

    @property
    def axes(self) -> tuple[AxisUnits, AxisUnits]:
        """Pan and tilt in device units, as :meth:`read_axes` found them."""
        if self._axes is None:
            raise DeviceConnectionError("the driver is not connected")
        return self._axes

    # ------------------------------------------------------------------ connect

    def handshake(self) -> None:
        """Drain what is waiting (banner, echoes, stale frames), then echo off and terse.

        Raises
        ------
        DeviceConnectionError
            If the other end closes the link at once after a line of text: a TCP bridge or
            emulator serving another host says so and hangs up ("Port already in use").
        """
        link = self._link
        try:
            link.drain()
            link.exchange(p.Command("ED"))
            link.exchange(p.Command("FT"))
        except DeviceConnectionError as err:
            if link.last_noise is None:
                raise
            raise DeviceConnectionError(
                f"{link.port_name} refused this connection, saying {link.last_noise!r}: "
                "another host is connected to the head (another selscan, a terminal); stop "
                "it or wait until it has finished, then try again"
            ) from err

    def read_axes(self) -> tuple[AxisUnits, AxisUnits]:
        """Read limits and resolutions, speeds and accelerations, and the positions.

        Raises
        ------
        ProtocolError
            If a limit or resolution is impossible twice in a row (:meth:`AxisUnits.checked`).
        """
        try:
            pan, tilt = self._read_limits()
        except ProtocolError as err:
            # A corrupted digit still parses: ask once more before refusing the head.
            log.warning("impossible axis limits (%s); asking again", err)
            self._link.drain()
            pan, tilt = self._read_limits()
        link = self._link
        self.motion = Motion(*(max(1, link.query_int(op)) for op in ("PS", "TS", "PA", "TA")))
        pl, pu, tl, tu = (max(1, link.query_int(op)) for op in ("PL", "PU", "TL", "TU"))
        self.speed_bounds = SpeedBounds((pl, max(pl, pu)), (tl, max(tl, tu)))
        self.base_speeds = (self._base_speed("PB"), self._base_speed("TB"))
        self.read_position()
        self._axes = (pan, tilt)
        return pan, tilt

    def _base_speed(self, op: str) -> int:
        """``PB``/``TB``; 0 (ramps from rest, the slower assumption) if the head has none."""
        try:
            return max(0, self._link.query_int(op))
        except DeviceFault as err:
            if err.code != p.ErrorCode.UNKNOWN_COMMAND:
                raise
            log.info("%s does not know %s: timing its moves from rest", self.name, op)
            return 0

    def _read_limits(self) -> tuple[AxisUnits, AxisUnits]:
        link = self._link
        pan_limits = (link.query_int("PN"), link.query_int("PX"), link.query_float("PR"))
        tilt_limits = (link.query_int("TN"), link.query_int("TX"), link.query_float("TR"))
        return AxisUnits.checked(*pan_limits, "pan"), AxisUnits.checked(*tilt_limits, "tilt")

    def timing(self, settle_s: float, measure_s: float) -> HeadTiming:
        """The head's timing in force, for :mod:`selscan.device_time` (after :meth:`read_axes`).

        ``settle_s`` and ``measure_s`` are what no command reports (the rangefinder's part).
        """
        pan, tilt = self.axes
        bounds = self._bounds()
        m = self.motion
        pb, tb = self.base_speeds
        return HeadTiming(
            AxisTiming(
                m.pan_speed, m.pan_accel, pan.deg_per_pos, max(m.pan_speed, bounds.pan[1]), pb
            ),
            AxisTiming(
                m.tilt_speed, m.tilt_accel, tilt.deg_per_pos, max(m.tilt_speed, bounds.tilt[1]), tb
            ),
            settle_s,
            measure_s,
        )

    def motion_bounds(self) -> MotionBounds:
        """What :meth:`set_motion` accepts, in degrees (after :meth:`read_axes`)."""
        pan, tilt = self.axes
        bounds = self._bounds()

        def axis(units: AxisUnits, speeds: tuple[int, int], prefix: str) -> AxisMotionBounds:
            dpp = units.deg_per_pos
            return AxisMotionBounds(
                speeds[0] * dpp,
                speeds[1] * dpp,
                ACCEL_BOUNDS_POS_S2[0] * dpp,
                ACCEL_BOUNDS_POS_S2[1] * dpp,
                (f"{prefix}L", f"{prefix}U"),
            )

        return MotionBounds(axis(pan, bounds.pan, "P"), axis(tilt, bounds.tilt, "T"))

    def _bounds(self) -> SpeedBounds:
        if self.speed_bounds is None:
            raise DeviceConnectionError("the driver is not connected")
        return self.speed_bounds

    def set_motion(self, speed_deg_s: float | None, accel_deg_s2: float | None) -> None:
        """Set both axes' speed (``PS``/``TS``) and acceleration (``PA``/``TA``) in degrees.

        None leaves a setting as it is. Every value is checked against the bounds read at
        connect before anything is sent.

        Raises
        ------
        LimitError
            Naming the axis, the value in degrees and positions, and the bound it breaks;
            also when the head itself refuses a value (E004, E005).
        """
        pan, tilt = self.axes
        bounds = self._bounds()
        m = self.motion
        settings = {
            "PS": m.pan_speed, "TS": m.tilt_speed, "PA": m.pan_accel, "TA": m.tilt_accel
        }  # fmt: skip
        wanted = (
            (speed_deg_s, "S", "speed", "/s", {"P": bounds.pan, "T": bounds.tilt}),
            (accel_deg_s2, "A", "acceleration", "/s^2", dict.fromkeys("PT", ACCEL_BOUNDS_POS_S2)),
        )
        commands: list[p.Command] = []
        for value, op, what, unit, limits in wanted:
            if value is None:
                continue
            for prefix, units in (("P", pan), ("T", tilt)):
                names = (
                    (f"lower speed bound {prefix}L", f"upper speed bound {prefix}U")
                    if op == "S"
                    else ("lowest acceleration", "acceleration bound")
                )
                axis = "pan" if prefix == "P" else "tilt"
                pos = _checked(value, units, limits[prefix], names, axis, what, unit)
                settings[prefix + op] = pos
                commands.append(p.Command(prefix + op, pos))
        try:
            for command in commands:
                self._link.exchange(command)
        except DeviceFault as err:
            if err.code not in (p.ErrorCode.SPEED_OUT_OF_RANGE, p.ErrorCode.ACCEL_OUT_OF_RANGE):
                raise
            raise LimitError(f"{self.name} refused the setting: {err.message}", err.code) from err
        self.motion = Motion(*(settings[op] for op in ("PS", "TS", "PA", "TA")))

    def restore_motion(self) -> None:
        """Send the speeds and accelerations in force again (a reset head is back at its own)."""
        m = self.motion
        for op, value in zip(
            ("PS", "TS", "PA", "TA"),
            (m.pan_speed, m.tilt_speed, m.pan_accel, m.tilt_accel),
            strict=True,
        ):
            self._link.exchange(p.Command(op, value))

    def read_position(self) -> tuple[int, int]:
        """Ask both axes where they stand (after a reset they may not be where we left them)."""
        self.pos = (self._link.query_int("PP"), self._link.query_int("TP"))
        return self.pos

    # ------------------------------------------------------------------ motion and events

    def move(self, pan_pos: int, tilt_pos: int, margin_s: float, *, skip_unchanged: bool) -> None:
        """Move both axes to absolute positions and wait (``A``) the modelled time + ``margin_s``.

        ``skip_unchanged`` leaves out the target of an axis that does not move.
        """
        link = self._link
        d_pan, d_tilt = pan_pos - self.pos[0], tilt_pos - self.pos[1]
        wait_s = self.motion.move_s(d_pan, d_tilt)
        if d_pan or not skip_unchanged:
            link.exchange(p.Command("PP", pan_pos))
        if d_tilt or not skip_unchanged:
            link.exchange(p.Command("TP", tilt_pos))
        link.exchange(p.Command("A"), wait_s + margin_s)
        self.pos = (pan_pos, tilt_pos)

    def events(self) -> list[DeviceEvent]:
        """Take the unprompted events (limit hits, faults) seen so far, on any link."""
        return self._link.take_events()

    def halt(self, *also: p.Command, max_s: float) -> bool:
        """Send ``H`` (and ``also``) at once and drain their replies; best effort, never raises.

        Returns whether the bytes reached the link.
        """
        data = b"".join(p.encode_command(c) for c in (p.Command("H"), *also))
        try:
            self._link.write(data)
            self._link.drain(max_s=max_s)
        except Exception as err:  # a safe stop must not raise on a dead link
            log.warning("safe stop could not reach %s: %s", self.name, err)
            return False
        return True

    # ------------------------------------------------------------------ a lost link

    def reconnect(
        self,
        open_at: Callable[[int], serial.SerialBase],
        rates: Sequence[int],
        restore: Callable[[int], None],
        *,
        where: str,
        cause: ScannerError,
    ) -> None:
        """Reopen a lost link until ``timeouts.reconnect_s`` has passed, trying each rate.

        ``open_at(baud)`` opens the port, ``restore(baud)`` brings the head back to a known
        state on the new link (the driver's part: its extensions, the baud switch). Events
        seen before the loss stay queued.

        Raises
        ------
        DeviceConnectionError
            Naming ``where`` and the last error, if no attempt succeeded in time.
        """
        old = self._link
        old.close()
        timeouts = old.timeouts
        deadline = time.monotonic() + timeouts.reconnect_s
        last: ScannerError = cause
        while time.monotonic() < deadline:
            for baud in dict.fromkeys(rates):
                try:
                    self._link = old.reopened(open_at(baud))
                    restore(baud)
                    return
                except ScannerError as err:
                    last = err
                    self._link.close()
            time.sleep(timeouts.busy_poll_s)
        raise DeviceConnectionError(
            f"lost the link to {where} during a raster and could not reconnect within "
            f"{timeouts.reconnect_s:.3g} s ({last}); check the cable and the head's power"
        ) from cause


def _checked(
    value: float,
    units: AxisUnits,
    limits: tuple[int, int],
    names: tuple[str, str],
    axis: str,
    what: str,
    unit: str,
) -> int:
    """``value`` (degrees) in whole positions, refused outside ``limits`` (positions).

    ``unit`` is the time part (``/s``, ``/s^2``) of both the degree and the position unit.
    """
    dpp = units.deg_per_pos
    if not (value > 0 and value < float("inf")):
        raise LimitError(f"{axis} {what} {value!r} deg{unit} must be a positive number")
    pos = round(value / dpp)
    lo, hi = limits
    if pos > hi or pos < lo:
        side, bound = (names[1], hi) if pos > hi else (names[0], lo)
        raise LimitError(
            f"{axis} {what} {value:g} deg{unit} ({pos} positions{unit}) is "
            f"{'above' if pos > hi else 'below'} the head's {side} = {bound} positions{unit} "
            f"({bound * dpp:.4g} deg{unit}); choose a value in {lo * dpp:.4g} .. "
            f"{hi * dpp:.4g} deg{unit}"
        )
    return pos
