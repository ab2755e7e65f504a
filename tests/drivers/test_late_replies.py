"""Late replies (issue 13 item 1): never paired with a later command, named in the error.

With ``--delay-ms`` above the query timeout the driver used to take each late reply for the
next command's, read nonsense limits (resolution -0.858 deg, tilt min == max) and fail later
with a limits error. The emulator plays the delay here (``scansim://?delay_ms=``).
"""

from __future__ import annotations

import itertools

import pytest
from driver_scripts import FAST, connect_script
from scripted_port import TimedPort, expected_protocol

from drivers.errors import DeviceTimeoutError, LateReplyError, ProtocolError
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import SerialLink, Timeouts

urlhandler = pytest.importorskip("sim_device.urlhandler")
QUICK = Timeouts(query_s=0.2, drain_quiet_s=0.02, drain_max_s=0.5)
_names = itertools.count()


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def _url(delay_ms: int) -> str:
    return f"scansim://late{next(_names)}?scene=door&noise=0&delay_ms={delay_ms}"


@pytest.mark.parametrize("delay_ms", [250, 300, 500])  # as --delay-ms 1250, 1500, 2500 at 1 s
def test_replies_later_than_the_timeout_give_a_timeout_that_names_the_delay(
    delay_ms: int,
) -> None:
    driver = SerialScannerDriver(_url(delay_ms), timeouts=QUICK)
    with pytest.raises(LateReplyError) as caught:
        driver.open()
    assert isinstance(caught.value, DeviceTimeoutError)  # the CLI's exit 4
    message = str(caught.value)
    assert f"came {delay_ms / 1000:.2f} s after the command" in message
    assert "past the 0.2 s timeout" in message
    assert "query_timeout_s" in message
    assert not driver.is_open


def test_with_a_longer_timeout_the_same_head_identifies_correctly() -> None:
    driver = SerialScannerDriver(_url(250), timeouts=QUICK, query_timeout_s=0.6)
    with driver:
        info = driver.identify()
    assert info.pan.resolution_deg == pytest.approx(185.1428 / 3600)
    assert info.tilt.min_deg < 0 < info.tilt.max_deg
    assert info.pan.min_deg == pytest.approx(-158.914, abs=1e-3)


def test_a_reply_that_comes_after_its_timeout_is_never_the_next_commands() -> None:
    # TN at once, then PN answered 0.3 s late (timeout 0.2 s), PX at once. Before, PX read
    # PN's late -3090 as its own answer.
    port = TimedPort(
        [
            (b"TN ", b"* -907\r\n", 0.0),
            (b"PN ", b"* -3090\r\n", 0.3),
            (b"PX ", b"* 3090\r\n", 0.0),
        ]
    )
    link = SerialLink(port, FAST, retries=0)
    assert link.query_int("TN") == -907
    with pytest.raises(LateReplyError, match=r"reply to 'PN' came 0\.3"):
        link.query_int("PN")
    assert link.query_int("PX") == 3090
    port.assert_done()


def test_on_a_head_not_heard_yet_a_retry_takes_the_late_first_reply() -> None:
    # A silent link is not waited on (a dead head is reported as fast as before), but the
    # order still holds: PN's first reply answers PN, the retry's reply is dropped, PX gets
    # its own.
    port = TimedPort(
        [
            (b"PN ", b"* -3090\r\n", 0.3),
            (b"PN ", b"* -3090\r\n", 0.3),
            (b"PX ", b"* 3090\r\n", 0.0),
        ]
    )
    link = SerialLink(port, FAST, retries=1)
    assert link.query_int("PN") == -3090
    assert link.query_int("PX") == 3090
    assert link.late_replies == 2  # the first attempt's (taken) and the retry's (dropped)
    port.assert_done()


@pytest.mark.parametrize(
    ("index", "reply", "named"),
    [
        (6, b"* -3090\r\n", "pan resolution -3090.0"),
        (8, b"* -907\r\n", "tilt limits -907 .. -907"),
        (5, b"* 99999999\r\n", "pan limits"),
    ],
)
def test_impossible_limits_read_twice_are_a_protocol_error_naming_the_value(
    index: int, reply: bytes, named: str
) -> None:
    script = connect_script()
    script[index] = (script[index][0], reply)
    script = script[:10] + script[4:10]  # the six limit queries, checked, asked again once
    with expected_protocol(script) as port:
        driver = SerialScannerDriver(port, timeouts=FAST)
        with pytest.raises(ProtocolError, match=named):
            driver.open()


def test_impossible_limits_read_once_are_asked_again() -> None:
    # A corrupted digit that still parses (PR 9185.1428) is asked again, not scanned with.
    script = connect_script()
    good = script[6]
    script[6] = (good[0], b"* 9185.1428\r\n")
    script = [*script[:10], *connect_script()[4:]]
    with expected_protocol(script) as port:
        driver = SerialScannerDriver(port, timeouts=FAST)
        assert driver.open().pan.resolution_deg == pytest.approx(185.1428 / 3600)
