"""The composite driver (plain PTU + LWNX rangefinder) against the emulator playing both."""

from __future__ import annotations

import contextlib
import struct
import threading
from collections.abc import Iterator

import numpy as np
import pytest
import serial

from drivers import lwnx
from drivers.composite import CompositeScannerDriver
from selscan.geometry import points_from_polar
from selscan.windows import ScanWindow
from sim_device.faults import FaultConfig
from sim_device.link import DeviceLink
from sim_device.options import World, build_links
from sim_device.rangefinder import NoiseModel
from sim_device.transports import PtyServer, TcpServer

from emulator_fixtures import distances_to_scene  # isort: skip


@contextlib.contextmanager
def two_devices(kind: str) -> Iterator[tuple[str, str, list[DeviceLink]]]:
    world = World.load(
        mesh=None,
        scene="figurine",
        place=None,
        size_m=None,
        distance_m=None,
        seed=1,
        noise=NoiseModel(0, 0),
    )
    links = build_links(world, FaultConfig(), realtime=False, two_devices=True)
    servers: list[PtyServer | TcpServer] = [
        PtyServer(link) if kind == "pty" else TcpServer(link) for link in links
    ]
    stop = threading.Event()
    threads = [threading.Thread(target=s.serve_forever, args=(stop,), daemon=True) for s in servers]
    for t in threads:
        t.start()
    try:
        yield servers[0].url, servers[1].url, links
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5)
        for s in servers:
            s.close()


@pytest.mark.parametrize("kind", [pytest.param("pty", marks=pytest.mark.pty), "tcp"])
def test_composite_raster_lies_on_the_mesh(kind: str) -> None:
    window = ScanWindow.square((-1.0, 1.0), (-1.0, 1.0), 1.0)
    with two_devices(kind) as (ptu_url, rf_url, _):
        driver = CompositeScannerDriver(ptu_url, rangefinder=rf_url, settle_s=0.0)
        with driver:
            info = driver.identify()
            blocks = list(driver.raster(window))
    assert info.pan.resolution_deg == pytest.approx(185.1428 / 3600)
    assert sum(len(b) for b in blocks) == window.n_points
    pan = np.concatenate([b.pan_deg for b in blocks])
    tilt = np.concatenate([b.tilt_deg for b in blocks])
    rng = np.concatenate([b.range_m for b in blocks])
    points = points_from_polar(pan, tilt, rng)
    valid = np.isfinite(points).all(axis=1)
    assert valid.any()
    # The LW20 reports whole centimetres: half a centimetre along the beam at most.
    assert distances_to_scene(points[valid], "figurine").max() < 0.0051


def test_rangefinder_follows_the_ptu_beam() -> None:
    with two_devices("tcp") as (ptu_url, rf_url, links):
        with (
            serial.serial_for_url(ptu_url, timeout=1) as ptu,
            serial.serial_for_url(rf_url, timeout=1) as rf,
        ):
            decoder = lwnx.PacketDecoder()

            def distance_cm() -> int:
                rf.write(lwnx.read_request(lwnx.Command.DISTANCE_DATA))
                while True:
                    packets = decoder.decode(rf.read(1))
                    if packets:
                        return int(struct.unpack("<h", packets[0].data[:2])[0])

            straight = distance_cm()
            ptu.write(b"TP1000 ")
            assert ptu.read_until(b"\n").startswith(b"! E003"), "limits are on"
            ptu.write(b"TP-900 A ")
            assert ptu.read_until(b"\n") == b"*\r\n"
            assert ptu.read_until(b"\n") == b"*\r\n"
            down = distance_cm()
    assert straight > 0
    assert down != straight
    assert links[0].device.baud == 115200
