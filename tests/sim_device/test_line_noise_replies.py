"""The emulator quotes line noise escaped, so its replies stay within the codec's ASCII contract.

docs/protocol.md section 1: ``! E001 Unknown command '\\x80\\x01'``. The shared encoder refuses
anything but printable ASCII (tests/drivers/test_reply_encoding.py); this is the device side.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.protocol import ErrorReply, parse_reply_line
from sim_device.device import EmulatedScanner


@pytest.mark.parametrize(
    ("noise", "shown"),
    [
        (b"\x80\x01", r"'\x80\x01'"),
        ("café".encode(), r"'caf\xc3\xa9'"),
        (b"PP\x7f", r"'PP\x7f'"),
    ],
)
def test_line_noise_is_quoted_escaped(noise: bytes, shown: str) -> None:
    (line,) = EmulatedScanner(None).receive(noise + b" ")
    assert line == f"! E001 Unknown command {shown}\r\n".encode()


NOISY_TOKENS = st.binary(min_size=1, max_size=40).filter(
    lambda b: not set(b) & set(b" \r\n") and any(not 0x21 <= x <= 0x7E for x in b)
)


@settings(max_examples=80, deadline=None)
@given(NOISY_TOKENS)
def test_any_noisy_token_gets_one_printable_error_line(token: bytes) -> None:
    (line,) = EmulatedScanner(None).receive(token + b" ")
    assert line.endswith(b"\r\n")
    assert all(0x20 <= b <= 0x7E for b in line[:-2]), line
    reply = parse_reply_line(line).reply
    assert isinstance(reply, ErrorReply)
    assert reply.code == 1
