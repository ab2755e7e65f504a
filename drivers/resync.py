"""Start-byte resynchronisation shared by the binary decoders: LWNX packets and raster frames.

Both binary streams follow LightWare's rule: a unit is a start byte, a header that announces
the payload length, the payload and a CRC-16/XMODEM trailer (LE) over everything before it.
A decoder must not trust the start byte: it accepts a unit only when the header is sane, the
CRC matches and the payload decodes, and otherwise drops that start byte and searches again.
Every dropped byte is counted, never silently lost.

Pure and I/O free; neither protocol module depends on the other through it.
"""

from __future__ import annotations

import binascii
import struct
from abc import ABC, abstractmethod
from typing import ClassVar, Final, Generic, TypeVar

UnitT = TypeVar("UnitT")

CRC: Final = struct.Struct("<H")


def crc16_xmodem(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0, no reflection): ``b"123456789"`` gives 0x31C3."""
    return binascii.crc_hqx(data, crc)


class StartByteDecoder(ABC, Generic[UnitT]):
    """Incremental decoder of start byte | header | payload | CRC-16/XMODEM units.

    A subclass names its start byte and header size and says where a header's unit ends
    (:meth:`_unit_end`) and how a checked unit decodes (:meth:`_decode_unit`); the search,
    the CRC check and the counting live here once.
    """

    START_BYTE: ClassVar[int]
    HEADER_SIZE: ClassVar[int]

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.dropped_bytes = 0
        self.crc_errors = 0

    def feed(self, data: bytes | bytearray | memoryview) -> None:
        """Append received bytes."""
        self._buffer += data

    @abstractmethod
    def _unit_end(self, buffer: bytearray) -> int | None:
        """Offset of the CRC for the header at ``buffer[0]``, or None if that header is not sane."""

    @abstractmethod
    def _decode_unit(self, buffer: bytearray, end: int) -> UnitT | None:
        """The unit in ``buffer[:end]`` (CRC already checked), or None if its payload is invalid."""

    def _next_unit(self) -> UnitT | None:
        """The next valid unit, or None until more bytes arrive."""
        buffer = self._buffer
        while True:
            start = buffer.find(self.START_BYTE)
            if start < 0:
                self._drop(len(buffer))
                return None
            self._drop(start)
            if len(buffer) < self.HEADER_SIZE:
                return None
            end = self._unit_end(buffer)
            if end is None:
                self._drop(1)
                continue
            if len(buffer) < end + CRC.size:
                return None
            (crc,) = CRC.unpack_from(buffer, end)
            if crc != crc16_xmodem(buffer[:end]):
                self.crc_errors += 1
                self._drop(1)
                continue
            unit = self._decode_unit(buffer, end)
            if unit is None:
                self._drop(1)
                continue
            del buffer[: end + CRC.size]
            return unit

    def _drop(self, count: int) -> None:
        if count:
            del self._buffer[:count]
            self.dropped_bytes += count
