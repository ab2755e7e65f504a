"""Hypothesis fuzzing of the reply, command and frame parsers.

Random and mutated input never hangs, never raises anything but the documented errors, and
never yields a frame that failed its CRC.
"""

from __future__ import annotations

import itertools

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scripted_port import ScriptedPort

from drivers import protocol as p
from drivers.errors import ScannerError
from drivers.serial_link import SerialLink, Timeouts

seqs = st.integers(0, 0xFFFF)


@st.composite
def sample_frames(draw: st.DrawFn) -> p.SampleFrame:
    n = draw(st.integers(0, 40))
    ints = st.integers(-(2**31), 2**31 - 1)
    return p.sample_frame(
        draw(seqs),
        draw(seqs),
        draw(seqs),
        draw(seqs),
        draw(ints),
        draw(ints),
        draw(ints),
        draw(st.lists(st.integers(0, p.MAX_RANGE_UNITS), min_size=n, max_size=n)),
        draw(st.lists(st.integers(0, 255), min_size=n, max_size=n)),
        draw(st.lists(st.integers(0, 255), min_size=n, max_size=n)),
    )


frames = st.one_of(
    sample_frames(),
    st.builds(p.EndFrame, seqs, seqs, st.integers(0, 2**32 - 1), seqs, st.integers(0, 255)),
    st.builds(
        p.EventFrame, seqs, seqs, st.integers(0, 255), st.integers(0, 255), st.integers(-5, 5)
    ),
    st.builds(
        p.ReplyFrame,
        seqs,
        st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), min_size=1, max_size=128),
    ),
)


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    return [data[a:b] for a, b in itertools.pairwise(points)]


def _decode_all(chunks: list[bytes]) -> list[p.Frame]:
    decoder = p.FrameDecoder()
    out: list[p.Frame] = []
    for chunk in chunks:
        decoder.feed(chunk)
        while (frame := decoder.next_frame()) is not None:
            out.append(frame)
    return out


@given(st.binary(max_size=2000), st.lists(st.integers(0, 4000), max_size=8))
def test_random_bytes_never_raise_and_only_yield_crc_valid_frames(
    data: bytes, cuts: list[int]
) -> None:
    for frame in _decode_all(_chunks(data, cuts)):
        assert p.encode_frame(frame) in data


@given(
    st.lists(frames, min_size=1, max_size=6),
    st.lists(st.binary(max_size=40), min_size=7, max_size=7),
    st.lists(st.integers(0, 10000), max_size=10),
)
def test_frames_survive_garbage_between_them_and_any_chunking(
    items: list[p.Frame], garbage: list[bytes], cuts: list[int]
) -> None:
    encoded = [p.encode_frame(f) for f in items]
    stream = garbage[0] + b"".join(e + g for e, g in zip(encoded, garbage[1:], strict=False))
    decoded = _decode_all(_chunks(stream, cuts))
    decoded_bytes = [p.encode_frame(f) for f in decoded]
    it = iter(decoded_bytes)
    assert all(any(e == d for d in it) for e in encoded), "a frame was lost"
    assert all(d in stream for d in decoded_bytes)


@settings(suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(frames, min_size=2, max_size=5),
    st.integers(0, 4),
    st.lists(st.integers(0, 10**6), min_size=1, max_size=3),
)
def test_up_to_three_bit_errors_in_a_frame_are_always_caught(
    items: list[p.Frame], victim_index: int, flips: list[int]
) -> None:
    encoded = [p.encode_frame(f) for f in items]
    victim = victim_index % len(encoded)
    damaged = bytearray(encoded[victim])
    body_bits = (len(damaged) - 3) * 8  # type, seq, payload and CRC: the length stays intact
    positions = {3 * 8 + f % body_bits for f in flips}
    for bit in positions:
        damaged[bit // 8] ^= 1 << (bit % 8)
    stream = b"".join(bytes(damaged) if i == victim else e for i, e in enumerate(encoded))
    decoded = [p.encode_frame(f) for f in _decode_all([stream])]
    assert bytes(damaged) not in decoded or bytes(damaged) == encoded[victim]
    others = [e for i, e in enumerate(encoded) if i != victim]
    assert [d for d in decoded if d != bytes(damaged)] == others


@given(st.binary(max_size=300))
def test_reply_parser_never_raises(line: bytes) -> None:
    parsed = p.parse_reply_line(line)
    assert parsed.reply is None or parsed.noise is None


@given(st.text(max_size=80))
def test_command_parser_raises_only_command_errors(token: str) -> None:
    try:
        command = p.parse_command(token)
    except p.CommandError as err:
        code = int(err.error_code)
    else:
        code = 0
        assert p.parse_command(p.encode_command(command).decode()) == command
    assert 0 <= code <= 299


@given(st.binary(max_size=600), st.integers(1, 64))
def test_splitters_never_raise_and_stay_bounded(data: bytes, max_line: int) -> None:
    splitter = p.CommandSplitter(max_line=max_line)
    tokens = splitter.feed(data)
    assert all(t is None or 0 < len(t) <= max_line for t in tokens)
    lines = p.LineSplitter(max_line=max_line)
    assert all(b"\n" not in line for line in lines.feed(data))
    assert len(lines.take_pending()) <= max_line


FAST = Timeouts(query_s=0.01, poll_s=0.001)


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=200))
def test_link_turns_any_device_bytes_into_a_value_or_a_documented_error(noise: bytes) -> None:
    link = SerialLink(ScriptedPort([(b"PP ", noise)], poll_s=0.001), FAST, retries=0)
    try:
        value = link.exchange(p.Command("PP"))
    except ScannerError:
        return
    assert isinstance(value, str)
