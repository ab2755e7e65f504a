"""The device-time model against the emulated head's clock, through the serial driver.

Windows of every shape a session plans (one row, many short rows, long rows, a single shot,
windows far apart) and a whole multi-window plan, in stop-and-shoot and continuous serpentine
mode, on the factory head and on a head set faster: the model, fed what the head reports,
must predict the ``$CK`` difference of every raster and of the plan within 5 %.
"""

from __future__ import annotations

import itertools

import pytest

from drivers import protocol as p
from drivers.serial_driver import SerialScannerDriver
from selscan.device_time import TIMING_QUERIES, HeadTiming, plan_time, window_time
from selscan.windows import ScanWindow

urlhandler = pytest.importorskip("sim_device.urlhandler")
TOLERANCE = 0.05
MODES = {"stop-and-shoot": 0, "continuous serpentine": 3}
SHAPES = {
    "one row": ScanWindow(-10.0, 10.0, 2.0, 2.0, 0.1, 0.1),
    "many short rows": ScanWindow(-1.0, 1.0, -5.0, 5.0, 0.1, 0.1),
    "long rows": ScanWindow(-20.0, 20.0, -2.0, 2.0, 0.25, 0.5),
    "one shot": ScanWindow(3.0, 3.0, 4.0, 4.0, 0.1, 0.1),
    "far away": ScanWindow(100.0, 102.0, -30.0, -28.0, 0.2, 0.2),
    "two columns": ScanWindow(-40.0, -39.9, -10.0, 10.0, 0.1, 0.25),
}
#: A fine level as the planner leaves it: small windows scattered over the object.
PLAN = (
    ScanWindow(-8.0, -6.0, -3.0, -1.5, 0.103, 0.103),
    ScanWindow(5.0, 9.0, -3.0, -2.5, 0.103, 0.103),
    ScanWindow(-2.0, 2.0, 6.0, 9.0, 0.103, 0.103),
    ScanWindow(-7.0, -6.5, 8.0, 8.5, 0.103, 0.103),
    ScanWindow(30.0, 31.0, -20.0, -19.0, 0.103, 0.103),
)
_names = itertools.count()


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def _timing(driver: SerialScannerDriver) -> HeadTiming:
    link = driver._require_link()
    return HeadTiming.from_queries({op: link.query_float(op) for op in TIMING_QUERIES})


def _measured(driver: SerialScannerDriver, window: ScanWindow) -> float:
    before = driver.device_seconds()
    rows = list(driver.raster(window))
    assert sum(len(b) for b in rows) == window.n_points
    return driver.device_seconds() - before


def _open(mode: int, settings: tuple[str, ...] = ()) -> SerialScannerDriver:
    driver = SerialScannerDriver(
        f"scansim://devtime{next(_names)}?scene=door&noise=0", mode=p.RasterMode(mode)
    )
    driver.open()
    for setting in settings:  # e.g. "PS2900": a head set to other speeds than the factory's
        op, value = setting[:2], int(setting[2:])
        driver._require_link().exchange(p.Command(op, value))
    return driver


HEADS = {"factory head": (), "fast head": ("PU2900", "PS2900", "TS2000", "PA20000", "TA9000")}


@pytest.mark.parametrize("head", HEADS)
@pytest.mark.parametrize("mode", MODES)
def test_every_window_shape_is_predicted_within_5_percent(mode: str, head: str) -> None:
    driver = _open(MODES[mode], HEADS[head])
    try:
        timing = _timing(driver)
        pose = (driver._require_link().query_int("PP"), driver._require_link().query_int("TP"))
        for name, window in SHAPES.items():
            predicted = window_time(window, timing, MODES[mode], pose)
            measured = _measured(driver, window)
            assert predicted.seconds == pytest.approx(measured, rel=TOLERANCE), name
            pose = predicted.end
    finally:
        driver.close()


@pytest.mark.parametrize("mode", MODES)
def test_a_whole_plan_is_predicted_within_5_percent(mode: str) -> None:
    driver = _open(MODES[mode])
    try:
        timing = _timing(driver)
        driver.move_to(20.0, 10.0)  # the plan starts away from its first window
        start = (driver._require_link().query_int("PP"), driver._require_link().query_int("TP"))
        predicted = plan_time(PLAN, timing, MODES[mode], start)
        before = driver.device_seconds()
        each = [_measured(driver, w) for w in PLAN]
        total = driver.device_seconds() - before
    finally:
        driver.close()
    assert predicted.seconds == pytest.approx(total, rel=TOLERANCE)
    for estimate, seconds in zip(predicted.windows, each, strict=True):
        assert estimate.seconds == pytest.approx(seconds, rel=TOLERANCE)
    assert all(w.approach_s > 0 for w in predicted.windows)
    if MODES[mode] & p.RasterMode.CONTINUOUS:
        # Here the moves between windows exceed the tolerance: a model without them would fail.
        assert sum(w.approach_s for w in predicted.windows) > TOLERANCE * total
    assert predicted.seconds >= predicted.bound.seconds
