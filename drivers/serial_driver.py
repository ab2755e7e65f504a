"""The serial pan-tilt/laser driver: :class:`SerialScannerDriver` speaks docs/protocol.md.

Open it with any pyserial URL (``/dev/ttyUSB0``, a pty path, ``socket://host:port``,
``rfc2217://...``, ``spy://...``, ``loop://`` or a registered handler such as ``scansim://``), or
hand it an already open ``serial.SerialBase``::

    with SerialScannerDriver.from_url("socket://127.0.0.1:4000") as head:
        head.move_to(10.0, -5.0)
        for block in head.raster(ScanWindow.square((-10, 10), (-5, 5), 0.5)):
            xyz = head.points(block)

Degrees become positions with the resolution the head reports at connect. Rasters stream in
CRC-checked frames; a lost or corrupt frame makes the driver abort and resume from the first
row it lacks, so rows reach the caller whole, in order and without silent loss.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections.abc import Generator, Iterator

import numpy as np
import numpy.typing as npt
import serial

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    DeviceTimeoutError,
    LateReplyError,
    ProtocolError,
    ScannerError,
)
from drivers.interface import (
    CONTINUOUS,
    STOP_AND_SHOOT,
    DeviceInfo,
    Measurement,
    SampleBlock,
    SampleFlags,
    ScanSettings,
    strength_from_device,
)
from drivers.lifecycle import ContextManagedDriver
from drivers.ptu_head import PtuHead
from drivers.raster_rows import AxisUnits, plan_raster
from drivers.raster_stream import RasterStream
from drivers.serial_link import DeviceEvent, SerialLink, Timeouts, open_port
from selscan.geometry import points_from_polar
from selscan.windows import ScanWindow

log = logging.getLogger(__name__)

_END_TEXT = {
    int(p.EndStatus.HALTED): "halted (H)",
    int(p.EndStatus.LIMIT): "an axis hit a limit",
    int(p.EndStatus.LASER_FAULT): "the laser failed",
    int(p.EndStatus.ABORTED): "aborted by another command",
}


# Device faults after which the head's laser is off (a laser fault switches it off).
_LASER_DOWN = frozenset({int(p.ErrorCode.LASER_FAULT), int(p.ErrorCode.LASER_OFF)})


class SerialScannerDriver(ContextManagedDriver):
    """A :class:`~drivers.interface.ScannerDriver` for the selscan head over pyserial.

    Parameters
    ----------
    port
        A pyserial URL or device path (opened by :meth:`open`), or an open ``serial.SerialBase``.
    baudrate
        The port's rate at open (the head's power-up default is 115200).
    link_baud
        If set, switch the head and the port to this rate after connecting (``@(b,0,F)``).
    mode
        Raster mode bits: stop-and-shoot or continuous, serpentine or not.
    beam_offset_m
        The beam origin's offset from the axes' crossing in the head frame (metres), used by
        :meth:`points`.
    timeouts, retries
        Per-class timeouts, and how often idempotent commands are retried after a timeout.
    query_timeout_s
        If set, the timeout of queries and settings instead of ``timeouts.query_s`` (1 s), for
        a link or head whose replies come later than that.
    max_resumes
        Resumes in a row without progress before a raster gives up with a ProtocolError.
    max_reconnects
        Reopenings of a lost link (URL ports only) during one raster before it gives up.
    """

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        baudrate: int = p.HOST_ASSUMES.baud,
        link_baud: int | None = None,
        mode: p.RasterMode = p.RasterMode.STOP_AND_SHOOT,
        beam_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        timeouts: Timeouts | None = None,
        query_timeout_s: float | None = None,
        retries: int = 2,
        max_resumes: int = 5,
        max_reconnects: int = 3,
    ) -> None:
        self._port_arg = port
        self.baudrate = baudrate
        self.link_baud = link_baud
        self.mode = p.RasterMode(mode)
        x, y, z = (float(v) for v in beam_offset_m)
        self.beam_offset_m = (x, y, z)
        self.timeouts = timeouts or Timeouts()
        if query_timeout_s is not None:
            if not 0 < query_timeout_s < math.inf:
                raise ValueError(
                    f"query_timeout_s must be a positive number of seconds, not {query_timeout_s}"
                )
            self.timeouts = dataclasses.replace(self.timeouts, query_s=float(query_timeout_s))
        self.retries = retries
        self.max_resumes = max_resumes
        self.max_reconnects = max_reconnects
        self.reconnects = 0
        self._head: PtuHead | None = None
        self._info: DeviceInfo | None = None
        self._laser_on = False
        self._abort = threading.Event()
        self.resumes = 0

    @classmethod
    def from_url(cls, url: str, **options: object) -> SerialScannerDriver:
        """A driver for ``url``; ``options`` are the keyword arguments of the constructor."""
        return cls(url, **options)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ lifecycle

    @property
    def is_open(self) -> bool:
        """Whether the link is open (``with driver:`` opens it only if not)."""
        return self._head is not None

    @property
    def _link(self) -> SerialLink | None:
        return self._head.link if self._head is not None else None

    def open(self) -> DeviceInfo:
        """Open the link, force terse mode and echo off, drain, read identity and limits."""
        if self._head is not None:
            return self.identify()
        if isinstance(self._port_arg, serial.SerialBase):
            link = SerialLink(self._port_arg, self.timeouts, self.retries)
            self._head = PtuHead(link, "the head")
            self._connect_or_close()
            return self.identify()
        # A head left at link_baud by an earlier session (no power cycle) answers only there.
        rates = list(dict.fromkeys([self.baudrate] + ([self.link_baud] if self.link_baud else [])))
        for i, baud in enumerate(rates):
            port = open_port(self._port_arg, baud, self.timeouts)
            self._head = PtuHead(SerialLink(port, self.timeouts, self.retries), "the head")
            try:
                self._connect_or_close()
                break
            except LateReplyError:
                raise  # the head answers at this rate, only too late
            except DeviceTimeoutError as err:
                if i + 1 == len(rates):
                    raise DeviceTimeoutError(
                        f"no selscan head answers on {self._port_arg} at "
                        f"{' or '.join(map(str, rates))} baud ({err}): check that the head is "
                        f"on and cabled, that the port's rate is the head's (driver option "
                        f"baudrate; a head powers up at {p.HOST_ASSUMES.baud}) and that this port "
                        "is the head's, not another device's"
                    ) from err
                log.info("no answer at %d baud, trying %s", baud, self.link_baud)
        return self.identify()

    def _connect_or_close(self) -> None:
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    def _connect(self) -> None:
        head = self._require_head()
        link = head.link
        link.write(p.encode_command(p.Command("$RX")))  # ends a stream a previous host left
        head.handshake()
        if self.link_baud is not None and int(link.port.baudrate or 0) != self.link_baud:
            self._switch_baud(self.link_baud)
        try:
            identity = link.query(p.Command("$ID"), p.Identity.parse)
        except DeviceFault as err:
            if err.code != p.ErrorCode.UNKNOWN_COMMAND:
                raise
            raise ProtocolError(
                "the device answers the PTU dialect but not the selscan extensions ($ID): it "
                "is a plain pan-tilt; use the 'composite' driver with a separate rangefinder"
            ) from err
        if identity.protocol_version.split(".")[0] != p.PROTOCOL_VERSION.split(".")[0]:
            raise ProtocolError(
                f"the head speaks protocol {identity.protocol_version}, this driver "
                f"{p.PROTOCOL_VERSION}; update selscan or the head's firmware"
            )
        pan, tilt = head.read_axes()
        self._laser_on = link.exchange(p.Command("$LQ")) == "1"
        self._info = DeviceInfo(
            identity.model,
            identity.serial,
            identity.firmware,
            identity.protocol_version,
            pan.info(),
            tilt.info(),
            {"port": str(getattr(link.port, "port", "") or ""), "baud": str(link.port.baudrate)},
            beam_offset_m=self.beam_offset_m,
            timing=head.timing(p.HOST_ASSUMES.settle_s, p.HOST_ASSUMES.measure_s),
            motion_bounds=head.motion_bounds(),
            scan_modes=(STOP_AND_SHOOT, CONTINUOUS),
            scans_columns=True,  # every protocol 1.0 head takes $RS modes 0..7
        )
        log.info("connected to %s %s", identity.model, identity.serial)

    def _switch_baud(self, baud: int) -> None:
        link = self._require_link()
        link.exchange(p.BaudCommand(baud))
        link.set_baudrate(baud)
        link.drain()
        try:
            link.exchange(p.Command("V"))
        except DeviceTimeoutError as err:
            raise DeviceConnectionError(
                f"the head stopped answering after switching to {baud} baud; power-cycle it "
                "(it restarts at its saved rate) and use a lower link_baud"
            ) from err

    def close(self) -> None:
        """Close the link; closing twice is harmless."""
        if self._head is not None:
            self._head.link.close()
            self._head = None

    # ------------------------------------------------------------------ queries

    def _require_head(self) -> PtuHead:
        if self._head is None:
            raise DeviceConnectionError("the driver is not open; call open() or use `with`")
        return self._head

    def _require_link(self) -> SerialLink:
        return self._require_head().link

    def identify(self) -> DeviceInfo:
        """Model, firmware, protocol version, limits and resolution read at connect."""
        self._require_link()
        if self._info is None:
            raise DeviceConnectionError("the driver is not connected")
        return self._info

    def _axes(self) -> tuple[AxisUnits, AxisUnits]:
        return self._require_head().axes

    def device_seconds(self) -> float:
        """The head's clock (``$CK``), seconds since power-up."""
        return self._require_link().query_float("$CK")

    def events(self) -> list[DeviceEvent]:
        """Take the unprompted events (limit hits, faults) seen so far."""
        return self._require_head().events()

    def set_scan(self, settings: ScanSettings) -> DeviceInfo:
        """Set the raster mode, speed and acceleration of the next rasters (both modes).

        The speed and acceleration are checked against ``PL``..``PU`` / ``TL``..``TU`` and
        the acceleration range before anything is sent; the returned description's
        ``timing`` is the one now in force.

        Raises
        ------
        LimitError
            Naming the bound a value breaks.
        """
        head = self._require_head()
        info = self.identify()
        head.set_motion(settings.speed_deg_s, settings.accel_deg_s2)
        self.mode = p.RasterMode(settings.mode_bits)
        self._info = dataclasses.replace(
            info, timing=head.timing(p.HOST_ASSUMES.settle_s, p.HOST_ASSUMES.measure_s)
        )
        return self._info

    # ------------------------------------------------------------------ motion and laser

    def move_to(self, pan_deg: float, tilt_deg: float) -> None:
        """Move both axes and wait until they stand; raises LimitError before sending."""
        head = self._require_head()
        pan, tilt = head.axes
        target = (pan.to_pos(pan_deg, "pan"), tilt.to_pos(tilt_deg, "tilt"))
        head.move(*target, self.timeouts.move_margin_s, skip_unchanged=False)

    def set_laser(self, on: bool) -> None:
        """Switch the laser on or off."""
        self._require_link().exchange(p.Command("$LO" if on else "$LF"))
        self._laser_on = on

    def measure(self) -> Measurement:
        """One measurement at the current pose (switches the laser on if needed)."""
        if not self._laser_on:
            self.set_laser(True)
        value = self._require_link().query(p.Command("$LM"), p.MeasurementValue.parse)
        no_return = value.range_units == 0 or value.flags & int(SampleFlags.NO_RETURN)
        range_m = float("nan") if no_return else value.range_units * p.RANGE_UNIT_M
        strength = int(strength_from_device(value.strength, p.WIRE_STRENGTH_FULL_SCALE))
        return Measurement(range_m, strength, value.flags)

    def points(self, block: SampleBlock) -> npt.NDArray[np.float64]:
        """Scanner-frame points (n, 3) of ``block`` in metres; NaN rows for no return."""
        return points_from_polar(block.pan_deg, block.tilt_deg, block.range_m, self.beam_offset_m)

    # ------------------------------------------------------------------ stopping

    def abort(self) -> None:
        """Stop a running raster stream (from the consumer's thread or another one)."""
        self._abort.set()

    def safe_stop(self) -> None:
        """Halt the axes and switch the laser off; best effort, never raises."""
        if self._head is not None and self._head.halt(p.Command("$LF"), max_s=0.5):
            self._laser_on = False

    # ------------------------------------------------------------------ raster

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        """Scan ``window`` from row ``start_row`` on, yielding one block per whole row.

        Raises
        ------
        LimitError
            Before anything is sent, if the window leaves the travel limits.
        DeviceFault
            If the head ends the stream early (halt, limit, laser fault); rows received
            before that have been yielded.
        ProtocolError
            If the link stays too corrupt to make progress after ``max_resumes`` resumes.
        """
        pan, tilt = self._axes()
        command = plan_raster(window, pan, tilt, self.mode, start_row)
        self._abort.clear()
        return self._rows(command)

    def _rows(self, command: p.RasterCommand) -> Generator[SampleBlock, None, None]:
        if not self._laser_on:
            self.set_laser(True)
        next_row = command.start_row
        stalled = reconnects = 0
        resumes_before = self.resumes
        while next_row < command.lines:
            stream: RasterStream | None = None
            try:
                if self.resumes > resumes_before:
                    self._refresh_state()
                stream = self._open_stream(command, next_row)
                yield from stream.rows()
                stream.stop()
            except GeneratorExit:
                self._stop_quietly(stream)
                raise
            except DeviceConnectionError as err:
                next_row = stream.next_row if stream is not None else next_row
                if reconnects >= self.max_reconnects or not isinstance(self._port_arg, str):
                    raise
                reconnects += 1
                self._reconnect(err)
                continue
            except BaseException as err:
                if isinstance(err, DeviceFault) and err.code in _LASER_DOWN:
                    self._laser_on = False  # so the next raster switches it on again
                self._stop_quietly(stream)
                raise
            progressed = stream.next_row > next_row
            next_row = stream.next_row
            if self._abort.is_set():
                return
            if stream.end is not None and not stream.broken:
                self._check_end(stream)
                if next_row >= command.lines:
                    return
            stalled = 0 if progressed else stalled + 1
            if stalled > self.max_resumes:
                raise ProtocolError(
                    f"the raster made no progress after {self.max_resumes} resumes at row "
                    f"{next_row} ({stream.broken or 'stream ended early'}); the link is too "
                    "noisy: check the cable or lower the baud rate"
                )
            self.resumes += 1
            log.warning("resuming the raster at row %d: %s", next_row, stream.broken)

    def _open_stream(self, command: p.RasterCommand, row: int) -> RasterStream:
        timeouts = (self._row_timeout_s(command, first=True), self._row_timeout_s(command, False))
        return RasterStream(self._require_link(), command, row, self._axes(), timeouts, self._abort)

    def _stop_quietly(self, stream: RasterStream | None) -> None:
        """End a stream on the way out of an error; the original error wins."""
        if stream is None or not stream.active or self._link is None:
            return
        try:
            stream.stop()
        except ScannerError as err:
            log.warning("could not end the raster stream cleanly: %s", err)

    def _refresh_state(self) -> None:
        """Re-read laser and axes before resuming: the head may have been reset meanwhile."""
        head = self._require_head()
        if head.link.exchange(p.Command("$LQ")) != "1":
            log.warning(
                "the laser was off when resuming (the head was reset?); setting its speeds and "
                "accelerations again and switching it on"
            )
            head.restore_motion()
            self.set_laser(True)
        else:
            self._laser_on = True
        head.read_position()

    def _reconnect(self, cause: ScannerError) -> None:
        """Reopen a lost link (same URL) and bring the head back to terse, echo-off, laser on.

        Tries the rate the link last ran at, then the power-up rate (switching to
        ``link_baud`` again), until ``timeouts.reconnect_s`` has passed.
        """
        url = str(self._port_arg)
        head = self._require_head()
        rates = [head.link.baudrate or self.baudrate, self.baudrate]
        log.warning("link to %s lost during a raster (%s); reconnecting", url, cause)

        def restore(baud: int) -> None:
            head.link.write(p.encode_command(p.Command("$RX")))
            head.handshake()
            if self.link_baud is not None and baud != self.link_baud:
                self._switch_baud(self.link_baud)
            self._refresh_state()

        try:
            head.reconnect(
                lambda baud: open_port(url, baud, self.timeouts),
                rates,
                restore,
                where=url,
                cause=cause,
            )
        except DeviceConnectionError:
            self._head = None
            raise
        self.reconnects += 1

    def _check_end(self, stream: RasterStream) -> None:
        end, next_row = stream.end, stream.next_row
        if end is None or end.status == p.EndStatus.COMPLETE:
            return
        reason = _END_TEXT.get(end.status, f"status {end.status}")
        if end.status == p.EndStatus.LASER_FAULT:
            self._laser_on = False
        raise DeviceFault(
            f"the head ended the raster early: {reason}; rows {stream.command.start_row}.."
            f"{next_row - 1} were received, resume with start_row={next_row}"
        )

    def _row_timeout_s(self, command: p.RasterCommand, first: bool) -> float:
        cols = command.per_line
        head = self._require_head()
        motion = head.motion
        if command.by_columns:  # a line sweeps the tilt; the next one is a pan step away
            step, speed = command.tilt_step, motion.tilt_speed
            along = (0, command.tilt_stop - command.tilt_start)
            across = (command.pan_step, 0)
        else:
            step, speed = command.pan_step, motion.pan_speed
            along = (command.pan_stop - command.pan_start, 0)
            across = (0, command.tilt_step)
        if command.mode & p.RasterMode.CONTINUOUS:
            interval = max(step / speed, p.HOST_ASSUMES.measure_s)
            row_s = cols * interval
        else:
            one_step = (0, step) if command.by_columns else (step, 0)
            per_point = motion.move_s(*one_step) + p.HOST_ASSUMES.settle_s
            row_s = cols * (per_point + p.HOST_ASSUMES.measure_s)
        row_s += motion.move_s(along[0] + across[0], along[1] + across[1])
        if first:
            start = (command.pan_start - head.pos[0], command.tilt_start - head.pos[1])
            row_s += motion.move_s(*start)
        frame_bytes = cols * p.RECORD_SIZE + 28 * (cols // p.MAX_SAMPLES_PER_FRAME + 1)
        link_s = frame_bytes * 10.0 / max(head.link.baudrate, 9600)
        return row_s + link_s + self.timeouts.frame_margin_s
