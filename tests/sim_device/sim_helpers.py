"""Helpers for driving :class:`EmulatedScanner` directly, bytes in and bytes out."""

from __future__ import annotations

import re
import tomllib
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from drivers.interface import SampleFlags
from drivers.protocol import RANGE_UNIT_M, EndFrame, Frame, FrameDecoder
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
