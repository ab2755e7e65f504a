"""Hypothesis fuzzing of the emulator's command parser, from raw bytes to the port.

Any bytes a host sends, in any chunks, never hang the head, never raise out of it, and leave
it answering the next well-formed command as documented.
"""

from __future__ import annotations

import itertools

import serial
from hypothesis import given
from hypothesis import strategies as st

from drivers.protocol import FrameDecoder
from sim_device.device import EmulatedScanner
from sim_device.urlhandler import register_url_handler

from test_device_fuzz import LASER  # isort: skip

register_url_handler()
IDENTITY = b"* SELSCAN-H1,SH1-000001,1.0.0,1.0\r\n"
MAX_PUMPS = 10_000  # a stream of the largest window ends well before this

# Bytes that look like commands now and then, so the parser's deeper paths are reached.
pieces = st.one_of(
    st.binary(max_size=40),
    st.sampled_from([b"$RS-10,10,5,-3,3,3,0 ", b"$RX ", b"PP100 ", b"@(9600,0,F) ", b"DS ",
                     b"EE ", b"$LO ", b"\x00", b"\xaa\x55", b" ", b"\r", b"\n"]),
)  # fmt: skip


def _drain_stream(device: EmulatedScanner) -> list[bytes]:
    out: list[bytes] = []
    for _ in range(MAX_PUMPS):
        if not device.streaming:
            return out
        out += device.pump()
    raise AssertionError("a stream never ended: the head hangs")


@given(st.lists(pieces, max_size=30))
def test_any_bytes_in_any_chunks_never_break_the_head(chunks: list[bytes]) -> None:
    device = EmulatedScanner(LASER)
    device.take_boot_output()
    for chunk in chunks:
        units = device.receive(chunk)
        if device.streaming:
            units += _drain_stream(device)
        for unit in units:
            if unit[:1] == b"\xaa" and unit not in chunk:  # not an echo (EE) of the host's bytes
                assert len(FrameDecoder().decode(unit)) == 1, "an invalid frame went out"
    device.receive(b" \r $RX ")
    _drain_stream(device)
    if device.baud != 115200:  # the fuzz changed the rate: a host would follow it
        assert device.baud in serial.Serial.BAUDRATES
    answer = b"".join(device.receive(b" ED FT $ID "))
    assert answer.endswith(IDENTITY), answer


@given(st.binary(max_size=500), st.lists(st.integers(0, 500), max_size=6))
def test_the_scansim_port_never_hangs_on_any_bytes(data: bytes, cuts: list[int]) -> None:
    port = serial.serial_for_url("scansim://?scene=figurine&noise=0&baud_check=0", timeout=0.01)
    try:
        bounds = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
        for a, b in itertools.pairwise(bounds):
            port.write(data[a:b])
        port.write(b" \r $RX ")
        for _ in range(2000):  # read until the head falls silent; a hang fails here
            if not port.read(65536):
                break
        else:
            raise AssertionError("the head never fell silent")
        port.baudrate = 115200
        port.write(b"@(115200,0,F) ED FT ")
        while port.read(65536):
            pass
        port.write(b"$ID ")
        reply = b""
        for _ in range(200):
            reply += port.read(65536)
            if reply.endswith(b"\r\n"):
                break
        assert reply.endswith(IDENTITY), reply
    finally:
        port.close()
