"""The emulated LWNX rangefinder: LW20 identity, distance data along the PTU beam, writes."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from drivers import lwnx
from sim_device.device import DeviceConfig, EmulatedScanner
from sim_device.lwnx_device import EmulatedLwnxRangefinder
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene

WALL_Z = 1.5


@pytest.fixture
def pair() -> tuple[EmulatedScanner, EmulatedLwnxRangefinder]:
    v = np.array([[-3.0, -3, WALL_Z], [3, -3, WALL_Z], [3, 3, WALL_Z], [-3, 3, WALL_Z]])
    mesh = Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), name="wall")
    laser = Rangefinder(MeshScene.from_mesh(mesh), RangefinderConfig(noise=NoiseModel(0, 0)))
    ptu = EmulatedScanner(None, DeviceConfig(scan_extensions=False))
    return ptu, EmulatedLwnxRangefinder(laser, ptu)


def request(
    rf: EmulatedLwnxRangefinder, command: int, data: bytes = b"", write: bool = False
) -> lwnx.Packet:
    out = rf.receive(lwnx.encode_packet(lwnx.Packet(command, data, write)))
    packets = lwnx.PacketDecoder().decode(b"".join(out))
    assert len(packets) == 1
    return packets[0]


def test_identity(pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder]) -> None:
    _, rf = pair
    assert lwnx.parse_text(request(rf, lwnx.Command.PRODUCT_NAME).data) == "LW20"
    assert lwnx.parse_firmware(request(rf, lwnx.Command.FIRMWARE_VERSION).data) == "1.6.4"
    assert lwnx.parse_text(request(rf, lwnx.Command.SERIAL_NUMBER).data) == "LW20-EMU-01"


def test_distance_follows_the_ptu(pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder]) -> None:
    ptu, rf = pair
    mask = int(lwnx.DistanceOutput.FIRST_RAW_CM | lwnx.DistanceOutput.FIRST_STRENGTH_PCT)
    reply = request(rf, lwnx.Command.DISTANCE_OUTPUT, struct.pack("<I", mask), write=True)
    assert struct.unpack("<I", reply.data)[0] == mask
    values = lwnx.parse_distance(request(rf, lwnx.Command.DISTANCE_DATA).data, mask)
    assert values[lwnx.DistanceOutput.FIRST_RAW_CM] == 150
    assert 0 < values[lwnx.DistanceOutput.FIRST_STRENGTH_PCT] <= 100
    ptu.receive(b"PP1000 ")
    # The PTU has not been waited for: on its clock it still points straight ahead.
    still = lwnx.parse_distance(request(rf, lwnx.Command.DISTANCE_DATA).data, mask)
    assert still[lwnx.DistanceOutput.FIRST_RAW_CM] == 150
    ptu.receive(b"A ")
    moved = lwnx.parse_distance(request(rf, lwnx.Command.DISTANCE_DATA).data, mask)
    pan = math.radians(1000 * 185.1428 / 3600)
    assert moved[lwnx.DistanceOutput.FIRST_RAW_CM] == round(100 * WALL_Z / math.cos(pan))


def test_laser_off_gives_no_return(pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder]) -> None:
    _, rf = pair
    assert request(rf, lwnx.Command.LASER_FIRING, b"\x00", write=True).data == b"\x00"
    values = lwnx.parse_distance(request(rf, lwnx.Command.DISTANCE_DATA).data, 0x11)
    assert values[lwnx.DistanceOutput.FIRST_RAW_CM] == -1


def test_bad_requests_get_a_text_message(
    pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder],
) -> None:
    _, rf = pair
    assert request(rf, 200).command == lwnx.Command.TEXT_MESSAGE
    assert request(rf, lwnx.Command.MEASUREMENT_MODE, b"\x09", write=True).command == 7
    assert request(rf, lwnx.Command.PRODUCT_NAME, b"x", write=True).command == 7


def test_baud_switches_after_the_reply(
    pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder],
) -> None:
    _, rf = pair
    assert rf.baud == 115200
    assert request(rf, lwnx.Command.BAUD_RATE, b"\x06", write=True).data == b"\x06"
    assert rf.baud == 460800


def test_stream_mode_pumps_distance_packets(
    pair: tuple[EmulatedScanner, EmulatedLwnxRangefinder],
) -> None:
    _, rf = pair
    assert not rf.streaming
    request(rf, lwnx.Command.STREAM, struct.pack("<I", 5), write=True)
    assert rf.streaming
    packets = lwnx.PacketDecoder().decode(b"".join(rf.pump() + rf.pump()))
    assert [p.command for p in packets] == [44, 44]
    assert rf.device_seconds == pytest.approx(2 / 388)
