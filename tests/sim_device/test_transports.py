"""The pty, TCP and in-process transports: same bytes, reconnects, link faults, baud rates."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import serial
from sim_helpers import unhex

from drivers.protocol import EndFrame, FrameDecoder, SampleFrame
from sim_device.device import EmulatedScanner
from sim_device.faults import FaultConfig, FaultInjector
from sim_device.link import DeviceLink
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene
from sim_device.transports import BUSY_LINE, PtyServer, TcpServer
from sim_device.urlhandler import register_url_handler
from sim_device.urlhandler.protocol_scansim import release

Server = PtyServer | TcpServer


def wall() -> Rangefinder:
    v = np.array([[-3.0, -3, 1.5], [3, -3, 1.5], [3, 3, 1.5], [-3, 3, 1.5]])
    mesh = Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), name="wall")
    return Rangefinder(MeshScene.from_mesh(mesh), RangefinderConfig(noise=NoiseModel(0, 0)))


WALL = wall()


def make_link(faults: FaultConfig | None = None, realtime: bool = False) -> DeviceLink:
    injector = FaultInjector(faults)
    return DeviceLink(EmulatedScanner(WALL, faults=injector), injector, realtime=realtime)


def serve(server: Server) -> Iterator[Server]:
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        yield server
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()
        assert not thread.is_alive()


ServerFactory = Callable[[DeviceLink], Server]
KINDS: dict[str, ServerFactory] = {
    "pty": lambda link: PtyServer(link),
    "tcp": lambda link: TcpServer(link),
}


def _open(server: Server, baudrate: int = 115200) -> serial.SerialBase:
    return serial.serial_for_url(server.url, baudrate=baudrate, timeout=2.0)


def exchange(port: serial.SerialBase, text: str) -> bytes:
    port.write(text.encode("ascii") + b" ")
    return bytes(port.read_until(b"\n"))


def read_stream(
    port: serial.SerialBase, timeout_s: float = 10.0
) -> tuple[list[SampleFrame], EndFrame]:
    """Frames up to END, read in large blocks (pyserial's socket in_waiting is only 0 or 1)."""
    decoder = FrameDecoder()
    samples: list[SampleFrame] = []
    deadline = time.monotonic() + timeout_s
    saved, port.timeout = port.timeout, 0.05
    try:
        while time.monotonic() < deadline:
            for frame in decoder.decode(port.read(65536)):
                if isinstance(frame, EndFrame):
                    return samples, frame
                assert isinstance(frame, SampleFrame)
                samples.append(frame)
    finally:
        port.timeout = saved
    raise AssertionError("no END frame")


@pytest.fixture(params=["pty", "tcp"])
def server(request: pytest.FixtureRequest) -> Iterator[Server]:
    if request.param == "pty":
        request.applymarker(pytest.mark.pty)
    yield from serve(KINDS[request.param](make_link()))


@pytest.mark.pty
def test_pty_url_is_a_device_path() -> None:
    for s in serve(PtyServer(make_link())):
        assert s.url.startswith("/dev/")


def test_tcp_url_names_the_real_port() -> None:
    for s in serve(TcpServer(make_link(), port=0)):
        assert s.url.startswith("socket://127.0.0.1:")
        assert int(s.url.rsplit(":", 1)[1]) > 0


def test_identify_and_golden_replies(server: Server) -> None:
    with _open(server) as port:
        assert exchange(port, "$ID") == b"* SELSCAN-H1,SH1-000001,1.0.0,1.0\r\n"
        assert exchange(port, "PP3200") == unhex(
            "21 20 45 30 30 33 20 4d 61 78 69 6d 75 6d 20 61 6c 6c 6f 77 61 62 6c 65 20 70 61 6e"
            " 20 70 6f 73 69 74 69 6f 6e 20 69 73 20 33 30 39 30 0d 0a"
        )


def test_a_61_by_61_raster_arrives_whole(server: Server) -> None:
    with _open(server) as port:
        assert exchange(port, "$LO") == b"*\r\n"
        assert exchange(port, "$RS-300,300,10,-300,300,10,2") == b"* 1,61,61\r\n"
        samples, end = read_stream(port)
        assert end.count == 61 * 61
        assert sum(f.count for f in samples) == 61 * 61
        assert [f.seq for f in samples] == list(range(61))


def test_reconnect_keeps_the_device_state(server: Server) -> None:
    with _open(server) as port:
        assert exchange(port, "PP321") == b"*\r\n"
    time.sleep(0.1)
    with _open(server) as port:
        assert exchange(port, "PP") == b"* 321\r\n"


@pytest.mark.parametrize("kind", [pytest.param("pty", marks=pytest.mark.pty), "tcp"])
def test_link_drop_then_reconnect(kind: str) -> None:
    link = make_link(FaultConfig(link_drop_after_bytes=(300,)))
    for s in serve(KINDS[kind](link)):
        port = _open(s)
        port.timeout = 0.5
        try:
            assert exchange(port, "$LO") == b"*\r\n"
            port.write(b"$RS-300,300,10,-300,300,10,0 ")
            received = b""
            with pytest.raises(serial.SerialException):  # noqa: PT012
                while True:
                    # Small reads: pyserial's socket read() drops what it holds on EOF.
                    chunk = port.read(1 if kind == "tcp" else 4096)
                    received += chunk
                    if not chunk and kind == "pty":
                        # A cut pty goes silent; the host's recovery is to reopen the port.
                        raise serial.SerialException("timeout")
                    if not chunk and kind == "tcp":
                        port.write(b"$RQ ")  # a closed socket errors on use
        finally:
            port.close()
        assert len(received) == 300 - len(b"*\r\n")  # the $LO reply counts too
        time.sleep(0.1)
        with _open(s) as again:
            again.timeout = 2.0
            # As the protocol's host rules say: end a stream a previous host left running.
            again.write(b"$RX ")
            time.sleep(0.2)
            again.reset_input_buffer()
            reply = exchange(again, "$RQ")
            assert reply.startswith(b"* 1,")
            assert exchange(again, "$LQ") == b"* 1\r\n"


@pytest.mark.pty
def test_pty_baud_must_match() -> None:
    for s in serve(PtyServer(make_link())):
        with serial.Serial(s.url, 9600, timeout=0.3) as port:
            port.write(b"PP ")
            assert port.read(50) == b"", "a head at 115200 does not hear a 9600 host"
        with serial.Serial(s.url, 115200, timeout=1.0) as port:
            assert exchange(port, "@(460800,0,F)") == b"*\r\n"
            port.write(b"PP ")
            garbled = port.read(5)
            assert garbled != b"* 0\r\n"
            port.baudrate = 460800
            time.sleep(0.05)
            port.reset_input_buffer()
            assert exchange(port, "PP") == b"* 0\r\n"


def test_realtime_paces_the_stream_to_the_baud_rate() -> None:
    for s in serve(TcpServer(make_link(realtime=True))):
        with _open(s) as port:
            exchange(port, "$LO")
            start = time.monotonic()
            exchange(port, "$RS0,400,2,0,0,1,1")
            _samples, end = read_stream(port)
            elapsed = time.monotonic() - start
        # 201 samples: ~1.05 kB on the wire (0.09 s at 115200) and 0.2 s of sweeping.
        assert end.count == 201
        assert elapsed > 0.2


def test_scansim_url_in_process() -> None:
    register_url_handler()
    with serial.serial_for_url(
        "scansim://?scene=chair&noise=0&seed=3", baudrate=115200, timeout=0.5
    ) as port:
        assert exchange(port, "$ID").startswith(b"* SELSCAN-H1")
        start = time.monotonic()
        assert port.read(1) == b""
        assert time.monotonic() - start >= 0.45, "read() waits for the port timeout"
        exchange(port, "$LO")
        assert exchange(port, "$RS-100,100,20,-100,100,20,0") == b"* 1,11,11\r\n"
        _samples, end = read_stream(port)
        assert end.count == 121


def test_scansim_named_head_survives_reopen() -> None:
    register_url_handler()
    url = "scansim://reopen-test?scene=chair"
    with serial.serial_for_url(url, baudrate=115200, timeout=0.5) as port:
        exchange(port, "PP77")
    with serial.serial_for_url(url, baudrate=115200, timeout=0.5) as port:
        assert exchange(port, "PP") == b"* 77\r\n"


def test_scansim_bad_option_is_named() -> None:
    register_url_handler()
    with pytest.raises(serial.SerialException, match="unknown scansim option"):
        serial.serial_for_url("scansim://?colour=red", baudrate=115200)


def test_scansim_link_drop_then_reopen_the_named_head() -> None:
    register_url_handler()
    url = "scansim://cut-test?scene=chair&link_drop_after_bytes=20"
    try:
        with serial.serial_for_url(url, baudrate=115200, timeout=0.5) as port:
            assert exchange(port, "PP55") == b"*\r\n"
            port.write(b"$ID ")
            head = port.read(100)
            assert head == b"* SELSCAN-H1,SH1-"[: 20 - 3]
            with pytest.raises(serial.SerialException, match="link dropped"):
                port.read(1)
            with pytest.raises(serial.SerialException, match="link dropped"):
                port.write(b"PP ")
        with serial.serial_for_url(url, baudrate=115200, timeout=0.5) as port:
            assert exchange(port, "PP") == b"* 55\r\n"
    finally:
        release("cut-test")


def test_a_second_tcp_client_is_refused_with_a_message_while_one_is_served() -> None:
    for server in serve(TcpServer(make_link())):
        host, port = server.host, server.port
        with serial.serial_for_url(server.url, timeout=1) as first:
            first.write(b"$ID ")
            assert first.readline().startswith(b"* SELSCAN-H1")
            with socket.create_connection((host, port), timeout=2) as second:
                heard = b""
                while chunk := second.recv(256):  # the server closes after its line
                    heard += chunk
            assert heard == BUSY_LINE
            first.write(b"PP ")  # the first client is still served
            assert first.readline() == b"* 0\r\n"
        with serial.serial_for_url(server.url, timeout=1) as later:  # free again once it left
            later.write(b"$ID ")
            assert later.readline().startswith(b"* SELSCAN-H1")
