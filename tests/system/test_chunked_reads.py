"""Chunked reads on every transport: never a byte per system call (issue 3, "Reading is chunked").

pyserial's ``socket://`` port reports ``in_waiting`` as 0 or 1, so a driver that reads what is
"waiting" makes one ``recv`` per byte or two. These tests count the reads that reach the OS
while a real raster streams from the emulator, and the bytes each one brought.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from typing import Any

import pytest
from emulator_fixtures import emulator

from drivers.errors import DeviceConnectionError
from drivers.serial_driver import SerialScannerDriver
from selscan.windows import ScanWindow

WINDOW = ScanWindow.square((-3.0, 3.0), (-3.0, 3.0), 0.25)  # 25 x 25 stop-and-shoot raster
MIN_MEAN_BYTES = 32
"""A raster row is about 150 bytes; per-byte reading brings at most 2 bytes a call."""


class CountingSocket:
    """A socket stand-in that records the size of every ``recv`` and forwards everything."""

    def __init__(self, sock: socket.socket) -> None:
        self._sock = sock
        self.sizes: list[int] = []

    def recv(self, size: int, *flags: int) -> bytes:
        data = self._sock.recv(size, *flags)
        self.sizes.append(len(data))
        return data

    def fileno(self) -> int:
        return self._sock.fileno()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


def _raster_points(driver: SerialScannerDriver) -> int:
    return sum(len(block) for block in driver.raster(WINDOW))


def _summary(sizes: list[int]) -> str:
    return f"{len(sizes)} reads, {sum(sizes)} bytes, sizes {sorted(sizes)[:10]}..."


def test_tcp_reads_arrive_in_chunks_not_bytes() -> None:
    with emulator("tcp") as emu, SerialScannerDriver.from_url(emu.url) as driver:
        port = driver._link.port
        counter = CountingSocket(port._socket)
        port._socket = counter
        points = _raster_points(driver)
    assert points == WINDOW.n_cols * WINDOW.n_rows
    sizes = [n for n in counter.sizes if n]
    assert sum(sizes) > 4 * points  # the whole stream (about 6 bytes a sample) went through recv
    assert sum(sizes) / len(sizes) >= MIN_MEAN_BYTES, _summary(sizes)


def test_tcp_link_loss_while_reading_is_a_connection_error() -> None:
    with emulator("tcp") as emu, SerialScannerDriver.from_url(emu.url) as driver:
        link = driver._link
        port = link.port
        port._socket.shutdown(socket.SHUT_RDWR)  # the socket now reads as closed (EOF)
        with pytest.raises(DeviceConnectionError, match="lost while reading"):
            link.read_chunk()


@pytest.mark.pty
def test_pty_reads_arrive_in_chunks_not_bytes() -> None:
    with emulator("pty") as emu, SerialScannerDriver.from_url(emu.url) as driver:
        port = driver._link.port
        sizes: list[int] = []
        read: Callable[[int], bytes] = port.read

        def counting_read(size: int = 1) -> bytes:
            data = read(size)
            sizes.append(len(data))
            return data

        port.read = counting_read
        points = _raster_points(driver)
    assert points == WINDOW.n_cols * WINDOW.n_rows
    sizes = [n for n in sizes if n]
    assert sum(sizes) / len(sizes) >= MIN_MEAN_BYTES, _summary(sizes)
