"""What a session directory holds so far, counted from its stored rasters and ROI plans.

The manifest's totals (``points_coarse``, ``points_fine``, ``rois``) are written when a run ends,
so an interrupted session (killed, aborted, failed, or still running) has them missing or stale,
and a run on a full disk may not write them at all. Raster chunks and plans are written as the
session goes, so counting them says what is really on disk: a point is a stored ray with a
return (a finite range), as the job counts them. The closing summary of ``run`` and ``resume``
and ``selscan status`` both count here, so they agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.raster_clouds import coarse_returns
from controller.store import DamagedFileError, RasterData, SessionStore


@dataclass(frozen=True)
class RasterProgress:
    """How far one stored raster got: rows on disk (up to a damaged chunk) of its window's."""

    name: str
    rows_done: int
    rows: int

    @property
    def complete(self) -> bool:
        """Every row of the window is on disk."""
        return self.rows_done >= self.rows


@dataclass(frozen=True)
class StoredCounts:
    """Rays, points, ROIs and device time on disk; ``fine_*`` sum every fine window's raster.

    ``rasters`` are the rasters begun, ``rasters_planned`` the coarse stage's (the coarse
    raster, and a second pass's as planned once the first pass is scanned) plus every window
    of the ROI plans stored so far (a later level is planned only once the one before is
    scanned).
    """

    rays_coarse: int
    points_coarse: int
    rays_fine: int
    points_fine: int
    rois: int
    levels_planned: int
    device_seconds: float = 0.0
    rasters: tuple[RasterProgress, ...] = ()
    rasters_planned: int = 1
    #: Rasters of the coarse stage's second pass, planned (or begun, while unplanned).
    coarse_second_pass: int = 0
    #: Of those, the probe columns (:mod:`selscan.gap_probes`).
    coarse_probes: int = 0
    damaged: tuple[DamagedFileError, ...] = field(default=())

    @property
    def points_total(self) -> int:
        """Coarse and fine points, as the ``--json`` result's ``points_total``."""
        return self.points_coarse + self.points_fine

    @property
    def rasters_complete(self) -> int:
        """How many rasters have every row on disk."""
        return sum(r.complete for r in self.rasters)


def stored_counts(store: SessionStore) -> StoredCounts:
    """Count the session's stored rasters and ROI plans (nothing is changed).

    A damaged file is left out of the counts and listed in ``damaged``. A raster directory
    that holds neither a window nor a chunk (a controller killed as it began the raster) is a
    raster not begun yet, not damage (:meth:`SessionStore.rasters` leaves it out).

    Raises
    ------
    SessionStorageError
        When the rasters on disk do not fit together (overlapping chunks).
    """
    damaged: list[DamagedFileError] = []
    rays = {True: 0, False: 0}
    points = {True: 0, False: 0}
    seconds = 0.0
    progress: list[RasterProgress] = []
    coarse_data: list[RasterData] = []
    for key in store.rasters():
        try:
            data = store.read_raster(key, on_damaged=damaged.append)
        except DamagedFileError as err:  # its window: nothing of the raster can be read
            damaged.append(err)
            continue
        rays[key.is_coarse] += len(data)
        if key.is_coarse:
            coarse_data.append(data)
        else:
            points[False] += int(np.isfinite(data.range_m).sum())
        seconds += data.device_seconds
        progress.append(RasterProgress(key.name, data.next_row, data.window.n_lines))
    points[True] = coarse_returns(coarse_data)  # a probe column's shot on a row is the row's
    rois, levels, windows = 0, 0, 0
    for plan_key in store.plans():
        try:
            plan = store.read_plan(plan_key)
        except DamagedFileError as err:
            damaged.append(err)
            continue
        if plan is None:
            continue
        rois += len(plan.rois)
        windows += sum(len(roi.windows) for roi in plan.rois)
        levels += 1
    coarse, probes = _coarse_planned(store, damaged)
    return StoredCounts(
        rays_coarse=rays[True],
        points_coarse=points[True],
        rays_fine=rays[False],
        points_fine=points[False],
        rois=rois,
        levels_planned=levels,
        device_seconds=seconds,
        rasters=tuple(progress),
        rasters_planned=coarse + windows,
        coarse_second_pass=coarse - 1,
        coarse_probes=probes,
        damaged=tuple(damaged),
    )


def _coarse_planned(store: SessionStore, damaged: list[DamagedFileError]) -> tuple[int, int]:
    """The coarse stage's rasters: one, or the first pass and the second pass as planned (as
    many as begun while it is unplanned or its plan is damaged), and of those the probe
    columns the plan holds."""
    try:
        second = store.read_second_pass()
    except DamagedFileError as err:
        damaged.append(err)
        second = None
    if second is None:
        return max(1, len(store.coarse_rasters())), 0
    return 1 + len(second), sum(w.by_columns for w in second)
