"""Codec against the golden vectors of docs/protocol.md, byte for byte."""

from __future__ import annotations

from typing import Any

import pytest
from protocol_golden import VECTORS, command_of, frame_of, parsed_of, unhex

from drivers import protocol as p


def _ids(vectors: list[dict[str, Any]]) -> list[str]:
    return [v["name"] for v in vectors]


def test_document_has_enough_vectors() -> None:
    assert len(VECTORS["exchange"]) >= 12
    assert {v["type"] for v in VECTORS["frame"]} == {"SAMPLES", "END", "EVENT", "REPLY"}


@pytest.mark.parametrize("vector", VECTORS["exchange"], ids=_ids(VECTORS["exchange"]))
def test_exchange(vector: dict[str, Any]) -> None:
    send = unhex(vector["send_hex"])
    reply = unhex(vector["reply_hex"])
    assert send == vector["send"].encode("ascii"), "hex and text of the request disagree"
    assert reply == vector["reply"].encode("ascii"), "hex and text of the reply disagree"
    command = command_of(vector)
    assert p.encode_command(command) == send
    assert p.parse_command(send.rstrip(b" ")) == command
    assert p.CommandSplitter().feed(send) == [send.rstrip(b" ")]
    parsed = parsed_of(vector["parsed"])
    assert p.parse_reply_line(reply) == parsed
    assert reply.endswith(b"\r\n")
    assert p.LineSplitter().feed(reply) == [reply[:-2]]
    events = b"".join(f"!{e.axis}".encode() for e in parsed.events)
    assert parsed.reply is not None
    assert events + p.encode_reply(parsed.reply) == reply


@pytest.mark.parametrize("vector", VECTORS["rejected"], ids=_ids(VECTORS["rejected"]))
def test_rejected(vector: dict[str, Any]) -> None:
    send = unhex(vector["send_hex"])
    assert send == vector["send"].encode("ascii")
    [token] = p.CommandSplitter().feed(send)
    assert token is not None
    with pytest.raises(p.CommandError) as caught:
        p.parse_command(token)
    reply = unhex(vector["reply_hex"])
    assert p.encode_reply(caught.value.reply()) == reply
    assert p.parse_reply_line(reply) == parsed_of(vector["parsed"])


@pytest.mark.parametrize("vector", VECTORS["line"], ids=_ids(VECTORS["line"]))
def test_device_line(vector: dict[str, Any]) -> None:
    line = unhex(vector["line_hex"])
    assert line == vector["line"].encode("ascii")
    assert p.parse_reply_line(line) == parsed_of(vector["parsed"])


@pytest.mark.parametrize("vector", VECTORS["frame"], ids=_ids(VECTORS["frame"]))
def test_frame(vector: dict[str, Any]) -> None:
    data = unhex(vector["hex"])
    frame = frame_of(vector)
    assert p.encode_frame(frame) == data
    decoder = p.FrameDecoder()
    assert decoder.decode(data) == [frame]
    assert decoder.dropped_bytes == 0
    assert decoder.buffered == 0


def test_the_documented_stream_decodes_in_order() -> None:
    frames = [frame_of(v) for v in VECTORS["frame"][:4]]
    stream = b"".join(unhex(v["hex"]) for v in VECTORS["frame"][:4])
    decoded = p.FrameDecoder().decode(stream)
    assert decoded == frames
    assert [f.seq for f in decoded] == [0, 1, 2, 3]
    samples = [f for f in decoded if isinstance(f, p.SampleFrame)]
    assert sorted(samples[1].columns().tolist()) == [0, 1, 2, 3, 4]
    end = decoded[-1]
    assert isinstance(end, p.EndFrame)
    assert end.count == sum(f.count for f in samples)


def _reference_crc(data: bytes) -> int:
    """Bitwise CRC-16/XMODEM, written from the definition, to check the fast one."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


@pytest.mark.parametrize("vector", VECTORS["crc"], ids=_ids(VECTORS["crc"]))
def test_crc(vector: dict[str, Any]) -> None:
    data = unhex(vector["data_hex"])
    assert p.crc16_xmodem(data) == vector["crc"]
    assert _reference_crc(data) == vector["crc"]


@pytest.mark.parametrize("vector", VECTORS["frame"], ids=_ids(VECTORS["frame"]))
def test_frame_crc_matches_reference(vector: dict[str, Any]) -> None:
    data = unhex(vector["hex"])
    assert int.from_bytes(data[-2:], "little") == _reference_crc(data[:-2])
