"""Ctrl-C handling: once pauses, twice aborts, and a pause that ends resets the count."""

from __future__ import annotations

import signal

import pytest

from controller.commands._session_cli import OperatorInterrupts


class RecordingJob:
    """Stands in for ScanJob: records what the handler asked of it."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def request_pause(self) -> None:
        self.calls.append("pause")

    def request_abort(self, cause: str = "the operator") -> None:
        self.calls.append(f"abort: {cause}")


def test_ctrl_c_twice_aborts() -> None:
    interrupts, job = OperatorInterrupts(), RecordingJob()
    interrupts.attach(job)  # type: ignore[arg-type]
    interrupts(signal.SIGINT, None)
    with pytest.raises(KeyboardInterrupt):
        interrupts(signal.SIGINT, None)
    assert job.calls == ["pause", "abort: the operator (Ctrl-C)"]


def test_a_pause_resumed_elsewhere_lets_the_next_ctrl_c_pause_again() -> None:
    """The console's Resume button ends the pause, not the terminal prompt: the count resets
    on the job's "resumed" event, whoever answered the pause."""
    interrupts, job = OperatorInterrupts(), RecordingJob()
    interrupts.attach(job)  # type: ignore[arg-type]
    interrupts(signal.SIGINT, None)
    interrupts.on_job_event({"kind": "resumed", "state": "fine_scanning"})
    interrupts(signal.SIGINT, None)
    assert job.calls == ["pause", "pause"]
