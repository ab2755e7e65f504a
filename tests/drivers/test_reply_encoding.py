"""The reply encoder's contract: printable 7-bit ASCII lines, or a ValueError that says why.

docs/protocol.md section 1: ASCII lines are 7-bit, and a line never contains the frame start
byte 0xAA or a CR/LF of its own. Any text goes in; what comes out is either exactly one such
line that parses back to the reply, or a plain ValueError naming the character.
"""

from __future__ import annotations

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from drivers import protocol as p

PRINTABLE = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=60)
ANY_TEXT = st.text(max_size=60)  # every Unicode category, surrogates excepted
CODES = st.none() | st.integers(0, 999)


def _is_printable_ascii(text: str) -> bool:
    return all(0x20 <= ord(c) <= 0x7E for c in text)


def _check_line(data: bytes) -> None:
    assert data.endswith(b"\r\n")
    assert all(0x20 <= b <= 0x7E for b in data[:-2]), data


def _encode_or_error(reply: p.Reply) -> bytes | ValueError:
    try:
        return p.encode_reply(reply)
    except ValueError as err:
        return err


@given(ANY_TEXT, CODES)
def test_an_error_reply_is_one_printable_line_or_a_value_error(text: str, code: int | None) -> None:
    outcome = _encode_or_error(p.ErrorReply(text, code))
    if _is_printable_ascii(text):
        assert isinstance(outcome, bytes)
        _check_line(outcome)
    else:
        assert type(outcome) is ValueError  # not a UnicodeEncodeError from deep inside
        assert "printable 7-bit ASCII" in str(outcome)
        bad = next(c for c in text if not 0x20 <= ord(c) <= 0x7E)
        assert f"U+{ord(bad):04X}" in str(outcome)


@given(ANY_TEXT)
def test_an_ok_reply_is_one_printable_line_or_a_value_error(value: str) -> None:
    outcome = _encode_or_error(p.OkReply(value))
    if _is_printable_ascii(value):
        assert isinstance(outcome, bytes)
        _check_line(outcome)
    else:
        assert type(outcome) is ValueError
        assert "reply value" in str(outcome)


@given(PRINTABLE, CODES)
def test_printable_replies_round_trip(text: str, code: int | None) -> None:
    text = text.strip(" ")
    assume(not text.startswith(("P", "T")) or code is not None)  # "!P..." reads as an event
    assume(code is not None or p.parse_reply_line(f"! {text}").reply == p.ErrorReply(text))
    for reply in (p.ErrorReply(text, code), p.OkReply(text)):
        parsed = p.parse_reply_line(p.encode_reply(reply))
        assert parsed.events == ()
        assert parsed.reply == reply


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ("Unknown command '\ufffd'", "'\\ufffd'"),  # what a decoder's replacement yields
        ("caf\u00e9", "'\\xe9'"),
        ("two\r\nlines", "'\\r'"),
        ("tab\there", "'\\t'"),
        ("\x7f", "'\\x7f'"),
    ],
)
def test_the_error_names_the_character_and_what_to_do(text: str, shown: str) -> None:
    with pytest.raises(ValueError, match="escape or drop it") as caught:
        p.encode_reply(p.ErrorReply(text, 1))
    assert shown in str(caught.value)


@pytest.mark.parametrize("code", [-1, 1000, 12345])
def test_an_error_code_must_fit_three_digits(code: int) -> None:
    with pytest.raises(ValueError, match=r"0\.\.999"):
        p.encode_reply(p.ErrorReply("Axis fault", code))


@given(ANY_TEXT)
def test_a_reply_frame_carries_only_what_the_host_accepts(text: str) -> None:
    frame = p.ReplyFrame(7, text)
    if _is_printable_ascii(text) and 1 <= len(text) <= p.MAX_REPLY_TEXT:
        assert p.FrameDecoder().decode(p.encode_frame(frame)) == [frame]
    else:
        with pytest.raises(ValueError, match="REPLY frame") as caught:
            p.encode_frame(frame)
        assert type(caught.value) is ValueError
