"""The wire codec of the selscan head: ASCII commands and replies, binary raster frames, CRC.

Pure and I/O free, so that the serial driver and the emulator share one implementation of the
bytes while keeping their logic apart; ``docs/protocol.md`` is the specification and its golden
vectors test this module byte for byte.

Three layers:

* commands (host to device): :class:`Command`, :class:`RasterCommand`, :class:`BaudCommand`,
  :func:`encode_command`, :func:`parse_command` and the tokenizer :class:`CommandSplitter`;
* replies (device to host, ASCII lines): :class:`OkReply`, :class:`ErrorReply`, limit events
  :class:`LimitEvent`, :func:`encode_reply`, :func:`parse_reply_line`, :class:`LineSplitter`,
  and the typed values carried in ``* <value>`` replies (:class:`Identity`,
  :class:`MeasurementValue`, :class:`RasterAck`, :class:`Progress`);
* raster frames (device to host, binary): :class:`SampleFrame`, :class:`EndFrame`,
  :class:`EventFrame`, :class:`ReplyFrame`, :func:`encode_frame`, :class:`FrameDecoder` and
  :func:`crc16_xmodem`.
"""

from __future__ import annotations

import binascii
import enum
import math
import re
import struct
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from drivers.errors import ProtocolError

PROTOCOL_VERSION: Final = "1.0"

# --------------------------------------------------------------------------------------------
# Device units and defaults
# --------------------------------------------------------------------------------------------

ARCSEC_PER_DEGREE: Final = 3600.0
RANGE_UNIT_M: Final = 1e-4  # ranges travel in 0.1 mm
MAX_RANGE_UNITS: Final = 0xFFFFFF  # u24 in SAMPLE records: 1677.7215 m
BAUD_RATES: Final = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


@dataclass(frozen=True)
class DeviceDefaults:
    """Power-up (and ``DF`` factory) values of the head, in device units."""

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
    speed_upper_pos_s: int = 2900
    speed_lower_pos_s: int = 10
    speed_bound_max_pos_s: int = 10000
    accel_max_pos_s2: int = 100000
    baud: int = 115200
    measure_s: float = 0.001
    settle_s: float = 0.005
    homing_s: float = 1.0
    max_line: int = 64


DEFAULTS: Final = DeviceDefaults()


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


def move_time_s(distance_pos: int, speed_pos_s: float, accel_pos_s2: float) -> float:
    """Duration of a trapezoidal (or triangular) move profile, as the device times moves."""
    d = abs(distance_pos)
    if d == 0:
        return 0.0
    ramp = speed_pos_s * speed_pos_s / accel_pos_s2
    if d >= ramp:
        return d / speed_pos_s + speed_pos_s / accel_pos_s2
    return 2.0 * math.sqrt(d / accel_pos_s2)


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


class CommandError(ProtocolError):
    """A command the device must reject; ``code`` is the :class:`ErrorCode` it replies with."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message, code=int(code))
        self.error_code = code

    def reply(self) -> ErrorReply:
        """The error reply the device sends for this rejection."""
        return ErrorReply(self.message, int(self.error_code))


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------

# Commands that take an optional signed integer argument (set) or none (query).
SETTABLE_OPS: Final = frozenset(
    {"PP", "TP", "PO", "TO", "PS", "TS", "PA", "TA", "PU", "PL", "TU", "TL"}
)
# Commands that never take an argument: queries, mode switches and actions.
PLAIN_OPS: Final = frozenset(
    {
        "PR", "TR", "PN", "PX", "TN", "TX",
        "I", "S", "A", "H", "R", "V",
        "F", "FT", "FV", "E", "EE", "ED", "L", "LE", "LD",
        "DS", "DR", "DF",
        "$ID", "$LM", "$LO", "$LF", "$LQ", "$CK", "$RX", "$RQ",
    }
)  # fmt: skip
ALL_OPS: Final = SETTABLE_OPS | PLAIN_OPS
# Longest first, so that "EE" wins over "E" and "$LM" over nothing shorter.
_OPS_BY_LENGTH: Final = tuple(sorted(ALL_OPS, key=len, reverse=True))
_INT_RE: Final = re.compile(r"[+-]?\d{1,10}")
_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1
DELIMITERS: Final = b" \r\n"


@dataclass(frozen=True)
class Command:
    """A PTU-dialect or simple ``$`` command: ``op`` (upper case) and an optional argument.

    ``arg is None`` is the query form of a settable command (``PP``) or a plain command
    (``A``, ``$LM``); an integer sets (``PP100``).
    """

    op: str
    arg: int | None = None

    def __post_init__(self) -> None:
        if self.op not in ALL_OPS:
            raise ValueError(f"unknown command {self.op!r}")
        if self.arg is not None:
            if self.op not in SETTABLE_OPS:
                raise ValueError(f"{self.op} takes no argument")
            if not _I32_MIN <= self.arg <= _I32_MAX:
                raise ValueError(f"argument {self.arg} does not fit a signed 32-bit integer")


class RasterMode(enum.IntFlag):
    """The ``<mode>`` bits of ``$RS``: 0 is stop-and-shoot, left to right on every row."""

    STOP_AND_SHOOT = 0
    CONTINUOUS = 1
    SERPENTINE = 2


@dataclass(frozen=True)
class RasterCommand:
    """``$RS``: stream a raster of rows ``tilt_start..tilt_stop`` by ``tilt_step`` (positions).

    Each row runs ``pan_start..pan_stop`` by ``pan_step``; both ends inclusive when the span is
    a whole number of steps. ``start_row`` resumes a scan from that row.
    """

    pan_start: int
    pan_stop: int
    pan_step: int
    tilt_start: int
    tilt_stop: int
    tilt_step: int
    mode: RasterMode = RasterMode.STOP_AND_SHOOT
    start_row: int = 0

    def __post_init__(self) -> None:
        problem = self._problem()
        if problem:
            raise CommandError(ErrorCode.BAD_WINDOW, problem)

    def _problem(self) -> str:
        if self.pan_step <= 0 or self.tilt_step <= 0:
            return "Raster steps must be positive"
        if self.pan_stop < self.pan_start or self.tilt_stop < self.tilt_start:
            return "Raster window stop is below its start"
        if int(self.mode) & ~0x3:
            return "Raster mode must be 0..3"
        if self.cols > 0xFFFF or self.rows > 0xFFFF:
            return "Raster window has more than 65535 rows or columns"
        if not 0 <= self.start_row < self.rows:
            return f"Raster start row must be 0..{self.rows - 1}"
        return ""

    @property
    def cols(self) -> int:
        """Samples per row."""
        return (self.pan_stop - self.pan_start) // self.pan_step + 1

    @property
    def rows(self) -> int:
        """Rows of the window."""
        return (self.tilt_stop - self.tilt_start) // self.tilt_step + 1


@dataclass(frozen=True)
class BaudCommand:
    """``@(<baud>,0,F)``: change the host link's baud rate; ``persist`` (``T``) saves it."""

    baud: int
    persist: bool = False


AnyCommand = Command | RasterCommand | BaudCommand


def encode_command(command: AnyCommand) -> bytes:
    """The bytes the host sends for ``command``, ending with the space delimiter."""
    if isinstance(command, RasterCommand):
        fields = [
            command.pan_start,
            command.pan_stop,
            command.pan_step,
            command.tilt_start,
            command.tilt_stop,
            command.tilt_step,
            int(command.mode),
        ]
        if command.start_row:
            fields.append(command.start_row)
        text = "$RS" + ",".join(str(f) for f in fields)
    elif isinstance(command, BaudCommand):
        text = f"@({command.baud},0,{'T' if command.persist else 'F'})"
    else:
        text = command.op if command.arg is None else f"{command.op}{command.arg}"
    return text.encode("ascii") + b" "


_BAUD_RE: Final = re.compile(r"@\((\d{1,7}),(\d{1,3}),([FT])\)")


def parse_command(token: bytes | str) -> AnyCommand:
    """Parse one delimiter-free command token (case-insensitive), as the device does.

    Raises
    ------
    CommandError
        With the :class:`ErrorCode` the device replies with: unknown command, malformed or
        forbidden argument, bad raster window, unsupported baud rate.
    """
    raw = token.decode("ascii", errors="replace") if isinstance(token, bytes) else token
    text = raw.strip(" \r\n").upper()
    if not text:
        raise CommandError(ErrorCode.UNKNOWN_COMMAND, "Empty command")
    if text.startswith("@"):
        return _parse_baud(text)
    if text.startswith("$RS"):
        return _parse_raster(text[3:])
    for op in _OPS_BY_LENGTH:
        if text.startswith(op):
            return _parse_simple(op, text[len(op) :], raw)
    raise CommandError(ErrorCode.UNKNOWN_COMMAND, f"Unknown command {raw.strip()!r}")


def _parse_simple(op: str, rest: str, raw: str) -> Command:
    if not rest:
        return Command(op)
    if not _INT_RE.fullmatch(rest):
        if rest[0] in "+-0123456789":
            raise CommandError(ErrorCode.MALFORMED_ARGUMENT, f"Malformed argument {rest!r}")
        raise CommandError(ErrorCode.UNKNOWN_COMMAND, f"Unknown command {raw.strip()!r}")
    if op not in SETTABLE_OPS:
        raise CommandError(ErrorCode.NO_ARGUMENT_ALLOWED, f"{op} takes no argument")
    value = int(rest)
    if not _I32_MIN <= value <= _I32_MAX:
        raise CommandError(ErrorCode.MALFORMED_ARGUMENT, f"Argument {rest} is out of 32 bits")
    return Command(op, value)


def _parse_raster(rest: str) -> RasterCommand:
    parts = rest.split(",")
    if len(parts) not in (7, 8) or not all(_INT_RE.fullmatch(p) for p in parts):
        raise CommandError(
            ErrorCode.MALFORMED_ARGUMENT,
            "$RS needs p0,p1,dp,t0,t1,dt,mode[,start_row] as integers",
        )
    values = [int(p) for p in parts]
    if any(not _I32_MIN <= v <= _I32_MAX for v in values):
        raise CommandError(ErrorCode.MALFORMED_ARGUMENT, "$RS argument is out of 32 bits")
    start_row = values[7] if len(values) == 8 else 0
    if int(values[6]) & ~0x3 or values[6] < 0:
        raise CommandError(ErrorCode.BAD_WINDOW, "Raster mode must be 0..3")
    p0, p1, dp, t0, t1, dt = values[:6]
    return RasterCommand(p0, p1, dp, t0, t1, dt, RasterMode(values[6]), start_row)


def _parse_baud(text: str) -> BaudCommand:
    match = _BAUD_RE.fullmatch(text)
    if not match:
        raise CommandError(ErrorCode.MALFORMED_ARGUMENT, "Baud command is @(<baud>,0,F|T)")
    baud, handshake, persist = int(match[1]), int(match[2]), match[3] == "T"
    if baud not in BAUD_RATES or handshake != 0:
        raise CommandError(ErrorCode.BAD_BAUD, f"Unsupported baud rate {baud} (use 9600 to 921600)")
    return BaudCommand(baud, persist)


class CommandSplitter:
    """Split the host's byte stream into command tokens on space, CR or LF (device side).

    A token longer than ``max_line`` is discarded; :meth:`feed` reports it as ``None`` so the
    device can answer ``! E008`` for it.
    """

    def __init__(self, max_line: int = DEFAULTS.max_line) -> None:
        self._buffer = bytearray()
        self._max_line = max_line
        self._overflowed = False

    def feed(self, data: bytes) -> list[bytes | None]:
        """Tokens completed by ``data`` (without delimiters); ``None`` for an overlong one."""
        tokens: list[bytes | None] = []
        for byte in data:
            if byte in DELIMITERS:
                if self._overflowed:
                    tokens.append(None)
                elif self._buffer:
                    tokens.append(bytes(self._buffer))
                self._buffer.clear()
                self._overflowed = False
            elif len(self._buffer) >= self._max_line:
                self._overflowed = True
            else:
                self._buffer.append(byte)
        return tokens


# --------------------------------------------------------------------------------------------
# ASCII replies
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OkReply:
    """``*`` or ``* <value>``: the command was accepted; ``value`` is "" for a bare ``*``."""

    value: str = ""


@dataclass(frozen=True)
class ErrorReply:
    """``! E<nnn> <text>`` (``code`` set) or a PTU-style ``! <text>`` (``code`` None)."""

    message: str
    code: int | None = None


Reply = OkReply | ErrorReply
Axis = Literal["P", "T"]


@dataclass(frozen=True)
class LimitEvent:
    """An unprompted ``!P`` / ``!T``: the pan or tilt axis reached a limit."""

    axis: Axis


@dataclass(frozen=True)
class ParsedLine:
    """One device line taken apart: leading limit events, then a reply, or else noise.

    ``noise`` holds a line that is neither (the power-up banner, verbose chatter).
    """

    events: tuple[LimitEvent, ...] = ()
    reply: Reply | None = None
    noise: str | None = None


_ERROR_RE: Final = re.compile(r"E(\d{3})(?:\s+(.*))?", re.DOTALL)


def parse_reply_line(line: bytes | str) -> ParsedLine:
    """Parse one line from the device (CR/LF already stripped or not); never raises."""
    text = line.decode("ascii", errors="replace") if isinstance(line, bytes) else line
    text = text.strip(" \r\n")
    events: list[LimitEvent] = []
    while len(text) >= 2 and text[0] == "!" and text[1] in "PT":
        if len(text) > 2 and text[2] not in "!* ":
            break  # "!Pan ..." would be a message, not an event
        events.append(LimitEvent("P" if text[1] == "P" else "T"))
        text = text[2:].lstrip(" ")
    if not text:
        return ParsedLine(tuple(events))
    if text[0] == "*":
        return ParsedLine(tuple(events), OkReply(text[1:].strip(" ")))
    if text[0] == "!":
        message = text[1:].strip(" ")
        match = _ERROR_RE.fullmatch(message)
        if match:
            return ParsedLine(tuple(events), ErrorReply(match[2] or "", int(match[1])))
        return ParsedLine(tuple(events), ErrorReply(message))
    return ParsedLine(tuple(events), noise=text)


def encode_reply(reply: Reply) -> bytes:
    """The device's line for ``reply``, with CR LF."""
    if isinstance(reply, OkReply):
        text = "*" if not reply.value else f"* {reply.value}"
    elif reply.code is None:
        text = f"! {reply.message}"
    else:
        text = f"! E{reply.code:03d} {reply.message}".rstrip(" ")
    return text.encode("ascii") + b"\r\n"


def encode_limit_event(event: LimitEvent) -> bytes:
    """The unprompted line ``!P`` or ``!T`` with CR LF."""
    return f"!{event.axis}\r\n".encode("ascii")


class LineSplitter:
    """Split device output into lines on LF (host side), dropping a trailing CR.

    A line longer than ``max_line`` bytes is dropped and counted in :attr:`dropped_bytes`, so
    garbage without line ends cannot grow the buffer without bound.
    """

    def __init__(self, max_line: int = 256) -> None:
        self._buffer = bytearray()
        self._max_line = max_line
        self._discarding = False
        self.dropped_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        """The lines completed by ``data``."""
        self._buffer += data
        lines: list[bytes] = []
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                break
            line = bytes(self._buffer[:end])
            del self._buffer[: end + 1]
            if self._discarding:
                self.dropped_bytes += len(line) + 1
                self._discarding = False
                continue
            lines.append(line.rstrip(b"\r"))
        if len(self._buffer) > self._max_line:
            self.dropped_bytes += len(self._buffer)
            self._buffer.clear()
            self._discarding = True
        return lines

    def take_pending(self) -> bytes:
        """Bytes of an unfinished line (e.g. the start of a binary stream), emptying the buffer."""
        pending = bytes(self._buffer)
        self._buffer.clear()
        self._discarding = False
        return pending


# --------------------------------------------------------------------------------------------
# Values carried by ``* <value>`` replies
# --------------------------------------------------------------------------------------------


def _fields(value: str, count: int, what: str) -> list[str]:
    parts = [p.strip() for p in value.split(",")]
    if len(parts) != count or not all(parts):
        raise ProtocolError(f"{what} reply needs {count} comma-separated fields, got {value!r}")
    return parts


def _ints(parts: list[str], what: str) -> list[int]:
    try:
        return [int(p) for p in parts]
    except ValueError as err:
        raise ProtocolError(f"{what} reply has a non-integer field: {parts}") from err


def parse_int_value(value: str, what: str) -> int:
    """An integer ``* <value>`` (positions, speeds)."""
    return _ints([value.strip()], what)[0]


def parse_float_value(value: str, what: str) -> float:
    """A decimal ``* <value>`` (``PR``/``TR`` resolutions, ``$CK`` seconds)."""
    try:
        number = float(value.strip())
    except ValueError as err:
        raise ProtocolError(f"{what} reply is not a number: {value!r}") from err
    if not math.isfinite(number):
        raise ProtocolError(f"{what} reply is not finite: {value!r}")
    return number


@dataclass(frozen=True)
class Identity:
    """``$ID`` reply: ``* <model>,<serial>,<firmware>,<protocol_version>``."""

    model: str
    serial: str
    firmware: str
    protocol_version: str

    @classmethod
    def parse(cls, value: str) -> Identity:
        """From the reply value; raises ProtocolError when it has not four fields."""
        return cls(*_fields(value, 4, "$ID"))

    def format(self) -> str:
        """The reply value."""
        return f"{self.model},{self.serial},{self.firmware},{self.protocol_version}"


@dataclass(frozen=True)
class MeasurementValue:
    """``$LM`` reply: ``* <range 0.1 mm>,<strength>,<flags>``; range 0 means no return."""

    range_units: int
    strength: int
    flags: int

    @classmethod
    def parse(cls, value: str) -> MeasurementValue:
        """From the reply value; raises ProtocolError on a malformed or negative field."""
        numbers = _ints(_fields(value, 3, "$LM"), "$LM")
        if min(numbers) < 0 or numbers[0] > MAX_RANGE_UNITS or numbers[1] > 255:
            raise ProtocolError(f"$LM reply field out of range: {value!r}")
        return cls(*numbers)

    def format(self) -> str:
        """The reply value."""
        return f"{self.range_units},{self.strength},{self.flags}"


@dataclass(frozen=True)
class RasterAck:
    """``$RS`` reply: ``* <scan_id>,<rows>,<cols>``; binary frames follow it."""

    scan_id: int
    rows: int
    cols: int

    @classmethod
    def parse(cls, value: str) -> RasterAck:
        """From the reply value."""
        return cls(*_ints(_fields(value, 3, "$RS"), "$RS"))

    def format(self) -> str:
        """The reply value."""
        return f"{self.scan_id},{self.rows},{self.cols}"


SCAN_STATES: Final = ("IDLE", "RUNNING", "COMPLETE", "ABORTED", "HALTED", "LIMIT", "LASER_FAULT")


@dataclass(frozen=True)
class Progress:
    """``$RQ`` reply: ``* <scan_id>,<state>,<next_row>,<rows>``.

    ``next_row`` is where a resume starts: the row after the last one the device sent whole.
    """

    scan_id: int
    state: str
    next_row: int
    rows: int

    @classmethod
    def parse(cls, value: str) -> Progress:
        """From the reply value; ``state`` must be one of :data:`SCAN_STATES`."""
        parts = _fields(value, 4, "$RQ")
        if parts[1] not in SCAN_STATES:
            raise ProtocolError(f"$RQ reply has an unknown state {parts[1]!r}")
        scan_id, next_row, rows = _ints([parts[0], parts[2], parts[3]], "$RQ")
        return cls(scan_id, parts[1], next_row, rows)

    def format(self) -> str:
        """The reply value."""
        return f"{self.scan_id},{self.state},{self.next_row},{self.rows}"


# --------------------------------------------------------------------------------------------
# Binary raster frames
# --------------------------------------------------------------------------------------------

START_BYTE: Final = 0xAA
HEADER = struct.Struct("<BHBH")  # start, payload length, type, sequence number
CRC = struct.Struct("<H")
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


def crc16_xmodem(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0, no reflection): ``b"123456789"`` gives 0x31C3."""
    return binascii.crc_hqx(data, crc)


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
    text = frame.text.encode("ascii")
    if not 1 <= len(text) <= MAX_REPLY_TEXT or b"\r" in text or b"\n" in text:
        raise ValueError(f"a REPLY frame carries 1..{MAX_REPLY_TEXT} bytes without CR/LF")
    return FrameType.REPLY, text


def encode_frame(frame: Frame) -> bytes:
    """The bytes of ``frame``: start, length, type, seq, payload, CRC-16/XMODEM (LE).

    Raises
    ------
    ValueError
        If a field does not fit its wire type (struct.error is re-raised as ValueError).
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


class FrameDecoder:
    """Incremental frame decoder that resynchronises after garbage (the LWNX rule).

    It searches for the start byte, accepts a frame only when its type is known, its length
    is sane for that type and its CRC matches, and otherwise drops the start byte and searches
    again. Dropped bytes are counted, never silently lost.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.dropped_bytes = 0
        self.crc_errors = 0
        self.frames_decoded = 0

    def feed(self, data: bytes | bytearray | memoryview) -> None:
        """Append received bytes."""
        self._buffer += data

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
        buffer = self._buffer
        while True:
            start = buffer.find(START_BYTE)
            if start < 0:
                self._drop(len(buffer))
                return None
            self._drop(start)
            if len(buffer) < HEADER.size:
                return None
            _, length, kind, seq = HEADER.unpack_from(buffer)
            if not _length_is_sane(kind, length):
                self._drop(1)
                continue
            end = HEADER.size + length
            if len(buffer) < end + CRC.size:
                return None
            (crc,) = CRC.unpack_from(buffer, end)
            if crc != crc16_xmodem(buffer[:end]):
                self.crc_errors += 1
                self._drop(1)
                continue
            frame = _decode_payload(kind, seq, bytes(buffer[HEADER.size : end]))
            if frame is None:
                self._drop(1)
                continue
            del buffer[: end + CRC.size]
            self.frames_decoded += 1
            return frame

    def _drop(self, count: int) -> None:
        if count:
            del self._buffer[:count]
            self.dropped_bytes += count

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
