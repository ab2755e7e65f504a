"""What a session directory holds so far, counted from its stored rasters and ROI plans.

The manifest's totals (``points_coarse``, ``points_fine``, ``rois``) are written when a run ends,
so an interrupted session (killed, aborted, failed, or still running) has them missing or stale.
Raster chunks and plans are written as the session goes, so counting them says what is really
on disk: a point is a stored ray with a return (a finite range), as the job counts them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.store import SessionStore


@dataclass(frozen=True)
class StoredCounts:
    """Rays, points and ROIs on disk; ``fine_*`` sum every fine window's raster."""

    rays_coarse: int
    points_coarse: int
    rays_fine: int
    points_fine: int
    rois: int
    levels_planned: int

    @property
    def points_total(self) -> int:
        """Coarse and fine points, as the ``--json`` result's ``points_total``."""
        return self.points_coarse + self.points_fine


def stored_counts(store: SessionStore) -> StoredCounts:
    """Count the session's stored rasters and ROI plans (nothing is changed).

    Raises
    ------
    SessionStorageError
        When a raster or plan on disk is unreadable.
    """
    rays = {True: 0, False: 0}
    points = {True: 0, False: 0}
    for key in store.rasters():
        data = store.read_raster(key)
        rays[key.is_coarse] += len(data)
        points[key.is_coarse] += int(np.isfinite(data.range_m).sum())
    rois, levels = 0, 0
    for plan_key in store.plans():
        plan = store.read_plan(plan_key)
        rois += len(plan.rois) if plan else 0
        levels += 1
    return StoredCounts(rays[True], points[True], rays[False], points[False], rois, levels)
