"""Every golden vector of docs/protocol.md through the emulated head, byte for byte.

The codec tests check that the codec produces these bytes; these check that the device, with its
own logic, answers each request with them when it is in the state the vector describes. Vectors
whose values depend on the world (ranges, strengths) are reproduced with a scripted laser; the
clock value depends on the motion so far, and only its format is checked.
"""

from __future__ import annotations

import re
from typing import Any

import pytest
from sim_helpers import ScriptedShots, ask, drain_stream, golden_vectors, unhex

from sim_device.device import EmulatedScanner

VECTORS = golden_vectors()
EXCHANGES = {v["name"]: v for v in VECTORS["exchange"]}
FRAMES = {v["name"]: v for v in VECTORS["frame"]}


def _raster_poses(shots: ScriptedShots) -> None:
    """Script the laser with the records of the 5 x 3 golden stream."""
    for name in (
        "SAMPLES, row 0 of the raster above, left to right",
        "SAMPLES, row 1 run right to left (serpentine)",
        "SAMPLES, row 2",
    ):
        f = FRAMES[name]
        for i, record in enumerate(zip(f["range_units"], f["strength"], f["flags"], strict=True)):
            shots.by_pose[(f["pan_start"] + i * f["pan_step"], f["tilt_pos"])] = record


def _prepare(device: EmulatedScanner, shots: ScriptedShots, vector: dict[str, Any]) -> None:
    """Put the device in the state the vector's reply presumes."""
    name = vector["name"]
    if name == "measure: 1.5234 m, strength 187, valid":
        shots.queue.append((15234, 187, 1))
    elif name == "measure: no return":
        shots.queue.append((0, 0, 2))
    elif name == "measure with the laser off":
        assert ask(device, "$LF") == b"*\r\n"
    elif name == "laser state query":
        assert ask(device, "$LO") == b"*\r\n"


def test_every_exchange_in_document_order() -> None:
    shots = ScriptedShots()
    _raster_poses(shots)
    device = EmulatedScanner(shots)
    assert device.take_boot_output() == [unhex(VECTORS["line"][0]["line_hex"])]
    checked = 0
    for vector in VECTORS["exchange"]:
        if vector["name"] == "progress after a complete raster":
            continue  # checked right after the raster it describes, below
        _prepare(device, shots, vector)
        reply = b"".join(device.receive(unhex(vector["send_hex"])))
        if vector["name"] == "device clock":
            assert re.fullmatch(rb"\* \d+\.\d{6}\r\n", reply), reply
        else:
            assert reply == unhex(vector["reply_hex"]), vector["name"]
        checked += 1
        if vector["name"] == "raster 5 x 3, serpentine":
            frames = drain_stream(device)
            expected = [FRAMES[n] for n in list(FRAMES)[:4]]
            assert frames == [unhex(f["hex"]) for f in expected]
            progress = EXCHANGES["progress after a complete raster"]
            assert b"".join(device.receive(unhex(progress["send_hex"]))) == unhex(
                progress["reply_hex"]
            )
            checked += 1
        elif vector["name"] == "resume a raster from row 2":
            assert drain_stream(device), "the resumed raster sends its last row"
    assert checked == len(VECTORS["exchange"])


@pytest.mark.parametrize("vector", VECTORS["rejected"], ids=lambda v: v["name"])
def test_rejected(vector: dict[str, Any]) -> None:
    device = EmulatedScanner(ScriptedShots())
    before = [ask(device, q) for q in ("PP", "TP", "PS", "L", "E", "F")]
    reply = b"".join(device.receive(unhex(vector["send_hex"])))
    assert reply == unhex(vector["reply_hex"])
    assert [ask(device, q) for q in ("PP", "TP", "PS", "L", "E", "F")] == before


def test_abort_during_a_stream_matches_the_golden_frames() -> None:
    shots = ScriptedShots()
    _raster_poses(shots)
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
