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
acquired so far on disk. The rasters themselves, and the retries of recoverable device faults,
are run by :class:`~controller.window_runner.WindowRunner`. On every failure or abort the head
is halted and the laser switched off.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from controller.artifacts import device_to_dict, limits_of, model_attributes, write_stage_cloud
from controller.coarse_passes import (
    PROBES_NOTE,
    estimated_before,
    first_pass_of,
    rows_between_form,
    second_pass_cues,
    second_pass_note,
)
from controller.coarse_rows import (
    coarse_raster,
    coarse_raster_on,
    dividing_note,
    measured_poses,
)
from controller.config import SessionConfig, check_against_device, fine_steps
from controller.errors import (
    ConfigError,
    DeviceTimeBudgetError,
    EmptyScanError,
    InconsistentSessionError,
    SessionAborted,
)
from controller.level_plan import HeadMotion, PlanSource, level_budget, plan_level
from controller.machine import ScanMachine
from controller.modelling import convergence_fields, train_source_map
from controller.raster_clouds import coarse_cloud, coarse_returns, probe_cloud, scan_cloud
from controller.records import LevelPlan, PlannedRoi
from controller.session_keys import ModelKey, PlanKey, RasterKey
from controller.stage_time import (
    check_stage,
    estimate_stage,
    format_seconds,
    legacy_scans,
    session_scans,
    timing_under,
)
from controller.store import DamagedFileError, RasterData, SessionStore
from controller.window_runner import WindowRunner
from drivers.interface import DeviceInfo, ScannerDriver, ScanSettings
from selscan.coarse_fill import check_second_pass, fill_rows, first_pass, second_pass
from selscan.device_grid import AxisSteps, SessionGrid, step_notes
from selscan.device_time import Pose
from selscan.fill_cues import FillCues, cue_rows
from selscan.gap_probes import probe_columns
from selscan.merge import MergedModel, merge_clouds
from selscan.planning import check_limits as check_window_limits
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel
from selscan.windows import ScanWindow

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
    """A cloud to model at one level: the coarse scan (level 0), or one ROI's fine cloud."""

    level: int
    roi_id: int
    scan: ScanCloud
    windows: tuple[ScanWindow, ...]
    #: Every shot, when ``scan`` shows only some (coarse rows shot at the fine pan step,
    #: :mod:`controller.coarse_rows`); the merge keeps them all.
    full: ScanCloud | None = None
    #: The coarse stage's probe columns (:mod:`selscan.gap_probes`) and their shots, apart
    #: from its rows (``windows``, ``scan``), if it shot any.
    probe_windows: tuple[ScanWindow, ...] = ()
    probes: ScanCloud | None = None

    def level_clouds(self) -> list[ScanCloud]:
        """The clouds as the merge takes them (level 0 and ROI -1 for the coarse scan)."""
        cloud = self.scan if self.full is None else self.full
        clouds = [cloud.at_level(self.level, self.roi_id, self.windows)]
        if self.probes is not None:
            clouds.append(self.probes.at_level(self.level, self.roi_id, self.probe_windows))
        return clouds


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
    (snapped to its positions). With no return the window misses the object; with a few, it
    sees the object but holds too few rays on it (a small window or a coarse step).
    """
    if points == 0:
        cause = (
            "The window misses it: aim the head at the object, or check the window "
            "(coarse.pan_deg/tilt_deg, --pan/--tilt) and that the object is within range"
        )
    else:
        cause = (
            f"The window sees the object but holds only {points} ray(s) on it: widen the "
            "window (coarse.pan_deg/tilt_deg, --pan/--tilt) or make the step smaller "
            "(coarse.step_deg, --coarse-step)"
        )
    return (
        f"the coarse scan got {points} return(s) from {rays} rays in the window pan "
        f"{pan_deg[0]:g}:{pan_deg[1]:g}, tilt {tilt_deg[0]:g}:{tilt_deg[1]:g} deg (scanned as "
        f"pan {scanned.pan_min_deg:.4g}..{scanned.pan_max_deg:.4g}, tilt "
        f"{scanned.tilt_min_deg:.4g}..{scanned.tilt_max_deg:.4g}); at least {MIN_COARSE_POINTS} "
        f"are needed to model the object. {cause}, then start a new session (resuming would "
        "scan the same window again)"
    )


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
        self.machine = ScanMachine(listeners=list(machine_listeners))
        self.totals = SessionTotals()
        self.info: DeviceInfo | None = None
        self.merged: MergedModel | None = None
        self.error: BaseException | None = None
        self._pause_requested = False
        self._abort_requested = False
        self._abort_cause = "the operator (Ctrl-C)"
        self.grid: SessionGrid | None = None
        self.scans: dict[str, ScanSettings] = {}
        self._dense_rows: int | None = None  # the coarse pan step over the raster's
        self._coarse_shot: tuple[ScanWindow, ...] = ()  # the coarse rasters, as run
        self._pose = (0, 0)  # where the estimates leave the head (positions)
        self.runner = WindowRunner(
            driver,
            store,
            config.retry,
            emit=self.emit,
            safe_point=self._safe_point,
            stop_requested=lambda: self._pause_requested or self._abort_requested,
            sleep=sleep,
        )

    # ----------------------------------------------------------------- operator control
    def request_pause(self) -> None:
        """Pause at the next safe point (thread- and signal-safe: it only sets a flag)."""
        self._pause_requested = True

    def request_abort(self, cause: str = "the operator") -> None:
        """Abort at the next safe point; ``cause`` ends the message ("aborted by ...")."""
        self._abort_requested = True
        self._abort_cause = cause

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
            raise SessionAborted(f"aborted by {self._abort_cause}")
        if not self._pause_requested:
            return
        self._pause_requested = False
        self.driver.safe_stop()
        self.emit("paused")
        if not self.pause_prompt():
            raise SessionAborted("aborted by the operator at the pause prompt")
        if self._abort_requested:
            raise SessionAborted(f"aborted by {self._abort_cause}")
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
            coarse = self._coarse()
            self.machine.send("coarse_done")
            fine = self._levels(coarse)
            self._merge(coarse, fine)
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
            raise SessionAborted(f"aborted by {self._abort_cause}") from err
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

    # ----------------------------------------------------------------- connecting
    def _connect(self) -> None:
        info = self.runner.retry("connect", self.driver.open)
        self.info = info
        c = self.config
        self.grid = self._session_grid(check_against_device(c, info))
        try:
            check_window_limits([self.grid.coarse_window], limits_of(info))
        except ValueError as err:
            raise ConfigError(f"coarse window: {err}") from err
        began_with_scan = "scan" in (self.store.read_manifest().get("config") or {})
        self.scans = session_scans(c, info) if began_with_scan else legacy_scans(c)
        self.emit("connected", device=device_to_dict(info), grid=self.grid.to_dict())
        for note in step_notes(self.grid, c.coarse.step_deg, fine_steps(c)):
            self.emit("note", message=note)
        dividing = dividing_note(c, self.grid, self.scans["coarse"])
        if dividing is not None:
            self.emit("note", message=dividing)

    def _session_grid(self, snapped: SessionGrid) -> SessionGrid:
        """The grid the session was started on (a resume never re-snaps differently)."""
        recorded = self.store.read_manifest().get("grid")
        if recorded is None:
            if self.store.has_raster(RasterKey.COARSE):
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

    def _device(self) -> DeviceInfo:
        if self.info is None:
            raise RuntimeError("the device is known only once it is identified")
        return self.info

    def _grid(self) -> SessionGrid:
        if self.grid is None:
            raise RuntimeError("the session grid is known only once the device is identified")
        return self.grid

    def _coarse_window(self) -> ScanWindow:
        """The coarse raster as the head shoots it (its rows at the fine pan step when that
        costs no head time, :mod:`controller.coarse_rows`)."""
        if self._dense_rows is None:
            settings = self.scans["coarse"]
            _, self._dense_rows = coarse_raster_on(
                self.config, self._grid(), self._device(), settings
            )
        return coarse_raster(self._grid(), self._dense_rows)

    def _begin_stage(
        self,
        stage: str,
        windows: Sequence[ScanWindow],
        done: Sequence[int],
        detail: str | None = None,
        stored_s: float = 0.0,
    ) -> None:
        """Estimate the stage (refused if too long, :mod:`controller.stage_time`), then set
        its scan settings on the head.

        ``done`` gives the rows of each window already stored (left out of the estimate), and
        ``stored_s`` the device seconds they took (spent, for the budget: a resumed stage's
        earlier runs).
        """
        settings = self.scans[stage]
        estimate = estimate_stage(
            stage, windows, self._device(), settings, self._pose, done, detail=detail
        )
        self._pose = estimate.end
        self.emit("estimate", summary=estimate.describe(), **estimate.to_dict())
        check_stage(estimate, self.config, self.totals.device_seconds + stored_s)
        self.runner.retry(f"{stage} scan settings", lambda: self.driver.set_scan(settings))
        self.runner.scan = settings

    def _stored_progress(self, key: RasterKey) -> tuple[int, float]:
        """Rows of ``key`` already stored and the device seconds they took, read once (0 and
        0.0 for a raster not begun or damaged: the runner sets those aside and shoots them
        again)."""
        if not self.store.has_raster(key):
            return 0, 0.0
        try:
            data = self.store.read_raster(key, on_damaged=lambda _: None)
        except DamagedFileError:
            return 0, 0.0
        return data.next_row, data.device_seconds

    def _stored_rows(self, key: RasterKey) -> int:
        """Rows of ``key`` already stored (see :meth:`_stored_progress`)."""
        return self._stored_progress(key)[0]

    def _stored_seconds(self, keys: Sequence[RasterKey]) -> float:
        """Device seconds the stored rows of ``keys`` took (see :meth:`_stored_progress`)."""
        return sum(self._stored_progress(key)[1] for key in keys)

    # ----------------------------------------------------------------- rasters
    def _coarse(self) -> Source:
        """Scan (or finish) the coarse window, in one pass or two
        (:mod:`controller.coarse_passes`); its cloud is the first level's source."""
        window = self._coarse_window()
        first = self._first_pass(window)
        data, shot = self._coarse_rasters(window, first)
        self._coarse_shot = shot
        steps = AxisSteps(window.pan_step_deg, window.tilt_step_deg)
        full = coarse_cloud(data, steps, self._device().beam_offset_m)
        probes = probe_cloud(data, self._device().beam_offset_m)
        factor = self._dense_rows or 1
        scan = full.every_nth_column(factor, window.pan_min_deg) if factor > 1 else full
        rays = sum(len(d) for d in data)
        seconds = sum(d.device_seconds for d in data)
        self.totals.points_coarse = coarse_returns(data)
        self.totals.rays += rays
        self.totals.device_seconds += seconds
        self.emit(
            "stage_summary",
            stage="coarse",
            rays=rays,
            points=self.totals.points_coarse,
            device_seconds=seconds,
            scan=self.scans["coarse"].to_dict(),
            passes=1 if first is None else 2,
        )
        if int(scan.valid.sum()) < MIN_COARSE_POINTS:
            c = self.config.coarse
            raise EmptyScanError(
                empty_coarse_message(c.pan_deg, c.tilt_deg, window, self.totals.points_coarse, rays)
            )
        rows = tuple(w for w in shot if not w.by_columns)
        columns = tuple(w for w in shot if w.by_columns)
        return Source(0, -1, scan, rows, full if factor > 1 else None, columns, probes)

    def _coarse_rasters(
        self, window: ScanWindow, first: ScanWindow | None
    ) -> tuple[list[RasterData], tuple[ScanWindow, ...]]:
        """Shoot (or finish) the coarse raster, or its ``first`` pass and then its second;
        returns their data and windows in scan order."""
        stored = self._stored_rows(RasterKey.COARSE)
        start = self._pose
        spent = self._stored_seconds(self.store.coarse_rasters())  # a resume's earlier runs
        cues = second_pass_cues(self.config)
        windows, detail = estimated_before(window, first, self.config.coarse.probe_gaps, cues)
        self._begin_stage("coarse", windows, [stored] + [0] * (len(windows) - 1), detail, spent)
        data = [self.runner.run(RasterKey.COARSE, window if first is None else first, "coarse")]
        if first is None:
            return data, (window,)
        fills = self._stored(lambda: self._read_second_pass(window))
        if fills is None:  # planned once, so a resume or a rebuild shoots the same rasters
            planned = self._second_pass(window, data[0], cues)
            fills = self._probes_that_fit(first, planned, stored, start, spent)
            self.store.write_second_pass(fills, rows_between_form(window, fills, cues))
        self._check_begun(fills)
        keys = [RasterKey.coarse_pass(i) for i in range(1, len(fills) + 1)]
        # Estimated (and checked against the budget) again now that the second pass is
        # planned: the whole stage from where it began, as the first estimate was.
        self._pose = start
        done = [stored, *(self._stored_rows(k) for k in keys)]
        probes = sum(w.by_columns for w in fills)
        note = second_pass_note(self.store.second_pass_rows_between())
        note += ", " + PROBES_NOTE.format(n=probes) if probes else ""
        self._begin_stage("coarse", [first, *fills], done, note, spent)
        data += [self.runner.run(k, w, "coarse") for k, w in zip(keys, fills, strict=True)]
        return data, (first, *fills)

    def _probes_that_fit(
        self,
        first: ScanWindow,
        fills: tuple[ScanWindow, ...],
        stored: int,
        start: Pose,
        spent_s: float,
    ) -> tuple[ScanWindow, ...]:
        """``fills`` less their probe columns where those alone would take the coarse stage
        over the device-time budget or the 4-hour guard: the stage was judged on its rows
        before the first pass, and the columns are planned from it (a note says so)."""
        rows = tuple(w for w in fills if not w.by_columns)
        if len(rows) == len(fills):
            return fills
        windows, done = [first, *fills], [stored] + [0] * len(fills)
        settings = self.scans["coarse"]
        estimate = estimate_stage("coarse", windows, self._device(), settings, start, done)
        try:
            check_stage(estimate, self.config, self.totals.device_seconds + spent_s)
        except DeviceTimeBudgetError:
            seconds = "?" if estimate.seconds is None else format_seconds(estimate.seconds)
            self.emit(
                "note",
                message=f"the coarse stage's {len(fills) - len(rows)} probe column(s) are left "
                f"out: with them the stage is estimated at {seconds}, over the device-time "
                "budget or the 4-hour guard",
            )
            return rows
        return fills

    def _first_pass(self, window: ScanWindow) -> ScanWindow | None:
        """The coarse stage's first pass (None: one pass); a session already begun keeps the
        passes it began with, whatever the head reports now."""
        if self.store.has_raster(RasterKey.COARSE):
            try:
                begun = self.store.read_window(RasterKey.COARSE)
            except DamagedFileError:
                begun = None  # set aside by the runner; decided afresh
            if begun is not None:
                first = first_pass(window)
                return first if begun == first else None
        timed = self._device().timing is not None
        first, note = first_pass_of(self.config, window, timed)
        if note is not None:
            self.emit("note", message=note)
        return first

    def _read_second_pass(self, window: ScanWindow) -> tuple[ScanWindow, ...] | None:
        """The stored second-pass plan, refused as damaged unless it is one
        :func:`~selscan.coarse_fill.second_pass` could have made for ``window``."""
        plan = self.store.read_second_pass()
        if plan is None:
            return None
        try:
            step = self._grid().fine_step(1)
            check_second_pass(window, plan, (step.pan_deg, step.tilt_deg))
        except ValueError as err:
            raise DamagedFileError(self.store.second_pass_path, "second-pass plan", err) from err
        return plan

    def _check_begun(self, fills: Sequence[ScanWindow]) -> None:
        """Refuse a second pass that does not hold the second-pass rasters already begun (its
        plan was lost and planned again differently, or edited)."""
        for key in self.store.coarse_rasters()[1:]:
            i = key.window - 1
            held = i < len(fills)
            if held:
                try:
                    held = self.store.read_window(key) == fills[i]
                except DamagedFileError:
                    continue  # the runner sets it aside and writes the plan's window again
            if not held:
                raise InconsistentSessionError(
                    f"{self.store.second_pass_path}: the coarse stage's second pass "
                    f"({len(fills)} rasters) does not hold {key.relpath}, already begun; the "
                    "plan was lost and planned again on another head timing, or edited: "
                    "restore the plan, resume on the head's original settings, or move "
                    f"{key.relpath} and the second-pass rasters after it aside to shoot them "
                    "again"
                )

    def _second_pass(
        self, window: ScanWindow, first: RasterData, cues: FillCues | None
    ) -> tuple[ScanWindow, ...]:
        """The rows between the first pass's where its ``cues`` show (None: wherever it
        returned; :func:`~controller.coarse_passes.second_pass_cues`), and with ``[coarse]
        probe_gaps`` the probe columns through the gaps of its rows."""
        timing = self._device().timing
        settings = self.scans["coarse"]
        if timing is None:
            raise ConfigError(
                f"{self.store.root}: this session's coarse stage runs in two passes and its "
                "second pass is not planned yet, but the head reports no timing to plan it "
                "by: resume on a head that reports its speeds and accelerations"
            )
        grid = self._grid()
        column = grid.coarse_window.pan_step_deg
        hit = np.isfinite(first.range_m)
        if cues is not None:
            steps = AxisSteps(window.pan_step_deg, 2 * window.tilt_step_deg)
            shot = scan_cloud([first], steps, self._device().beam_offset_m)
            rows = cue_rows(window, column, shot, cues)
        else:
            rows = fill_rows(window, column, first.pan_deg, first.tilt_deg, hit)
        fills = second_pass(window, rows, timing_under(timing, settings), settings.mode_bits)
        if not self.config.coarse.probe_gaps:
            return fills
        step = grid.fine_step(1)
        shots = (first.pan_deg, first.tilt_deg, hit)
        return fills + probe_columns(grid.coarse_window, shots, step.pan_deg, step.tilt_deg)

    # ----------------------------------------------------------------- levels
    def _levels(self, coarse: Source) -> list[Source]:
        """Model, select and fine-scan each level in turn; returns every fine ROI's source."""
        sources = [coarse]
        fine: list[Source] = []
        for level in range(1, self.config.levels + 1):
            models = self._model(level, sources)
            self.machine.send("modelled")
            plan = self._select(level, sources, models)
            if not plan.rois:
                self.machine.send("no_rois")
                return fine
            self.machine.send("rois_selected")
            order = plan.windows_in_scan_order()
            keys = [RasterKey.fine(level, r.roi_id, i) for r, i in order]
            stored = [self._stored_progress(k) for k in keys]
            done = [rows for rows, _ in stored]
            windows = [r.windows[i] for r, i in order]
            self._begin_stage("fine", windows, done, stored_s=sum(s for _, s in stored))
            sources = self._fine_level(level, plan)
            fine.extend(sources)
            if level < self.config.levels:
                self.machine.send("next_level")
        self.machine.send("fine_done")
        return fine

    def _model(self, level: int, sources: Sequence[Source]) -> dict[int, MapModel]:
        """The map of each source (loaded if stored; sources with too few returns have none)."""
        models: dict[int, MapModel] = {}
        for src in sources:
            self._safe_point()
            key = ModelKey(src.level, src.roi_id)
            stored = self._stored(functools.partial(self.store.read_model, key))
            if stored is not None:
                models[src.roi_id] = MapModel(*stored)
                continue
            trained = train_source_map(self.config, level, src.roi_id, src.scan)
            if trained is None:
                self.emit("model_skipped", key=key.name, points=int(src.scan.valid.sum()))
                continue
            m = trained.model
            self.store.write_model(key, m.neural_map, m.normalization, m.trained_on)
            models[src.roi_id] = m
            self.emit(
                "stage_summary",
                stage="modelling",
                key=key.name,
                level=level,
                points=int(m.trained_on.size),
                nodes=m.neural_map.size,
                edges=int(m.neural_map.edges.shape[0]),
                stop_reason=m.neural_map.stop_reason,
                wall_seconds=trained.wall_seconds,
                **convergence_fields(m),
            )
        return models

    def _stored(self, read: Callable[[], T | None]) -> T | None:
        """What ``read`` finds stored; a damaged file is set aside and made again.

        A model is trained again from the same rasters with the same seed, a plan planned
        again: neither is measurement data, and the damaged file goes to ``quarantine/``.
        """
        try:
            return read()
        except DamagedFileError as err:
            moved = self.store.quarantine(err.path)
            self.emit("quarantined", path=str(err.path), moved_to=str(moved), reason=str(err))
            return None

    def _select(
        self, level: int, sources: Sequence[Source], models: dict[int, MapModel]
    ) -> LevelPlan:
        """Choose the ROIs of ``level`` and plan their windows (loaded if already planned)."""
        stored = self._stored(lambda: self.store.read_plan(PlanKey(level)))
        if stored is not None:
            self.totals.rois += len(stored.rois)
            return stored
        self._safe_point()
        previous = self.store.read_plan(PlanKey(level - 1)) if level > 1 else None
        plan_sources = [
            PlanSource(s.roi_id, s.scan, models[s.roi_id], row_shots=s.full, probes=s.probes)
            for s in sources
            if s.roi_id in models
        ]
        plan, candidates = plan_level(
            self.config,
            level,
            plan_sources,
            self._grid(),
            limits_of(self._device()),
            previous.next_roi_id if previous else 0,
            level_budget(self.config, self.totals.rays, self.totals.device_seconds),
            self._head_motion(),
            measured_poses(self._grid(), self._coarse_shot, level),
        )
        self.store.write_plan(plan)
        self.totals.rois += len(plan.rois)
        self.emit(
            "stage_summary",
            stage="selecting_rois",
            level=level,
            rois=len(plan.rois),
            candidates=candidates,
            rays=plan.rays,
            over_budget=list(plan.over_budget),
            next_roi_id=plan.next_roi_id,
            **({"sweep": plan.sweep.to_json()} if plan.sweep is not None else {}),
        )
        return plan

    def _head_motion(self) -> HeadMotion | None:
        """The fine stage's timing and mode, for a time-aware plan (None: no timing known)."""
        timing = self._device().timing
        if timing is None:
            return None
        settings = self.scans["fine"]
        columns = self.config.fine.columns and self._device().scans_columns
        return HeadMotion(timing_under(timing, settings), settings.mode_bits, self._pose, columns)

    def _fine_level(self, level: int, plan: LevelPlan) -> list[Source]:
        """Scan a level's windows in scan order; each region's cloud once its last one is in.

        A time-aware plan interleaves regions (:meth:`LevelPlan.windows_in_scan_order`), so a
        region is done, and summarised, when the last of its windows is. The sources come
        back in the plan's region order, whatever the scan order.
        """
        order = plan.windows_in_scan_order()
        data: dict[int, list[RasterData | None]] = {
            r.roi_id: [None] * len(r.windows) for r, _ in order
        }
        last = {r.roi_id: k for k, (r, _) in enumerate(order)}
        sources: list[Source] = []
        for k, (roi, i) in enumerate(order):
            key = RasterKey.fine(level, roi.roi_id, i)
            data[roi.roi_id][i] = self.runner.run(
                key, roi.windows[i], f"fine L{level} ROI {roi.roi_id}"
            )
            if last[roi.roi_id] == k:
                rasters = [d for d in data[roi.roi_id] if d is not None]
                sources.append(self._fine_roi(level, roi, rasters))
                self.machine.send("roi_done")
        rank = {r.roi_id: k for k, r in enumerate(plan.rois)}
        return sorted(sources, key=lambda src: rank[src.roi_id])

    def _fine_roi(self, level: int, roi: PlannedRoi, data: Sequence[RasterData]) -> Source:
        """One region's cloud from its rasters, counted in the totals and summarised."""
        roi_id = roi.roi_id
        windows = roi.windows
        step = windows[0].pan_step_deg
        steps = AxisSteps(step, windows[0].tilt_step_deg)
        scan = scan_cloud(data, steps, self._device().beam_offset_m)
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
        self.emit(
            "stage_summary",
            stage="fine_scanning",
            level=level,
            roi_id=roi_id,
            rays=rays,
            points=n_valid,
            device_seconds=seconds,
            windows=len(windows),
            scan=self.scans["fine"].to_dict(),
        )
        return Source(level, roi_id, scan, windows)

    # ----------------------------------------------------------------- merging
    def _merge(self, coarse_source: Source, fine: Sequence[Source]) -> None:
        self._safe_point()
        started = time.perf_counter()
        coarse = coarse_source.level_clouds()
        parts = [*coarse, *(c for src in fine for c in src.level_clouds())]
        merged = merge_clouds(parts, self.config.merge.rule)
        self.merged = merged
        from selscan.cloud_io import write_cloud

        write_stage_cloud(write_cloud, self.store.stage_cloud_path(0), coarse)
        for level in sorted({p.level for p in parts if p.level > 0}):
            write_stage_cloud(
                write_cloud,
                self.store.stage_cloud_path(level),
                [p for p in parts if p.level == level],
            )
        if len(merged) < 3:
            raise ValueError(
                f"the merged model has only {len(merged)} points: the scan saw (almost) "
                "nothing; check the window and that the object is in range"
            )
        write_cloud(self.store.merged_path, merged.points, model_attributes(merged))
        self.totals.merged_points = len(merged)
        self.totals.merged_path = str(self.store.merged_path)
        self.emit(
            "stage_summary",
            stage="merging",
            points=len(merged),
            by_level={str(k): v for k, v in merged.counts_by_level().items()},
            wall_seconds=time.perf_counter() - started,
        )
