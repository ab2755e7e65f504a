"""Progress bars per stage (rich), fed by the job's events; quiet unless stdout is a terminal.

A bar fills by rays (every pose is one ray, so rays set the time left), but what it reports is
points: the rays that came back with a range, which is what the operator is acquiring. The
rate is in points per second, the ETA from the rays still to go.
"""

from __future__ import annotations

import sys
from typing import Any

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


class _PointsColumn(ProgressColumn):
    """Points so far, then the rays done of the rays planned."""

    def render(self, task: Task) -> Text:
        total = "?" if task.total is None else f"{int(task.total):,}"
        points = int(task.fields.get("points", 0))
        return Text(
            f"{points:,} points  {int(task.completed):,}/{total} rays",
            style="progress.download",
        )


class _PointsPerSecond(ProgressColumn):
    """Points per second: rich's recent ray rate times this run's share of rays with a return.

    Rays stored before a resume (``done_*`` of the first event) count in the totals but not in
    the rate, so a resumed bar does not start at an impossible speed.
    """

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        fresh_rays = int(task.fields.get("fresh_rays", 0))
        if speed is None or fresh_rays == 0:
            return Text("", style="progress.data.speed")
        share = int(task.fields.get("fresh_points", 0)) / fresh_rays
        return Text(f"{speed * share:,.0f} points/s", style="progress.data.speed")


def _stage_name(stage: str) -> str:
    if stage == "coarse":
        return "coarse scan"
    return stage.split(" ROI")[0].replace("fine", "fine scan")


class ProgressReporter:
    """A job listener that draws one bar per stage: the coarse scan, then each fine level."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console()
        self.progress = Progress(
            TextColumn("{task.description:<16}"),
            BarColumn(),
            _PointsColumn(),
            _PointsPerSecond(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self.console,
            transient=False,
        )
        self._tasks: dict[str, TaskID] = {}
        self._current: str | None = None

    @staticmethod
    def wanted(json_output: bool) -> bool:
        """Bars only for a terminal and never with ``--json``."""
        return not json_output and sys.stdout.isatty()

    def __enter__(self) -> ProgressReporter:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def _task(self, name: str, total: int | None) -> TaskID:
        if name not in self._tasks:
            self._tasks[name] = self.progress.add_task(
                name, total=total, points=0, fresh_points=0, fresh_rays=0
            )
        return self._tasks[name]

    def _fields(self, task: TaskID) -> dict[str, Any]:
        return self.progress.tasks[self.progress.task_ids.index(task)].fields

    def _begin(self, event: dict[str, Any]) -> None:
        stage = str(event["stage"])
        name = _stage_name(stage)
        task = self._task(name, int(event["rays"]) if stage == "coarse" else None)
        self._current = name
        done_rays = int(event.get("done_rays") or 0)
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

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Advance the bar of the stage the event belongs to."""
        kind = event["kind"]
        if kind == "raster_begin":
            self._begin(event)
        elif kind == "block":
            self._block(event)
        elif kind == "stage_summary" and event.get("stage") == "selecting_rois":
            self._task(f"fine scan L{event['level']}", int(event["rays"]))
        elif kind == "paused":
            self.progress.stop()
        elif kind == "resumed":
            self.progress.start()
        elif kind == "retry":
            self.console.print(f"[yellow]retrying {event['what']}: {event['error']}[/yellow]")
