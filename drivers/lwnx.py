"""LightWare LWNX packet codec (LW20/SF20 family), pure and I/O free.

The framing of LightWare's binary serial protocol, as its public documentation describes it
(``LightWare-Optoelectronics/LW20-docs``: ``serial.md``, ``commands.md``,
``command_detail.md``)::

    0xAA | flags u16 LE | id u8 | data[N] | crc u16 LE

``flags`` holds the payload length (the id byte plus the data, 1..1023) in bits 15..6 and the
write bit in bit 0. The CRC is CRC-16-CCITT 0x1021 with init 0 (XMODEM) over every byte before
it. A request is answered by a response with the same id; streaming packets arrive unasked.
The host must check the length and the CRC, not trust the start byte.

Shared by :mod:`drivers.composite` (host) and the emulator (device).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import Final

from drivers.resync import CRC, StartByteDecoder, crc16_xmodem

START_BYTE: Final = 0xAA
MAX_PAYLOAD: Final = 1023  # id + data
_HEAD = struct.Struct("<BHB")  # start, flags, id


class Command(enum.IntEnum):
    """LW20 command ids used here (``commands.md``)."""

    PRODUCT_NAME = 0
    HARDWARE_VERSION = 1
    FIRMWARE_VERSION = 2
    SERIAL_NUMBER = 3
    TEXT_MESSAGE = 7
    DISTANCE_OUTPUT = 27
    STREAM = 30
    DISTANCE_DATA = 44
    LASER_FIRING = 50
    BAUD_RATE = 90
    MEASUREMENT_MODE = 93


class DistanceOutput(enum.IntFlag):
    """Bits of command 27: which int16 fields command 44 carries, in bit order."""

    FIRST_RAW_CM = 1 << 0
    FIRST_CLOSEST_CM = 1 << 1
    FIRST_MEDIAN_CM = 1 << 2
    FIRST_FURTHEST_CM = 1 << 3
    FIRST_STRENGTH_PCT = 1 << 4
    LAST_RAW_CM = 1 << 5
    LAST_CLOSEST_CM = 1 << 6
    LAST_MEDIAN_CM = 1 << 7
    LAST_FURTHEST_CM = 1 << 8
    LAST_STRENGTH_PCT = 1 << 9
    BACKGROUND_NOISE = 1 << 10


# Baud rate codes of command 90.
BAUD_CODES: Final = {0: 9600, 1: 19200, 2: 38400, 3: 57600, 4: 115200, 5: 230400}
BAUD_CODES_FAST: Final = {6: 460800, 7: 921600}


@dataclass(frozen=True)
class Packet:
    """One LWNX packet: command id, data bytes and the write flag."""

    command: int
    data: bytes = b""
    write: bool = False


def encode_packet(packet: Packet) -> bytes:
    """The bytes of ``packet``.

    Raises
    ------
    ValueError
        If the data do not fit the 10-bit length field or the id is not a byte.
    """
    length = 1 + len(packet.data)
    if length > MAX_PAYLOAD or not 0 <= packet.command <= 0xFF:
        raise ValueError(f"LWNX payload must be 1..{MAX_PAYLOAD} bytes with a byte-sized id")
    flags = (length << 6) | (1 if packet.write else 0)
    body = _HEAD.pack(START_BYTE, flags, packet.command) + packet.data
    return body + CRC.pack(crc16_xmodem(body))


def read_request(command: int) -> bytes:
    """A read request for ``command`` (no data)."""
    return encode_packet(Packet(command))


def write_request(command: int, data: bytes) -> bytes:
    """A write request for ``command``."""
    return encode_packet(Packet(command, data, write=True))


class PacketDecoder(StartByteDecoder[Packet]):
    """Incremental LWNX decoder: resync on 0xAA, sane length, valid CRC, dropped bytes counted."""

    START_BYTE = START_BYTE
    HEADER_SIZE = _HEAD.size

    def decode(self, data: bytes = b"") -> list[Packet]:
        """Append ``data`` and return every complete valid packet."""
        self.feed(data)
        packets: list[Packet] = []
        while (packet := self.next_packet()) is not None:
            packets.append(packet)
        return packets

    def next_packet(self) -> Packet | None:
        """The next valid packet, or None until more bytes arrive."""
        return self._next_unit()

    def _unit_end(self, buffer: bytearray) -> int | None:
        flags: int = _HEAD.unpack_from(buffer)[1]
        length = flags >> 6
        if not 1 <= length <= MAX_PAYLOAD or flags & 0x3E:
            return None  # reserved bits set or an impossible length: not a packet
        return 3 + length

    def _decode_unit(self, buffer: bytearray, end: int) -> Packet:
        _, flags, command = _HEAD.unpack_from(buffer)
        return Packet(command, bytes(buffer[_HEAD.size : end]), bool(flags & 1))


def parse_text(data: bytes) -> str:
    """A null-terminated string field (product name, serial number)."""
    return data.split(b"\x00", 1)[0].decode("ascii", errors="replace")


def format_text(text: str, size: int = 16) -> bytes:
    """A null-terminated, zero-padded string field of ``size`` bytes."""
    raw = text.encode("ascii")[: size - 1]
    return raw + b"\x00" * (size - len(raw))


def parse_firmware(data: bytes) -> str:
    """Command 2's four bytes (patch, minor, major, reserved) as ``major.minor.patch``."""
    if len(data) < 3:
        raise ValueError(f"firmware version needs 4 bytes, got {len(data)}")
    return f"{data[2]}.{data[1]}.{data[0]}"


def distance_fields(output: int) -> list[DistanceOutput]:
    """The fields command 44 carries for a command-27 ``output`` mask, in wire order."""
    return [bit for bit in DistanceOutput if output & bit]


def parse_distance(data: bytes, output: int) -> dict[DistanceOutput, int]:
    """Command 44's int16 fields by name; raises ValueError on a length mismatch."""
    fields = distance_fields(output)
    if len(data) != 2 * len(fields):
        raise ValueError(
            f"distance data of {len(data)} bytes does not match output mask {output:#x}"
        )
    values = struct.unpack(f"<{len(fields)}h", data)
    return dict(zip(fields, values, strict=True))


def format_distance(values: dict[DistanceOutput, int], output: int) -> bytes:
    """Command 44's data for the fields of ``output`` (missing fields are 0)."""
    fields = distance_fields(output)
    return struct.pack(f"<{len(fields)}h", *(values.get(f, 0) for f in fields))
