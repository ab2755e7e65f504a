"""Honest geometry in continuous mode: shots taken, and reported, where the head triggered.

Noise-free, on the emulated door, one window is scanned stop-and-shoot and as continuous
serpentine sweeps (at the top speed, factory and raised accelerations, so rows begin and end
on the ramps): the poses are the same grid positions, the ranges the same, and every point lies
on the surface as exactly in one mode as in the other (0.1 mm range units).
"""

from __future__ import annotations

import numpy as np
import pytest

from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, ScanSettings
from drivers.serial_driver import SerialScannerDriver
from selscan.geometry import points_from_polar
from selscan.windows import ScanWindow
from sim_device.urlhandler import register_url_handler

from emulator_fixtures import distances_to_scene  # isort: skip

register_url_handler()
WINDOW = ScanWindow(-12.0, 14.0, -15.0, 12.0, 0.5, 1.5)  # 51 columns: rows on their ramps


def _scan(settings: ScanSettings) -> dict[str, np.ndarray]:
    with SerialScannerDriver("scansim://?scene=door&noise=0") as driver:
        driver.set_scan(settings)
        blocks = list(driver.raster(WINDOW))
    order = lambda name: np.concatenate([getattr(b, name) for b in blocks])  # noqa: E731
    rows, cols = order("row"), order("col")
    index = np.lexsort((cols, rows))
    return {k: order(k)[index] for k in ("row", "col", "pan_deg", "tilt_deg", "range_m")}


@pytest.mark.parametrize("accel_deg_s2", [102.857, 2000.0])
def test_continuous_points_lie_on_the_surface_as_exactly_as_stop_and_shoot(accel_deg_s2: float):
    stop = _scan(ScanSettings(STOP_AND_SHOOT, False))
    sweep = _scan(ScanSettings(CONTINUOUS, True, 149.14, accel_deg_s2))
    assert len(stop["range_m"]) == len(sweep["range_m"]) == WINDOW.n_points
    for key in ("row", "col", "pan_deg", "tilt_deg"):
        np.testing.assert_array_equal(sweep[key], stop[key], err_msg=key)
    np.testing.assert_array_equal(np.isfinite(sweep["range_m"]), np.isfinite(stop["range_m"]))
    hit = np.isfinite(stop["range_m"])
    assert hit.sum() > WINDOW.n_points // 3
    distances = {}
    for name, scan in (("stop", stop), ("sweep", sweep)):
        pan, tilt, rng = (scan[k][hit] for k in ("pan_deg", "tilt_deg", "range_m"))
        points = points_from_polar(pan, tilt, rng)
        distances[name] = distances_to_scene(points, "door")
        # Ranges travel in 0.1 mm: a noise-free point is within that (and float32) of the door.
        assert distances[name].max() < 1.5e-4, name
    np.testing.assert_allclose(distances["sweep"], distances["stop"], atol=1e-9)
