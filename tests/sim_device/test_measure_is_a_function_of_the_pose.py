"""``$LM`` noise is keyed by the pose (docs/emulator.md): repeats at one pose agree exactly."""

from __future__ import annotations

import serial

from sim_device.urlhandler import register_url_handler

register_url_handler()


def _ask(port: serial.SerialBase, text: str) -> str:
    port.write(f"{text} ".encode())
    while True:
        line = port.read_until(b"\r\n").decode().strip()
        if line.startswith(("*", "!")):
            return line


def test_repeated_measurements_at_one_pose_return_the_same_range() -> None:
    with serial.serial_for_url("scansim://?scene=door&seed=3", baudrate=115200, timeout=1) as s:
        assert _ask(s, "$LO") == "*"
        first = _ask(s, "$LM")
        assert first.startswith("* ")
        assert [_ask(s, "$LM") for _ in range(3)] == [first] * 3
        _ask(s, "PP1")
        elsewhere = _ask(s, "$LM")
        _ask(s, "PP0")
        assert _ask(s, "$LM") == first  # back at the pose: the same draw
        assert elsewhere != first  # a neighbouring position draws afresh


def test_another_seed_draws_other_noise() -> None:
    def first_range(seed: int) -> str:
        url = f"scansim://?scene=door&seed={seed}"
        with serial.serial_for_url(url, baudrate=115200, timeout=1) as s:
            _ask(s, "$LO")
            return _ask(s, "$LM")

    assert first_range(3) != first_range(4)
