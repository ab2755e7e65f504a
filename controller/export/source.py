"""What an export reads from a session: the merged model and every raster, read-only.

Everything goes through :class:`~controller.store.SessionStore` and its typed keys; the lock is
never taken, so an export neither waits for nor disturbs a controller running on the session
(files in flight are temporary files the store's readers skip).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.artifacts import beam_offset_of
from controller.errors import NotASessionError, SessionStorageError
from controller.export.errors import ExportInputError
from controller.session_keys import RasterKey
from controller.store import DamagedFileError, RasterData, SessionStore
from selscan.cloud_io import PointCloud
from selscan.geometry import beam_directions, points_from_polar


@dataclass(frozen=True)
class RasterScan:
    """One stored raster as an export sees it: every stored ray, with or without a return.

    Attributes
    ----------
    key
        Which raster (the coarse scan or one fine window).
    data
        The stored samples (row, col, pan, tilt, range, strength, flags) and the window.
    xyz : (n, 3) float
        Scanner-frame metres with the device's beam offset; for a ray without a return, the
        unit beam direction (``has_return`` is False there).
    has_return : (n,) bool
        Whether the ray measured a range.
    """

    key: RasterKey
    data: RasterData
    xyz: npt.NDArray[np.float64]
    has_return: npt.NDArray[np.bool_]


@dataclass
class SessionSource:
    """An opened session: its manifest, and the files left out because they were damaged."""

    store: SessionStore
    manifest: dict[str, Any]
    left_out: list[str]

    @classmethod
    def open(cls, root: Path) -> SessionSource:
        """Open ``root`` for reading.

        Raises
        ------
        ExportInputError
            When ``root`` is missing, not a session, or its manifest is unreadable.
        """
        try:
            store = SessionStore.open(root)
            manifest = store.read_manifest()
        except NotASessionError as err:
            raise ExportInputError(
                f"{err}; give a directory made by `selscan run` or `selscan demo`"
            ) from err
        except SessionStorageError as err:
            raise ExportInputError(str(err)) from err
        return cls(store, manifest, [])

    @property
    def state(self) -> str:
        """The session's state as its manifest records it."""
        return str(self.manifest.get("state", "idle"))

    def merged(self) -> PointCloud:
        """The merged model with its stored attributes.

        Raises
        ------
        ExportInputError
            When the session has not been merged yet, or ``merged.ply`` is damaged.
        """
        try:
            cloud = self.store.read_merged()
        except DamagedFileError as err:
            raise ExportInputError(
                f"{err}; export the rasters with --format e57, or restore merged.ply"
            ) from err
        if cloud is None:
            root = self.store.root
            raise ExportInputError(
                f"{root}: no merged model yet (state {self.state!r}); finish the session with "
                f"`selscan resume {root}`, or export its rasters with --format e57"
            )
        return cloud

    def rasters(self) -> list[RasterScan]:
        """Every raster with at least one stored row, coarse first; damaged files left out.

        A damaged chunk (or window) is skipped and named in :attr:`left_out`, as the report
        does, so an export of a damaged session still carries everything readable.
        """
        offset = beam_offset_of(self.manifest)
        scans = []
        for key in sorted(self.store.rasters(), key=_raster_order):
            try:
                data = self.store.read_raster(key, on_damaged=self._leave_out)
            except DamagedFileError as err:
                self._leave_out(err)
                continue
            if len(data) == 0:
                continue
            has_return = np.isfinite(data.range_m)
            xyz = points_from_polar(data.pan_deg, data.tilt_deg, data.range_m, offset)
            directions = beam_directions(data.pan_deg, data.tilt_deg)
            xyz[~has_return] = directions[~has_return]
            scans.append(RasterScan(key, data, xyz, has_return))
        return scans

    def _leave_out(self, err: DamagedFileError) -> None:
        self.left_out.append(str(err))


def _raster_order(key: RasterKey) -> tuple[int, int, int]:
    return (key.level, key.roi_id, key.window)
