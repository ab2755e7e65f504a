"""Every golden vector of docs/protocol.md through the emulated head, byte for byte.

The codec tests check that the codec produces these bytes; these check that the device, with its
own logic, answers each request with them when it is in the state the vector describes. Vectors
whose values depend on the world (ranges, strengths) are reproduced with a scripted laser; the
clock value depends on the motion so far, and only its format is checked.
"""

from __future__ import annotations

from typing import Any

import pytest
from sim_helpers import (
    DirectWire,
    ScriptedShots,
    ask,
    golden_shots,
    golden_vectors,
    golden_walk,
    unhex,
)

from sim_device.device import EmulatedScanner

VECTORS = golden_vectors()
FRAMES = {v["name"]: v for v in VECTORS["frame"]}


def test_every_exchange_in_document_order() -> None:
    shots = golden_shots()
    device = EmulatedScanner(shots)
    assert device.take_boot_output() == [unhex(VECTORS["line"][0]["line_hex"])]
    assert golden_walk(DirectWire(device), shots) == len(VECTORS["exchange"])


@pytest.mark.parametrize("vector", VECTORS["rejected"], ids=lambda v: v["name"])
def test_rejected(vector: dict[str, Any]) -> None:
    device = EmulatedScanner(ScriptedShots())
    before = [ask(device, q) for q in ("PP", "TP", "PS", "L", "E", "F")]
    reply = b"".join(device.receive(unhex(vector["send_hex"])))
    assert reply == unhex(vector["reply_hex"])
    assert [ask(device, q) for q in ("PP", "TP", "PS", "L", "E", "F")] == before


def test_abort_during_a_stream_matches_the_golden_frames() -> None:
    shots = golden_shots()
    device = EmulatedScanner(shots)
    ask(device, "$LO")
    assert ask(device, "$RS-194,194,97,-97,97,97,2") == b"* 1,3,5\r\n"
    first_row = device.pump()
    assert first_row == [unhex(FRAMES["SAMPLES, row 0 of the raster above, left to right"]["hex"])]
    assert ask(device, "$RQ") == unhex(FRAMES["REPLY to $RQ sent during a stream"]["hex"])
    abort = ask(device, "$RX")
    assert abort == unhex(FRAMES["REPLY to $RX during a stream"]["hex"]) + unhex(
        FRAMES["END after $RX: 5 samples, resume row 1, ABORTED"]["hex"]
    )
    assert not device.streaming
    assert ask(device, "$RQ") == b"* 1,ABORTED,1,3\r\n"
