"""Transcripts of whole driver operations, built from the golden vectors of docs/protocol.md."""

from __future__ import annotations

from protocol_golden import VECTORS, unhex
from scripted_port import ScriptedPort

from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts

FAST = Timeouts(
    query_s=0.2,
    drain_quiet_s=0.01,
    drain_max_s=0.2,
    frame_margin_s=0.3,
    poll_s=0.002,
    busy_poll_s=0.01,
)


def golden(name: str) -> tuple[bytes, bytes]:
    """The (request, reply) bytes of the exchange vector called ``name``."""
    for vector in VECTORS["exchange"]:
        if vector["name"] == name:
            return unhex(vector["send_hex"]), unhex(vector["reply_hex"])
    raise KeyError(f"docs/protocol.md has no exchange vector {name!r}")


def frame_bytes(*indices: int) -> bytes:
    """The concatenated hex of frame vectors by position."""
    return b"".join(unhex(VECTORS["frame"][i]["hex"]) for i in indices)


#: The speed bound queries after PS TS PA TA, with the factory bounds (10 .. 2900), then the
#: base speeds (factory 1000).
SPEED_BOUNDS = [
    (b"PL ", b"* 10\r\n"),
    (b"PU ", b"* 2900\r\n"),
    (b"TL ", b"* 10\r\n"),
    (b"TU ", b"* 2900\r\n"),
    (b"PB ", b"* 1000\r\n"),
    (b"TB ", b"* 1000\r\n"),
]


def connect_script(laser_on: bool = False, fast: bool = False) -> list[tuple[bytes, bytes | None]]:
    """What the driver sends at open (docs/protocol.md section 10), with a default head.

    ``fast`` reports quick axes (speed 10000, acceleration 100000) so modelled move and row
    times, and with them the driver's stream timeouts, stay short in tests.
    """
    speed, accel = (b"10000", b"100000") if fast else (b"1000", b"2000")
    return [
        (b"$RX ", b"*\r\n"),
        golden("echo off"),
        golden("terse replies"),
        golden("identify"),
        golden("pan minimum position"),
        golden("pan maximum position"),
        golden("pan resolution (arc-seconds per position)"),
        golden("tilt minimum position"),
        golden("tilt maximum position"),
        (b"TR ", b"* 185.1428\r\n"),
        (b"PS ", b"* " + speed + b"\r\n") if fast else golden("query pan speed"),
        (b"TS ", b"* " + speed + b"\r\n"),
        (b"PA ", b"* " + accel + b"\r\n"),
        (b"TA ", b"* " + accel + b"\r\n"),
        *SPEED_BOUNDS,
        golden("query pan position"),
        (b"TP ", b"* 0\r\n"),
        (b"$LQ ", b"* 1\r\n" if laser_on else b"* 0\r\n"),
    ]


SAFE_STOP = (b"H $LF ", b"*\r\n*\r\n")


def open_driver(port: ScriptedPort, **options: object) -> SerialScannerDriver:
    """A driver opened on ``port`` with fast timeouts."""
    driver = SerialScannerDriver(port, timeouts=FAST, **options)  # type: ignore[arg-type]
    driver.open()
    return driver
