"""Helpers for driving :class:`EmulatedScanner` directly, bytes in and bytes out."""

from __future__ import annotations

import re
import tomllib
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from drivers.interface import SampleFlags
from drivers.protocol import RANGE_UNIT_M, EndFrame, Frame, FrameDecoder, SampleFrame, encode_frame
from sim_device.device import EmulatedScanner
from sim_device.rangefinder import Shots
from sim_device.raster import STRENGTH_SCALE


class ScriptedShots:
    """A laser whose answers are given in advance: queued ones first, else looked up by pose.

    It stands in for the world only where a test must reproduce exact wire bytes (the golden
    vectors carry ranges no real scene would produce); everything else uses real ray casting.
    """

    def __init__(self) -> None:
        self.by_pose: dict[tuple[int, int], tuple[int, int, int]] = {}
        self.queue: deque[tuple[int, int, int]] = deque()

    def measure(
        self,
        pan_pos: npt.ArrayLike,
        tilt_pos: npt.ArrayLike,
        pan_res_arcsec: float,
        tilt_res_arcsec: float,
        shot: npt.ArrayLike = 0,
    ) -> Shots:
        pans, tilts = np.broadcast_arrays(np.atleast_1d(pan_pos), np.atleast_1d(tilt_pos))
        records = []
        for p, t in zip(pans.tolist(), tilts.tolist(), strict=True):
            if self.queue:
                records.append(self.queue.popleft())
            else:
                records.append(self.by_pose[(p, t)])
        units = np.array([r[0] for r in records], dtype=np.float64)
        range_m = np.where(units > 0, units * RANGE_UNIT_M, np.nan)
        strength = (np.array([r[1] for r in records]) * STRENGTH_SCALE).astype(np.uint16)
        flags = np.array([r[2] for r in records], dtype=np.uint16)
        return Shots(range_m, strength, flags)


def ask(device: EmulatedScanner, text: str) -> bytes:
    """Send ``text`` (a delimiter is added) and return everything the device answered."""
    return b"".join(device.receive(text.encode("ascii") + b" "))


def drain_stream(device: EmulatedScanner) -> list[bytes]:
    """Pump a running raster to its end; the frames' bytes, one entry per unit."""
    units: list[bytes] = []
    while device.streaming:
        units += device.pump()
    return units


def decode(units: Iterable[bytes]) -> list[Frame]:
    """Every frame in ``units``, checking that nothing else was in between."""
    decoder = FrameDecoder()
    frames = decoder.decode(b"".join(units))
    assert decoder.dropped_bytes == 0
    assert decoder.buffered == 0
    return frames


def end_of(frames: list[Frame]) -> EndFrame:
    """The END frame closing ``frames``."""
    last = frames[-1]
    assert isinstance(last, EndFrame)
    return last


VALID = int(SampleFlags.VALID)


PROTOCOL_MD = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def golden_vectors() -> dict[str, list[dict[str, Any]]]:
    """The ``toml golden`` blocks of docs/protocol.md, merged by kind."""
    block = re.compile(r"^```toml golden\n(.*?)^```", re.DOTALL | re.MULTILINE)
    merged: dict[str, list[dict[str, Any]]] = {}
    for text in block.findall(PROTOCOL_MD.read_text(encoding="utf-8")):
        for kind, entries in tomllib.loads(text).items():
            merged.setdefault(kind, []).extend(entries)
    return merged


def unhex(text: str) -> bytes:
    """Bytes from the document's spaced hex."""
    return bytes.fromhex(" ".join(text.split()))


class Wire(Protocol):
    """The host's end of a link to the head, for replaying golden vectors."""

    def send(self, data: bytes) -> None: ...

    def read_exact(self, n: int) -> bytes: ...

    def read_line(self) -> bytes: ...

    def set_baud(self, baud: int) -> None: ...


class DirectWire:
    """A wire straight into an :class:`EmulatedScanner` (no transport)."""

    def __init__(self, device: EmulatedScanner) -> None:
        self.device = device
        self.buffer = bytearray()

    def send(self, data: bytes) -> None:
        self.buffer += b"".join(self.device.receive(data))
        while self.device.streaming:
            self.buffer += b"".join(self.device.pump())

    def read_exact(self, n: int) -> bytes:
        data = bytes(self.buffer[:n])
        del self.buffer[:n]
        return data

    def read_line(self) -> bytes:
        end = self.buffer.find(b"\n") + 1
        return self.read_exact(end if end else len(self.buffer))

    def set_baud(self, baud: int) -> None:
        """Nothing to do: no UART in between."""


def golden_shots() -> ScriptedShots:
    """A laser scripted with the records of the 5 x 3 golden stream."""
    shots = ScriptedShots()
    frames = {v["name"]: v for v in golden_vectors()["frame"]}
    for name in (
        "SAMPLES, row 0 of the raster above, left to right",
        "SAMPLES, row 1 run right to left (serpentine)",
        "SAMPLES, row 2",
    ):
        f = frames[name]
        for i, record in enumerate(zip(f["range_units"], f["strength"], f["flags"], strict=True)):
            shots.by_pose[(f["pan_start"] + i * f["pan_step"], f["tilt_pos"])] = record
    return shots


def _prepare(wire: Wire, shots: ScriptedShots, name: str) -> None:
    """Put the device in the state the vector's reply presumes."""
    if name == "measure: 1.5234 m, strength 187, valid":
        shots.queue.append((15234, 187, 1))
    elif name == "measure: no return":
        shots.queue.append((0, 0, 2))
    elif name in ("measure with the laser off", "laser state query"):
        wire.send(b"$LF " if name == "measure with the laser off" else b"$LO ")
        assert wire.read_line() == b"*\r\n"


def golden_walk(wire: Wire, shots: ScriptedShots) -> int:
    """Replay every exchange vector of docs/protocol.md in order; returns how many passed.

    The 5 x 3 raster's frames are checked byte for byte too, and the progress vector right
    after that raster (the state it describes). The clock's value depends on the motion so
    far: only its format is checked.
    """
    vectors = golden_vectors()
    exchanges = {v["name"]: v for v in vectors["exchange"]}
    stream = [unhex(f["hex"]) for f in vectors["frame"][:4]]
    checked = 0
    for vector in vectors["exchange"]:
        name = vector["name"]
        if name == "progress after a complete raster":
            continue
        _prepare(wire, shots, name)
        wire.send(unhex(vector["send_hex"]))
        if name == "device clock":
            assert re.fullmatch(rb"\* \d+\.\d{6}\r\n", wire.read_line())
        else:
            expected = unhex(vector["reply_hex"])
            assert wire.read_exact(len(expected)) == expected, name
        if "baud" in vector:
            wire.set_baud(vector["baud"]["baud"])
        checked += 1
        if name == "raster 5 x 3, serpentine":
            for frame in stream:
                assert wire.read_exact(len(frame)) == frame, name
            progress = exchanges["progress after a complete raster"]
            wire.send(unhex(progress["send_hex"]))
            expected = unhex(progress["reply_hex"])
            assert wire.read_exact(len(expected)) == expected
            checked += 1
        elif name == "resume a raster from row 2":
            row2, end = stream[2], stream[3]
            # The resumed stream: scan 2's row 2 and its END (5 samples, next row 3).
            assert len(wire.read_exact(len(row2) + len(end))) == len(row2) + len(end)
        elif name == "raster 5 x 3 by columns, continuous serpentine":
            _column_stream(wire, vectors["frame"])
    return checked


def _column_stream(wire: Wire, frames: list[dict[str, Any]]) -> None:
    """The column raster's stream: five columns of three, column 1 byte for byte, then END."""
    [golden] = [f for f in frames if f["name"].startswith("SAMPLES by columns")]
    sample_bytes = 8 + 20 + 5 * 3  # framing, SAMPLES header, three records
    end_bytes = 8 + 9
    got = FrameDecoder().decode(wire.read_exact(5 * sample_bytes + end_bytes))
    samples = [f for f in got if isinstance(f, SampleFrame)]
    assert [(f.row, f.count) for f in samples] == [(c, 3) for c in range(5)]
    assert encode_frame(samples[1]) == unhex(golden["hex"])
    assert isinstance(got[-1], EndFrame)
    assert (got[-1].count, got[-1].next_row) == (15, 5)
