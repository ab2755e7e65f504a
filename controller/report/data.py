"""What a session report shows, read from a session directory (nothing is changed).

Everything comes from what the store keeps while a session runs (rasters, models, plans), so a
session that was aborted or failed half way still gets a report of the stages it finished; the
merged model is shown only once ``merged.ply`` exists.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.artifacts import beam_offset_of
from controller.errors import NotASessionError, SessionStorageError
from controller.raster_clouds import coarse_cloud, probe_cloud
from controller.records import LevelPlan
from controller.session_keys import ModelKey, RasterKey
from controller.store import DamagedFileError, RasterData, SessionStore
from selscan.device_grid import AxisSteps
from selscan.geometry import points_from_polar
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.roi import RoiDetection, detect_regions
from selscan.windows import ScanWindow

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class ReportInputError(SessionStorageError):
    """The directory cannot be reported on: not a session, or no data yet."""


@dataclass(frozen=True)
class MapView:
    """The coarse scan's map in metres and its high-density part (the paper's rule)."""

    nodes_m: FloatArray
    edges: IntArray
    detection: RoiDetection
    neural_map: NeuralMap
    normalization: Normalization

    def convergence_text(self) -> str:
        """The map's convergence in words: ``QE 1.2 mm -> 0.9 mm, 4 epochs`` when adapted."""
        record = self.neural_map.convergence
        if record is None:
            return "convergence not recorded (a model stored before it was)"
        before, after = (
            float(self.normalization.scale_length(e)) * 1e3
            for e in (record.error_grown, record.error_converged)
        )
        if not record.converged:
            return f"QE {before:.3g} mm, not adapted after growth (adapt_epochs = 0)"
        return f"QE {before:.3g} mm -> {after:.3g} mm, {record.epochs} epochs"


@dataclass(frozen=True)
class FineCloud:
    """The valid points of one fine-scanned ROI (all its windows)."""

    level: int
    roi_id: int
    points: FloatArray


@dataclass
class SessionView:
    """The session's clouds, map, plans and numbers, ready to draw.

    ``damaged`` names the stored files that could not be read and were left out.
    """

    root: Path
    manifest: dict[str, Any]
    coarse: FloatArray
    coarse_rays: int
    map: MapView | None
    plans: dict[int, LevelPlan] = field(default_factory=dict)
    fine: list[FineCloud] = field(default_factory=list)
    merged: FloatArray | None = None
    merged_level: IntArray | None = None
    merged_damaged: bool = False
    damaged: list[str] = field(default_factory=list)
    #: The coarse raster as the head shot it (its rows may be at the fine pan step; in two
    #: passes, the first pass: every other row).
    coarse_window: ScanWindow | None = None
    coarse_passes: int = 1
    #: How the second pass chose its rows between (the stored plan's; None: one pass).
    coarse_rows_between: str | None = None
    coarse_probes: int = 0  # the second pass's probe columns (selscan.gap_probes)


def load_session(root: Path) -> SessionView:
    """Read a session directory for the report.

    Raises
    ------
    ReportInputError
        When ``root`` is not a session directory or holds no coarse scan points yet.
    SessionStorageError
        When the coarse scan's window is unreadable or its chunks overlap; any other damaged
        file is left out and named in ``SessionView.damaged``.
    """
    root = Path(root)
    if not root.is_dir():
        raise ReportInputError(f"{root}: no such session directory; give the --out of a session")
    if not SessionStore(root).manifest_path.exists():
        raise ReportInputError(
            f"{root}: not a selscan session (no manifest.json); give a directory made by "
            "`selscan run` or `selscan demo`"
        )
    # SessionStore.open only reads (temporary files are cleaned by lock(), which the report
    # never takes: in a session still running elsewhere they are the files being written)
    try:
        store = SessionStore.open(root)
    except NotASessionError as err:
        raise ReportInputError(str(err)) from err
    manifest = store.read_manifest()
    offset = beam_offset_of(manifest)
    if not store.has_raster(RasterKey.COARSE):
        raise ReportInputError(
            f"{root}: the session has no data yet (no coarse scan, state "
            f"{manifest.get('state', 'idle')!r}); run or resume it first: `selscan resume {root}`"
        )
    damaged: list[DamagedFileError] = []
    raster = store.read_raster(RasterKey.COARSE, on_damaged=damaged.append)
    parts = [raster, *_second_pass(store, damaged)]
    steps = AxisSteps(raster.window.pan_step_deg, raster.window.tilt_step_deg)
    # As the session's coarse cloud, then its probe columns (as clouds/coarse.ply holds them).
    probes = probe_cloud(parts, offset)
    rows = _valid(coarse_cloud(parts, steps, offset).points)
    coarse = rows if probes is None else np.concatenate([rows, _valid(probes.points)])
    if coarse.shape[0] < 3:
        raise ReportInputError(
            f"{root}: the coarse scan holds {coarse.shape[0]} points with a return, too few to "
            "report on; resume the session or check that the object is in the scan window"
        )
    rays = sum(len(p) for p in parts)
    view = SessionView(root, manifest, coarse, rays, _map_view(store, manifest, rows, damaged))
    view.coarse_window = raster.window
    view.coarse_passes = 2 if _first_of_two(raster.window, manifest) else 1
    view.coarse_probes = sum(p.window.by_columns for p in parts)
    view.coarse_rows_between = store.second_pass_rows_between()
    view.plans = _plans(store, damaged)
    view.fine = _fine_clouds(store, offset, damaged)
    try:
        merged = store.read_merged()
    except DamagedFileError as err:
        damaged.append(err)
        view.merged_damaged = True
        merged = None
    if merged is not None:
        view.merged = merged.points
        level = merged.attributes.get("level")
        view.merged_level = (
            np.asarray(level, dtype=np.int64)
            if level is not None
            else np.zeros(len(merged), dtype=np.int64)
        )
    view.damaged = [str(err) for err in damaged]
    return view


def _valid(points: FloatArray) -> FloatArray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return pts[np.isfinite(pts).all(axis=1)]


def _roi_factor(manifest: dict[str, Any]) -> float:
    """The paper rule's threshold factor from the config (1.0, the paper's, by default)."""
    roi = manifest.get("config", {}).get("roi", {}) or {}
    factor = (
        (roi.get("options") or {}).get("factor", 1.0) if roi.get("strategy") == "paper" else 1.0
    )
    try:
        return float(factor) if float(factor) > 0 else 1.0
    except (TypeError, ValueError):
        return 1.0


def _map_view(
    store: SessionStore,
    manifest: dict[str, Any],
    coarse: FloatArray,
    damaged: list[DamagedFileError],
) -> MapView | None:
    try:
        stored = store.read_model(ModelKey.COARSE)
    except DamagedFileError as err:
        damaged.append(err)
        return None
    if stored is None:
        return None
    neural_map, norm, _ = stored
    detection = detect_regions(neural_map, coarse, factor=_roi_factor(manifest), normalization=norm)
    return MapView(norm.invert(neural_map.nodes), neural_map.edges, detection, neural_map, norm)


def _plans(store: SessionStore, damaged: list[DamagedFileError]) -> dict[int, LevelPlan]:
    plans: dict[int, LevelPlan] = {}
    for key in store.plans():
        try:
            plan = store.read_plan(key)
        except DamagedFileError as err:
            damaged.append(err)
            continue
        if plan is not None:
            plans[key.level] = plan
    return plans


def _first_of_two(window: ScanWindow, manifest: dict[str, Any]) -> bool:
    """Whether the coarse raster is the first of two passes (every other row of the grid's;
    so also before any raster of the second pass is stored)."""
    try:
        rows = float(manifest["grid"]["coarse"]["tilt_step_deg"])
    except (KeyError, TypeError, ValueError):
        return False
    return abs(window.tilt_step_deg - 2 * rows) < 1e-9 * max(rows, 1.0)


def _second_pass(store: SessionStore, damaged: list[DamagedFileError]) -> list[RasterData]:
    """The rasters of the coarse stage's second pass (none in one pass), the readable ones."""
    out: list[RasterData] = []
    for key in store.coarse_rasters()[1:]:
        try:
            out.append(store.read_raster(key, on_damaged=damaged.append))
        except DamagedFileError as err:
            damaged.append(err)
    return out


def _fine_clouds(
    store: SessionStore, offset: tuple[float, float, float], damaged: list[DamagedFileError]
) -> list[FineCloud]:
    """Every fine raster's valid points, grouped by (level, ROI)."""
    groups: dict[tuple[int, int], list[FloatArray]] = {}
    for key in store.rasters():
        if key.is_coarse:
            continue
        try:
            data = store.read_raster(key, on_damaged=damaged.append)
        except DamagedFileError as err:
            damaged.append(err)
            continue
        pts = _valid(points_from_polar(data.pan_deg, data.tilt_deg, data.range_m, offset))
        groups.setdefault((key.level, key.roi_id), []).append(pts)
    return [
        FineCloud(level, roi, np.concatenate(parts))
        for (level, roi), parts in sorted(groups.items())
        if sum(p.shape[0] for p in parts)
    ]
