"""Property tests: whatever the host sends, the head answers within the protocol and stays sane."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.protocol import ALL_OPS, FrameDecoder, parse_reply_line
from sim_device.device import EmulatedScanner
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene


def _laser() -> Rangefinder:
    v = np.array([[-3.0, -3, 1.0], [3, -3, 1.0], [3, 3, 1.0], [-3, 3, 1.0]])
    mesh = Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), name="wall")
    return Rangefinder(MeshScene.from_mesh(mesh), RangefinderConfig(noise=NoiseModel(0, 0)))


LASER = _laser()

tokens = st.one_of(
    st.sampled_from(sorted(ALL_OPS)),
    st.builds(
        lambda op, n: f"{op}{n}",
        st.sampled_from(["PP", "TP", "PO", "TO", "PS", "TS", "PA", "TA", "PU", "PL", "TU", "TL"]),
        st.integers(-5000, 12000),
    ),
    st.builds(
        lambda a, b, c, d, e, f, m: f"$RS{a},{b},{c},{d},{e},{f},{m}",
        *[st.integers(-400, 400)] * 2,
        st.integers(-5, 200),
        *[st.integers(-300, 300)] * 2,
        st.integers(-5, 200),
        st.integers(-1, 4),
    ),
    st.sampled_from(["@(460800,0,F)", "@(115200,0,F)", "@(12,0,F)", "LD", "LE", "$LO"]),
    st.text(alphabet=st.characters(min_codepoint=33, max_codepoint=126), max_size=70),
)


def _check_output(units: list[bytes]) -> None:
    for unit in units:
        if unit[:1] == b"\xaa":
            decoder = FrameDecoder()
            assert len(decoder.decode(unit)) == 1, "a frame unit is one valid frame"
            assert decoder.buffered == 0
        else:
            assert unit.endswith(b"\r\n"), unit
            for line in unit.split(b"\r\n")[:-1]:
                parsed = parse_reply_line(line)
                assert parsed.reply is not None or parsed.events or b"firmware" in line, line


@settings(max_examples=60, deadline=None)
@given(st.lists(tokens, max_size=25), st.sampled_from([b" ", b"\r", b"\n"]))
def test_any_command_sequence(commands: list[str], delimiter: bytes) -> None:
    device = EmulatedScanner(LASER)
    device.take_boot_output()
    last_clock = 0.0
    for command in commands:
        sent = command.encode("ascii") + delimiter
        echoing = device._echo and not device.streaming
        units = device.receive(sent)
        if echoing:  # the head returns the host's bytes first, as received (docs/protocol.md)
            assert units[0] == sent
            units = units[1:]
        if device.streaming and "$RX" not in command:
            units += device.pump()
        _check_output(units)
        assert device.device_seconds >= last_clock
        last_clock = device.device_seconds
        pan, tilt = device.pose_positions()
        assert device.pan.config.hard_min <= pan <= device.pan.config.hard_max
        assert device.tilt.config.hard_min <= tilt <= device.tilt.config.hard_max
    while device.streaming:
        _check_output(device.pump())


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_garbage_never_breaks_the_head(noise: bytes) -> None:
    device = EmulatedScanner(LASER)
    device.take_boot_output()
    device.receive(noise)
    device.receive(b" \r")
    assert b"".join(device.receive(b"ED FT $ID ")).endswith(
        b"* SELSCAN-H1,SH1-000001,1.0.0,1.0\r\n"
    )
