"""The power-up banner: what a client that connects later sees, and that the driver needs none.

The decision (docs/emulator.md, "The banner"): a connection is not a power-up, so a new client
gets no banner, as a host that opens the port of a head powered up earlier sees nothing. Only
a power cycle while a client is connected sends one, and the driver ignores it wherever it
lands; it identifies the head with ``$ID``.
"""

from __future__ import annotations

import time

import pytest
import serial
from emulator_fixtures import emulator

from drivers.serial_driver import SerialScannerDriver
from sim_device.faults import FaultConfig

QUIET_S = 0.3
"""How long a fresh client listens: the emulator answers in milliseconds when it sends."""

KINDS = [pytest.param("pty", marks=pytest.mark.pty), "tcp"]


def _listen(url: str) -> bytes:
    """Everything a client that opens ``url`` and sends nothing hears within QUIET_S."""
    port = serial.serial_for_url(url, baudrate=115200, timeout=0.05)
    try:
        heard = b""
        deadline = time.monotonic() + QUIET_S
        while time.monotonic() < deadline:
            heard += port.read(4096)
        return heard
    finally:
        port.close()


@pytest.mark.parametrize("kind", KINDS)
def test_a_new_connection_gets_no_banner_and_the_driver_needs_none(kind: str) -> None:
    with emulator(kind) as emu:
        assert _listen(emu.url) == b""  # the head was powered up before anyone listened
        with SerialScannerDriver.from_url(emu.url) as driver:
            assert driver.identify().model == "SELSCAN-H1"
        assert _listen(emu.url) == b""  # nor does a reconnect replay it


@pytest.mark.parametrize("kind", KINDS)
def test_a_power_cycle_sends_the_banner_to_the_connected_client(kind: str) -> None:
    faults = FaultConfig(power_cycle_after_s=0.5)
    with emulator(kind, faults=faults) as emu:
        port = serial.serial_for_url(emu.url, baudrate=115200, timeout=0.05)
        try:
            port.write(b"PP3000 A ")  # a 3 s move: the head dies half-way
            heard = b""
            deadline = time.monotonic() + 5.0
            while b"firmware" not in heard and time.monotonic() < deadline:
                heard += port.read(4096)
        finally:
            port.close()
        assert b"SELSCAN-H1 pan-tilt/laser head firmware" in heard
        assert emu.link is not None
        assert emu.link.device.power_cycles == 1
        with SerialScannerDriver.from_url(emu.url) as driver:  # after it: no banner, no matter
            assert driver.identify().model == "SELSCAN-H1"
