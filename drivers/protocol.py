"""The wire codec of the selscan head: ASCII commands and replies, binary raster frames, CRC.

Pure and I/O free, so that the serial driver and the emulator share one implementation of the
bytes while keeping their logic apart; ``docs/protocol.md`` is the specification and its golden
vectors test this module byte for byte.

Three layers:

* commands (host to device): :class:`Command`, :class:`RasterCommand`, :class:`BaudCommand`,
  :func:`encode_command`, :func:`parse_command` and the tokenizer :class:`CommandSplitter`;
* replies (device to host, ASCII lines): :class:`OkReply`, :class:`ErrorReply`, limit events
  :class:`LimitEvent`, :func:`encode_reply` (printable 7-bit ASCII only, else ValueError:
  :func:`printable_ascii`), :func:`parse_reply_line`, :class:`LineSplitter`,
  and the typed values carried in ``* <value>`` replies (:class:`Identity`,
  :class:`MeasurementValue`, :class:`RasterAck`, :class:`Progress`);
* raster frames (device to host, binary): :class:`SampleFrame`, :class:`EndFrame`,
  :class:`EventFrame`, :class:`ReplyFrame`, :func:`encode_frame`, :class:`FrameDecoder` and
  :func:`crc16_xmodem`.

The code lives in four small modules (``wire_units``: units, defaults, timing, error codes;
``wire_commands``; ``wire_replies``; ``wire_frames``), with the start-byte resync and the CRC in
``resync``, shared with the LWNX codec; import it from here.
"""

from __future__ import annotations

from drivers.resync import CRC, crc16_xmodem
from drivers.wire_commands import (
    ALL_OPS,
    DELIMITERS,
    PLAIN_OPS,
    SETTABLE_OPS,
    AnyCommand,
    BaudCommand,
    Command,
    CommandError,
    CommandSplitter,
    RasterCommand,
    RasterMode,
    encode_command,
    parse_command,
)
from drivers.wire_frames import (
    END_PAYLOAD,
    EVENT_PAYLOAD,
    FRAME_OVERHEAD,
    HEADER,
    MAX_PAYLOAD,
    MAX_REPLY_TEXT,
    MAX_SAMPLES_PER_FRAME,
    RECORD_SIZE,
    SAMPLE_HEADER,
    START_BYTE,
    EndFrame,
    EndStatus,
    EventAxis,
    EventCode,
    EventFrame,
    Frame,
    FrameDecoder,
    FrameType,
    ReplyFrame,
    SampleFrame,
    encode_frame,
    points_per_second,
    sample_frame,
)
from drivers.wire_replies import (
    SCAN_STATES,
    Axis,
    ErrorReply,
    Identity,
    LimitEvent,
    LineSplitter,
    MeasurementValue,
    OkReply,
    ParsedLine,
    Progress,
    RasterAck,
    Reply,
    encode_limit_event,
    encode_reply,
    parse_float_value,
    parse_int_value,
    parse_reply_line,
    printable_ascii,
)
from drivers.wire_units import (
    ARCSEC_PER_DEGREE,
    BAUD_RATES,
    HOST_ASSUMES,
    MAX_RANGE_UNITS,
    MAX_TOKEN_CHARS,
    PROTOCOL_VERSION,
    RANGE_UNIT_M,
    WIRE_STRENGTH_FULL_SCALE,
    ErrorCode,
    HostAssumptions,
    degrees_from_positions,
    move_time_s,
    positions_from_degrees,
)

__all__ = [
    "ALL_OPS",
    "ARCSEC_PER_DEGREE",
    "BAUD_RATES",
    "CRC",
    "DELIMITERS",
    "END_PAYLOAD",
    "EVENT_PAYLOAD",
    "FRAME_OVERHEAD",
    "HEADER",
    "HOST_ASSUMES",
    "MAX_PAYLOAD",
    "MAX_RANGE_UNITS",
    "MAX_REPLY_TEXT",
    "MAX_SAMPLES_PER_FRAME",
    "MAX_TOKEN_CHARS",
    "PLAIN_OPS",
    "PROTOCOL_VERSION",
    "RANGE_UNIT_M",
    "RECORD_SIZE",
    "SAMPLE_HEADER",
    "SCAN_STATES",
    "SETTABLE_OPS",
    "START_BYTE",
    "WIRE_STRENGTH_FULL_SCALE",
    "AnyCommand",
    "Axis",
    "BaudCommand",
    "Command",
    "CommandError",
    "CommandSplitter",
    "EndFrame",
    "EndStatus",
    "ErrorCode",
    "ErrorReply",
    "EventAxis",
    "EventCode",
    "EventFrame",
    "Frame",
    "FrameDecoder",
    "FrameType",
    "HostAssumptions",
    "Identity",
    "LimitEvent",
    "LineSplitter",
    "MeasurementValue",
    "OkReply",
    "ParsedLine",
    "Progress",
    "RasterAck",
    "RasterCommand",
    "RasterMode",
    "Reply",
    "ReplyFrame",
    "SampleFrame",
    "crc16_xmodem",
    "degrees_from_positions",
    "encode_command",
    "encode_frame",
    "encode_limit_event",
    "encode_reply",
    "move_time_s",
    "parse_command",
    "parse_float_value",
    "parse_int_value",
    "parse_reply_line",
    "points_per_second",
    "positions_from_degrees",
    "printable_ascii",
    "sample_frame",
]
