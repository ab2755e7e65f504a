"""Codec behaviour beyond the golden vectors: resync, corruption, splitting, values."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import protocol as p
from drivers.errors import ProtocolError

D46_ARCSEC_PER_POS = 185.1428  # the factory head's PR (docs/protocol.md section 2)


def _samples(seq: int, n: int = 4) -> p.SampleFrame:
    return p.sample_frame(seq, 3, seq, 0, 10, -50, 5, range(1000, 1000 + n), [9] * n, [1] * n)


def test_decoder_resyncs_after_garbage_and_counts_it() -> None:
    frames = [_samples(0), _samples(1)]
    garbage = b"\x00\xaa\x13\xff" + b"hello\xaa"
    data = garbage + p.encode_frame(frames[0]) + b"\xaa\xaa" + p.encode_frame(frames[1])
    decoder = p.FrameDecoder()
    assert decoder.decode(data) == frames
    assert decoder.dropped_bytes == len(garbage) + 2


def test_decoder_waits_for_the_rest_of_a_split_frame() -> None:
    data = p.encode_frame(_samples(0))
    decoder = p.FrameDecoder()
    for byte in data[:-1]:
        assert decoder.decode(bytes([byte])) == []
    assert decoder.decode(data[-1:]) == [_samples(0)]


@pytest.mark.parametrize("position", [1, 3, 4, 10, 30, -1])
def test_a_flipped_bit_never_passes(position: int) -> None:
    data = bytearray(p.encode_frame(_samples(0)))
    data[position] ^= 0x04
    decoder = p.FrameDecoder()
    assert decoder.decode(bytes(data)) == []
    follow = p.encode_frame(_samples(1))
    assert decoder.decode(follow) == [_samples(1)]


def test_take_pending_returns_ascii_after_end() -> None:
    end = p.encode_frame(p.EndFrame(0, 1, 0, 0, 0))
    decoder = p.FrameDecoder()
    assert len(decoder.decode(end + b"*")) == 1
    assert decoder.take_pending() == b"*"


def test_serpentine_columns_count_down() -> None:
    frame = p.sample_frame(0, 1, 1, 4, 0, 20, -5, [1, 2, 3], [0, 0, 0], [1, 1, 1])
    assert frame.columns().tolist() == [4, 3, 2]
    assert frame.pan_positions().tolist() == [20, 15, 10]


def test_sample_frame_rejects_out_of_range_records() -> None:
    with pytest.raises(ValueError, match="range_units"):
        p.sample_frame(0, 1, 0, 0, 0, 0, 1, [p.MAX_RANGE_UNITS + 1], [0], [0])
    n = p.MAX_SAMPLES_PER_FRAME + 1
    too_long = p.sample_frame(0, 1, 0, 0, 0, 0, 1, [1] * n, [0] * n, [0] * n)
    with pytest.raises(ValueError, match="at most"):
        p.encode_frame(too_long)


def test_encode_frame_reports_fields_that_do_not_fit() -> None:
    with pytest.raises(ValueError, match="out of range"):
        p.encode_frame(p.EndFrame(70000, 1, 0, 0, 0))


def test_command_splitter_handles_mixed_delimiters_and_overlong_tokens() -> None:
    splitter = p.CommandSplitter(max_line=8)
    assert splitter.feed(b"pp100\rTP") == [b"pp100"]
    assert splitter.feed(b"-5  \n A ") == [b"TP-5", b"A"]
    assert splitter.feed(b"X" * 20 + b" I ") == [None, b"I"]


def test_parse_command_is_case_insensitive_and_picks_the_longest_op() -> None:
    assert p.parse_command(b"ee") == p.Command("EE")
    assert p.parse_command("e") == p.Command("E")
    assert p.parse_command("$rs0,10,5,0,0,1,3") == p.RasterCommand(
        0, 10, 5, 0, 0, 1, p.RasterMode.CONTINUOUS | p.RasterMode.SERPENTINE
    )


@pytest.mark.parametrize(
    ("token", "code"),
    [
        ("PPX", p.ErrorCode.UNKNOWN_COMMAND),
        ("PP99999999999", p.ErrorCode.MALFORMED_ARGUMENT),
        ("$RS1,2,3", p.ErrorCode.MALFORMED_ARGUMENT),
        ("$RS0,10,1,0,10,1,8", p.ErrorCode.BAD_WINDOW),
        ("$RS0,10,1,0,10,1,0,11", p.ErrorCode.BAD_WINDOW),
        ("@(115200,1,F)", p.ErrorCode.BAD_BAUD),
        ("A5", p.ErrorCode.NO_ARGUMENT_ALLOWED),
        ("", p.ErrorCode.UNKNOWN_COMMAND),
    ],
)
def test_parse_command_rejections(token: str, code: p.ErrorCode) -> None:
    with pytest.raises(p.CommandError) as caught:
        p.parse_command(token)
    assert caught.value.error_code is code
    assert isinstance(caught.value, ProtocolError)


def test_raster_command_geometry() -> None:
    command = p.RasterCommand(-194, 194, 97, -97, 97, 97)
    assert (command.rows, command.cols) == (3, 5)
    assert p.RasterCommand(0, 10, 3, 0, 0, 1).cols == 4


def test_line_splitter_drops_overlong_garbage() -> None:
    splitter = p.LineSplitter(max_line=16)
    assert splitter.feed(b"x" * 40) == []
    assert splitter.feed(b"yy\n* 5\r\n") == [b"* 5"]
    assert splitter.dropped_bytes == 43


def test_value_parsers() -> None:
    assert p.Identity.parse("M,S,F,1.0").protocol_version == "1.0"
    assert p.MeasurementValue.parse("15234,187,1") == p.MeasurementValue(15234, 187, 1)
    assert p.Progress.parse("4,ABORTED,2,9").next_row == 2
    assert p.RasterAck.parse("1,3,5") == p.RasterAck(1, 3, 5)
    for bad in ("1,2", "a,b,c", "-1,0,0"):
        with pytest.raises(ProtocolError):
            p.MeasurementValue.parse(bad)
    with pytest.raises(ProtocolError):
        p.Progress.parse("1,SLEEPING,0,0")
    with pytest.raises(ProtocolError):
        p.parse_float_value("nan", "PR")


def test_unit_conversions_round_trip() -> None:
    res = D46_ARCSEC_PER_POS
    assert p.positions_from_degrees(10.0, res) == 194
    assert abs(float(p.degrees_from_positions(3090, res)) - 158.914) < 1e-3
    positions = np.arange(-3090, 3091)
    back = [p.positions_from_degrees(d, res) for d in p.degrees_from_positions(positions, res)]
    assert back == positions.tolist()


def test_move_time_profiles() -> None:
    assert p.move_time_s(0, 1000, 2000) == 0.0
    assert p.move_time_s(1000, 1000, 2000) == pytest.approx(1.5)
    assert p.move_time_s(-100, 1000, 2000) == pytest.approx(2 * (100 / 2000) ** 0.5)


def test_points_per_second_matches_the_document_table() -> None:
    assert round(p.points_per_second(115200, 250)) == 2254
    assert round(p.points_per_second(921600, 40)) == 16168
