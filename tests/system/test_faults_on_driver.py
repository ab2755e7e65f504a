"""Each injected fault against the serial driver: its documented recovery, or its error.

The emulator's noise is reproducible per pose, so a raster that recovered from faults must
return exactly the ranges of an undisturbed one: recovery may cost time, never data.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from emulator_fixtures import emulator

from drivers.errors import DeviceConnectionError, DeviceFault, DeviceTimeoutError, ProtocolError
from drivers.interface import SampleBlock
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.windows import ScanWindow
from sim_device.device import EmulatedScanner
from sim_device.faults import FaultConfig
from sim_device.urlhandler.protocol_scansim import open_link, release

WINDOW = ScanWindow.square((-3.0, 3.0), (-3.0, 3.0), 0.3)
FAST = Timeouts(frame_margin_s=0.3, query_s=0.5, drain_max_s=1.0)


def raster(url: str) -> tuple[list[SampleBlock], int]:
    with SerialScannerDriver.from_url(url, timeouts=FAST) as driver:
        blocks = list(driver.raster(WINDOW))
        return blocks, driver.resumes


@pytest.fixture(scope="module")
def reference() -> list[SampleBlock]:
    with emulator("scansim", "figurine") as emu:
        return raster(emu.url)[0]


def same(a: list[SampleBlock], b: list[SampleBlock]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.range_m, y.range_m, equal_nan=True) and np.array_equal(x.col, y.col)
        for x, y in zip(a, b, strict=True)
    )


@pytest.mark.parametrize(
    "faults",
    [
        pytest.param({"corrupt_p": 0.0005}, id="corrupt"),
        pytest.param({"drop_p": 0.03}, id="drop"),
    ],
)
def test_link_noise_is_recovered_or_reported(
    reference: list[SampleBlock], faults: dict[str, float]
) -> None:
    recovered = 0
    for seed in range(6):
        config = FaultConfig(seed=seed, **faults)  # type: ignore[arg-type]
        with emulator("scansim", "figurine", faults=config) as emu:
            try:
                blocks, resumes = raster(emu.url)
            except (ProtocolError, DeviceTimeoutError):
                continue  # a documented error: the driver could not make sense of the link
        assert same(blocks, reference), f"seed {seed}: data changed under faults"
        recovered += resumes > 0
    assert recovered >= 1, "at least one run had to resume and did"


def test_delayed_replies_change_nothing(reference: list[SampleBlock]) -> None:
    with emulator("scansim", "figurine", faults=FaultConfig(delay_ms=15)) as emu:
        blocks, resumes = raster(emu.url)
    assert same(blocks, reference)
    assert resumes == 0


def test_command_fault_is_a_device_fault_then_the_head_works() -> None:
    faults = FaultConfig(fail_commands={"$LM": 1.0, "A": 1.0})
    with emulator("tcp", "figurine", faults=faults) as emu:
        with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
            with pytest.raises(DeviceFault) as laser:
                driver.measure()
            assert laser.value.code == 201
            driver.set_laser(True)  # a laser fault leaves the laser off
            assert math.isfinite(driver.measure().range_m)
            with pytest.raises(DeviceFault) as axis:
                driver.move_to(1.0, 1.0)
            assert axis.value.code == 202
            driver.move_to(1.0, 1.0)


def test_power_cycle_mid_raster_is_recovered_or_reported(reference: list[SampleBlock]) -> None:
    """The driver may resume by itself (laser back on) or raise DeviceFault naming the row."""
    # The window takes about 7.6 device seconds: the head dies a third of the way through.
    faults = FaultConfig(power_cycle_after_s=2.5)
    with emulator("scansim", "figurine", faults=faults, name="power-cycle") as emu:
        got: list[SampleBlock] = []
        reported = ""
        try:
            with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
                for block in driver.raster(WINDOW):
                    got.append(block)
        except DeviceFault as err:
            reported = str(err)
        try:
            if reported:
                assert f"start_row={len(got)}" in reported or "Laser is off" in reported
                assert 0 < len(got) < len(reference)
                with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
                    got += list(driver.raster(WINDOW, start_row=len(got)))
            head = open_link(emu.url).device
            assert isinstance(head, EmulatedScanner)
            assert head.power_cycles == 1
        finally:
            release("power-cycle")
    assert same(got, reference)


@pytest.mark.parametrize("transport", ["scansim", "tcp"])
def test_busy_homing_after_power_up_is_waited_out(
    transport: str, reference: list[SampleBlock]
) -> None:
    with emulator(transport, "figurine", home=True) as emu:
        start = time.monotonic()
        with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
            waited = time.monotonic() - start
            blocks = list(driver.raster(WINDOW))
    assert waited > 0.5, "the head answered E101 while it homed"
    assert same(blocks, reference)


@pytest.mark.pty
def test_link_cut_on_a_pty_is_recovered_or_reported(reference: list[SampleBlock]) -> None:
    """A cut pty goes silent; the driver reconnects (or raises and a new connection resumes)."""
    faults = FaultConfig(link_drop_after_bytes=(1200,))
    with emulator("pty", "figurine", faults=faults) as emu:
        got: list[SampleBlock] = []
        try:
            with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
                for block in driver.raster(WINDOW):
                    got.append(block)
        except (DeviceTimeoutError, DeviceConnectionError):
            with SerialScannerDriver.from_url(emu.url, timeouts=FAST) as driver:
                got += list(driver.raster(WINDOW, start_row=len(got)))
    assert same(got, reference)
