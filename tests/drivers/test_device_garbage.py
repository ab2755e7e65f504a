"""Device bytes never reach the terminal raw (issue 13 item 7), and garbage is no device fault.

A device (or a noisy link) can send ESC, BEL and any other byte. Messages quote what it sent, so
every driver error escapes non-printable characters; a "reply" of line noise that starts with
``!`` is a protocol error, not the head refusing; a head that answers garbage after an abort
is not reported as having stopped answering. And a second host on a TCP head is refused with
a clear message instead of waiting unseen.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Iterator

import pytest
from driver_scripts import FAST, SAFE_STOP, connect_script, frame_bytes, golden, open_driver
from scripted_port import expected_protocol

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    ProtocolError,
    ScannerError,
    escape_device_text,
)
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import SerialLink
from selscan.windows import ScanWindow

urlhandler = pytest.importorskip("sim_device.urlhandler")
TERMINAL_CONTROLS = "\x1b\x07\x08\x0d\x0a\x00\x7f\x9b"
_names = itertools.count()


def _printable(message: str) -> bool:
    return not any(c in message for c in TERMINAL_CONTROLS)


def test_every_driver_error_escapes_control_characters() -> None:
    raw = "bad \x1b]0;owned\x07 reply \x9b31m\x00"
    err = ScannerError(raw, code=1)
    assert _printable(str(err))
    assert "\\x1b]0;owned\\x07" in str(err)
    assert escape_device_text("plain text, ±1 °") == "plain text, ±1 °"


def test_a_garbage_line_starting_with_bang_is_a_protocol_error_not_a_fault() -> None:
    script = [(b"PP ", b"! \x1b]0;owned\x07\x93\r\n")] * 3
    with expected_protocol(script) as port:
        with pytest.raises(ProtocolError, match="garbled reply to 'PP'") as caught:
            SerialLink(port, FAST, retries=2).exchange(p.Command("PP"))
    assert not isinstance(caught.value, DeviceFault)
    assert _printable(str(caught.value))
    assert "\\x1b" in str(caught.value)


def test_a_garbled_error_reply_is_asked_again() -> None:
    script = [(b"PP ", b"!\x07\x1b\r\n"), (b"PP ", b"* 12\r\n")]
    with expected_protocol(script) as port:
        assert SerialLink(port, FAST).query_int("PP") == 12


def test_an_identity_with_control_bytes_is_garbled_not_stored() -> None:
    with pytest.raises(ProtocolError, match="not printable"):
        p.Identity.parse("SELSCAN-H1\x1b[2J,SH1,1.0.0,1.0")


def test_garbage_after_an_abort_is_not_a_head_that_stopped_answering() -> None:
    request, ack = golden("raster 5 x 3, serpentine")
    garbage = b"\x1b[2J\x07\xfe\xfd" * 4 + b"\r\n"
    script = [
        *connect_script(laser_on=True, fast=True),
        (request, ack + frame_bytes(0)),  # then only garbage comes
        (b"$RX ", garbage),
        *[(b"$RQ ", b"* \x1b\x07" + garbage)] * 3,
        SAFE_STOP,
    ]
    with expected_protocol(script) as port:
        with open_driver(port, mode=p.RasterMode.SERPENTINE) as driver:
            with pytest.raises(ProtocolError, match="answers, but with garbled bytes") as caught:
                list(driver.raster(ScanWindow.square((-10.0, 10.0), (-5.0, 5.0), 5.0)))
    assert "stopped answering" not in str(caught.value)
    assert _printable(str(caught.value))


@pytest.mark.parametrize("seed", [2, 3])
def test_a_link_corrupting_five_percent_of_bytes_is_reported_as_garbage(seed: int) -> None:
    # As `sim-device --corrupt 0.05`: no raster survives it, and the message must say why.
    urlhandler.register_url_handler()
    url = f"scansim://garbage{next(_names)}?scene=door&corrupt=0.05&seed={seed}"
    with pytest.raises(ScannerError) as caught:
        with SerialScannerDriver(url, timeouts=FAST) as driver:
            list(driver.raster(ScanWindow.square((-2.0, 2.0), (-2.0, 2.0), 0.5)))
    message = str(caught.value)
    assert isinstance(caught.value, ProtocolError), message
    assert "stopped answering" not in message
    assert _printable(message)


@pytest.fixture
def tcp_head() -> Iterator[str]:
    from sim_device.faults import FaultConfig
    from sim_device.options import World, build_links
    from sim_device.rangefinder import NoiseModel
    from sim_device.transports import TcpServer

    world = World.load(
        mesh=None, scene="door", place=None, size_m=None, distance_m=None, seed=0,
        noise=NoiseModel(0, 0),
    )  # fmt: skip
    [link] = build_links(world, FaultConfig(), realtime=False, two_devices=False)
    server = TcpServer(link)
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    yield server.url
    stop.set()
    thread.join(timeout=5)
    server.close()


def test_a_second_controller_on_a_tcp_head_is_refused_clearly(tcp_head: str) -> None:
    with SerialScannerDriver(tcp_head, timeouts=FAST) as first:
        second = SerialScannerDriver(tcp_head, timeouts=FAST)
        with pytest.raises(DeviceConnectionError, match="refused this connection") as caught:
            second.open()
        assert "Port already in use" in str(caught.value)
        assert "another host is connected" in str(caught.value)
        assert not second.is_open
        assert first.identify().model == "SELSCAN-H1"  # the first one is undisturbed
        first.move_to(1.0, 1.0)
    with SerialScannerDriver(tcp_head, timeouts=FAST) as later:  # free once the first left
        assert later.identify().model == "SELSCAN-H1"
