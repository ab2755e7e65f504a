"""``DF`` restores the factory settings but leaves the baud rate alone (docs/protocol.md 4).

The host rate changes only through ``@(...)``; a rate saved with ``@(...,T)`` applies at the
next power-up, after ``DF`` as before it.
"""

from __future__ import annotations

import pytest

from sim_device.device import EmulatedScanner


def ask(head: EmulatedScanner, command: str) -> bytes:
    return b"".join(head.receive(command.encode() + b" "))


@pytest.fixture
def head() -> EmulatedScanner:
    device = EmulatedScanner(None)
    device.take_boot_output()
    return device


def test_df_keeps_the_current_rate(head: EmulatedScanner) -> None:
    assert ask(head, "@(460800,0,F)") == b"*\r\n"
    ask(head, "PS1500")
    assert ask(head, "DF") == b"*\r\n"
    assert head.baud == 460800
    assert ask(head, "PS") == b"* 1000\r\n"  # the settings did go back to the factory values


def test_df_keeps_the_saved_power_up_rate(head: EmulatedScanner) -> None:
    ask(head, "@(230400,0,T)")
    ask(head, "@(460800,0,F)")
    ask(head, "DF")
    head._power_up()
    assert head.baud == 230400


def test_without_a_saved_rate_power_up_is_at_the_default(head: EmulatedScanner) -> None:
    ask(head, "@(460800,0,F)")
    ask(head, "DF")
    head._power_up()
    assert head.baud == 115200
