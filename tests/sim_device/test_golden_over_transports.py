"""Every golden exchange and frame of docs/protocol.md through a real pty and over TCP."""

from __future__ import annotations

import threading

import pytest
import serial
from sim_helpers import golden_shots, golden_vectors, golden_walk

from sim_device.device import EmulatedScanner
from sim_device.link import DeviceLink
from sim_device.transports import PtyServer, TcpServer


class SerialWire:
    """The host's end on a pyserial port."""

    def __init__(self, port: serial.SerialBase) -> None:
        self.port = port

    def send(self, data: bytes) -> None:
        self.port.write(data)

    def read_exact(self, n: int) -> bytes:
        return bytes(self.port.read(n))

    def read_line(self) -> bytes:
        return bytes(self.port.read_until(b"\n"))

    def set_baud(self, baud: int) -> None:
        self.port.baudrate = baud


@pytest.mark.parametrize("kind", [pytest.param("pty", marks=pytest.mark.pty), "tcp"])
def test_golden_exchanges_over_a_transport(kind: str) -> None:
    shots = golden_shots()
    link = DeviceLink(EmulatedScanner(shots))
    server: PtyServer | TcpServer = PtyServer(link) if kind == "pty" else TcpServer(link)
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        with serial.serial_for_url(server.url, baudrate=115200, timeout=2.0) as port:
            assert golden_walk(SerialWire(port), shots) == len(golden_vectors()["exchange"])
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()
