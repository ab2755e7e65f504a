"""The driver never depends on the power-up banner: none at all, or one at any point of connect.

A host that opens the port of a head powered up earlier sees no banner; a head that powers up
(or is power-cycled) while the host connects prints it in the middle of the exchange. Either way
the driver identifies the head by ``$ID`` and treats the banner as noise (docs/protocol.md 3.1).
"""

from __future__ import annotations

import pytest
from driver_scripts import connect_script, open_driver
from scripted_port import expected_protocol

BANNER = b"SELSCAN-H1 pan-tilt/laser head firmware 1.0.0 protocol 1.0\r\n"
STEPS = len(connect_script())


def test_connect_without_any_banner() -> None:
    with expected_protocol(connect_script()) as port:
        info = open_driver(port).identify()
    assert info.model == "SELSCAN-H1"


@pytest.mark.parametrize("step", range(STEPS))
def test_a_banner_before_any_reply_of_the_connect_sequence_is_ignored(step: int) -> None:
    script = connect_script()
    sent, reply = script[step]
    assert reply is not None
    script[step] = (sent, BANNER + reply)
    with expected_protocol(script) as port:
        driver = open_driver(port)
    info = driver.identify()
    assert (info.model, info.firmware, info.protocol_version) == ("SELSCAN-H1", "1.0.0", "1.0")
    assert info.pan.min_deg < 0 < info.pan.max_deg
