"""ASCII reply lines of the selscan head and the values they carry (docs/protocol.md 3.1, 5).

Part of the wire codec re-exported by :mod:`drivers.protocol`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Final, Literal

from drivers.errors import ProtocolError
from drivers.wire_units import MAX_RANGE_UNITS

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


PRINTABLE_ASCII: Final = range(0x20, 0x7F)
"""The bytes a reply line or REPLY frame may carry: 7-bit printable ASCII (docs/protocol.md 1)."""


def printable_ascii(text: str, what: str) -> bytes:
    r"""``text`` as wire bytes, checked to be printable 7-bit ASCII.

    A line must stay one 7-bit line (no CR or LF inside, no 0xAA start byte), so anything else
    is refused rather than replaced: replacing would hide a device bug behind a silently
    changed message. A device shows foreign bytes escaped instead (the emulator writes
    ``\\xNN``).

    Raises
    ------
    ValueError
        Naming the first character that is not printable ASCII, its index and ``what``.
    """
    for index, char in enumerate(text):
        if ord(char) not in PRINTABLE_ASCII:
            raise ValueError(
                f"{what} must be printable 7-bit ASCII (0x20-0x7E), but character {index} is "
                f"{char!a} (U+{ord(char):04X}); escape or drop it before encoding"
            )
    return text.encode("ascii")


def encode_reply(reply: Reply) -> bytes:
    """The device's line for ``reply``, with CR LF.

    Raises
    ------
    ValueError
        If the value or message is not printable 7-bit ASCII (:func:`printable_ascii`), or an
        error code is outside 0..999 (it must fit ``E<nnn>``).
    """
    if isinstance(reply, OkReply):
        text = "*" if not reply.value else f"* {reply.value}"
        return printable_ascii(text, "a reply value") + b"\r\n"
    if reply.code is None:
        text = f"! {reply.message}"
    elif 0 <= reply.code <= 999:
        text = f"! E{reply.code:03d} {reply.message}".rstrip(" ")
    else:
        raise ValueError(f"an error code must be 0..999 to fit E<nnn>, not {reply.code}")
    return printable_ascii(text, "an error message") + b"\r\n"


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
        """From the reply value; raises ProtocolError unless it is four printable fields."""
        if not (value.isascii() and value.isprintable()):
            raise ProtocolError(f"$ID reply is not printable ASCII: {value!r}")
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
