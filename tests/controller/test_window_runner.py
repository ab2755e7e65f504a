"""The one retry helper of the session: attempts, progress, recovery and the events it sends."""

from __future__ import annotations

from typing import Any

import pytest

from controller.config import RetryConfig
from controller.store import SessionStore
from controller.window_runner import WindowRunner
from drivers.errors import DeviceConnectionError, DeviceTimeoutError, LimitError
from drivers.interface import CONTINUOUS, ScanSettings


class RecordingHead:
    """Counts the recovery calls the runner makes (no raster is run here)."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def abort(self) -> None:
        self.calls.append("abort")

    def close(self) -> None:
        self.calls.append("close")

    def open(self) -> None:
        self.calls.append("open")

    def set_scan(self, settings: ScanSettings) -> None:
        self.calls.append(f"set_scan {settings.mode}")


def runner(tmp_path, head: RecordingHead, events: list[dict[str, Any]], sleeps: list[float]):
    def emit(kind: str, **fields: Any) -> None:
        events.append({"kind": kind, **fields})

    return WindowRunner(
        head,  # type: ignore[arg-type]
        SessionStore.create(tmp_path / "s", {}),
        RetryConfig(max_attempts=3, backoff_s=0.5),
        emit=emit,
        safe_point=lambda: events.append({"kind": "safe_point"}),
        stop_requested=lambda: False,
        sleep=sleeps.append,
    )


def failing(errors: list[Exception], result: str = "ok"):
    def action() -> str:
        if errors:
            raise errors.pop(0)
        return result

    return action


def test_recoverable_faults_are_retried_with_growing_backoff_then_succeed(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    errors: list[Exception] = [DeviceTimeoutError("slow"), DeviceConnectionError("gone")]
    assert r.retry("connect", failing(errors)) == "ok"
    assert sleeps == [0.5, 1.0]
    assert head.calls == ["abort", "abort", "close", "open"]  # a lost link is reopened
    kinds = [e["kind"] for e in events]
    assert kinds == ["safe_point", "retry", "safe_point", "retry", "safe_point"]
    assert [e["attempt"] for e in events if e["kind"] == "retry"] == [1, 2]
    assert all("row" not in e for e in events)


def test_a_reopened_link_gets_the_stages_scan_settings_again(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    r.scan = ScanSettings(CONTINUOUS, True, 100.0, 200.0)
    errors: list[Exception] = [DeviceTimeoutError("slow"), DeviceConnectionError("gone")]
    assert r.retry("coarse", failing(errors)) == "ok"
    # A timeout keeps the link (and the head's settings); a reopened one may face a head
    # power-cycled back to its own speeds.
    assert head.calls == ["abort", "abort", "close", "open", "set_scan continuous"]


def test_the_last_attempt_raises_and_says_so(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    errors: list[Exception] = [DeviceTimeoutError(f"t{i}") for i in range(3)]
    with pytest.raises(DeviceTimeoutError, match="t2"):
        r.retry("connect", failing(errors))
    assert events[-1] == {
        "kind": "retry_exhausted",
        "what": "connect",
        "error": "t2",
        "attempts": 3,
    }
    assert len(sleeps) == 2


def test_a_limit_error_is_not_retried(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    with pytest.raises(LimitError):
        r.retry("connect", failing([LimitError("pan 99 deg")]))
    assert (head.calls, sleeps) == ([], [])


def test_progress_since_the_last_fault_starts_the_count_again(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    row = {"n": 0}

    def stream() -> int:
        row["n"] += 1  # every attempt stores one row, then the link times out
        if row["n"] < 6:
            raise DeviceTimeoutError(f"after row {row['n']}")
        return row["n"]

    # five faults in a row would exhaust three attempts, but each came after progress
    assert r.retry("L1-R0000-W000", stream, progress=lambda: row["n"]) == 6
    retries = [e for e in events if e["kind"] == "retry"]
    assert [(e["attempt"], e["row"]) for e in retries] == [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5)]


def test_done_repeats_the_action_until_it_says_finished(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    calls = iter(range(1, 10))
    assert r.retry("x", lambda: next(calls), done=lambda n: n >= 3) == 3
    assert [e["kind"] for e in events] == ["safe_point"] * 3


class DeadHead(RecordingHead):
    """A head whose link is gone: every reopening is refused."""

    def open(self) -> None:
        self.calls.append("open")
        raise DeviceConnectionError("cannot open 'socket://h:1': Connection refused")


def test_a_link_that_stays_down_is_reopened_first_and_named_at_the_end(tmp_path):
    """Issue 13, item 5: after a failed reconnect the next attempt reopens the link before
    calling the driver (not a stream on a closed driver: "the driver is not open"), and the
    error raised at the end is the one that took the link down."""
    head, events, sleeps = DeadHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    lost = DeviceConnectionError(
        "lost the link to socket://h:1 during a raster and could not reconnect within 10 s "
        "(cannot open 'socket://h:1': Connection refused)"
    )
    actions: list[str] = []

    def stream() -> str:
        actions.append("stream")
        raise lost

    with pytest.raises(DeviceConnectionError) as raised:
        r.retry("L1-R0000-W000", stream)
    assert raised.value is lost
    assert actions == ["stream"]  # never again on a closed link
    assert head.calls.count("open") == 3  # the recovery's, then one per attempt
    assert events[-1]["kind"] == "retry_exhausted"


def test_a_link_lost_outside_a_raster_names_the_loss_and_the_refused_reopening(tmp_path):
    head, events, sleeps = DeadHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    errors: list[Exception] = [DeviceConnectionError("the link was lost while reading")]
    with pytest.raises(DeviceConnectionError) as raised:
        r.retry("L1-R0000-W000", failing(errors))
    assert str(raised.value) == (
        "the link was lost while reading, and reopening the link failed: "
        "cannot open 'socket://h:1': Connection refused"
    )


def test_a_link_that_comes_back_is_used_again(tmp_path):
    head, events, sleeps = RecordingHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    opens = {"n": 0}

    def open_second_time() -> None:
        opens["n"] += 1
        head.calls.append("open")
        if opens["n"] == 1:
            raise DeviceConnectionError("refused")

    head.open = open_second_time  # type: ignore[method-assign]
    errors: list[Exception] = [DeviceConnectionError("lost")]
    assert r.retry("L1-R0000-W000", failing(errors)) == "ok"
    assert head.calls == ["abort", "close", "open", "open"]
    assert r.link_down is None


def test_a_head_that_never_answers_at_connect_is_named_once(tmp_path):
    head, events, sleeps = DeadHead(), [], []
    r = runner(tmp_path, head, events, sleeps)
    with pytest.raises(DeviceConnectionError) as raised:
        r.retry("connect", head.open)
    assert str(raised.value) == "cannot open 'socket://h:1': Connection refused"
