"""Binary raster frames of the selscan head and their CRC (docs/protocol.md section 6).

Part of the wire codec re-exported by :mod:`drivers.protocol`.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt

from drivers.resync import CRC, StartByteDecoder, crc16_xmodem
from drivers.wire_replies import printable_ascii
from drivers.wire_units import MAX_RANGE_UNITS

# --------------------------------------------------------------------------------------------
# Binary raster frames
# --------------------------------------------------------------------------------------------

START_BYTE: Final = 0xAA
HEADER = struct.Struct("<BHBH")  # start, payload length, type, sequence number
SAMPLE_HEADER = struct.Struct("<HHHHiii")  # scan_id, row, first_col, count, tilt, pan0, dpan
END_PAYLOAD = struct.Struct("<HIHB")  # scan_id, count, next_row, status
EVENT_PAYLOAD = struct.Struct("<HBBi")  # scan_id, code, axis, position
RECORD_SIZE: Final = 5  # range u24, strength u8, flags u8
MAX_SAMPLES_PER_FRAME: Final = 250
MAX_REPLY_TEXT: Final = 128
MAX_PAYLOAD: Final = SAMPLE_HEADER.size + RECORD_SIZE * MAX_SAMPLES_PER_FRAME
FRAME_OVERHEAD: Final = HEADER.size + CRC.size


class FrameType(enum.IntEnum):
    """The type byte of a frame."""

    SAMPLES = 0x01
    END = 0x02
    EVENT = 0x03
    REPLY = 0x04


class EndStatus(enum.IntEnum):
    """Why a raster stream ended (END frame ``status``)."""

    COMPLETE = 0
    ABORTED = 1
    HALTED = 2
    LIMIT = 3
    LASER_FAULT = 4


class EventCode(enum.IntEnum):
    """EVENT frame ``code``; decoders keep unknown codes as plain integers."""

    LIMIT = 1
    LASER_FAULT = 2


class EventAxis(enum.IntEnum):
    """EVENT frame ``axis``."""

    NONE = 0
    PAN = 1
    TILT = 2


def _checked_ints(values: npt.ArrayLike, what: str, top: int) -> npt.NDArray[np.int64]:
    array = np.asarray(values, dtype=np.int64).reshape(-1)
    if array.size and (array.min() < 0 or array.max() > top):
        raise ValueError(f"{what} must be 0..{top}")
    return array


@dataclass(frozen=True, eq=False)
class SampleFrame:
    """A chunk of one raster row: ``count`` consecutive samples in acquisition order.

    Sample ``i`` was taken at pan position ``pan_start + i * pan_step`` and tilt ``tilt_pos``;
    its window column is ``first_col + i`` (``- i`` when ``pan_step`` is negative, i.e. a
    serpentine row run backwards). ``range_units`` (u24, 0.1 mm, 0 = no return),
    ``strength`` (u8) and ``flags`` (u8, :class:`drivers.interface.SampleFlags`) are (count,).
    """

    seq: int
    scan_id: int
    row: int
    first_col: int
    tilt_pos: int
    pan_start: int
    pan_step: int
    range_units: npt.NDArray[np.uint32]
    strength: npt.NDArray[np.uint8]
    flags: npt.NDArray[np.uint8]

    @property
    def count(self) -> int:
        """Samples in this frame."""
        return int(self.range_units.shape[0])

    def columns(self) -> npt.NDArray[np.int32]:
        """Window column of each sample."""
        direction = -1 if self.pan_step < 0 else 1
        return (self.first_col + direction * np.arange(self.count)).astype(np.int32)

    def pan_positions(self) -> npt.NDArray[np.int64]:
        """Pan position of each sample."""
        return self.pan_start + self.pan_step * np.arange(self.count, dtype=np.int64)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SampleFrame):
            return NotImplemented
        heads = (self.seq, self.scan_id, self.row, self.first_col)
        other_heads = (other.seq, other.scan_id, other.row, other.first_col)
        axes = (self.tilt_pos, self.pan_start, self.pan_step)
        other_axes = (other.tilt_pos, other.pan_start, other.pan_step)
        return (
            heads == other_heads
            and axes == other_axes
            and np.array_equal(self.range_units, other.range_units)
            and np.array_equal(self.strength, other.strength)
            and np.array_equal(self.flags, other.flags)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class EndFrame:
    """The last frame of a stream: ``count`` samples sent since ``$RS``, resume row, status."""

    seq: int
    scan_id: int
    count: int
    next_row: int
    status: int


@dataclass(frozen=True)
class EventFrame:
    """An asynchronous event during a stream (a limit hit, a laser fault)."""

    seq: int
    scan_id: int
    code: int
    axis: int
    position: int


@dataclass(frozen=True)
class ReplyFrame:
    """The reply to a command the host sent during a stream: an ASCII line without CR LF."""

    seq: int
    text: str = field(default="*")


Frame = SampleFrame | EndFrame | EventFrame | ReplyFrame


def sample_frame(
    seq: int,
    scan_id: int,
    row: int,
    first_col: int,
    tilt_pos: int,
    pan_start: int,
    pan_step: int,
    range_units: npt.ArrayLike,
    strength: npt.ArrayLike,
    flags: npt.ArrayLike,
) -> SampleFrame:
    """Build a :class:`SampleFrame` from array-likes, checking every record's value range."""
    ranges = _checked_ints(range_units, "range_units", MAX_RANGE_UNITS).astype(np.uint32)
    strengths = _checked_ints(strength, "strength", 255).astype(np.uint8)
    flag_bits = _checked_ints(flags, "flags", 255).astype(np.uint8)
    if not ranges.shape == strengths.shape == flag_bits.shape:
        raise ValueError("range_units, strength and flags must have the same length")
    return SampleFrame(
        seq, scan_id, row, first_col, tilt_pos, pan_start, pan_step, ranges, strengths, flag_bits
    )


def _payload(frame: Frame) -> tuple[FrameType, bytes]:
    if isinstance(frame, SampleFrame):
        count = frame.count
        if count > MAX_SAMPLES_PER_FRAME:
            raise ValueError(f"a frame holds at most {MAX_SAMPLES_PER_FRAME} samples")
        records = np.zeros((count, RECORD_SIZE), dtype=np.uint8)
        ranges = frame.range_units.astype(np.uint32)
        records[:, 0] = ranges & 0xFF
        records[:, 1] = (ranges >> 8) & 0xFF
        records[:, 2] = (ranges >> 16) & 0xFF
        records[:, 3] = frame.strength
        records[:, 4] = frame.flags
        head = SAMPLE_HEADER.pack(
            frame.scan_id,
            frame.row,
            frame.first_col,
            count,
            frame.tilt_pos,
            frame.pan_start,
            frame.pan_step,
        )
        return FrameType.SAMPLES, head + records.tobytes()
    if isinstance(frame, EndFrame):
        body = END_PAYLOAD.pack(frame.scan_id, frame.count, frame.next_row, frame.status)
        return FrameType.END, body
    if isinstance(frame, EventFrame):
        body = EVENT_PAYLOAD.pack(frame.scan_id, frame.code, frame.axis, frame.position)
        return FrameType.EVENT, body
    text = printable_ascii(frame.text, "a REPLY frame's text")  # the host's validity rule
    if not 1 <= len(text) <= MAX_REPLY_TEXT:
        raise ValueError(f"a REPLY frame carries 1..{MAX_REPLY_TEXT} bytes, not {len(text)}")
    return FrameType.REPLY, text


def encode_frame(frame: Frame) -> bytes:
    """The bytes of ``frame``: start, length, type, seq, payload, CRC-16/XMODEM (LE).

    Raises
    ------
    ValueError
        If a field does not fit its wire type (struct.error is re-raised as ValueError), or a
        REPLY frame's text is empty, longer than 128 bytes or not printable 7-bit ASCII.
    """
    try:
        kind, payload = _payload(frame)
        head = HEADER.pack(START_BYTE, len(payload), int(kind), frame.seq)
    except struct.error as err:
        raise ValueError(f"frame field out of range: {err}") from err
    body = head + payload
    return body + CRC.pack(crc16_xmodem(body))


def _length_is_sane(kind: int, length: int) -> bool:
    if kind == FrameType.SAMPLES:
        body = length - SAMPLE_HEADER.size
        return 0 <= body <= RECORD_SIZE * MAX_SAMPLES_PER_FRAME and body % RECORD_SIZE == 0
    if kind == FrameType.END:
        return length == END_PAYLOAD.size
    if kind == FrameType.EVENT:
        return length == EVENT_PAYLOAD.size
    if kind == FrameType.REPLY:
        return 1 <= length <= MAX_REPLY_TEXT
    return False


def _decode_payload(kind: int, seq: int, payload: bytes) -> Frame | None:
    if kind == FrameType.SAMPLES:
        scan_id, row, first_col, count, tilt, pan0, dpan = SAMPLE_HEADER.unpack_from(payload)
        if SAMPLE_HEADER.size + RECORD_SIZE * count != len(payload):
            return None
        records = np.frombuffer(payload, dtype=np.uint8, offset=SAMPLE_HEADER.size)
        records = records.reshape(count, RECORD_SIZE)
        ranges: npt.NDArray[np.uint32] = (
            records[:, 0].astype(np.uint32)
            | (records[:, 1].astype(np.uint32) << np.uint32(8))
            | (records[:, 2].astype(np.uint32) << np.uint32(16))
        )
        return SampleFrame(
            seq,
            scan_id,
            row,
            first_col,
            tilt,
            pan0,
            dpan,
            ranges,
            records[:, 3].copy(),
            records[:, 4].copy(),
        )
    if kind == FrameType.END:
        return EndFrame(seq, *END_PAYLOAD.unpack(payload))
    if kind == FrameType.EVENT:
        return EventFrame(seq, *EVENT_PAYLOAD.unpack(payload))
    if any(b < 0x20 or b > 0x7E for b in payload):
        return None
    return ReplyFrame(seq, payload.decode("ascii"))


class FrameDecoder(StartByteDecoder[Frame]):
    """Incremental frame decoder that resynchronises after garbage (the LWNX rule).

    It searches for the start byte, accepts a frame only when its type is known, its length
    is sane for that type and its CRC matches, and otherwise drops the start byte and searches
    again. Dropped bytes are counted, never silently lost.
    """

    START_BYTE = START_BYTE
    HEADER_SIZE = HEADER.size

    def __init__(self) -> None:
        super().__init__()
        self.frames_decoded = 0

    def decode(self, data: bytes | bytearray | memoryview = b"") -> list[Frame]:
        """Append ``data`` and return the frames now complete, up to and including an END.

        Bytes after an END frame stay pending (:meth:`take_pending`): the device speaks ASCII
        again after it, and searching them for a start byte would discard them.
        """
        self.feed(data)
        frames: list[Frame] = []
        while (frame := self.next_frame()) is not None:
            frames.append(frame)
            if isinstance(frame, EndFrame):
                break
        return frames

    def next_frame(self) -> Frame | None:
        """The next complete valid frame, or None until more bytes arrive."""
        frame = self._next_unit()
        if frame is not None:
            self.frames_decoded += 1
        return frame

    def _unit_end(self, buffer: bytearray) -> int | None:
        _, length, kind, _ = HEADER.unpack_from(buffer)
        return HEADER.size + length if _length_is_sane(kind, length) else None

    def _decode_unit(self, buffer: bytearray, end: int) -> Frame | None:
        _, _, kind, seq = HEADER.unpack_from(buffer)
        return _decode_payload(kind, seq, bytes(buffer[HEADER.size : end]))

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buffer)

    def take_pending(self) -> bytes:
        """Hand back the undecoded bytes (e.g. ASCII after the END frame), emptying the buffer."""
        pending = bytes(self._buffer)
        self._buffer.clear()
        return pending


def points_per_second(baud: int, samples_per_frame: int) -> float:
    """Raster throughput the link allows: 10 bits per byte (8N1), one SAMPLES frame per chunk."""
    frame_bytes = FRAME_OVERHEAD + SAMPLE_HEADER.size + RECORD_SIZE * samples_per_frame
    return baud / 10.0 * samples_per_frame / frame_bytes
