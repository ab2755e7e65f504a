"""What ``run``, ``resume`` and ``demo`` share: Ctrl-C handling, progress, the final report."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

from controller.errors import (
    ConfigError,
    InconsistentSessionError,
    RebuildNeedsTheHead,
    SessionAborted,
    SessionStorageError,
)
from controller.job import JobListener, ScanJob
from controller.progress import ProgressReporter
from controller.session import SessionOutcome, exit_code_for
from controller.session_keys import MERGED
from controller.session_result import empty_result
from controller.store_io import DamagedFileError
from drivers.errors import LimitError, ScannerError

Starter = Callable[..., SessionOutcome]
SIGTERM_CAUSE = "SIGTERM (the process was asked to stop: kill, a service manager)"


class OperatorInterrupts:
    """Ctrl-C once: pause at the next safe point and prompt; twice: abort at once."""

    def __init__(self) -> None:
        self.job: ScanJob | None = None
        self.count = 0

    def attach(self, job: ScanJob) -> None:
        """Remember the job the signals are for."""
        self.job = job

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.job is None:
            raise KeyboardInterrupt
        if self.count == 1:
            self.job.request_pause()
            print(
                "\nselscan: pausing at the next safe point (Ctrl-C again aborts)",
                file=sys.stderr,
                flush=True,
            )
            return
        self.job.request_abort("the operator (Ctrl-C)")
        raise KeyboardInterrupt

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Job listener: after a pause ends, by any prompt (the terminal's or the console's),
        the next Ctrl-C pauses again instead of aborting."""
        if event.get("kind") == "resumed":
            self.count = 0

    def terminate(self, signum: int, frame: FrameType | None) -> None:
        """SIGTERM: abort at once, making the head safe; the message says it was SIGTERM."""
        if self.job is not None:
            self.job.request_abort(SIGTERM_CAUSE)
        raise KeyboardInterrupt

    def prompt(self) -> bool:
        """Ask the operator; True resumes. End of input or 'a' aborts."""
        print(
            "selscan: paused; the head is halted and the laser off. Press Enter to resume, "
            "or type 'a' and Enter to abort.",
            file=sys.stderr,
            flush=True,
        )
        line = sys.stdin.readline()
        self.count = 0
        return bool(line) and line.strip().lower() not in ("a", "abort", "q", "quit")


class EstimatePrinter:
    """Prints each stage's estimate to stderr before the stage moves the head."""

    def __init__(self, command: str) -> None:
        self.command = command

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Print ``estimate`` events."""
        if event.get("kind") == "estimate":
            print(f"selscan {self.command}: {event['summary']}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def sigint_handler(handler: OperatorInterrupts) -> Iterator[None]:
    """Install ``handler`` for SIGINT, and an abort for SIGTERM, for the duration of the block.

    SIGTERM (``kill``, a service manager stopping us) aborts like Ctrl-C twice, so the head is
    halted and the laser switched off before the process ends.
    """
    previous = signal.signal(signal.SIGINT, handler)
    previous_term = signal.signal(signal.SIGTERM, handler.terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)


def _human_report(result: dict[str, Any]) -> None:
    print(f"session     {result['session_dir']}")
    print(f"state       {result['state']}")
    print(
        f"points      {result['points_coarse']} coarse + {result['points_fine']} fine = "
        f"{result['points_total']} ({result['rois']} ROIs, {result['levels']} level(s))"
    )
    print(
        f"time        {result['device_seconds']:.1f} s on the device, "
        f"{result['wall_seconds']:.1f} s wall"
    )
    if result["merged"]:
        print(f"merged      {result['merged']}")


def execute(command: str, starter: Starter, json_output: bool, **kwargs: Any) -> int:
    """Run a session through ``starter`` with operator controls, then report it."""
    interrupts = OperatorInterrupts()
    listeners: list[JobListener] = [interrupts]
    reporter = None
    if ProgressReporter.wanted(json_output):
        reporter = ProgressReporter()
        listeners.append(reporter)

    def on_job(job: ScanJob) -> None:
        interrupts.attach(job)
        if reporter is not None:
            reporter.follow(job)

    try:
        with sigint_handler(interrupts), reporter or contextlib.nullcontext():
            outcome = starter(
                listeners=listeners,
                pause_prompt=interrupts.prompt,
                on_job=on_job,
                **kwargs,
            )
    except (ConfigError, SessionStorageError, RebuildNeedsTheHead) as err:
        if json_output:
            print(json.dumps(empty_result()))
        print(f"selscan {command}: error: {err}", file=sys.stderr)
        return int(exit_code_for(err))
    if json_output:
        print(json.dumps(outcome.result))
    else:
        _human_report(outcome.result)
    where = outcome.result["session_dir"]
    if outcome.nothing_to_do and outcome.error is None:
        print(
            f"selscan {command}: {where} is done: nothing to resume (its merged model is "
            f"{outcome.result['merged']}; `selscan resume {where} --rebuild` remakes it from "
            "the stored rasters)",
            file=sys.stderr,
        )
    if outcome.error is not None:
        print(f"selscan {command}: {outcome.state}: {outcome.error}", file=sys.stderr)
        advice = next_step(outcome.error, where, _device_url(outcome))
        if advice is not None:
            print(f"selscan {command}: {advice}", file=sys.stderr)
    return int(outcome.exit_code)


def _device_url(outcome: SessionOutcome) -> str:
    """The URL the session's driver used, as its manifest records it ("URL" if unknown)."""
    try:
        url = outcome.store.read_manifest().get("config", {}).get("driver", {}).get("url")
    except SessionStorageError:
        url = None
    return url if isinstance(url, str) and url else "URL"


def next_step(error: BaseException, where: str, device_url: str) -> str | None:
    """What to do after a session stopped on ``error``, or None when its message says it.

    Resuming is advised only where it can help: after an abort, a device fault (with the
    head's URL, which may have changed), a disk that could not be written. A configuration
    error (a changed config, another head, a window that misses the object) names its own
    fix, and a session whose files contradict each other cannot be resumed into shape.
    """
    kept = f"everything acquired is kept in {where}"
    if isinstance(error, ConfigError):
        return None
    if isinstance(error, SessionAborted | KeyboardInterrupt):
        return f"{kept}; continue with `selscan resume {where}`"
    if isinstance(error, LimitError):
        return (
            f"{kept}; the session asked for a pose beyond the head's limits, which resuming "
            f"would ask again: please report it, with {where}/events.jsonl"
        )
    if isinstance(error, ScannerError):
        return (
            f"{kept}; once the head answers again, continue with "
            f"`selscan resume {where} --device {device_url}` (give the URL it answers at now, "
            "if that changed)"
        )
    if isinstance(error, RebuildNeedsTheHead):
        return None
    if isinstance(error, DamagedFileError) and error.path.name == MERGED:
        return (
            f"{kept}; rebuild the merged model from the stored rasters with "
            f"`selscan resume {where} --rebuild` (no head needed)"
        )
    if isinstance(error, DamagedFileError | InconsistentSessionError):
        return (
            f"{kept}, but resuming cannot repair this: restore the named file from a backup "
            f"(or move it out of {where}), or start a new session with `selscan run`"
        )
    if isinstance(error, SessionStorageError | OSError):
        return (
            f"{kept}; make room on its disk (or make it writable), then continue with "
            f"`selscan resume {where}`"
        )
    return (
        f"{kept}; this is a bug in selscan: please report it with {where}/events.jsonl, and "
        f"try `selscan resume {where}`"
    )
