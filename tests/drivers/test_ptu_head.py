"""PtuHead, the PTU half both drivers share: moves, the codec's halt, events across a reconnect."""

from __future__ import annotations

import pytest
import serial
from driver_scripts import FAST
from scripted_port import ScriptedPort, expected_protocol

from drivers import protocol as p
from drivers.errors import DeviceConnectionError
from drivers.ptu_head import PtuHead
from drivers.serial_link import SerialLink


def test_move_leaves_out_an_unmoved_axis_only_when_asked() -> None:
    script = [(b"PP10 ", b"*\r\n"), (b"A ", b"*\r\n"), (b"PP10 ", b"*\r\n"), (b"TP0 ", b"*\r\n")]
    with expected_protocol([*script, (b"A ", b"*\r\n")]) as port:
        head = PtuHead(SerialLink(port, FAST))
        head.move(10, 0, 0.5, skip_unchanged=True)
        head.move(10, 0, 0.5, skip_unchanged=False)
        assert head.pos == (10, 0)


def test_halt_sends_the_codecs_bytes_and_never_raises() -> None:
    with expected_protocol([(b"H $LF ", b"*\r\n*\r\n")]) as port:
        assert PtuHead(SerialLink(port, FAST)).halt(p.Command("$LF"), max_s=0.1)

    class Dead(ScriptedPort):
        def write(self, data: bytes | bytearray | memoryview) -> int:
            raise serial.SerialException("write failed")

    assert not PtuHead(SerialLink(Dead([]), FAST)).halt(max_s=0.1)


def test_events_seen_before_a_reconnect_stay_queued() -> None:
    head = PtuHead(SerialLink(ScriptedPort([], initial=b"!P\r\n"), FAST))
    head.link.drain(max_s=0.1)
    ports = [ScriptedPort([(b"V ", b"!T*\r\n")])]

    def restore(baud: int) -> None:
        head.link.exchange(p.Command("V"))

    head.reconnect(
        lambda baud: ports.pop(), [115200], restore, where="x", cause=DeviceConnectionError("lost")
    )
    assert [e.axis for e in head.events()] == ["pan", "tilt"]
    assert head.events() == []


def _axes_script(pb: bytes, tb: bytes) -> list[tuple[bytes, bytes]]:
    """What :meth:`PtuHead.read_axes` asks, with ``pb``/``tb`` the replies to PB and TB."""
    values = {
        "PN": b"-3090", "PX": b"3090", "PR": b"185.1428", "TN": b"-907", "TX": b"604",
        "TR": b"185.1428", "PS": b"2900", "TS": b"2900", "PA": b"2000", "TA": b"2000",
        "PL": b"10", "PU": b"2900", "TL": b"10", "TU": b"2900",
    }  # fmt: skip
    script = [(f"{op} ".encode(), b"* " + v + b"\r\n") for op, v in values.items()]
    return [*script, (b"PB ", pb), (b"TB ", tb), (b"PP ", b"* 0\r\n"), (b"TP ", b"* 0\r\n")]


def test_the_base_speeds_read_at_connect_time_the_moves() -> None:
    with expected_protocol(_axes_script(b"* 1000\r\n", b"* 500\r\n")) as port:
        head = PtuHead(SerialLink(port, FAST))
        head.read_axes()
        timing = head.timing(0.005, 0.001)
    assert (timing.pan.base_speed_pos_s, timing.tilt.base_speed_pos_s) == (1000, 500)
    # 40 positions toward 2900 positions/s at 2000 positions/s^2, from the base speed 1000.
    peak = (1000**2 + 2000 * 40) ** 0.5
    assert float(timing.pan.move_s(40)) == pytest.approx((peak - 1000) / 1000)


def test_a_head_without_base_speeds_is_timed_from_rest() -> None:
    unknown = b"! E001 Unknown command\r\n"
    with expected_protocol(_axes_script(unknown, unknown)) as port:
        head = PtuHead(SerialLink(port, FAST))
        head.read_axes()
        timing = head.timing(0.005, 0.001)
    assert (timing.pan.base_speed_pos_s, timing.tilt.base_speed_pos_s) == (0, 0)
    assert float(timing.pan.move_s(40)) == pytest.approx(2 * (40 / 2000) ** 0.5)
