"""A composite scanner: a FLIR-PTU-dialect pan-tilt on one port, an LWNX rangefinder on another.

The second in-tree driver, proof that the controller does not care which head it drives. The
pan-tilt speaks only the plain PTU dialect (no ``$`` extensions), so it works with a real FLIR
PTU; the rangefinder is a LightWare LW20/SF20 speaking LWNX (:mod:`drivers.lwnx`). Rasters
are stop-and-shoot on the host: move, wait ``settle_s`` for a fresh reading, read command 44.

There is no device clock on either unit: :meth:`CompositeScannerDriver.device_seconds` is the
host's monotonic time since :meth:`open`. The LW20 reports whole centimetres; a distance of 0
or less is taken as "no return" (the LW20 documents lost-signal handling only as a counter).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Generator, Iterator

import numpy as np
import serial

from drivers import lwnx
from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceTimeoutError,
    LimitError,
    ProtocolError,
    escape_device_text,
)
from drivers.interface import (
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
from drivers.serial_link import DeviceEvent, SerialLink, Timeouts, open_port
from selscan.windows import ColumnWindow, ScanWindow

log = logging.getLogger(__name__)

_OUTPUT = lwnx.DistanceOutput.FIRST_RAW_CM | lwnx.DistanceOutput.FIRST_STRENGTH_PCT


class LwnxRangefinder:
    """An LW20-family rangefinder on a serial link, request/response only (no streaming)."""

    def __init__(self, link: SerialLink, connect_attempts: int = 8) -> None:
        self.link = link
        self.connect_attempts = connect_attempts
        self._decoder = lwnx.PacketDecoder()
        # Responses still owed to requests that timed out, by command id: a late distance
        # must never be taken for the next point's (one response per request, in order).
        self._owed: Counter[int] = Counter()
        self._answered = False  # whether the rangefinder has answered on this link

    def _resync(self) -> None:
        """Wait up to two query timeouts for owed responses and drop them; then forget the rest.

        Not before the rangefinder has answered once: an LW20 ignores its first request.
        """
        deadline = self.link.clock() + 2 * self.link.timeouts.query_s
        while self._owed and self._answered and self.link.clock() < deadline:
            packet = self._decoder.next_packet()
            if packet is None:
                self._decoder.feed(self.link.read_chunk())
            elif self._owed[packet.command] > 0:
                self._owed[packet.command] -= 1
                self._owed += Counter()  # drops ids no longer owed
                log.warning("dropped a late LWNX response to command %d", packet.command)
        self._owed.clear()

    def request(self, command: int, data: bytes = b"", *, write: bool = False) -> lwnx.Packet:
        """Send a request and return the response with the same id (retried on timeout)."""
        raw = lwnx.encode_packet(lwnx.Packet(command, data, write))
        attempts = 1 + self.link.retries
        for attempt in range(attempts):
            self._resync()
            self.link.write(raw)
            deadline = self.link.clock() + self.link.timeouts.query_s
            while self.link.clock() < deadline:
                packet = self._decoder.next_packet()
                if packet is None:
                    self._decoder.feed(self.link.read_chunk())
                    continue
                if packet.command == command:
                    self._answered = True
                    return packet
                log.debug("ignoring LWNX packet %d while waiting for %d", packet.command, command)
            self._owed[command] += 1
            log.warning("LWNX request %d unanswered (%d/%d)", command, attempt + 1, attempts)
        raise DeviceTimeoutError(
            f"the rangefinder did not answer LWNX command {command}; check its port, baud "
            "rate (LW20 default 115200) and power"
        )

    def connect(self) -> tuple[str, str, str]:
        """Wake the LWNX interface and read product name, serial number and firmware.

        The LW20 ignores the first serial command and the first LWNX request, so the product
        name is requested until it answers (LightWare's documented connection procedure).
        """
        for _ in range(self.connect_attempts):
            try:
                name = lwnx.parse_text(self._once(lwnx.Command.PRODUCT_NAME).data)
                break
            except DeviceTimeoutError:
                continue
        else:
            raise DeviceTimeoutError(
                f"no LWNX rangefinder answered after {self.connect_attempts} product-name "
                "requests; check the rangefinder URL and baud rate"
            )
        serial_no = lwnx.parse_text(self.request(lwnx.Command.SERIAL_NUMBER).data)
        firmware = lwnx.parse_firmware(self.request(lwnx.Command.FIRMWARE_VERSION).data)
        self.request(lwnx.Command.STREAM, (0).to_bytes(4, "little"), write=True)
        self.request(lwnx.Command.DISTANCE_OUTPUT, int(_OUTPUT).to_bytes(4, "little"), write=True)
        return name, serial_no, firmware

    def _once(self, command: int) -> lwnx.Packet:
        retries, self.link.retries = self.link.retries, 0
        try:
            return self.request(command)
        finally:
            self.link.retries = retries

    def set_laser(self, on: bool) -> None:
        """Command 50: enable or disable laser firing."""
        self.request(lwnx.Command.LASER_FIRING, bytes([1 if on else 0]), write=True)

    def measure(self) -> Measurement:
        """Command 44: the latest first-return distance and strength."""
        data = self.request(lwnx.Command.DISTANCE_DATA).data
        try:
            fields = lwnx.parse_distance(data, int(_OUTPUT))
        except ValueError as err:
            raise ProtocolError(f"unexpected LWNX distance data: {err}") from err
        cm = fields[lwnx.DistanceOutput.FIRST_RAW_CM]
        strength = int(strength_from_device(fields[lwnx.DistanceOutput.FIRST_STRENGTH_PCT], 100))
        if cm <= 0:
            return Measurement(float("nan"), strength, int(SampleFlags.NO_RETURN))
        return Measurement(cm / 100.0, strength, int(SampleFlags.VALID))


class CompositeScannerDriver(ContextManagedDriver):
    """PTU-dialect pan-tilt (``url``) plus LWNX rangefinder (``rangefinder``) as one scanner.

    Parameters
    ----------
    url
        The pan-tilt's pyserial URL or device path, or an open ``serial.SerialBase``.
    rangefinder
        The rangefinder's URL, path or open port.
    baudrate, rangefinder_baudrate
        Port rates at open (115200 both; a PTU-D46 ships at 9600: pass ``baudrate=9600``).
    settle_s
        Wait after each move before reading, so the rangefinder's reading is fresh (an LW20
        updates at 48 to 388 Hz).
    serpentine
        Run odd rows backwards in rasters.
    beam_offset_m
        The beam origin's offset from the axes' crossing in the head frame (metres).
    """

    def __init__(
        self,
        url: str | serial.SerialBase,
        *,
        rangefinder: str | serial.SerialBase,
        baudrate: int = 115200,
        rangefinder_baudrate: int = 115200,
        settle_s: float = 0.025,
        serpentine: bool = False,
        beam_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        timeouts: Timeouts | None = None,
        retries: int = 2,
    ) -> None:
        self._ports = (url, rangefinder)
        self._bauds = (baudrate, rangefinder_baudrate)
        self.settle_s = settle_s
        self.serpentine = serpentine
        x, y, z = (float(v) for v in beam_offset_m)
        self.beam_offset_m = (x, y, z)
        self.timeouts = timeouts or Timeouts()
        self.retries = retries
        self._ptu: PtuHead | None = None
        self._rf: LwnxRangefinder | None = None
        self._info: DeviceInfo | None = None
        self._laser_on = False
        self._opened_at = 0.0
        self._abort = threading.Event()

    # ------------------------------------------------------------------ lifecycle

    @property
    def is_open(self) -> bool:
        """Whether :meth:`open` has run and :meth:`close` has not (``with`` opens only then)."""
        return self._ptu is not None

    def _link(self, index: int) -> SerialLink:
        port = self._ports[index]
        if not isinstance(port, serial.SerialBase):
            port = open_port(port, self._bauds[index], self.timeouts)
        return SerialLink(port, self.timeouts, self.retries)

    def open(self) -> DeviceInfo:
        """Open both ports, set the PTU terse with echo off, wake the rangefinder, identify."""
        if self._ptu is not None:
            return self.identify()
        try:
            self._ptu = PtuHead(self._link(0))
            self._rf = LwnxRangefinder(self._link(1))
            self._connect(self._ptu, self._rf)
        except BaseException:
            self.close()
            raise
        self._opened_at = time.monotonic()
        return self.identify()

    def _connect(self, ptu: PtuHead, rf: LwnxRangefinder) -> None:
        ptu.handshake()
        pan, tilt = ptu.read_axes()
        version = ptu.link.exchange(p.Command("V"))
        name, serial_no, firmware = rf.connect()
        rf.set_laser(False)
        # Both units' texts reach terminals and manifests: no raw control bytes in them.
        version, name = escape_device_text(version), escape_device_text(name)
        serial_no, firmware = escape_device_text(serial_no), escape_device_text(firmware)
        self._info = DeviceInfo(
            model=f"PTU + {name}",
            serial=serial_no,
            firmware=f"PTU {version}; {name} {firmware}",
            protocol_version="PTU+LWNX",
            pan=pan.info(),
            tilt=tilt.info(),
            extra={"ptu_version": version, "rangefinder": name},
            beam_offset_m=self.beam_offset_m,
            # No timing: a shot's time is the host's round trips to the rangefinder, which
            # neither unit reports (and the device clock is the host's).
            timing=None,
            motion_bounds=ptu.motion_bounds(),
            scan_modes=(STOP_AND_SHOOT,),
        )

    def close(self) -> None:
        """Close both ports; closing twice is harmless."""
        for link in (self._ptu.link if self._ptu else None, self._rf.link if self._rf else None):
            if link is not None:
                link.close()
        self._ptu = None
        self._rf = None

    # ------------------------------------------------------------------ queries

    def _require(self) -> tuple[PtuHead, LwnxRangefinder, AxisUnits, AxisUnits]:
        if self._ptu is None or self._rf is None:
            raise DeviceConnectionError("the driver is not open; call open() or use `with`")
        pan, tilt = self._ptu.axes
        return self._ptu, self._rf, pan, tilt

    def identify(self) -> DeviceInfo:
        """Both units' identity, the PTU's limits and resolution."""
        self._require()
        if self._info is None:
            raise DeviceConnectionError("the driver is not connected")
        return self._info

    def device_seconds(self) -> float:
        """Host monotonic seconds since open (neither unit has a clock)."""
        self._require()
        return time.monotonic() - self._opened_at

    def events(self) -> list[DeviceEvent]:
        """Take the PTU's unprompted limit events seen so far."""
        return self._require()[0].events()

    def set_scan(self, settings: ScanSettings) -> DeviceInfo:
        """Stop-and-shoot only; sets serpentine order and the PTU's speed and acceleration.

        Raises
        ------
        LimitError
            For continuous mode (the host triggers every shot), or a speed or acceleration
            outside the PTU's bounds.
        """
        ptu = self._require()[0]
        if settings.mode != STOP_AND_SHOOT:
            raise LimitError(
                f"the composite scanner scans stop-and-shoot only (its host triggers every "
                f'shot), not {settings.mode}: set [scan] mode = "stop_and_shoot"'
            )
        ptu.set_motion(settings.speed_deg_s, settings.accel_deg_s2)
        self.serpentine = settings.serpentine
        return self.identify()

    # ------------------------------------------------------------------ motion and laser

    def _move_pos(self, pan_pos: int, tilt_pos: int) -> None:
        ptu = self._require()[0]
        ptu.move(pan_pos, tilt_pos, self.timeouts.move_margin_s, skip_unchanged=True)

    def move_to(self, pan_deg: float, tilt_deg: float) -> None:
        """Move both axes and wait; raises LimitError before sending."""
        _, _, pan, tilt = self._require()
        self._move_pos(pan.to_pos(pan_deg, "pan"), tilt.to_pos(tilt_deg, "tilt"))

    def set_laser(self, on: bool) -> None:
        """Enable or disable the rangefinder's laser."""
        self._require()[1].set_laser(on)
        self._laser_on = on

    def measure(self) -> Measurement:
        """One reading at the current pose, after ``settle_s``."""
        rf = self._require()[1]
        if not self._laser_on:
            self.set_laser(True)
        if self.settle_s > 0:
            time.sleep(self.settle_s)
        return rf.measure()

    # ------------------------------------------------------------------ stopping

    def abort(self) -> None:
        """Stop a running raster after the current point."""
        self._abort.set()

    def safe_stop(self) -> None:
        """Halt the PTU and switch the laser off; best effort, never raises."""
        if self._ptu is not None:
            self._ptu.halt(max_s=0.3)
        if self._rf is not None:
            try:
                self._rf.link.write(lwnx.write_request(lwnx.Command.LASER_FIRING, b"\x00"))
                self._laser_on = False
            except Exception as err:  # idem for the rangefinder
                log.warning("safe stop could not reach the rangefinder: %s", err)

    # ------------------------------------------------------------------ raster

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        """Stop-and-shoot raster of ``window`` from ``start_row``, one block per row.

        Raises LimitError before anything moves if the window leaves the limits.
        """
        _, _, pan, tilt = self._require()
        mode = p.RasterMode.SERPENTINE if self.serpentine else p.RasterMode.STOP_AND_SHOOT
        if isinstance(window, ColumnWindow):  # point by point, rows scan the same poses
            window = window.as_rows()
        command = plan_raster(window, pan, tilt, mode, start_row)
        self._abort.clear()
        return self._rows(command, pan, tilt)

    def _rows(
        self, command: p.RasterCommand, pan: AxisUnits, tilt: AxisUnits
    ) -> Generator[SampleBlock, None, None]:
        cols = command.cols
        pan_pos = command.pan_start + command.pan_step * np.arange(cols, dtype=np.int64)
        for row in range(command.start_row, command.rows):
            tilt_pos = command.tilt_start + row * command.tilt_step
            order = range(cols - 1, -1, -1) if self.serpentine and row % 2 else range(cols)
            range_m = np.full(cols, np.nan)
            strength = np.zeros(cols, dtype=np.uint16)
            flags = np.zeros(cols, dtype=np.uint16)
            for col in order:
                if self._abort.is_set():
                    return
                self._move_pos(int(pan_pos[col]), tilt_pos)
                shot = self.measure()
                range_m[col], strength[col], flags[col] = shot.range_m, shot.strength, shot.flags
            yield SampleBlock(
                row=np.full(cols, row, dtype=np.int32),
                col=np.arange(cols, dtype=np.int32),
                pan_deg=pan.degrees(pan_pos),
                tilt_deg=np.full(cols, tilt.degree(tilt_pos)),
                range_m=range_m,
                strength=strength,
                flags=flags,
            )
