"""Host-to-device commands of the selscan head: PTU dialect and ``$`` extensions.

The grammar of docs/protocol.md sections 3 to 5: dataclasses, encoder, the device-side parser
and tokenizer. Part of the wire codec re-exported by :mod:`drivers.protocol`.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass
from typing import Final

from drivers.errors import ProtocolError
from drivers.wire_replies import ErrorReply
from drivers.wire_units import BAUD_RATES, MAX_TOKEN_CHARS, ErrorCode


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
    {"PP", "TP", "PO", "TO", "PS", "TS", "PA", "TA", "PB", "TB", "PU", "PL", "TU", "TL"}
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
    """The ``<mode>`` bits of ``$RS``: 0 is stop-and-shoot, left to right on every row.

    ``COLUMNS`` scans the window by columns of constant pan, each sweeping the tilt
    (docs/protocol.md 6.1): a silhouette that runs along the tilt is one long sweep, not many
    short ramp-bound rows.
    """

    STOP_AND_SHOOT = 0
    CONTINUOUS = 1
    SERPENTINE = 2
    COLUMNS = 4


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
        if int(self.mode) & ~0x7:
            return "Raster mode must be 0..7"
        if self.cols > 0xFFFF or self.rows > 0xFFFF:
            return "Raster window has more than 65535 rows or columns"
        if not 0 <= self.start_row < self.lines:
            return f"Raster start row must be 0..{self.lines - 1}"
        return ""

    @property
    def by_columns(self) -> bool:
        """Whether each line of the scan is a column (tilt swept at constant pan)."""
        return bool(self.mode & RasterMode.COLUMNS)

    @property
    def lines(self) -> int:
        """Lines the scan streams (rows; columns in ``COLUMNS`` mode); ``start_row`` counts them."""
        return self.cols if self.by_columns else self.rows

    @property
    def per_line(self) -> int:
        """Samples per line."""
        return self.rows if self.by_columns else self.cols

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
    if int(values[6]) & ~0x7 or values[6] < 0:
        raise CommandError(ErrorCode.BAD_WINDOW, "Raster mode must be 0..7")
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

    def __init__(self, max_line: int = MAX_TOKEN_CHARS) -> None:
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
