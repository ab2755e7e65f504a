"""The serial driver recovering from a dropped link and a power cycle, on ``scansim://``.

The emulator plays the faults (its own tests cover them); these tests check the driver's side:
rows arrive whole, in order and complete after a reconnect or a reset of the head.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from drivers.errors import DeviceConnectionError
from drivers.protocol import RasterMode
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.windows import ScanWindow

urlhandler = pytest.importorskip("sim_device.urlhandler")
WINDOW = ScanWindow.square((-6.0, 6.0), (-4.0, 4.0), 0.25)
TIMEOUTS = Timeouts(query_s=0.5, frame_margin_s=0.5, reconnect_s=5.0, busy_poll_s=0.05)
_names = itertools.count()


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def _url(faults: str) -> str:
    # A named head survives a reopen of its port, as a real head survives a replugged cable.
    return f"scansim://recovery{next(_names)}?scene=figurine&noise=0&{faults}"


def _driver(url: str, **options: object) -> SerialScannerDriver:
    # Continuous rows keep the modelled row time, and so the stream timeout, short.
    return SerialScannerDriver(
        url,
        timeouts=TIMEOUTS,
        mode=RasterMode.CONTINUOUS,
        **options,  # type: ignore[arg-type]
    )


def _scan(url: str, **options: object) -> tuple[list[int], SerialScannerDriver]:
    driver = _driver(url, **options)
    with driver:
        blocks = list(driver.raster(WINDOW))
    rows = [int(b.row[0]) for b in blocks]
    assert all(len(b) == WINDOW.n_cols for b in blocks)
    assert all(np.array_equal(b.col, np.arange(WINDOW.n_cols)) for b in blocks)
    return rows, driver


def test_a_dropped_link_is_reopened_and_the_raster_resumed() -> None:
    rows, driver = _scan(_url("link_drop_after_bytes=3000"))
    assert rows == list(range(WINDOW.n_rows))
    assert driver.reconnects == 1


def test_a_power_cycle_at_a_raised_baud_rate_is_recovered() -> None:
    rows, driver = _scan(_url("power_cycle_after_s=5"), link_baud=460800)
    assert rows == list(range(WINDOW.n_rows))
    assert driver.resumes + driver.reconnects >= 1


def test_reconnecting_gives_up_with_a_clear_message() -> None:
    # After the first drop every new connection drops at once: the head stays unreachable.
    url = _url("link_drop_after_bytes=3000," + ",".join(["0"] * 200))
    driver = _driver(url)
    driver.timeouts = dataclasses.replace(TIMEOUTS, reconnect_s=1.0)
    with driver, pytest.raises(DeviceConnectionError, match="could not reconnect within 1 s"):
        list(driver.raster(WINDOW))


def test_abort_mid_stream_leaves_the_head_ready_for_the_next_raster() -> None:
    with _driver(_url("seed=3")) as driver:
        rows = []
        for block in driver.raster(WINDOW):
            rows.append(int(block.row[0]))
            driver.abort()  # as a controller thread would; no break
        assert rows == [0]
        again = [int(b.row[0]) for b in driver.raster(WINDOW, start_row=1)]
        assert again == list(range(1, WINDOW.n_rows))
        assert driver.resumes == 0


@pytest.mark.parametrize("seed", [1, 2])
def test_a_garbling_link_yields_exactly_the_clean_scan(seed: int) -> None:
    with _driver(_url(f"seed={seed}")) as driver:
        reference = list(driver.raster(WINDOW))
    noisy_driver = _driver(_url(f"seed={seed}&corrupt=0.0005"))
    with noisy_driver:
        noisy = list(noisy_driver.raster(WINDOW))
    assert [int(b.row[0]) for b in noisy] == list(range(WINDOW.n_rows))
    for got, want in zip(noisy, reference, strict=True):
        np.testing.assert_array_equal(got.range_m, want.range_m)
        np.testing.assert_array_equal(got.pan_deg, want.pan_deg)
        np.testing.assert_array_equal(got.tilt_deg, want.tilt_deg)
        np.testing.assert_array_equal(got.flags, want.flags)
    assert noisy_driver.resumes >= 1


def test_open_finds_a_head_left_at_link_baud_by_an_earlier_session() -> None:
    url = _url("seed=4")
    first = _driver(url, link_baud=460800)
    first.open()
    first.close()  # no safe stop, no power cycle: the head stays at 460800 baud
    with _driver(url, link_baud=460800) as second:
        assert second.identify().extra["baud"] == "460800"
        assert len(list(second.raster(WINDOW))) == WINDOW.n_rows
