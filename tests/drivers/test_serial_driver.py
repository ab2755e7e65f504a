"""SerialScannerDriver against scripted byte transcripts: exact requests, replies, faults."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import serial
from driver_scripts import FAST, SAFE_STOP, connect_script, frame_bytes, golden, open_driver
from protocol_golden import VECTORS, command_of, frame_of, unhex
from scripted_port import ScriptedPort, ScriptMismatch, expected_protocol

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    DeviceTimeoutError,
    LimitError,
    ProtocolError,
)
from drivers.interface import ScannerDriver
from drivers.ptu_head import PtuHead
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import SerialLink
from selscan.windows import ScanWindow

GOLDEN_WINDOW = ScanWindow.square((-10.0, 10.0), (-5.0, 5.0), 5.0)
# Before a resume the driver re-reads laser and axes: the head may have been reset meanwhile.
RESUME_REFRESH = [(b"$LQ ", b"* 1\r\n"), (b"PP ", b"* 0\r\n"), (b"TP ", b"* 0\r\n")]


def test_driver_satisfies_the_interface() -> None:
    assert isinstance(SerialScannerDriver("loop://"), ScannerDriver)


def test_connect_reads_identity_limits_and_resolution() -> None:
    with expected_protocol(connect_script()) as port:
        info = open_driver(port).identify()
    assert (info.model, info.serial, info.firmware, info.protocol_version) == (
        "SELSCAN-H1",
        "SH1-000001",
        "1.0.0",
        "1.0",
    )
    assert info.pan.max_deg == pytest.approx(3090 * 185.1428 / 3600)
    assert info.tilt.min_deg == pytest.approx(-907 * 185.1428 / 3600)
    assert info.pan.resolution_deg == pytest.approx(0.0514286, rel=1e-5)


def test_connect_drains_banner_stale_bytes_and_echo() -> None:
    banner = b"SELSCAN-H1 pan-tilt/laser head firmware 1.0.0 protocol 1.0\r\n\xaa\x13garbage"
    script = connect_script()
    script[1] = (b"ED ", b"ED *\r\n")  # echo was on: the head echoes ED before it takes effect
    with expected_protocol(script, initial=banner) as port:
        open_driver(port)


@pytest.mark.parametrize(
    "vector", VECTORS["exchange"], ids=[v["name"] for v in VECTORS["exchange"]]
)
def test_every_golden_exchange_through_the_link(vector: dict[str, Any]) -> None:
    send, reply = unhex(vector["send_hex"]), unhex(vector["reply_hex"])
    with expected_protocol([(send, reply)]) as port:
        link = SerialLink(port, FAST, retries=0)
        parsed = vector["parsed"]
        if "error" in parsed:
            with pytest.raises(DeviceFault) as caught:
                link.exchange(command_of(vector))
            assert caught.value.code == parsed["error"]
        else:
            assert link.exchange(command_of(vector)) == parsed["ok"]
            assert [e.axis for e in link.events] == [
                {"P": "pan", "T": "tilt"}[a] for a in parsed.get("events", [])
            ]


def test_move_to_sends_absolute_targets_and_awaits() -> None:
    script = [
        *connect_script(),
        golden("pan to 10 degrees (194 positions)"),
        golden("tilt to -5 degrees (-97 positions)"),
        golden("await motion completion"),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port, open_driver(port) as driver:
        driver.move_to(10.0, -5.0)


def test_limits_are_checked_before_sending() -> None:
    with expected_protocol([*connect_script(), SAFE_STOP]) as port, open_driver(port) as driver:
        with pytest.raises(LimitError, match="outside the travel limits"):
            driver.move_to(170.0, 0.0)
        with pytest.raises(LimitError):
            driver.raster(ScanWindow.square((-10.0, 10.0), (0.0, 40.0), 1.0))
        with pytest.raises(LimitError, match="finer than the resolution"):
            driver.raster(ScanWindow.square((0.0, 1.0), (0.0, 1.0), 0.01))


def test_measure_switches_the_laser_on_and_reports_no_return_as_nan() -> None:
    script = [
        *connect_script(),
        golden("laser on"),
        golden("measure: 1.5234 m, strength 187, valid"),
        golden("measure: no return"),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port, open_driver(port) as driver:
        first = driver.measure()
        assert first.range_m == pytest.approx(1.5234)
        assert (first.strength, first.flags) == (187 * 257, 1)  # u8 on the wire, u16 here
        assert math.isnan(driver.measure().range_m)


def test_device_error_becomes_a_device_fault_with_its_code() -> None:
    script = [*connect_script(laser_on=True), golden("measure with the laser off"), SAFE_STOP]
    with expected_protocol(script) as port, open_driver(port) as driver:
        with pytest.raises(DeviceFault, match="Laser is off") as caught:
            driver.measure()
        assert caught.value.code == 104
        assert "E104" in str(caught.value)


def test_device_seconds() -> None:
    script = [*connect_script(), golden("device clock"), SAFE_STOP]
    with expected_protocol(script) as port, open_driver(port) as driver:
        assert driver.device_seconds() == pytest.approx(12.345678)


def _golden_raster_script() -> list[Any]:
    request, ack = golden("raster 5 x 3, serpentine")
    return [*connect_script(laser_on=True), (request, ack + frame_bytes(0, 1, 2, 3))]


def test_golden_raster_yields_whole_rows_in_order() -> None:
    script = [*_golden_raster_script(), SAFE_STOP]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            blocks = list(driver.raster(GOLDEN_WINDOW))
    assert [int(b.row[0]) for b in blocks] == [0, 1, 2]
    res = 185.1428 / 3600
    for block, vector in zip(blocks, VECTORS["frame"][:3], strict=True):
        assert block.col.tolist() == [0, 1, 2, 3, 4]
        assert block.pan_deg == pytest.approx(np.arange(-194, 195, 97) * res)
        assert block.tilt_deg == pytest.approx(np.full(5, vector["tilt_pos"] * res))
        ranges = np.asarray(vector["range_units"], dtype=float) * 1e-4
        order = np.argsort(block_columns(vector))
        expected = ranges[order]
        expected[expected == 0] = np.nan
        np.testing.assert_allclose(block.range_m, expected)
        assert block.flags.tolist() == np.asarray(vector["flags"])[order].tolist()
        # The wire's u8 strength becomes the interface's u16 (255 is full scale, 65535).
        wire = np.asarray(vector["strength"])[order]
        assert block.strength.dtype == np.uint16
        assert block.strength.tolist() == (wire * 257).tolist()


def block_columns(vector: dict[str, Any]) -> list[int]:
    sign = -1 if vector["pan_step"] < 0 else 1
    return [vector["first_col"] + sign * i for i in range(len(vector["range_units"]))]


def _rebuild(index: int, **changes: int) -> bytes:
    """A golden frame with changed header fields (a resumed stream has a new scan id)."""
    vector = dict(VECTORS["frame"][index])
    vector.update(changes)
    return p.encode_frame(frame_of(vector))


def test_corrupt_frame_triggers_abort_and_resume_from_the_missing_row() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    corrupt = bytearray(frame_bytes(1))
    corrupt[30] ^= 0xFF
    stream = frame_bytes(0) + bytes(corrupt) + frame_bytes(2, 3)
    resume_request = b"$RS-194,194,97,-97,97,97,2,1 "
    resumed = (
        b"* 2,3,5\r\n"
        + _rebuild(1, seq=0, scan_id=2)
        + _rebuild(2, seq=1, scan_id=2)
        + p.encode_frame(p.EndFrame(2, 2, 10, 3, 0))
    )
    script = [
        *connect_script(laser_on=True),
        (request, ack + stream),
        (b"$RX ", b"*\r\n"),
        *RESUME_REFRESH,
        (resume_request, resumed),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            blocks = list(driver.raster(GOLDEN_WINDOW))
            assert driver.resumes == 1
    assert [int(b.row[0]) for b in blocks] == [0, 1, 2]
    assert all(len(b) == 5 for b in blocks)


def test_abort_mid_stream_reads_up_to_end() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    aborted = unhex(VECTORS["frame"][5]["hex"]) + unhex(VECTORS["frame"][6]["hex"])
    script = [
        *connect_script(laser_on=True),
        (request, ack + frame_bytes(0)),
        (b"$RX ", aborted),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            rows = []
            for block in driver.raster(GOLDEN_WINDOW):
                rows.append(int(block.row[0]))
                driver.abort()
    assert rows == [0]


def test_limit_event_ends_the_raster_with_a_fault_and_keeps_the_event() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    event = p.encode_frame(p.EventFrame(1, 1, 1, 1, 3200))
    end = p.encode_frame(p.EndFrame(2, 1, 5, 1, int(p.EndStatus.LIMIT)))
    script = [*connect_script(laser_on=True), (request, ack + frame_bytes(0) + event + end)]
    script.append(SAFE_STOP)
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            received = []
            with pytest.raises(DeviceFault, match="start_row=1"):
                received.extend(driver.raster(GOLDEN_WINDOW))
            assert len(received) == 1
            [limit] = driver.events()
            assert (limit.kind, limit.axis, limit.position) == ("limit", "pan", 3200)


def test_query_is_retried_after_a_timeout() -> None:
    with expected_protocol([(b"PP ", None), (b"PP ", b"* 42\r\n")]) as port:
        assert SerialLink(port, FAST, retries=2).query_int("PP") == 42


def test_retries_are_bounded() -> None:
    with expected_protocol([(b"PP ", None)] * 3) as port:
        with pytest.raises(DeviceTimeoutError, match="no reply to 'PP'"):
            SerialLink(port, FAST, retries=2).query_int("PP")


def test_relative_moves_are_never_retried() -> None:
    with expected_protocol([(b"PO5 ", None)]) as port:
        with pytest.raises(DeviceTimeoutError):
            SerialLink(port, FAST, retries=2).exchange(p.Command("PO", 5))


def test_limit_lines_go_to_the_event_queue_not_into_replies() -> None:
    with expected_protocol([(b"PP ", b"!P\r\n!T* 7\r\n")]) as port:
        link = SerialLink(port, FAST)
        assert link.query_int("PP") == 7
        assert [e.axis for e in link.events] == ["pan", "tilt"]


def test_stale_reply_is_not_taken_for_the_next_one() -> None:
    with expected_protocol([(b"TP ", b"* 3\r\n")], initial=b"* 99\r\n") as port:
        link = SerialLink(port, FAST)
        assert link.query_int("TP") == 3
        assert link.stale_replies == 1


def test_reads_are_chunked() -> None:
    reply = b"* " + b"1" * 200 + b"\r\n"
    with expected_protocol([(b"V ", reply)]) as port:
        SerialLink(port, FAST).exchange(p.Command("V"))
    assert port.reads <= 3


def test_unexpected_request_fails_the_transcript() -> None:
    port = ScriptedPort([(b"TP ", b"*\r\n")])
    with pytest.raises(ScriptMismatch):
        SerialLink(port, FAST).exchange(p.Command("PP"))
    with pytest.raises(AssertionError, match="unprocessed"):
        port.assert_done()


def test_garbage_reply_is_a_protocol_error_after_the_retries() -> None:
    with expected_protocol([(b"PP ", b"* twelve\r\n")] * 3) as port:
        with pytest.raises(ProtocolError, match="PP"):
            SerialLink(port, FAST, retries=2).query_int("PP")


def test_a_garbled_reply_to_a_query_is_asked_again() -> None:
    with expected_protocol([(b"PR ", b"* 18\x055.1428\r\n"), (b"PR ", b"* 185.1428\r\n")]) as port:
        assert SerialLink(port, FAST).query_float("PR") == pytest.approx(185.1428)


def test_a_garbled_raster_ack_ends_any_stream_and_starts_again() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    script = [
        *connect_script(laser_on=True, fast=True),
        (request, b"* 1,3\x8a5\r\n" + frame_bytes(0, 1, 2, 3)),
        (b"$RX ", b"*\r\n"),
        *RESUME_REFRESH,
        (request, ack.replace(b"1,", b"2,") + _rebuild_all_for_scan(2)),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            rows = [int(b.row[0]) for b in driver.raster(GOLDEN_WINDOW)]
            assert driver.resumes == 1
    assert rows == [0, 1, 2]


def _rebuild_all_for_scan(scan_id: int) -> bytes:
    body = b"".join(_rebuild(i, scan_id=scan_id) for i in range(3))
    return body + p.encode_frame(p.EndFrame(3, scan_id, 15, 3, 0))


class _DeadPort(ScriptedPort):
    def read(self, size: int = 1) -> bytes:
        raise serial.SerialException("device reports readiness to read but returned no data")

    def write(self, data: bytes | bytearray | memoryview) -> int:
        raise serial.SerialException("write failed: [Errno 5] Input/output error")


def test_pyserial_errors_are_translated_at_the_port_boundary() -> None:
    link = SerialLink(_DeadPort([]), FAST)
    with pytest.raises(DeviceConnectionError, match="lost") as caught:
        link.write(b"PP ")
    assert isinstance(caught.value.__cause__, serial.SerialException)
    with pytest.raises(DeviceConnectionError):
        link.read_chunk()


def test_safe_stop_never_raises() -> None:
    with expected_protocol(connect_script()) as port:
        driver = open_driver(port)
    driver._head = PtuHead(SerialLink(_DeadPort([]), FAST))
    driver.safe_stop()
    driver.close()
    driver.close()


def test_a_port_that_cannot_open_names_the_url() -> None:
    with pytest.raises(DeviceConnectionError, match="/dev/ttyNOPE"):
        SerialScannerDriver("/dev/ttyNOPE", timeouts=FAST).open()


def test_loop_url_opens_but_a_loopback_is_no_head() -> None:
    driver = SerialScannerDriver("loop://", timeouts=FAST, retries=0)
    with pytest.raises(DeviceTimeoutError, match="no reply"):
        driver.open()
    assert driver._link is None


def test_methods_need_an_open_driver() -> None:
    with pytest.raises(DeviceConnectionError, match="not open"):
        SerialScannerDriver("loop://").measure()


RESUME_FROM_1 = b"$RS-194,194,97,-97,97,97,2,1 "


def _resumed_rows_1_2() -> bytes:
    return (
        b"* 2,3,5\r\n"
        + _rebuild(1, seq=0, scan_id=2)
        + _rebuild(2, seq=1, scan_id=2)
        + p.encode_frame(p.EndFrame(2, 2, 10, 3, 0))
    )


def test_a_silent_stream_times_out_aborts_and_resumes() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    abort_reply = p.encode_frame(p.ReplyFrame(1, "*")) + p.encode_frame(p.EndFrame(2, 1, 5, 1, 1))
    script = [
        *connect_script(laser_on=True, fast=True),
        (request, ack + frame_bytes(0)),  # then the link goes quiet
        (b"$RX ", abort_reply),
        *RESUME_REFRESH,
        (RESUME_FROM_1, _resumed_rows_1_2()),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            rows = [int(b.row[0]) for b in driver.raster(GOLDEN_WINDOW)]
            assert driver.resumes == 1
    assert rows == [0, 1, 2]


def test_a_lost_end_frame_is_settled_by_the_progress_query() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    script = [
        *connect_script(laser_on=True, fast=True),
        (request, ack + frame_bytes(0, 1, 2)),  # END lost
        (b"$RX ", b"*\r\n"),  # the head is idle already: ASCII reply, no END
        golden("progress after a complete raster"),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            rows = [int(b.row[0]) for b in driver.raster(GOLDEN_WINDOW)]
    assert rows == [0, 1, 2]


def test_consumer_stopping_early_aborts_the_stream() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    aborted = unhex(VECTORS["frame"][5]["hex"]) + unhex(VECTORS["frame"][6]["hex"])
    script = [
        *connect_script(laser_on=True, fast=True),
        (request, ack + frame_bytes(0)),
        (b"$RX ", aborted),
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            blocks = driver.raster(GOLDEN_WINDOW)
            first = next(iter(blocks))
            blocks.close()  # type: ignore[attr-defined]
    assert int(first.row[0]) == 0


def test_link_baud_switch_changes_the_port_rate() -> None:
    script = connect_script()
    at = 3  # after $RX, ED, FT
    script[at:at] = [golden("host baud to 460800"), (b"V ", b"* firmware\r\n")]
    with expected_protocol([*script, SAFE_STOP]) as port:
        with open_driver(port, link_baud=460800):
            assert port.baudrate == 460800


def test_busy_homing_is_waited_out() -> None:
    script = [(b"PP ", b"! E101 Busy homing\r\n"), (b"PP ", b"! E101 Busy homing\r\n")]
    with expected_protocol([*script, (b"PP ", b"* 5\r\n")]) as port:
        assert SerialLink(port, FAST).query_int("PP") == 5


def test_busy_homing_is_not_waited_out_for_a_relative_move() -> None:
    with expected_protocol([(b"PO5 ", b"! E101 Busy homing\r\n")]) as port:
        with pytest.raises(DeviceFault) as caught:
            SerialLink(port, FAST).exchange(p.Command("PO", 5))
    assert caught.value.code == 101


def test_a_plain_ptu_is_told_to_use_the_composite_driver() -> None:
    script = [*connect_script()[:3], (b"$ID ", b"! E001 Unknown command '$ID'\r\n")]
    with expected_protocol(script) as port:
        with pytest.raises(ProtocolError, match="composite"):
            open_driver(port)
