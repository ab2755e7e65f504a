"""The ``--json`` result of a session and its closing summary, counted from what is stored.

A run's own totals go stale the moment it stops early: a lost link, an abort or a full disk
leaves rows on disk that no stage summary counted, and a full disk may keep the manifest from
being written at all. So the result counts the stored rasters and plans
(:mod:`controller.stored_counts`), as ``selscan status`` does, and takes from the manifest only
what the counting cannot know (the levels configured, the wall time, the merged model's name).
"""

from __future__ import annotations

from typing import Any

from controller.errors import SessionStorageError
from controller.store import DamagedFileError, SessionStore
from controller.stored_counts import StoredCounts, stored_counts

RESULT_KEYS = (
    "session_dir",
    "state",
    "points_coarse",
    "points_fine",
    "points_total",
    "rois",
    "levels",
    "device_seconds",
    "wall_seconds",
    "merged",
)


def empty_result(state: str = "not_started") -> dict[str, Any]:
    """The ``--json`` object of a session that never started."""
    return {
        "session_dir": None,
        "state": state,
        "points_coarse": 0,
        "points_fine": 0,
        "points_total": 0,
        "rois": 0,
        "levels": 0,
        "device_seconds": 0.0,
        "wall_seconds": 0.0,
        "merged": None,
    }


def result_from_store(
    store: SessionStore,
    manifest: dict[str, Any] | None = None,
    counts: StoredCounts | None = None,
) -> dict[str, Any]:
    """The ``--json`` object: points, ROIs and device time counted on disk.

    ``manifest`` is the one to take the state and wall time from (a run's in-memory copy when
    the disk refused the last write); by default the stored one. When the rasters cannot be
    counted (chunks that overlap), the manifest's totals stand in.
    """
    m = store.read_manifest() if manifest is None else manifest
    if counts is None:
        try:
            counts = stored_counts(store)
        except SessionStorageError:
            counts = None
    if counts is None:
        coarse, fine = int(m.get("points_coarse", 0)), int(m.get("points_fine", 0))
        rois, seconds = int(m.get("rois", 0)), float(m.get("device_seconds", 0.0))
    else:
        coarse, fine = counts.points_coarse, counts.points_fine
        rois, seconds = counts.rois, round(counts.device_seconds, 6)
    merged = m.get("merged")
    return {
        "session_dir": str(store.root),
        "state": m.get("state", "idle"),
        "points_coarse": coarse,
        "points_fine": fine,
        "points_total": coarse + fine,
        "rois": rois,
        "levels": int(m.get("config", {}).get("levels", 1)),
        "device_seconds": seconds,
        "wall_seconds": float(m.get("wall_seconds", 0.0)),
        "merged": str(store.root / merged) if merged else None,
    }


def merged_damage(store: SessionStore) -> DamagedFileError | None:
    """Why a done session's merged model cannot be read (damaged or missing), or None."""
    try:
        if store.read_merged() is None:
            return DamagedFileError(store.merged_path, "merged model", "the file is missing")
    except DamagedFileError as err:
        return err
    return None
