"""Progress bars per stage (rich), fed by the job's events; quiet unless stdout is a terminal."""

from __future__ import annotations

import sys
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
    TransferSpeedColumn,
)


class _RaysPerSecond(TransferSpeedColumn):
    """Rate in rays per second rather than bytes."""

    def render(self, task: Any) -> Any:
        from rich.text import Text

        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{speed:,.0f} rays/s", style="progress.data.speed")


class ProgressReporter:
    """A job listener that draws one bar per stage: coarse, each fine level, modelling."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console()
        self.progress = Progress(
            TextColumn("{task.description:<16}"),
            BarColumn(),
            MofNCompleteColumn(),
            _RaysPerSecond(),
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
            self._tasks[name] = self.progress.add_task(name, total=total)
        return self._tasks[name]

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Advance the bar of the stage the event belongs to."""
        kind = event["kind"]
        if kind == "raster_begin":
            stage = str(event["stage"])
            name = (
                "coarse scan"
                if stage == "coarse"
                else stage.split(" ROI")[0].replace("fine", "fine scan")
            )
            total = int(event["rays"]) if stage == "coarse" else None
            task = self._task(name, total)
            self._current = name
            if event.get("done_rays"):
                self.progress.advance(task, int(event["done_rays"]))
        elif kind == "block" and self._current is not None:
            self.progress.advance(self._tasks[self._current], int(event["rays"]))
        elif kind == "stage_summary" and event.get("stage") == "selecting_rois":
            name = f"fine scan L{event['level']}"
            self._task(name, int(event["rays"]))
        elif kind == "paused":
            self.progress.stop()
        elif kind == "resumed":
            self.progress.start()
        elif kind == "retry":
            self.console.print(f"[yellow]retrying {event['what']}: {event['error']}[/yellow]")
