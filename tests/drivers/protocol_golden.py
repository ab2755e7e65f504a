"""The golden vectors of docs/protocol.md, parsed out of the document itself.

The document is the source of truth: the tests read its ``toml golden`` blocks, so changing a
byte in either the document or the codec makes a test fail.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from drivers import protocol as p

PROTOCOL_MD = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
_BLOCK = re.compile(r"^```toml golden\n(.*?)^```", re.DOTALL | re.MULTILINE)


def load() -> dict[str, list[dict[str, Any]]]:
    """Every golden table of the document, merged by kind (exchange, rejected, line, ...)."""
    merged: dict[str, list[dict[str, Any]]] = {}
    for block in _BLOCK.findall(PROTOCOL_MD.read_text(encoding="utf-8")):
        for kind, entries in tomllib.loads(block).items():
            merged.setdefault(kind, []).extend(entries)
    return merged


VECTORS = load()


def unhex(text: str) -> bytes:
    """Bytes from the document's spaced hex."""
    return bytes.fromhex(" ".join(text.split()))


def command_of(vector: dict[str, Any]) -> p.AnyCommand:
    """The command object an exchange vector names."""
    if "raster" in vector:
        r = vector["raster"]
        return p.RasterCommand(
            r["pan_start"],
            r["pan_stop"],
            r["pan_step"],
            r["tilt_start"],
            r["tilt_stop"],
            r["tilt_step"],
            p.RasterMode(r["mode"]),
            r["start_row"],
        )
    if "baud" in vector:
        return p.BaudCommand(vector["baud"]["baud"], vector["baud"]["persist"])
    return p.Command(vector["command"]["op"], vector["command"].get("arg"))


def parsed_of(parsed: dict[str, Any]) -> p.ParsedLine:
    """The ParsedLine a vector's ``parsed`` table describes."""
    events = tuple(p.LimitEvent(axis) for axis in parsed.get("events", []))
    reply: p.Reply | None = None
    if "ok" in parsed:
        reply = p.OkReply(parsed["ok"])
    elif "error" in parsed:
        reply = p.ErrorReply(parsed["message"], parsed["error"])
    elif "ptu_error" in parsed:
        reply = p.ErrorReply(parsed["ptu_error"])
    return p.ParsedLine(events, reply, parsed.get("noise"))


def frame_of(vector: dict[str, Any]) -> p.Frame:
    """The frame object a frame vector describes."""
    kind = vector["type"]
    if kind == "SAMPLES":
        return p.SampleFrame(
            vector["seq"],
            vector["scan_id"],
            vector["row"],
            vector["first_col"],
            vector["tilt_pos"],
            vector["pan_start"],
            vector["pan_step"],
            np.asarray(vector["range_units"], dtype=np.uint32),
            np.asarray(vector["strength"], dtype=np.uint8),
            np.asarray(vector["flags"], dtype=np.uint8),
        )
    if kind == "END":
        return p.EndFrame(
            vector["seq"], vector["scan_id"], vector["count"], vector["next_row"], vector["status"]
        )
    if kind == "EVENT":
        return p.EventFrame(
            vector["seq"], vector["scan_id"], vector["code"], vector["axis"], vector["position"]
        )
    if kind == "REPLY":
        return p.ReplyFrame(vector["seq"], vector["text"])
    raise ValueError(f"unknown frame type {kind!r} in docs/protocol.md")
