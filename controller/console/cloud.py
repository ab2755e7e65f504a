"""The session's clouds for display, read from its store as they grow, decimated.

:class:`StoreWatcher` keeps which chunk files it has read; each :meth:`StoreWatcher.poll` reads
only the new ones (a chunk is written atomically, so a file that exists is complete) and turns
them into points. Display batches are decimated to :data:`BATCH_POINTS`, so a browser never
gets more than it can draw, and the session's own reads and writes are never waited on.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.artifacts import beam_offset_of
from controller.records import LevelPlan
from controller.session_keys import ModelKey, PlanKey, RasterKey
from controller.store import SessionStore
from controller.store_io import DamagedFileError, load_arrays
from selscan.geometry import points_from_polar
from selscan.windows import ScanWindow

FloatArray = npt.NDArray[np.float64]
BATCH_POINTS = 4000
"""Most points one display batch carries (a stride keeps every k-th)."""
_CHUNK = re.compile(r"^rows-(\d{5,})-(\d{5,})\.npz$")
_POLAR = ("pan_deg", "tilt_deg", "range_m")
_OUTLINE_STEPS = 12  # segments per window side: the outline follows the sphere it lies on


@dataclass(frozen=True)
class CloudBatch:
    """New points of one level (0: coarse), decimated; ``stored`` counts them all."""

    level: int
    points: FloatArray
    stored: int


@dataclass
class WatchResult:
    """What one poll found: new batches, and the plans and coarse map if they changed."""

    batches: list[CloudBatch] = field(default_factory=list)
    plans: dict[int, LevelPlan] | None = None
    map_segments: FloatArray | None = None


def decimate(points: FloatArray, limit: int = BATCH_POINTS) -> FloatArray:
    """Every k-th row of ``points`` (n, 3), with k the smallest that leaves at most ``limit``."""
    if len(points) <= limit:
        return points
    stride = -(-len(points) // limit)
    return points[::stride]


def window_outline(window: ScanWindow, range_m: float) -> FloatArray:
    """The border of ``window`` at ``range_m`` as line segments (n, 2, 3), in metres."""
    p0, p1 = window.pan_min_deg, window.pan_max_deg
    t0, t1 = window.tilt_min_deg, window.tilt_max_deg
    s = np.linspace(0.0, 1.0, _OUTLINE_STEPS + 1)
    pans = np.concatenate([p0 + (p1 - p0) * s, np.full_like(s, p1), p1 - (p1 - p0) * s,
                           np.full_like(s, p0)])  # fmt: skip
    tilts = np.concatenate([np.full_like(s, t0), t0 + (t1 - t0) * s, np.full_like(s, t1),
                            t1 - (t1 - t0) * s])  # fmt: skip
    ring = points_from_polar(pans, tilts, np.full_like(pans, range_m))
    return np.stack([ring[:-1], ring[1:]], axis=1)


class StoreWatcher:
    """Reads a session directory's new chunks, plans and coarse map, off the session thread."""

    def __init__(self, root: Path) -> None:
        self.store = SessionStore(root)
        self._seen: set[Path] = set()
        self._plans_seen: set[int] = set()
        self._map_seen = False
        self._offset: tuple[float, float, float] | None = None
        self.coarse_range_m: float | None = None
        self.stored_points: dict[int, int] = {}

    def poll(self) -> WatchResult:
        """Read what is new since the last poll; damaged or half-seen files wait for the next."""
        result = WatchResult()
        if not self.store.manifest_path.exists():
            return result
        if self._offset is None:
            manifest = self.store.read_manifest()
            if not manifest.get("device"):
                return result  # no points before the device's beam offset is known
            self._offset = beam_offset_of(manifest)
        for key in self.store.rasters():
            for batch in self._new_points(key):
                result.batches.append(batch)
        result.plans = self._new_plans()
        if not self._map_seen:
            result.map_segments = self._coarse_map()
        return result

    def _new_points(self, key: RasterKey) -> list[CloudBatch]:
        folder = self.store.raster_dir(key)
        try:
            names = sorted(p for p in folder.iterdir() if _CHUNK.match(p.name))
        except OSError:
            return []
        found = []
        for path in names:
            if path in self._seen:
                continue
            try:
                arrays = load_arrays(path, "measurement chunk", _POLAR)
            except DamagedFileError:
                continue  # shown once the session has scanned those rows again
            self._seen.add(path)
            pan, tilt, rng = (arrays[n] for n in _POLAR)
            pts = points_from_polar(pan, tilt, rng, self._offset or (0.0, 0.0, 0.0))
            pts = pts[np.isfinite(pts).all(axis=1)]
            if key.is_coarse and len(pts):
                ranges = np.linalg.norm(pts, axis=1)
                self.coarse_range_m = float(np.median(ranges))
            self.stored_points[key.level] = self.stored_points.get(key.level, 0) + len(pts)
            if len(pts):
                found.append(CloudBatch(key.level, decimate(pts), len(pts)))
        return found

    def _new_plans(self) -> dict[int, LevelPlan] | None:
        levels = {k.level for k in self.store.plans()}
        if levels <= self._plans_seen:
            return None
        plans: dict[int, LevelPlan] = {}
        for level in sorted(levels):
            try:
                plan = self.store.read_plan(PlanKey(level))
            except DamagedFileError:
                continue
            if plan is not None:
                plans[level] = plan
        self._plans_seen = set(plans)
        return plans

    def _coarse_map(self) -> FloatArray | None:
        try:
            stored = self.store.read_model(ModelKey.COARSE)
        except DamagedFileError:
            return None
        if stored is None:
            return None
        neural_map, norm, _ = stored
        self._map_seen = True
        nodes = norm.invert(neural_map.nodes)
        edges = np.asarray(neural_map.edges, dtype=np.int64).reshape(-1, 2)
        return np.stack([nodes[edges[:, 0]], nodes[edges[:, 1]]], axis=1)

    def outlines(self, plans: dict[int, LevelPlan]) -> dict[int, FloatArray]:
        """Every planned window's border, per level, at the coarse cloud's median range."""
        range_m = self.coarse_range_m or 1.0
        return {
            level: np.concatenate(
                [window_outline(w, range_m) for roi in plan.rois for w in roi.windows]
            )
            for level, plan in plans.items()
            if any(roi.windows for roi in plan.rois)
        }
