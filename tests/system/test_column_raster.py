"""Rasters by columns (``$RS`` mode bit 4) end to end: serial driver, wire, emulator, model.

A window ``by_columns`` must give the same poses and, noise-free, the same ranges as the same
window by rows; its rows and columns must come back labelled as the window's; the head's clock
must agree with the device-time model, on the factory head and on one with different axes.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from drivers import protocol as p
from drivers.serial_driver import SerialScannerDriver
from selscan.device_time import TIMING_QUERIES, HeadTiming, window_time
from selscan.windows import ColumnWindow, ScanWindow

urlhandler = pytest.importorskip("sim_device.urlhandler")
_names = itertools.count()
WINDOW = ScanWindow(-3.0, 3.0, -8.0, 8.0, 0.2, 0.1)


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def _open(mode: int, settings: tuple[str, ...] = ()) -> SerialScannerDriver:
    driver = SerialScannerDriver(
        f"scansim://columns{next(_names)}?scene=door&noise=0", mode=p.RasterMode(mode)
    )
    driver.open()
    for setting in settings:
        driver._require_link().exchange(p.Command(setting[:2], int(setting[2:])))
    return driver


def _scan(driver: SerialScannerDriver, window: ScanWindow) -> dict[str, np.ndarray]:
    blocks = list(driver.raster(window))
    return {
        k: np.concatenate([getattr(b, k) for b in blocks])
        for k in ("row", "col", "pan_deg", "tilt_deg", "range_m")
    }


def _by_pose(scan: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    order = np.lexsort((scan["col"], scan["row"]))
    return {k: v[order] for k, v in scan.items()}


@pytest.mark.parametrize("mode", [0, 1, 3])
def test_columns_scan_the_same_poses_and_ranges_as_rows(mode: int) -> None:
    driver = _open(mode)
    try:
        rows = _by_pose(_scan(driver, WINDOW))
        columns_raw = _scan(driver, ColumnWindow(*dataclasses.astuple(WINDOW)))
    finally:
        driver.close()
    # One block per line, in line order: the first line is column 0, all its rows.
    assert np.all(columns_raw["col"][: WINDOW.n_rows] == 0)
    assert list(columns_raw["row"][: WINDOW.n_rows]) == list(range(WINDOW.n_rows))
    columns = _by_pose(columns_raw)
    assert columns["pan_deg"].size == WINDOW.n_points
    for key in ("row", "col", "pan_deg", "tilt_deg"):
        np.testing.assert_array_equal(columns[key], rows[key])
    np.testing.assert_array_equal(np.isnan(columns["range_m"]), np.isnan(rows["range_m"]))
    assert np.isfinite(rows["range_m"]).any()
    np.testing.assert_allclose(columns["range_m"], rows["range_m"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("head", [(), ("TS700", "TA9000", "PA3000")])
@pytest.mark.parametrize("mode", [0, 3])
def test_the_model_prices_a_column_raster_as_the_head_clocks_it(
    mode: int, head: tuple[str, ...]
) -> None:
    driver = _open(mode, head)
    try:
        link = driver._require_link()
        timing = HeadTiming.from_queries({op: link.query_float(op) for op in TIMING_QUERIES})
        window = ColumnWindow(*dataclasses.astuple(WINDOW))
        pose = (link.query_int("PP"), link.query_int("TP"))
        before = driver.device_seconds()
        list(driver.raster(window))
        measured = driver.device_seconds() - before
    finally:
        driver.close()
    predicted = window_time(window, timing, mode, pose)
    assert predicted.seconds == pytest.approx(measured, rel=1e-4)
    # Columns differ from rows where the axes differ: the model must not price them alike.
    if head:
        rows_s = window_time(WINDOW, timing, mode, pose).seconds
        assert abs(rows_s - predicted.seconds) > 0.01 * predicted.seconds
