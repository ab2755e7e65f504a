"""PtuHead, the PTU half both drivers share: moves, the codec's halt, events across a reconnect."""

from __future__ import annotations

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
