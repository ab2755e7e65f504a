"""CompositeScannerDriver: a plain PTU transcript plus an LWNX rangefinder transcript."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from driver_scripts import FAST, SPEED_BOUNDS
from scripted_port import ScriptedPort, TimedPort, expected_protocol

from drivers import lwnx
from drivers.composite import CompositeScannerDriver, LwnxRangefinder
from drivers.errors import DeviceTimeoutError, LimitError
from drivers.interface import ScannerDriver, strength_from_device
from drivers.registry import create_driver
from drivers.serial_link import SerialLink
from selscan.windows import ScanWindow

PTU_CONNECT = [
    (b"ED ", b"*\r\n"),
    (b"FT ", b"*\r\n"),
    (b"PN ", b"* -3090\r\n"),
    (b"PX ", b"* 3090\r\n"),
    (b"PR ", b"* 185.1428\r\n"),
    (b"TN ", b"* -907\r\n"),
    (b"TX ", b"* 604\r\n"),
    (b"TR ", b"* 185.1428\r\n"),
    (b"PS ", b"* 1000\r\n"),
    (b"TS ", b"* 1000\r\n"),
    (b"PA ", b"* 2000\r\n"),
    (b"TA ", b"* 2000\r\n"),
    *SPEED_BOUNDS,
    (b"PP ", b"* 0\r\n"),
    (b"TP ", b"* 0\r\n"),
    (b"V ", b"* Pan-Tilt Controller v3.0.0\r\n"),
]


def _response(command: int, data: bytes = b"", write: bool = False) -> bytes:
    return lwnx.encode_packet(lwnx.Packet(command, data, write))


def _distance(cm: int, strength: int) -> bytes:
    return _response(lwnx.Command.DISTANCE_DATA, struct.pack("<hh", cm, strength))


OUTPUT = (0x11).to_bytes(4, "little")
RF_CONNECT = [
    (lwnx.read_request(lwnx.Command.PRODUCT_NAME), None),  # the LW20 ignores the first one
    (
        lwnx.read_request(lwnx.Command.PRODUCT_NAME),
        _response(lwnx.Command.PRODUCT_NAME, lwnx.format_text("LW20")),
    ),
    (
        lwnx.read_request(lwnx.Command.SERIAL_NUMBER),
        _response(lwnx.Command.SERIAL_NUMBER, lwnx.format_text("LW20-0042")),
    ),
    (
        lwnx.read_request(lwnx.Command.FIRMWARE_VERSION),
        _response(lwnx.Command.FIRMWARE_VERSION, bytes([2, 1, 1, 0])),
    ),
    (
        lwnx.write_request(lwnx.Command.STREAM, bytes(4)),
        _response(lwnx.Command.STREAM, bytes(4), True),
    ),
    (
        lwnx.write_request(lwnx.Command.DISTANCE_OUTPUT, OUTPUT),
        _response(lwnx.Command.DISTANCE_OUTPUT, OUTPUT, True),
    ),
    (
        lwnx.write_request(lwnx.Command.LASER_FIRING, b"\x00"),
        _response(lwnx.Command.LASER_FIRING, b"\x00", True),
    ),
]
LASER_ON = (
    lwnx.write_request(lwnx.Command.LASER_FIRING, b"\x01"),
    _response(lwnx.Command.LASER_FIRING, b"\x01", True),
)
PTU_STOP = (b"H ", b"*\r\n")
RF_STOP = (lwnx.write_request(lwnx.Command.LASER_FIRING, b"\x00"), None)
READ_44 = lwnx.read_request(lwnx.Command.DISTANCE_DATA)


def _driver(ptu: ScriptedPort, rf: ScriptedPort, **options: object) -> CompositeScannerDriver:
    return CompositeScannerDriver(
        ptu,
        rangefinder=rf,
        timeouts=FAST,
        settle_s=0.0,
        **options,  # type: ignore[arg-type]
    )


def test_composite_is_a_scanner_driver_found_by_name() -> None:
    driver = create_driver("composite", "loop://", {"rangefinder": "loop://"})
    assert isinstance(driver, CompositeScannerDriver)
    assert isinstance(driver, ScannerDriver)


def test_connect_identifies_both_units() -> None:
    with (
        expected_protocol([*PTU_CONNECT, PTU_STOP]) as ptu,
        expected_protocol([*RF_CONNECT, RF_STOP]) as rf,
    ):
        with _driver(ptu, rf) as driver:
            info = driver.identify()
    assert info.model == "PTU + LW20"
    assert info.serial == "LW20-0042"
    assert "1.1.2" in info.firmware
    assert info.pan.max_deg == pytest.approx(158.914, abs=1e-3)


def test_move_and_measure_in_both_dialects() -> None:
    ptu_script = [*PTU_CONNECT, (b"PP194 ", b"*\r\n"), (b"A ", b"*\r\n"), PTU_STOP]
    rf_script = [*RF_CONNECT, LASER_ON, (READ_44, _distance(152, 87)), (READ_44, _distance(0, 0))]
    with expected_protocol(ptu_script) as ptu, expected_protocol([*rf_script, RF_STOP]) as rf:
        with _driver(ptu, rf) as driver:
            driver.move_to(10.0, 0.0)
            shot = driver.measure()
            assert shot.range_m == pytest.approx(1.52)
            assert shot.strength == round(87 * 65535 / 100)  # 87 % of full scale, in u16
            assert math.isnan(driver.measure().range_m)


def test_raster_is_stop_and_shoot_with_serpentine_rows() -> None:
    ptu_script = list(PTU_CONNECT)
    rf_script = [*RF_CONNECT, LASER_ON]
    # 2 x 2 window at 5 deg (97 positions): (0,0) (97,0) then row 1 backwards (97,97) (0,97).
    ptu_script += [(b"A ", b"*\r\n"), (b"PP97 ", b"*\r\n"), (b"A ", b"*\r\n")]
    ptu_script += [(b"TP97 ", b"*\r\n"), (b"A ", b"*\r\n"), (b"PP0 ", b"*\r\n"), (b"A ", b"*\r\n")]
    rf_script += [(READ_44, _distance(100 + i, 50)) for i in range(4)]
    with expected_protocol([*ptu_script, PTU_STOP]) as ptu:
        with expected_protocol([*rf_script, RF_STOP]) as rf:
            with _driver(ptu, rf, serpentine=True) as driver:
                blocks = list(driver.raster(ScanWindow.square((0.0, 5.0), (0.0, 5.0), 5.0)))
    np.testing.assert_allclose(blocks[0].range_m, [1.00, 1.01])
    np.testing.assert_allclose(blocks[1].range_m, [1.03, 1.02])  # shot right to left
    assert blocks[1].tilt_deg == pytest.approx([97 * 185.1428 / 3600] * 2)


def test_limits_are_checked_before_moving() -> None:
    with expected_protocol([*PTU_CONNECT, PTU_STOP]) as ptu:
        with expected_protocol([*RF_CONNECT, RF_STOP]) as rf, _driver(ptu, rf) as driver:
            with pytest.raises(LimitError):
                driver.move_to(0.0, 45.0)


def test_silent_rangefinder_times_out_with_a_clear_message() -> None:
    ptu = ScriptedPort(PTU_CONNECT)
    rf = ScriptedPort([(lwnx.read_request(lwnx.Command.PRODUCT_NAME), None)] * 8)
    driver = _driver(ptu, rf)
    with pytest.raises(DeviceTimeoutError, match="no LWNX rangefinder answered"):
        driver.open()


def test_strength_is_the_interfaces_u16_from_every_device_scale() -> None:
    # Before: the serial driver gave the wire's u8, the composite LWNX percent, for one field.
    assert strength_from_device([0, 1, 255], 255).tolist() == [0, 257, 65535]
    assert strength_from_device([-3, 0, 50, 100, 120], 100).tolist() == [0, 0, 32768, 65535, 65535]
    assert strength_from_device(255, 255).dtype == np.uint16
    with pytest.raises(ValueError, match="full-scale"):
        strength_from_device([1], 0)


def test_a_late_distance_is_never_taken_for_the_next_points() -> None:
    # The second reading comes 0.3 s late (timeout 0.2 s): before, the third request read it.
    name = _response(lwnx.Command.PRODUCT_NAME, lwnx.format_text("LW20"))
    port = TimedPort(
        [
            (lwnx.read_request(lwnx.Command.PRODUCT_NAME), name, 0.0),
            (READ_44, _distance(100, 50), 0.0),
            (READ_44, _distance(200, 50), 0.3),
            (READ_44, _distance(300, 50), 0.0),
        ]
    )
    rangefinder = LwnxRangefinder(SerialLink(port, FAST, retries=0))
    rangefinder.request(lwnx.Command.PRODUCT_NAME)
    assert rangefinder.measure().range_m == pytest.approx(1.0)
    with pytest.raises(DeviceTimeoutError):
        rangefinder.measure()
    assert rangefinder.measure().range_m == pytest.approx(3.0)
    port.assert_done()
