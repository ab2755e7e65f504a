"""The serial driver against the emulated head, in-process, over TCP and over a real pty."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from emulator_fixtures import TRANSPORTS, Emulator, distances_to_scene, emulator

from drivers.errors import DeviceFault, LimitError
from drivers.interface import SampleBlock, SampleFlags
from drivers.serial_driver import SerialScannerDriver
from selscan.geometry import polar_from_points
from selscan.windows import ScanWindow
from sim_device.rangefinder import NoiseModel
from sim_device.scenes import build_scene


def _marks(transport: str) -> list[pytest.MarkDecorator]:
    return [pytest.mark.pty] if transport == "pty" else []


PARAMS = [pytest.param(t, marks=_marks(t), id=t) for t in TRANSPORTS]


@pytest.fixture(params=PARAMS)
def head(request: pytest.FixtureRequest) -> Iterator[Emulator]:
    with emulator(request.param) as emu:
        yield emu


def window_on(scene: str, half_deg: float = 3.0, step_deg: float = 0.5) -> ScanWindow:
    """A small window centred on the scene's bounding box."""
    lo, hi = build_scene(scene).bounds
    pan, tilt, _ = polar_from_points(((lo + hi) / 2)[None, :])
    p, t = round(float(pan[0]), 1), round(float(tilt[0]), 1)
    return ScanWindow.square((p - half_deg, p + half_deg), (t - half_deg, t + half_deg), step_deg)


def scan(url: str, window: ScanWindow) -> tuple[list[SampleBlock], SerialScannerDriver]:
    driver = SerialScannerDriver.from_url(url)
    with driver:
        blocks = list(driver.raster(window))
    return blocks, driver


def test_identify(head: Emulator) -> None:
    with SerialScannerDriver.from_url(head.url) as driver:
        info = driver.identify()
    assert (info.model, info.serial, info.protocol_version) == ("SELSCAN-H1", "SH1-000001", "1.0")
    res = 185.1428 / 3600
    assert info.pan.resolution_deg == pytest.approx(res)
    assert info.pan.min_deg == pytest.approx(-3090 * res)
    assert info.tilt.max_deg == pytest.approx(604 * res)


def test_moves_and_measure(head: Emulator) -> None:
    with SerialScannerDriver.from_url(head.url) as driver:
        driver.move_to(1.0, -2.0)
        m = driver.measure()
        clock = driver.device_seconds()
    assert m.flags & SampleFlags.VALID
    assert 0.5 < m.range_m < 3.0
    assert clock > 0


def test_limits_are_checked_before_sending(head: Emulator) -> None:
    with SerialScannerDriver.from_url(head.url) as driver:
        with pytest.raises(LimitError):
            driver.move_to(0.0, 45.0)
        driver.move_to(0.0, 0.0)


def test_device_rejection_is_a_device_fault() -> None:
    from sim_device.faults import FaultConfig

    with emulator("tcp", faults=FaultConfig(fail_commands={"$LM": math.inf})) as emu:
        with SerialScannerDriver.from_url(emu.url) as driver:
            with pytest.raises(DeviceFault) as info:
                driver.measure()
    assert info.value.code == 201


@pytest.mark.parametrize("scene", ["door", "chair", "figurine"])
def test_raster_points_lie_on_the_mesh(scene: str) -> None:
    window = window_on(scene)
    with emulator("scansim", scene) as emu:
        blocks, driver = scan(emu.url, window)
    assert [int(b.row[0]) for b in blocks] == list(range(window.n_rows))
    assert sum(len(b) for b in blocks) == window.n_points
    points = np.concatenate([driver.points(b) for b in blocks])
    valid = np.isfinite(points).all(axis=1)
    assert valid.sum() > window.n_points // 4
    # Noise off: only the 0.1 mm range quantum (and float32 ray casting) is left.
    assert distances_to_scene(points[valid], scene).max() < 1.5e-4


def test_noisy_raster_lies_on_the_mesh_within_the_noise() -> None:
    window = window_on("chair", half_deg=2.0, step_deg=0.25)
    noise = NoiseModel(2.0, 100.0)
    with emulator("scansim", "chair", noise=noise) as emu:
        blocks, driver = scan(emu.url, window)
    points = np.concatenate([driver.points(b) for b in blocks])
    points = points[np.isfinite(points).all(axis=1)]
    d = distances_to_scene(points, "chair")
    sigma = float(noise.sigma_m(1.5))
    assert d.max() < 5 * sigma
    assert np.median(d) > 0.1 * sigma, "noise is on"


@pytest.mark.parametrize("transport", PARAMS)
def test_raster_is_the_same_over_every_transport(transport: str) -> None:
    window = window_on("figurine", half_deg=1.0, step_deg=0.25)
    with emulator("scansim", "figurine") as reference:
        expected, _ = scan(reference.url, window)
    with emulator(transport, "figurine") as emu:
        got, _ = scan(emu.url, window)
    for a, b in zip(expected, got, strict=True):
        assert np.array_equal(a.range_m, b.range_m, equal_nan=True)
        assert np.array_equal(a.pan_deg, b.pan_deg)
