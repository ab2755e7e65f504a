"""An emulated LightWare LW20-class rangefinder speaking LWNX packets, on its own port.

It plays the second device of the composite driver: a plain PTU points, this laser measures
along the PTU's beam wherever the PTU stands on its own clock (so a host that reads a distance
before the PTU finished moving, i.e. without ``A``, measures along the old direction, as it
would with real hardware). Only the framing comes from :mod:`drivers.lwnx`; what the laser
answers is decided here.

Commands (LW20 ids): 0 product name (``LW20``), 1 hardware version, 2 firmware version,
3 serial number, 27 distance output mask (u32), 30 stream (u32: 0 off, 5 distance packets),
44 distance data (int16 fields chosen by the mask: centimetres, strength in percent; -1 cm
for no return), 50 laser firing (u8), 90 baud rate code (u8; the reply goes out at the old
rate), 93 measurement mode (u8 1..8: 388/mode readings per second). An unknown id or a
malformed write is answered with a UTF-8 text message packet (id 7), like the LW20's own
diagnostics.
"""

from __future__ import annotations

import struct

import numpy as np

from drivers.lwnx import (
    BAUD_CODES,
    BAUD_CODES_FAST,
    Command,
    DistanceOutput,
    Packet,
    PacketDecoder,
    encode_packet,
    format_distance,
    format_text,
)
from sim_device.device import EmulatedScanner
from sim_device.raster import ShotSource

NO_RETURN_CM = -1
BASE_RATE_HZ = 388.0
DEFAULT_OUTPUT = int(DistanceOutput.FIRST_RAW_CM | DistanceOutput.FIRST_STRENGTH_PCT)
STREAM_DISTANCE = 5
FIRMWARE = bytes([4, 6, 1, 0])  # 1.6.4: patch, minor, major, reserved
_ALL_BAUDS = {**BAUD_CODES, **BAUD_CODES_FAST}


class EmulatedLwnxRangefinder:
    """The LWNX laser; sans-I/O like :class:`EmulatedScanner` (see the module docstring).

    Parameters
    ----------
    laser : ShotSource
        Shoots rays into the world.
    ptu : EmulatedScanner
        The pan-tilt unit whose beam the laser follows.
    serial : str
        What command 3 returns.
    """

    def __init__(
        self, laser: ShotSource, ptu: EmulatedScanner, serial: str = "LW20-EMU-01"
    ) -> None:
        self.laser = laser
        self.ptu = ptu
        self.serial = serial
        self._decoder = PacketDecoder()
        self._baud = 115200
        self._output = DEFAULT_OUTPUT
        self._stream = 0
        self._firing = True
        self._mode = 1
        self._now = 0.0

    @property
    def baud(self) -> int:
        """The UART's baud rate now."""
        return self._baud

    @property
    def device_seconds(self) -> float:
        """Time spent measuring since power-up."""
        return self._now

    @property
    def streaming(self) -> bool:
        """Whether distance packets stream unasked (command 30 set to 5)."""
        return self._stream == STREAM_DISTANCE

    def link_lost(self) -> None:
        """A half-received packet is lost with the link."""
        self._decoder = PacketDecoder()

    def receive(self, data: bytes) -> list[bytes]:
        """Request packets in, response packets out."""
        out: list[bytes] = []
        for packet in self._decoder.decode(data):
            out += self._answer(packet)
        return out

    def pump(self) -> list[bytes]:
        """One streamed distance packet (one measurement period of device time)."""
        if not self.streaming:
            return []
        return [self._packet(Command.DISTANCE_DATA, self._distance())]

    # ------------------------------------------------------------------ internals
    def _packet(self, command: int, data: bytes) -> bytes:
        return encode_packet(Packet(command, data))

    def _message(self, text: str) -> list[bytes]:
        return [self._packet(Command.TEXT_MESSAGE, text.encode("ascii")[:200] + b"\x00")]

    def _answer(self, packet: Packet) -> list[bytes]:
        cid = packet.command
        if packet.write:
            return self._write(cid, packet.data)
        value = self._read(cid)
        if value is None:
            return self._message(f"unknown command {cid}")
        return [self._packet(cid, value)]

    def _read(self, cid: int) -> bytes | None:
        readers = {
            Command.PRODUCT_NAME: lambda: format_text("LW20"),
            Command.HARDWARE_VERSION: lambda: struct.pack("<I", 11),
            Command.FIRMWARE_VERSION: lambda: FIRMWARE,
            Command.SERIAL_NUMBER: lambda: format_text(self.serial),
            Command.DISTANCE_OUTPUT: lambda: struct.pack("<I", self._output),
            Command.STREAM: lambda: struct.pack("<I", self._stream),
            Command.DISTANCE_DATA: self._distance,
            Command.LASER_FIRING: lambda: bytes([int(self._firing)]),
            Command.BAUD_RATE: lambda: bytes([_code_of(self._baud)]),
            Command.MEASUREMENT_MODE: lambda: bytes([self._mode]),
        }
        reader = readers.get(cid)  # type: ignore[call-overload]
        return None if reader is None else bytes(reader())

    def _write(self, cid: int, data: bytes) -> list[bytes]:
        try:
            if cid == Command.DISTANCE_OUTPUT:
                (self._output,) = struct.unpack("<I", data)
                self._output &= (1 << len(DistanceOutput)) - 1
            elif cid == Command.STREAM:
                (value,) = struct.unpack("<I", data)
                if value not in (0, STREAM_DISTANCE):
                    return self._message(f"stream {value} not supported (0 or 5)")
                self._stream = value
            elif cid == Command.LASER_FIRING:
                self._firing = _one_byte(data) != 0
            elif cid == Command.MEASUREMENT_MODE:
                mode = _one_byte(data)
                if not 1 <= mode <= 8:
                    return self._message(f"measurement mode {mode} not in 1..8")
                self._mode = mode
            elif cid == Command.BAUD_RATE:
                code = _one_byte(data)
                if code not in _ALL_BAUDS:
                    return self._message(f"baud rate code {code} not in 0..7")
                reply = [self._packet(cid, bytes([code]))]
                self._baud = _ALL_BAUDS[code]  # after the reply, as a UART would
                return reply
            else:
                return self._message(f"command {cid} is not writable")
        except (struct.error, ValueError) as err:
            return self._message(f"bad data for command {cid}: {err}")
        value = self._read(cid)
        return [self._packet(cid, value or b"")]

    def _distance(self) -> bytes:
        """Measure once along the PTU's beam at the PTU's present pose."""
        self._now += 1.0 / (BASE_RATE_HZ / self._mode)
        pan = self.ptu.pan.position_at(self.ptu.device_seconds)
        tilt = self.ptu.tilt.position_at(self.ptu.device_seconds)
        cm, pct = NO_RETURN_CM, 0
        if self._firing:
            shots = self.laser.measure(
                pan,
                tilt,
                self.ptu.pan.config.resolution_arcsec,
                self.ptu.tilt.config.resolution_arcsec,
            )
            if np.isfinite(shots.range_m[0]):
                cm = min(round(float(shots.range_m[0]) * 100.0), 32767)
                pct = round(float(shots.strength[0]) * 100.0 / 65535.0)
        values: dict[DistanceOutput, int] = {}
        for field in DistanceOutput:
            name = field.name or ""
            values[field] = pct if "STRENGTH" in name else 0 if "NOISE" in name else cm
        return format_distance(values, self._output)


def _one_byte(data: bytes) -> int:
    if len(data) != 1:
        raise ValueError(f"expected 1 byte, got {len(data)}")
    return data[0]


def _code_of(baud: int) -> int:
    return next(code for code, rate in _ALL_BAUDS.items() if rate == baud)
