"""A pyserial port that plays a byte transcript (the pymeasure ``expected_protocol`` idea).

Each script entry is ``(request, reply)``: the driver must write exactly ``request`` next, and
then ``reply`` becomes readable (``None``: the device stays silent, as for a lost command).
Writing anything else fails at once; entries left over fail :meth:`ScriptedPort.assert_done`.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import serial

Script = Sequence[tuple[bytes, bytes | None]]


class ScriptMismatch(AssertionError):
    """The driver wrote bytes the transcript does not expect."""


class ScriptedPort(serial.SerialBase):
    """An open in-memory port that checks every written byte against a transcript."""

    def __init__(self, script: Script, *, initial: bytes = b"", poll_s: float = 0.002) -> None:
        super().__init__(port=None, timeout=poll_s)
        self._script = list(script)
        self._written = bytearray()
        self._rx = bytearray(initial)
        self.writes: list[bytes] = []
        self.reads = 0
        self.is_open = True
        self.port = "scripted://"

    def _reconfigure_port(self) -> None:
        """Nothing to configure in memory."""

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    @property
    def in_waiting(self) -> int:
        return len(self._rx)

    def read(self, size: int = 1) -> bytes:
        self.reads += 1
        if not self._rx:
            time.sleep(self.timeout or 0)
            return b""
        data = bytes(self._rx[:size])
        del self._rx[:size]
        return data

    def write(self, data: bytes | bytearray | memoryview) -> int:
        chunk = bytes(data)
        self.writes.append(chunk)
        self._written += chunk
        while self._script and self._written:
            expected, reply = self._script[0]
            if self._written[: len(expected)] != expected[: len(self._written)]:
                raise ScriptMismatch(
                    f"driver wrote {bytes(self._written)!r}, transcript expects {expected!r}"
                )
            if len(self._written) < len(expected):
                break
            del self._written[: len(expected)]
            self._script.pop(0)
            if reply is not None:
                self._rx += reply
        if self._written and not self._script:
            raise ScriptMismatch(f"driver wrote {bytes(self._written)!r} after the transcript")
        return len(chunk)

    def flush(self) -> None:
        """Writes are immediate."""

    def reset_input_buffer(self) -> None:
        self._rx.clear()

    def assert_done(self) -> None:
        """Fail if transcript entries were not played."""
        if self._script:
            raise AssertionError(f"unprocessed transcript entries remain: {self._script}")


class TimedPort(ScriptedPort):
    """A transcript whose replies become readable ``delay_s`` after their request."""

    def __init__(self, script: list[tuple[bytes, bytes | None, float]]) -> None:
        super().__init__([(request, None) for request, _, _ in script])
        self._later = [(reply, delay) for _, reply, delay in script]
        self._due: list[tuple[float, bytes]] = []

    def write(self, data: bytes | bytearray | memoryview) -> int:
        before = len(self._script)
        n = super().write(data)
        for _ in range(before - len(self._script)):
            reply, delay = self._later.pop(0)
            if reply is not None:
                self._due.append((time.monotonic() + delay, reply))
        return n

    def _release(self) -> None:
        now = time.monotonic()
        while self._due and self._due[0][0] <= now:
            self._rx += self._due.pop(0)[1]

    @property
    def in_waiting(self) -> int:
        self._release()
        return len(self._rx)

    def read(self, size: int = 1) -> bytes:
        self._release()
        return super().read(size)


@contextmanager
def expected_protocol(script: Script, **kwargs: object) -> Iterator[ScriptedPort]:
    """A :class:`ScriptedPort` that must have played its whole transcript at the end."""
    port = ScriptedPort(script, **kwargs)  # type: ignore[arg-type]
    yield port
    port.assert_done()
