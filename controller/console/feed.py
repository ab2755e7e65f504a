"""What the console shows of a running session, collected from its events in O(1) per event.

:class:`SessionFeed` is a job listener and a state-machine listener. The session thread calls
it synchronously, so it only updates a few counters under a lock and appends to a bounded log;
the console thread takes a :meth:`SessionFeed.snapshot` when it redraws. No I/O, no numpy.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any

LOG_LENGTH = 200
_QUIET = frozenset({"block"})


@dataclass
class StageProgress:
    """One stage's rays (done of planned), points and the pace of this run's rays."""

    name: str
    planned_rays: int | None = None
    rays: int = 0
    points: int = 0
    fresh_rays: int = 0
    fresh_points: int = 0
    first_block_s: float | None = None
    last_block_s: float | None = None
    finished: bool = False
    estimate_s: float | None = None  # the device-time model's seconds for estimate_rays
    estimate_rays: int | None = None
    stored_rays: int = 0  # rays its rasters held when they began (a resume), left out of those

    def points_per_s(self) -> float | None:
        """Points per second of this run (rays stored before a resume do not count)."""
        if self.first_block_s is None or self.last_block_s is None:
            return None
        span = self.last_block_s - self.first_block_s
        return self.fresh_points / span if span > 0 else None

    def seconds_left(self) -> float | None:
        """Device seconds still to go: the device-time model's estimate of the stage, in
        proportion to the rays left of those it estimated; without an estimate (a head that
        reports no timing), the rays left at this run's ray rate (None before it can be told).
        """
        if self.finished:
            return 0.0
        if self.estimate_s is not None and self.estimate_rays and self.planned_rays is not None:
            left = max(self.planned_rays - self.rays, 0)
            return self.estimate_s * min(left / self.estimate_rays, 1.0)
        if self.planned_rays is None or self.first_block_s is None or self.last_block_s is None:
            return None
        span = self.last_block_s - self.first_block_s
        if span <= 0 or self.fresh_rays == 0:
            return None
        return max(self.planned_rays - self.rays, 0) / (self.fresh_rays / span)


@dataclass
class FeedSnapshot:
    """A copy of the feed at one moment (safe to read outside the lock)."""

    state: str
    version: int
    paused: bool
    pause_requested: bool
    device: dict[str, Any] | None
    stages: list[StageProgress]
    log: list[dict[str, Any]]
    visited: list[str] = field(default_factory=list)
    results: list[str] = field(default_factory=list)


def summary_line(event: dict[str, Any]) -> str | None:
    """One line for a stage that is not a raster: a map trained, ROIs chosen, the merge."""
    stage = event.get("stage")
    if stage == "modelling":
        line = (
            f"map {event.get('key')}: {event.get('nodes')} nodes, {event.get('edges')} edges "
            f"({event.get('stop_reason')})"
        )
        grown, converged = event.get("qe_grown_m"), event.get("qe_converged_m")
        if isinstance(grown, float) and isinstance(converged, float) and event.get("adapt_epochs"):
            line += (
                f", QE {1000 * grown:.1f} -> {1000 * converged:.1f} mm in "
                f"{event.get('adapt_epochs')} epochs"
            )
        return line
    if stage == "selecting_rois":
        line = (
            f"ROIs L{event.get('level')}: {event.get('rois')} of {event.get('candidates')} "
            f"candidates, {event.get('rays')} rays planned"
        )
        sweep = event.get("sweep")
        if isinstance(sweep, dict):
            line += (
                f", swept as {sweep.get('shape')} in {sweep.get('model_seconds', 0.0):.0f} s "
                f"(the rule's windows {sweep.get('strategy_model_seconds', 0.0):.0f} s)"
            )
        return line
    if stage == "merging":
        return f"merged: {event.get('points')} points"
    return None


def stage_group(stage: str) -> str:
    """The progress row a raster belongs to: ``coarse`` or ``fine L<level>`` (all its ROIs)."""
    return stage.split(" ROI")[0]


class SessionFeed:
    """Job and machine listener that keeps the console's picture of the session."""

    def __init__(self, state: str = "idle", clock: Any = time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._state = state
        self._visited: list[str] = [state]
        self._version = 0
        self._paused = False
        self._pause_requested = False
        self._device: dict[str, Any] | None = None
        self._stages: dict[str, StageProgress] = {}
        self._current: StageProgress | None = None
        self._fine_level: str | None = None  # the fine level planned last ("fine L<n>")
        # Rays and points counted for each raster, so that a resumed run's raster_begin, which
        # reports what the raster already holds, replaces what earlier runs' blocks counted
        # (a replayed events.jsonl holds both) instead of adding to it.
        self._raster_counts: dict[str, tuple[int, int]] = {}
        self._raster: str | None = None
        self._coarse_stored: dict[str, int] = {}  # this run's coarse rasters: rays at begin
        self._log: deque[dict[str, Any]] = deque(maxlen=LOG_LENGTH)
        self._results: list[str] = []

    # ------------------------------------------------------------- machine listener
    def after_transition(
        self, event: str, source: Any, target: Any, at: float | None = None
    ) -> None:
        """Record the new state (python-statemachine listener callback; ``at``: epoch s)."""
        state = str(getattr(target, "id", target))
        with self._lock:
            self._state = state
            if state not in self._visited:
                self._visited.append(state)
            self._log.append({"time": at or time.time(), "kind": "transition", "to": state,
                              "event": event})  # fmt: skip
            self._version += 1

    # ------------------------------------------------------------- job listener
    def on_job_event(self, event: dict[str, Any]) -> None:
        """Count a block, begin a stage, or log the event."""
        kind = event.get("kind")
        if kind == "transition":  # a recorded transition, replayed from events.jsonl
            self.after_transition(
                str(event.get("event")), event.get("from"), event.get("to"),
                _seconds(event.get("time")),
            )  # fmt: skip
            return
        with self._lock:
            self._version += 1
            if kind == "block":
                self._block(event)
                return
            self._log.append({**event, "time": _seconds(event.get("time")) or time.time()})
            if kind == "raster_begin":
                self._begin(event)
            elif kind == "run_started":  # a replayed resume: its estimates count anew
                self._coarse_stored.clear()
            elif kind == "connected":
                self._device = dict(event.get("device") or {})
            if kind == "stage_summary" and (line := summary_line(event)):
                self._results.append(line)
            if kind == "estimate":
                self._estimate(event)
            if kind == "stage_summary" and event.get("stage") == "selecting_rois":
                name = f"fine L{event['level']}"
                self._fine_level = name
                self._stages.setdefault(name, StageProgress(name)).planned_rays = int(
                    event.get("rays", 0)
                )
            elif kind == "stage_summary" and event.get("stage") == "coarse":
                self._stages.setdefault("coarse", StageProgress("coarse")).finished = True
            elif kind == "paused":
                self._paused, self._pause_requested = True, False
            elif kind == "resumed":
                self._paused = False

    def _estimate(self, event: dict[str, Any]) -> None:
        """A stage's device-time estimate (the coarse scan, or the fine level just planned)."""
        seconds = event.get("device_seconds_estimate")
        name = "coarse" if event.get("stage") == "coarse" else self._fine_level
        if seconds is None or name is None:
            return
        stage = self._stages.setdefault(name, StageProgress(name))
        stage.estimate_s, stage.estimate_rays = float(seconds), int(event.get("rays") or 0)
        if name == "coarse" and stage.planned_rays is not None:
            # Estimated again once its second pass is planned (after the first pass is in).
            stage.planned_rays = stage.stored_rays + stage.estimate_rays
            stage.finished = stage.rays >= stage.planned_rays

    def _begin(self, event: dict[str, Any]) -> None:
        name = stage_group(str(event.get("stage", "")))
        stage = self._stages.setdefault(name, StageProgress(name))
        raster = str(event.get("key") or event.get("stage", ""))
        done, done_points = int(event.get("done_rays") or 0), int(event.get("done_points") or 0)
        if name == "coarse":  # its estimate counts every pass, less the rays already stored
            self._coarse_stored[raster] = done
            stage.stored_rays = sum(self._coarse_stored.values())
            left = stage.estimate_rays
            if left is None:  # no estimate (a head without timing): this raster's own rays
                left = int(event.get("rays", 0)) - done
            stage.planned_rays = stage.stored_rays + left
        counted_rays, counted_points = self._raster_counts.get(raster, (0, 0))
        stage.rays += done - counted_rays
        stage.points += done_points - counted_points
        self._raster_counts[raster] = (done, done_points)
        for other in self._stages.values():
            if other is not stage and other.planned_rays and other.rays >= other.planned_rays:
                other.finished = True
        self._current, self._raster = stage, raster

    def _block(self, event: dict[str, Any]) -> None:
        stage = self._current
        if stage is None:
            return
        rays, points = int(event.get("rays", 0)), int(event.get("points", 0))
        now = self._clock()
        if stage.first_block_s is None:
            stage.first_block_s = now
        else:
            stage.fresh_rays += rays  # the first block only starts the clock
            stage.fresh_points += points
        stage.last_block_s = now
        stage.rays += rays
        stage.points += points
        if self._raster is not None:
            counted_rays, counted_points = self._raster_counts.get(self._raster, (0, 0))
            self._raster_counts[self._raster] = (counted_rays + rays, counted_points + points)
        if stage.planned_rays is not None and stage.rays >= stage.planned_rays:
            stage.finished = True

    # ------------------------------------------------------------- console side
    def note_pause_requested(self) -> None:
        """The console asked for a pause (shown until the session reaches a safe point)."""
        with self._lock:
            self._pause_requested = True
            self._version += 1

    def log(self, kind: str, message: str) -> None:
        """Add a console-side line (a button pressed) to the event log."""
        with self._lock:
            self._log.append({"time": time.time(), "kind": kind, "message": message})
            self._version += 1

    def replay(self, events: list[dict[str, Any]]) -> None:
        """Feed a finished session's ``events.jsonl`` through, timed by the events' own clock."""
        clock = self._clock
        try:
            for event in events:
                at = _seconds(event.get("time"))
                self._clock = (lambda at=at: at) if at is not None else clock
                self.on_job_event(event)
        finally:
            self._clock = clock
        with self._lock:  # a replay ends where the manifest says, not paused
            self._paused = self._pause_requested = False

    def snapshot(self) -> FeedSnapshot:
        """A consistent copy for drawing."""
        with self._lock:
            return FeedSnapshot(
                state=self._state,
                version=self._version,
                paused=self._paused,
                pause_requested=self._pause_requested,
                device=dict(self._device) if self._device else None,
                stages=[replace(s) for s in self._stages.values()],
                log=list(self._log),
                visited=list(self._visited),
                results=list(self._results),
            )


def _seconds(iso: Any) -> float | None:
    if not isinstance(iso, str):
        return None
    try:
        return datetime.fromisoformat(iso).timestamp()
    except ValueError:
        return None
