"""Progress bars per stage (rich), fed by the job's events; quiet unless stdout is a terminal.

One bar per stage, each on one line of an 80-column terminal: the coarse scan, then for each
level the modelling (maps trained of the maps to train, and their nodes), the ROI selection and
the fine scan. A scan bar fills by rays (every pose is one ray, so rays set the time left), but
what it reports is points: the rays that came back with a range, which is what the operator is
acquiring. The rate is in points per second, the ETA from the rays still to go.

Scan bars follow the job's events; the modelling and selection bars also follow the state
machine's transitions (:meth:`ProgressReporter.follow`), because those stages announce
themselves only when they end.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

if TYPE_CHECKING:
    from controller.job import ScanJob

#: Widest terminal line a bar may take: the classic terminal, where a wider one wrapped.
LINE_COLUMNS = 80
_RASTER, _MAPS, _SELECT = "raster", "maps", "select"


def compact(n: int) -> str:
    """A count in at most 6 characters: 9,999 then 12.3k then 1.23M."""
    if n < 10_000:
        return f"{n:,}"
    if n < 999_950:  # 999,950 would round to "1000.0k"
        return f"{n / 1e3:.1f}k"
    return f"{n / 1e6:.2f}M"


class _WhatColumn(ProgressColumn):
    """What the stage has done: points and rays, maps and nodes, or the ROIs chosen."""

    def render(self, task: Task) -> Text:
        f = task.fields
        total = "?" if task.total is None else compact(int(task.total))
        done = compact(int(task.completed))
        if f["kind"] == _MAPS:
            text = f"{compact(int(f['nodes']))} nodes {done}/{total} maps"
        elif f["kind"] == _SELECT:
            chosen = int(f["rois"])  # -1 until the selection reports (a stored plan never does)
            text = "choosing ROIs" if not task.finished else "plan loaded"
            text = f"{chosen} ROIs" if chosen >= 0 else text
        else:
            text = f"{compact(int(f['points']))} pts {done}/{total} rays"
        return Text(f"{text:<29}", style="progress.download")


class _PointsPerSecond(ProgressColumn):
    """Points per second: rich's recent ray rate times this run's share of rays with a return.

    Rays stored before a resume (``done_*`` of the first event) count in the totals but not in
    the rate, so a resumed bar does not start at an impossible speed.
    """

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        fresh_rays = int(task.fields.get("fresh_rays", 0))
        if task.fields["kind"] != _RASTER or speed is None or fresh_rays == 0:
            return Text(" " * 12, style="progress.data.speed")
        share = int(task.fields.get("fresh_points", 0)) / fresh_rays
        return Text(f"{compact(round(speed * share)):>6} pts/s", style="progress.data.speed")


def _stage_name(stage: str) -> str:
    if stage == "coarse":
        return "coarse scan"
    return stage.split(" ROI")[0].replace("fine", "fine scan")


class ProgressReporter:
    """A job listener that draws one bar per stage: coarse, then model, select, fine per level."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console()
        self.progress = Progress(
            TextColumn("{task.description:<12}"),
            BarColumn(bar_width=9),
            _WhatColumn(),
            _PointsPerSecond(),
            TimeElapsedColumn(),
            TimeRemainingColumn(compact=True),
            console=self.console,
            transient=False,
        )
        self._tasks: dict[str, TaskID] = {}
        self._current: str | None = None
        self._level = 0
        self._rois_done = 0  # fine ROIs of the current level: the next level's maps to train
        # The coarse stage's rays: what its latest estimate still counts, and what its rasters
        # held when they began (a second pass is estimated, then begun, after the first).
        self._coarse_estimate: int | None = None
        self._coarse_stored = 0

    @staticmethod
    def wanted(json_output: bool) -> bool:
        """Bars only for a terminal and never with ``--json``."""
        return not json_output and sys.stdout.isatty()

    def follow(self, job: ScanJob) -> None:
        """Also follow ``job``'s state machine, for the stages that send no event as they begin."""
        job.machine.add_listener(self)  # type: ignore[no-untyped-call]  # statemachine: untyped

    def __enter__(self) -> ProgressReporter:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def _task(self, name: str, total: int | None, kind: str = _RASTER) -> TaskID:
        if name not in self._tasks:
            self._tasks[name] = self.progress.add_task(
                name,
                total=total,
                kind=kind,
                points=0,
                fresh_points=0,
                fresh_rays=0,
                nodes=0,
                rois=0,
            )
        return self._tasks[name]

    def _fields(self, task: TaskID) -> dict[str, Any]:
        return self.progress.tasks[self.progress.task_ids.index(task)].fields

    def _finish(self, name: str) -> None:
        """Fill a bar whose remaining work was loaded from the store (a resume) or is done."""
        task = self._tasks.get(name)
        if task is None:
            return
        t = self.progress.tasks[self.progress.task_ids.index(task)]
        if t.total is None or t.completed < t.total:
            self.progress.update(task, total=max(t.completed, 1), completed=max(t.completed, 1))

    # ------------------------------------------------------------ the state machine's transitions
    def after_transition(self, event: str, source: Any, target: Any) -> None:
        """Begin and end the modelling and selection bars (python-statemachine listener)."""
        state = str(getattr(target, "id", target))
        if state == "modelling":
            self._level += 1
            maps = 1 if self._level == 1 else self._rois_done
            self._rois_done = 0
            self._task(f"modelling L{self._level}", maps or None, _MAPS)
        elif state == "selecting_rois":
            self._finish(f"modelling L{self._level}")
            task = self._task(f"selecting L{self._level}", 1, _SELECT)
            self.progress.update(task, rois=-1)
        elif str(getattr(source, "id", source)) == "selecting_rois":
            self._finish(f"selecting L{self._level}")
        if event == "roi_done":
            self._rois_done += 1

    # ------------------------------------------------------------ the job's events
    def _coarse_total(self, rays: int) -> int:
        """The coarse bar's total: the stage's estimate (its every pass) where one was sent,
        else the raster's own ``rays``, plus what its rasters held when they began."""
        left = self._coarse_estimate if self._coarse_estimate is not None else rays
        return self._coarse_stored + left

    def _estimated(self, event: dict[str, Any]) -> None:
        if event.get("stage") != "coarse":
            return
        self._coarse_estimate = int(event.get("rays") or 0)
        if _stage_name("coarse") in self._tasks:  # the second pass: the total it now knows
            task = self._tasks[_stage_name("coarse")]
            self.progress.update(task, total=self._coarse_stored + self._coarse_estimate)

    def _begin(self, event: dict[str, Any]) -> None:
        stage = str(event["stage"])
        name = _stage_name(stage)
        done_rays = int(event.get("done_rays") or 0)
        total = None
        if stage == "coarse":
            self._coarse_stored += done_rays
            total = self._coarse_total(int(event["rays"]) - done_rays)
        task = self._task(name, total)
        if total is not None:
            self.progress.update(task, total=total)
        self._current = name
        done_points = int(event.get("done_points") or 0)
        if done_rays or done_points:
            points = int(self._fields(task)["points"]) + done_points
            self.progress.update(task, advance=done_rays, points=points)

    def _block(self, event: dict[str, Any]) -> None:
        if self._current is None:
            return
        task = self._tasks[self._current]
        fields = self._fields(task)
        rays, points = int(event["rays"]), int(event.get("points", 0))
        self.progress.update(
            task,
            advance=rays,
            points=int(fields["points"]) + points,
            fresh_points=int(fields["fresh_points"]) + points,
            fresh_rays=int(fields["fresh_rays"]) + rays,
        )

    def _modelled(self, event: dict[str, Any]) -> None:
        level = int(event.get("level") or self._level or 1)
        task = self._task(f"modelling L{level}", None, _MAPS)
        nodes = int(self._fields(task)["nodes"]) + int(event.get("nodes", 0))
        self.progress.update(task, advance=1, nodes=nodes)

    def _selected(self, event: dict[str, Any]) -> None:
        level = int(event["level"])
        task = self._task(f"selecting L{level}", 1, _SELECT)
        self.progress.update(task, completed=1, rois=int(event.get("rois", 0)))
        self._task(f"fine scan L{level}", int(event["rays"]))

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Advance the bar of the stage the event belongs to."""
        kind = event["kind"]
        stage = event.get("stage")
        if kind == "raster_begin":
            self._begin(event)
        elif kind == "estimate":
            self._estimated(event)
        elif kind == "block":
            self._block(event)
        elif kind == "model_skipped" or (kind == "stage_summary" and stage == "modelling"):
            self._modelled(event)
        elif kind == "stage_summary" and stage == "selecting_rois":
            self._selected(event)
        elif kind == "paused":
            self.progress.stop()
        elif kind == "resumed":
            self.progress.start()
        elif kind == "retry":
            self.console.print(f"[yellow]retrying {event['what']}: {event['error']}[/yellow]")
