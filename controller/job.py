"""The scanning session's domain object: it drives the machine, the driver and selscan.

:class:`ScanJob` runs the stages in the order :class:`~controller.machine.ScanMachine` allows and
sends the machine one event per completed step. Every stage first looks in the store: a raster
continues from its first missing row, a model or plan already on disk is loaded instead of
recomputed. So a resumed session (``selscan resume``) runs the same code as a fresh one and,
because GNG seeds come from ``(seed, level, roi)`` and the data comes back bit for bit from the
store, ends with the same merged model as an uninterrupted run.

Safe points are the moments between two stored blocks and between stages. There a pause request
(Ctrl-C once) stops the raster stream, makes the head safe and asks the operator; an abort
request (Ctrl-C twice, or "a" at the prompt) ends the session in ``aborted`` with everything
acquired so far on disk. Recoverable device faults (timeouts, protocol errors, a lost link,
device fault replies) are retried ``retry.max_attempts`` times per operation without progress.
On every failure or abort the head is halted and the laser switched off.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from controller.artifacts import device_to_dict, limits_of, model_attributes, write_stage_cloud
from controller.config import SessionConfig, check_against_device, fine_steps
from controller.errors import ConfigError, EmptyScanError, SessionAborted
from controller.level_plan import PlanSource, budget_points, plan_level
from controller.machine import ScanMachine
from controller.store import RasterData, SessionStore, window_from_dict
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    DeviceTimeoutError,
    LimitError,
    ProtocolError,
)
from drivers.interface import DeviceInfo, ScannerDriver
from selscan.device_grid import AxisSteps, SessionGrid, step_notes
from selscan.geometry import points_from_polar
from selscan.gng import train_gng
from selscan.merge import MergedModel, merge_clouds
from selscan.normalize import fit_normalization
from selscan.planning import check_limits as check_window_limits
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel
from selscan.windows import ScanWindow

RECOVERABLE: tuple[type[Exception], ...] = (
    DeviceTimeoutError,
    ProtocolError,
    DeviceConnectionError,
    DeviceFault,
)
MIN_MODEL_POINTS = 20
MIN_COARSE_POINTS = 3
"""Fewest coarse returns a session goes on with (a cloud, a normalisation and a model need 3)."""
T = TypeVar("T")


class JobListener(Protocol):
    """Receives the job's events (progress, retries, pauses, stage summaries)."""

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Handle one event; ``event["kind"]`` names it."""
        ...


@dataclass(frozen=True)
class Source:
    """A cloud to model at one level: the coarse scan, or one ROI's fine cloud."""

    key: str
    level: int
    roi_id: int
    scan: ScanCloud
    windows: tuple[ScanWindow, ...]


@dataclass
class SessionTotals:
    """Counts the job keeps for the manifest and the ``--json`` result."""

    points_coarse: int = 0
    points_fine: int = 0
    rays: int = 0
    rois: int = 0
    device_seconds: float = 0.0
    merged_points: int = 0
    merged_path: str | None = None
    per_level: dict[int, dict[str, int]] = field(default_factory=dict)


def empty_coarse_message(
    pan_deg: Sequence[float], tilt_deg: Sequence[float], scanned: ScanWindow, points: int, rays: int
) -> str:
    """What to tell the operator when the coarse window returned (almost) nothing.

    ``pan_deg`` and ``tilt_deg`` are the window as configured, ``scanned`` as the head scanned it
    (snapped to its positions).
    """
    return (
        f"the coarse scan got {points} return(s) from {rays} rays in the window pan "
        f"{pan_deg[0]:g}:{pan_deg[1]:g}, tilt {tilt_deg[0]:g}:{tilt_deg[1]:g} deg (scanned as "
        f"pan {scanned.pan_min_deg:.4g}..{scanned.pan_max_deg:.4g}, tilt "
        f"{scanned.tilt_min_deg:.4g}..{scanned.tilt_max_deg:.4g}); at least {MIN_COARSE_POINTS} "
        "are needed to model the object. The window misses it: aim the head at the object, or "
        "check the window (coarse.pan_deg/tilt_deg, --pan/--tilt) and that the object is within "
        "range, then start a new session (resuming would scan the same window again)"
    )


def raster_key(level: int, roi_id: int, window_index: int) -> str:
    """Store key of one fine window's raster."""
    return f"L{level}-R{roi_id:04d}-W{window_index:03d}"


def model_key(level: int, roi_id: int) -> str:
    """Store key of the map trained at the start of ``level`` on one source."""
    return "coarse" if level == 1 else f"L{level - 1}-R{roi_id:04d}"


class ScanJob:
    """One session run (fresh or resumed) on one driver and one store."""

    def __init__(
        self,
        config: SessionConfig,
        store: SessionStore,
        driver: ScannerDriver,
        *,
        machine_listeners: Sequence[object] = (),
        listeners: Sequence[JobListener] = (),
        pause_prompt: Callable[[], bool] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.config = config
        self.store = store
        self.driver = driver
        self.listeners = list(listeners)
        self.pause_prompt = pause_prompt or (lambda: True)
        self.sleep = sleep
        self.machine = ScanMachine(listeners=list(machine_listeners))
        self.totals = SessionTotals()
        self.info: DeviceInfo | None = None
        self.merged: MergedModel | None = None
        self.error: BaseException | None = None
        self._pause_requested = False
        self._abort_requested = False
        self._progress = 0
        self.grid: SessionGrid | None = None
        offset = config.driver.options.get("beam_offset_m")
        self._offset = (0.0, 0.0, 0.0) if not isinstance(offset, list) else tuple(offset)

    # ----------------------------------------------------------------- operator control
    def request_pause(self) -> None:
        """Pause at the next safe point (thread- and signal-safe: it only sets a flag)."""
        self._pause_requested = True

    def request_abort(self) -> None:
        """Abort at the next safe point."""
        self._abort_requested = True

    @property
    def state(self) -> str:
        """The machine's current state id."""
        return str(self.machine.current_state_value)

    def emit(self, kind: str, **fields: Any) -> None:
        """Send an event to every job listener.

        A warning never raises (it is sent while handling another error).
        """
        event = {"kind": kind, "state": self.state, **fields}
        for listener in self.listeners:
            if kind == "warning":
                with contextlib.suppress(Exception):
                    listener.on_job_event(event)
            else:
                listener.on_job_event(event)

    def _safe_point(self) -> None:
        if self._abort_requested:
            raise SessionAborted("aborted by the operator")
        if not self._pause_requested:
            return
        self._pause_requested = False
        self.driver.safe_stop()
        self.emit("paused")
        if not self.pause_prompt():
            raise SessionAborted("aborted by the operator at the pause prompt")
        if self._abort_requested:
            raise SessionAborted("aborted by the operator")
        self.emit("resumed")

    # ----------------------------------------------------------------- the session
    def run(self) -> str:
        """Run (or continue) the session to a final state and return it.

        Raises
        ------
        SessionAborted
            After the machine reached ``aborted`` (the head is safe, the data on disk).
        Exception
            Whatever failed, after the machine reached ``failed`` and the head was made safe.
        """
        try:
            self.machine.send("start")
            self._connect()
            self.machine.send("connected")
            self._coarse()
            self.machine.send("coarse_done")
            self._levels()
            self._merge()
            self.machine.send("merged")
        except (SessionAborted, KeyboardInterrupt) as err:
            self._make_safe()
            self.error = err
            try:
                self.machine.send("abort")
            except Exception as again:  # e.g. a full disk: the abort itself still stands
                self.emit("warning", message=f"recording the abort failed: {again}")
            if isinstance(err, SessionAborted):
                raise
            raise SessionAborted("aborted by the operator (Ctrl-C)") from err
        except BaseException as err:
            self._make_safe()
            self.error = err
            if self.state not in ("done", "failed", "aborted", "idle"):
                try:
                    self.machine.send("fail")
                except Exception as again:  # e.g. a full disk: keep the first error
                    self.emit("warning", message=f"recording the failure failed: {again}")
            raise
        finally:
            self._close()
        return self.state

    def _make_safe(self) -> None:
        try:
            self.driver.abort()
        except Exception as err:  # the head's safety comes first; report and go on
            self.emit("warning", message=f"abort of the raster stream failed: {err}")
        self.driver.safe_stop()
        self.emit("safe_stop")

    def _close(self) -> None:
        try:
            self.driver.close()
        except Exception as err:  # closing must not mask the session's own outcome
            self.emit("warning", message=f"closing the driver failed: {err}")

    # ----------------------------------------------------------------- retry
    def _with_retry(self, what: str, action: Callable[[], T]) -> T:
        attempts = 0
        while True:
            self._safe_point()
            try:
                return action()
            except LimitError:
                raise
            except RECOVERABLE as err:
                attempts += 1
                if attempts >= self.config.retry.max_attempts:
                    self.emit("retry_exhausted", what=what, error=str(err), attempts=attempts)
                    raise
                self.emit("retry", what=what, error=str(err), attempt=attempts)
                self._recover(err)
                self.sleep(self.config.retry.backoff_s * attempts)

    def _recover(self, err: Exception) -> None:
        try:
            self.driver.abort()
            if isinstance(err, DeviceConnectionError):
                self.driver.close()
                self.driver.open()
        except RECOVERABLE as again:
            self.emit("recover_failed", error=str(again))

    # ----------------------------------------------------------------- connecting
    def _connect(self) -> None:
        info = self._with_retry("connect", self.driver.open)
        self.info = info
        self.grid = self._session_grid(check_against_device(self.config, info))
        try:
            check_window_limits([self.grid.coarse_window], limits_of(info))
        except ValueError as err:
            raise ConfigError(f"coarse window: {err}") from err
        self.emit("connected", device=device_to_dict(info), grid=self.grid.to_dict())
        c = self.config
        for note in step_notes(self.grid, c.coarse.step_deg, fine_steps(c)):
            self.emit("note", message=note)

    def _session_grid(self, snapped: SessionGrid) -> SessionGrid:
        """The grid the session was started on (a resume never re-snaps differently)."""
        recorded = self.store.read_manifest().get("grid")
        if recorded is None:
            if self.store.path("rasters/coarse/window.json").exists():
                raise ConfigError(
                    f"{self.store.root}: this session was started by a selscan that planned "
                    "on nominal steps (its manifest records no grid); finish it with that "
                    "version or start a new session"
                )
            return snapped
        grid = SessionGrid.from_dict(recorded)
        if not grid.same_as(snapped):
            raise ConfigError(
                f"{self.store.root}: the session was planned on the grid {recorded}, but on "
                f"this head it would be {snapped.to_dict()}: resume on the original head"
            )
        return grid

    def _grid(self) -> SessionGrid:
        if self.grid is None:
            raise RuntimeError("the session grid is known only once the device is identified")
        return self.grid

    def _coarse_window(self) -> ScanWindow:
        return self._grid().coarse_window

    # ----------------------------------------------------------------- rasters
    def _raster(self, key: str, window: ScanWindow, stage: str) -> RasterData:
        """Acquire (or finish) one raster, storing each block as it arrives."""
        self.store.begin_raster(key, window)
        data = self.store.read_raster(key)
        self.emit(
            "raster_begin",
            key=key,
            stage=stage,
            rows=window.n_rows,
            rays=window.n_points,
            done_rows=data.next_row,
            done_rays=len(data),
            done_points=int(np.isfinite(data.range_m).sum()),
        )
        self._progress = data.next_row
        attempts = 0
        while self._progress < window.n_rows:
            self._safe_point()
            start = self._progress
            try:
                self._stream(key, window, start)
            except LimitError:
                raise
            except RECOVERABLE as err:
                attempts = 1 if self._progress > start else attempts + 1
                if attempts >= self.config.retry.max_attempts:
                    self.emit("retry_exhausted", what=key, error=str(err), attempts=attempts)
                    raise
                self.emit("retry", what=key, error=str(err), attempt=attempts, row=self._progress)
                self._recover(err)
                self.sleep(self.config.retry.backoff_s * attempts)
        data = self.store.read_raster(key)
        self.emit("raster_end", key=key, stage=stage, rays=len(data), chunks=data.chunks)
        return data

    def _stream(self, key: str, window: ScanWindow, start_row: int) -> None:
        """Stream rows from ``start_row`` until done or a pause request, storing each block."""
        before = self.driver.device_seconds()
        blocks: Iterator[Any] = iter(self.driver.raster(window, start_row=start_row))
        try:
            for block in blocks:
                self.store.write_chunk(key, block)
                self._progress = int(block.row.max()) + 1
                points = int(np.isfinite(block.range_m).sum())
                self.emit("block", key=key, rays=len(block), points=points, next_row=self._progress)
                if self._pause_requested or self._abort_requested:
                    self.driver.abort()
                    break
        finally:
            close = getattr(blocks, "close", None)
            if close is not None:
                close()
        self.store.write_segment_time(key, start_row, self.driver.device_seconds() - before)

    def _cloud(self, data: Sequence[RasterData], step: AxisSteps) -> ScanCloud:
        pan = np.concatenate([d.pan_deg for d in data]) if data else np.zeros(0)
        tilt = np.concatenate([d.tilt_deg for d in data]) if data else np.zeros(0)
        rng = np.concatenate([d.range_m for d in data]) if data else np.zeros(0)
        points = points_from_polar(pan, tilt, rng, self._offset).reshape(-1, 3)
        return ScanCloud(step.pan_deg, pan, tilt, rng, points, step.tilt_deg)

    def _coarse(self) -> None:
        window = self._coarse_window()
        data = self._raster("coarse", window, "coarse")
        scan = self._cloud([data], self._grid().coarse_step)
        self.totals.points_coarse = int(scan.valid.sum())
        self.totals.rays += len(data)
        self.totals.device_seconds += data.device_seconds
        self._coarse_source = Source("coarse", 0, -1, scan, (window,))
        self.emit(
            "stage_summary",
            stage="coarse",
            rays=len(data),
            points=self.totals.points_coarse,
            device_seconds=data.device_seconds,
        )
        if self.totals.points_coarse < MIN_COARSE_POINTS:
            c = self.config.coarse
            raise EmptyScanError(
                empty_coarse_message(
                    c.pan_deg, c.tilt_deg, window, self.totals.points_coarse, len(data)
                )
            )

    # ----------------------------------------------------------------- levels
    def _levels(self) -> None:
        sources = [self._coarse_source]
        self._fine_parts: list[ScanCloud] = []
        for level in range(1, self.config.levels + 1):
            models = self._model(level, sources)
            self.machine.send("modelled")
            plan_json = self._select(level, sources, models)
            rois = plan_json["rois"]
            if not rois:
                self.machine.send("no_rois")
                return
            self.machine.send("rois_selected")
            sources = []
            for roi in rois:
                sources.append(self._fine_roi(level, roi))
                self.machine.send("roi_done")
            if level < self.config.levels:
                self.machine.send("next_level")
        self.machine.send("fine_done")

    def _model(self, level: int, sources: Sequence[Source]) -> dict[int, MapModel]:
        models: dict[int, MapModel] = {}
        for src in sources:
            self._safe_point()
            key = model_key(level, src.roi_id)
            stored = self.store.read_model(key)
            if stored is not None:
                models[src.roi_id] = MapModel(*stored)
                continue
            valid = np.flatnonzero(src.scan.valid).astype(np.int64)
            if valid.size < MIN_MODEL_POINTS:
                self.emit("model_skipped", key=key, points=int(valid.size))
                continue
            pts = src.scan.points[valid]
            norm = fit_normalization(pts)
            rng = np.random.default_rng([self.config.seed, level, src.roi_id + 1])
            started = time.perf_counter()
            nm = train_gng(norm.apply(pts), self.config.gng.params(int(valid.size), norm), rng)
            self.store.write_model(key, nm, norm, valid)
            models[src.roi_id] = MapModel(nm, norm, valid)
            self.emit(
                "stage_summary",
                stage="modelling",
                key=key,
                level=level,
                points=int(valid.size),
                nodes=nm.size,
                edges=int(nm.edges.shape[0]),
                stop_reason=nm.stop_reason,
                wall_seconds=time.perf_counter() - started,
            )
        return models

    def _select(
        self, level: int, sources: Sequence[Source], models: dict[int, MapModel]
    ) -> dict[str, Any]:
        """Choose the ROIs of ``level`` and plan their windows (loaded if already planned)."""
        relpath = f"plans/level-{level}.json"
        stored = self.store.read_json(relpath)
        if stored is not None:
            self.totals.rois += len(stored["rois"])
            return dict(stored)
        self._safe_point()
        if self.info is None:
            raise RuntimeError("ROI selection before the device was identified")
        previous = self.store.read_json(f"plans/level-{level - 1}.json") if level > 1 else None
        plan_sources = [
            PlanSource(s.roi_id, s.scan, models[s.roi_id]) for s in sources if s.roi_id in models
        ]
        plan_json, candidates = plan_level(
            self.config,
            level,
            plan_sources,
            self._grid(),
            limits_of(self.info),
            int(previous["next_roi_id"]) if previous else 0,
            budget_points(self.config, self.totals.rays, self.totals.device_seconds),
        )
        self.store.write_json(relpath, plan_json)
        self.totals.rois += len(plan_json["rois"])
        self.emit(
            "stage_summary",
            stage="selecting_rois",
            level=level,
            rois=len(plan_json["rois"]),
            candidates=candidates,
            rays=plan_json["rays"],
            over_budget=plan_json["over_budget"],
            next_roi_id=plan_json["next_roi_id"],
        )
        return plan_json

    def _fine_roi(self, level: int, roi: dict[str, Any]) -> Source:
        roi_id = int(roi["roi_id"])
        windows = tuple(window_from_dict(w) for w in roi["windows"])
        data = [
            self._raster(raster_key(level, roi_id, i), w, f"fine L{level} ROI {roi_id}")
            for i, w in enumerate(windows)
        ]
        step = windows[0].pan_step_deg
        scan = self._cloud(data, AxisSteps(step, windows[0].tilt_step_deg))
        n_valid = int(scan.valid.sum())
        rays = sum(len(d) for d in data)
        seconds = sum(d.device_seconds for d in data)
        self.totals.points_fine += n_valid
        self.totals.rays += rays
        self.totals.device_seconds += seconds
        lv = self.totals.per_level.setdefault(level, {"rois": 0, "rays": 0, "points": 0})
        lv["rois"] += 1
        lv["rays"] += rays
        lv["points"] += n_valid
        self._fine_parts.append(scan.at_level(level, roi_id, windows))
        self.emit(
            "stage_summary",
            stage="fine_scanning",
            level=level,
            roi_id=roi_id,
            rays=rays,
            points=n_valid,
            device_seconds=seconds,
            windows=len(windows),
        )
        return Source(f"L{level}-R{roi_id:04d}", level, roi_id, scan, windows)

    # ----------------------------------------------------------------- merging
    def _merge(self) -> None:
        self._safe_point()
        started = time.perf_counter()
        c = self._coarse_source
        coarse = c.scan.at_level(0, -1, c.windows)
        parts = [coarse, *getattr(self, "_fine_parts", [])]
        merged = merge_clouds(parts, self.config.merge.rule)
        self.merged = merged
        from selscan.cloud_io import write_cloud

        self.store.path("clouds").mkdir(exist_ok=True)
        write_stage_cloud(write_cloud, self.store.path("clouds/coarse.ply"), [coarse])
        for level in sorted({p.level for p in parts if p.level > 0}):
            write_stage_cloud(
                write_cloud,
                self.store.path(f"clouds/level-{level}.ply"),
                [p for p in parts if p.level == level],
            )
        if len(merged) < 3:
            raise ValueError(
                f"the merged model has only {len(merged)} points: the scan saw (almost) "
                "nothing; check the window and that the object is in range"
            )
        write_cloud(self.store.path("merged.ply"), merged.points, model_attributes(merged))
        self.totals.merged_points = len(merged)
        self.totals.merged_path = str(self.store.path("merged.ply"))
        self.emit(
            "stage_summary",
            stage="merging",
            points=len(merged),
            by_level={str(k): v for k, v in merged.counts_by_level().items()},
            wall_seconds=time.perf_counter() - started,
        )
