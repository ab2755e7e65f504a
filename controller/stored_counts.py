"""What a session directory holds so far, counted from its stored rasters and ROI plans.

The manifest's totals (``points_coarse``, ``points_fine``, ``rois``) are written when a run ends,
so an interrupted session (killed, aborted, failed, or still running) has them missing or stale.
Raster chunks and plans are written as the session goes, so counting them says what is really
on disk: a point is a stored ray with a return (a finite range), as the job counts them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.store import DamagedFileError, SessionStore


@dataclass(frozen=True)
class StoredCounts:
    """Rays, points and ROIs on disk; ``fine_*`` sum every fine window's raster."""

    rays_coarse: int
    points_coarse: int
    rays_fine: int
    points_fine: int
    rois: int
    levels_planned: int
    damaged: tuple[DamagedFileError, ...] = field(default=())

    @property
    def points_total(self) -> int:
        """Coarse and fine points, as the ``--json`` result's ``points_total``."""
        return self.points_coarse + self.points_fine


def stored_counts(store: SessionStore) -> StoredCounts:
    """Count the session's stored rasters and ROI plans (nothing is changed).

    A damaged file is left out of the counts and listed in ``damaged``.

    Raises
    ------
    SessionStorageError
        When the rasters on disk do not fit together (overlapping chunks).
    """
    damaged: list[DamagedFileError] = []
    rays = {True: 0, False: 0}
    points = {True: 0, False: 0}
    for key in store.rasters():
        try:
            data = store.read_raster(key, on_damaged=damaged.append)
        except DamagedFileError as err:  # its window: nothing of the raster can be read
            damaged.append(err)
            continue
        rays[key.is_coarse] += len(data)
        points[key.is_coarse] += int(np.isfinite(data.range_m).sum())
    rois, levels = 0, 0
    for plan_key in store.plans():
        try:
            plan = store.read_plan(plan_key)
        except DamagedFileError as err:
            damaged.append(err)
            continue
        rois += len(plan.rois) if plan else 0
        levels += 1
    return StoredCounts(
        rays[True], points[True], rays[False], points[False], rois, levels, tuple(damaged)
    )
