"""Rebuilding a finished session's products from what it stored, without the head.

A done session whose ``merged.ply`` was damaged or deleted still holds every measurement: its
rasters, and the models and plans made from them (each remade with the same seed when damaged).
``selscan resume DIR --rebuild`` runs the session's own stages again on a :class:`StoredHead`,
a driver that answers as the recorded head did and scans nothing; every raster being whole,
no stage asks it to. Same data and seed give the same merged model, byte for byte.
"""

from __future__ import annotations

from collections.abc import Iterator
from types import TracebackType
from typing import Any, Self

from controller.errors import RebuildNeedsTheHead
from controller.store import SessionStore
from controller.stored_counts import stored_counts
from drivers.interface import (
    STOP_AND_SHOOT,
    AxisInfo,
    AxisMotionBounds,
    DeviceInfo,
    Measurement,
    MotionBounds,
    SampleBlock,
    ScanSettings,
)
from selscan.device_time import AxisTiming, HeadTiming
from selscan.windows import ScanWindow


def device_from_dict(device: dict[str, Any]) -> DeviceInfo:
    """The head's identity as the manifest records it (by ``artifacts.device_to_dict``).

    Raises
    ------
    KeyError, TypeError, ValueError
        When the record lacks a field or holds one of the wrong type.
    """

    def axis(d: dict[str, Any]) -> AxisInfo:
        return AxisInfo(float(d["min_deg"]), float(d["max_deg"]), float(d["resolution_deg"]))

    offset = [float(v) for v in device.get("beam_offset_m", (0.0, 0.0, 0.0))]
    if len(offset) != 3:
        raise ValueError(f"beam_offset_m has {len(offset)} components, not 3")
    return DeviceInfo(
        model=str(device["model"]),
        serial=str(device["serial"]),
        firmware=str(device["firmware"]),
        protocol_version=str(device["protocol_version"]),
        pan=axis(device["pan"]),
        tilt=axis(device["tilt"]),
        extra={str(k): str(v) for k, v in dict(device.get("extra", {})).items()},
        beam_offset_m=(offset[0], offset[1], offset[2]),
        motion_bounds=_motion_bounds(device.get("motion_bounds")),
        scan_modes=tuple(str(m) for m in device.get("scan_modes", [STOP_AND_SHOOT])),
        timing=_timing(device.get("timing")),
        scans_columns=bool(device.get("scans_columns", False)),
    )


def _timing(recorded: Any) -> HeadTiming | None:
    """The head timing the manifest records (None for sessions that recorded none)."""
    if recorded is None:
        return None

    def axis(d: dict[str, Any]) -> AxisTiming:
        top = d.get("top_speed_pos_s")
        return AxisTiming(
            float(d["speed_pos_s"]),
            float(d["accel_pos_s2"]),
            float(d["deg_per_pos"]),
            None if top is None else float(top),
            # Sessions stored before heads reported PB/TB were timed from rest.
            float(d.get("base_speed_pos_s", 0.0)),
        )

    return HeadTiming(
        axis(recorded["pan"]),
        axis(recorded["tilt"]),
        float(recorded["settle_s"]),
        float(recorded["measure_s"]),
    )


def _motion_bounds(recorded: Any) -> MotionBounds | None:
    """The recorded speed and acceleration bounds (None: not recorded, or none reported)."""
    if not isinstance(recorded, dict):
        return None

    def axis(d: dict[str, Any]) -> AxisMotionBounds:
        names = d.get("speed_names", ("lower speed bound", "upper speed bound"))
        return AxisMotionBounds(
            float(d["min_speed_deg_s"]),
            float(d["max_speed_deg_s"]),
            float(d["min_accel_deg_s2"]),
            float(d["max_accel_deg_s2"]),
            (str(names[0]), str(names[1])),
        )

    return MotionBounds(axis(recorded["pan"]), axis(recorded["tilt"]))


class StoredHead:
    """A :class:`~drivers.interface.ScannerDriver` that is the recorded head, offline.

    It identifies as the head the session was acquired with and refuses to move or measure:
    a rebuild must find every row on disk.
    """

    def __init__(self, info: DeviceInfo, root: str) -> None:
        self.info = info
        self.root = root

    def open(self) -> DeviceInfo:
        """The recorded identity."""
        return self.info

    def close(self) -> None:
        """Nothing to close."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def identify(self) -> DeviceInfo:
        """The recorded identity."""
        return self.info

    def _refuse(self, what: str) -> RebuildNeedsTheHead:
        return RebuildNeedsTheHead(
            f"{self.root}: rebuilding found {what} to acquire, which needs the head: resume the "
            f"session on it (`selscan resume {self.root} --device URL`)"
        )

    def move_to(self, pan_deg: float, tilt_deg: float) -> None:
        """Refused: there is no head."""
        raise self._refuse(f"a move to pan {pan_deg:g}, tilt {tilt_deg:g} deg")

    def measure(self) -> Measurement:
        """Refused: there is no head."""
        raise self._refuse("a measurement")

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        """Refused: there is no head."""
        raise self._refuse(f"rows {start_row} and on of a raster")

    def abort(self) -> None:
        """Nothing runs."""

    def safe_stop(self) -> None:
        """Nothing moves."""

    def device_seconds(self) -> float:
        """No device time passes."""
        return 0.0

    def set_scan(self, settings: ScanSettings) -> DeviceInfo:
        """Accepted: nothing is scanned, so no setting reaches a head."""
        return self.info


def check_rebuildable(store: SessionStore) -> None:
    """Refuse, before anything is written, a session whose rasters are not all whole.

    Models and plans may be damaged (they are made again from the rasters); measurements
    cannot be.

    Raises
    ------
    RebuildNeedsTheHead
        Naming the damaged chunks or the partial rasters.
    """
    counts = stored_counts(store)
    folders = {key.name: store.raster_dir(key) for key in store.rasters()}
    hit = {n for n, f in folders.items() if any(e.path.is_relative_to(f) for e in counts.damaged)}
    damaged = [
        str(e) for e in counts.damaged if any(e.path.is_relative_to(f) for f in folders.values())
    ]
    partial = [
        f"{r.name} has {r.rows_done} of {r.rows} rows"
        for r in counts.rasters
        if not r.complete and r.name not in hit
    ]
    if damaged or partial:
        raise RebuildNeedsTheHead(
            f"{store.root}: rebuilding needs every raster whole, but "
            + "; ".join([*damaged, *partial])
            + ": restore the damaged files from a backup; the rows of a raster can only be "
            "acquired again on the head"
        )
