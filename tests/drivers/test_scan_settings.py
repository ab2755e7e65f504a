"""The head's timing in the device description, and ``set_scan``: mode, speed, acceleration.

On the emulated selscan head (both modes, bounds read at connect), the composite driver's PTU
(stop-and-shoot only) by transcript, and the default that ``ContextManagedDriver`` gives a
third-party driver.
"""

from __future__ import annotations

import itertools

import pytest
from driver_scripts import FAST
from scripted_port import expected_protocol
from test_composite import PTU_CONNECT, PTU_STOP, RF_CONNECT, RF_STOP, _driver

from drivers import protocol as p
from drivers.errors import LimitError
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, DeviceInfo, ScanSettings
from drivers.lifecycle import ContextManagedDriver
from drivers.serial_driver import SerialScannerDriver
from selscan.device_time import TIMING_QUERIES, HeadTiming
from selscan.windows import ScanWindow

urlhandler = pytest.importorskip("sim_device.urlhandler")
DEG_PER_POS = 185.1428 / 3600
_names = itertools.count()


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def _open() -> SerialScannerDriver:
    driver = SerialScannerDriver(f"scansim://settings{next(_names)}?scene=door", timeouts=FAST)
    driver.open()
    return driver


def _queried(driver: SerialScannerDriver) -> HeadTiming:
    link = driver._require_link()
    return HeadTiming.from_queries({op: link.query_float(op) for op in TIMING_QUERIES})


def test_the_selscan_head_reports_its_timing_bounds_and_both_modes() -> None:
    with _open() as driver:
        info = driver.identify()
        assert info.timing == _queried(driver)
        assert info.timing is not None
        assert info.timing.pan.top_speed_pos_s == 2900
        assert info.scan_modes == (STOP_AND_SHOOT, CONTINUOUS)
        assert info.supports_continuous
        bounds = info.motion_bounds
        assert bounds is not None
        assert bounds.top_speed_deg_s == pytest.approx(2900 * DEG_PER_POS)
        assert bounds.pan.min_speed_deg_s == pytest.approx(10 * DEG_PER_POS)
        assert bounds.max_accel_deg_s2 == pytest.approx(100000 * DEG_PER_POS)


def test_set_scan_sets_both_axes_and_the_timing_in_force() -> None:
    with _open() as driver:
        speed, accel = 2900 * DEG_PER_POS, 20000 * DEG_PER_POS
        info = driver.set_scan(ScanSettings(CONTINUOUS, True, speed, accel))
        link = driver._require_link()
        assert [link.query_int(op) for op in ("PS", "TS", "PA", "TA")] == [2900] * 2 + [20000] * 2
        assert info.timing == _queried(driver) == driver.identify().timing
        assert driver.mode == p.RasterMode.CONTINUOUS | p.RasterMode.SERPENTINE
        # None leaves a setting alone; the mode follows every call.
        driver.set_scan(ScanSettings(STOP_AND_SHOOT, False, None, 2000 * DEG_PER_POS))
        assert [link.query_int(op) for op in ("PS", "PA")] == [2900, 2000]
        assert driver.mode == p.RasterMode.STOP_AND_SHOOT


@pytest.mark.parametrize(
    ("settings", "named"),
    [
        (ScanSettings(CONTINUOUS, True, 200.0, None), "upper speed bound PU = 2900"),
        (ScanSettings(CONTINUOUS, True, 0.1, None), "lower speed bound PL = 10"),
        (ScanSettings(CONTINUOUS, True, None, 6000.0), "acceleration bound = 100000"),
    ],
)
def test_a_value_outside_the_heads_bounds_is_refused_before_anything_is_sent(
    settings: ScanSettings, named: str
) -> None:
    with _open() as driver:
        with pytest.raises(LimitError, match=named):
            driver.set_scan(settings)
        link = driver._require_link()
        assert [link.query_int(op) for op in ("PS", "TS", "PA", "TA")] == [1000] * 2 + [2000] * 2
        assert driver.mode == p.RasterMode.STOP_AND_SHOOT


def test_the_composite_reports_no_timing_and_refuses_continuous_mode() -> None:
    speed = 1500 * DEG_PER_POS
    with (
        expected_protocol(
            [*PTU_CONNECT, (b"PS1500 ", b"*\r\n"), (b"TS1500 ", b"*\r\n"), PTU_STOP]
        ) as ptu,
        expected_protocol([*RF_CONNECT, RF_STOP]) as rf,
    ):
        with _driver(ptu, rf) as driver:
            info = driver.identify()
            assert info.timing is None
            assert info.scan_modes == (STOP_AND_SHOOT,)
            with pytest.raises(LimitError, match="stop-and-shoot only"):
                driver.set_scan(ScanSettings(CONTINUOUS, True))
            driver.set_scan(ScanSettings(STOP_AND_SHOOT, True, speed))
            assert driver.serpentine


class OneWayDriver(ContextManagedDriver):
    """A third-party driver that writes no set_scan of its own."""

    is_open = True

    def identify(self) -> DeviceInfo:
        from drivers.interface import AxisInfo

        return DeviceInfo("MyLidar", "", "", "1", AxisInfo(-1, 1, 0.1), AxisInfo(-1, 1, 0.1))


def test_a_driver_without_set_scan_of_its_own_accepts_plain_stop_and_shoot_only() -> None:
    driver = OneWayDriver()
    assert driver.set_scan(ScanSettings()).model == "MyLidar"
    for settings, refused in (
        (ScanSettings(CONTINUOUS), "stop-and-shoot only"),
        (ScanSettings(STOP_AND_SHOOT, True), "serpentine"),
        (ScanSettings(STOP_AND_SHOOT, False, 10.0), "speed or acceleration"),
    ):
        with pytest.raises(LimitError, match=refused):
            driver.set_scan(settings)


def test_a_head_reset_mid_raster_gets_its_speeds_and_accelerations_again() -> None:
    from sim_device.urlhandler.protocol_scansim import open_link, release

    url = "scansim://settings-reset?scene=door&power_cycle_after_s=2"
    speed, accel = 2900 * DEG_PER_POS, 20000 * DEG_PER_POS
    try:
        with SerialScannerDriver(url, timeouts=FAST) as driver:
            driver.set_scan(ScanSettings(STOP_AND_SHOOT, False, speed, accel))
            window = ScanWindow(-10.0, 10.0, -5.0, 5.0, 0.5, 1.0)
            assert sum(len(b) for b in driver.raster(window)) == window.n_points
            link = driver._require_link()
            settings = [link.query_int(op) for op in ("PS", "TS", "PA", "TA")]
        assert open_link(url).device.power_cycles == 1  # type: ignore[attr-defined]
    finally:
        release("settings-reset")
    assert settings == [2900, 2900, 20000, 20000]
