"""The LightWare LWNX codec: framing, LightWare's own CRC routine, resync, fields."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers import lwnx


def _lightware_crc(data: bytes) -> int:
    """The CRC routine printed in LightWare's serial.md, transcribed to Python."""
    crc = 0
    for byte in data:
        code = (crc >> 8) & 0xFF
        code ^= byte
        code ^= code >> 4
        crc = (crc << 8) & 0xFFFF
        crc ^= code
        code = (code << 5) & 0xFFFF
        crc ^= code
        code = (code << 7) & 0xFFFF
        crc ^= code
    return crc


def test_product_name_read_request_layout() -> None:
    request = lwnx.read_request(lwnx.Command.PRODUCT_NAME)
    assert request[:4] == bytes([0xAA, 0x40, 0x00, 0x00])  # length 1 (id only) << 6, read
    assert struct.unpack("<H", request[4:])[0] == _lightware_crc(request[:4])


def test_write_flag_and_length_bits() -> None:
    packet = lwnx.write_request(lwnx.Command.LASER_FIRING, b"\x01")
    flags = struct.unpack_from("<H", packet, 1)[0]
    assert flags >> 6 == 2
    assert flags & 1 == 1


@given(st.integers(0, 255), st.binary(max_size=64), st.booleans())
def test_round_trip_and_lightware_crc(command: int, data: bytes, write: bool) -> None:
    packet = lwnx.Packet(command, data, write)
    raw = lwnx.encode_packet(packet)
    assert struct.unpack("<H", raw[-2:])[0] == _lightware_crc(raw[:-2])
    assert lwnx.PacketDecoder().decode(raw) == [packet]


def test_resync_after_garbage_and_bad_crc() -> None:
    good = lwnx.encode_packet(lwnx.Packet(44, b"\x10\x00\x20\x00"))
    bad = bytearray(good)
    bad[5] ^= 1
    decoder = lwnx.PacketDecoder()
    assert decoder.decode(b"\x00\xaa\xff\xff" + bytes(bad) + good) == [lwnx.Packet(44, good[4:-2])]
    assert decoder.crc_errors >= 1
    assert decoder.dropped_bytes >= 4 + len(bad)


def test_oversized_payload_is_refused() -> None:
    with pytest.raises(ValueError, match=r"1\.\.1023"):
        lwnx.encode_packet(lwnx.Packet(0, bytes(1023)))


def test_text_and_firmware_fields() -> None:
    assert lwnx.parse_text(lwnx.format_text("LW20")) == "LW20"
    assert len(lwnx.format_text("LW20")) == 16
    assert lwnx.parse_firmware(bytes([2, 1, 1, 0])) == "1.1.2"


def test_distance_fields_follow_the_output_mask() -> None:
    mask = lwnx.DistanceOutput.FIRST_RAW_CM | lwnx.DistanceOutput.FIRST_STRENGTH_PCT
    data = lwnx.format_distance({lwnx.DistanceOutput.FIRST_RAW_CM: 152}, mask)
    assert lwnx.parse_distance(data, mask) == {
        lwnx.DistanceOutput.FIRST_RAW_CM: 152,
        lwnx.DistanceOutput.FIRST_STRENGTH_PCT: 0,
    }
    with pytest.raises(ValueError, match="does not match"):
        lwnx.parse_distance(data + b"\x00\x00", mask)


@given(st.binary(max_size=300))
def test_random_bytes_never_raise_or_yield_a_bad_packet(data: bytes) -> None:
    for packet in lwnx.PacketDecoder().decode(data):
        raw = lwnx.encode_packet(packet)
        assert raw in data
