"""Running rasters on the driver: each block stored as it arrives, device faults retried.

:class:`WindowRunner` is the only place the session calls the driver for measurements. A raster
continues from its first row not yet on disk, so a retry, a pause or a resumed session repeats
no stored row. Recoverable device faults (timeouts, protocol errors, a lost link, device fault
replies) are retried ``retry.max_attempts`` times without progress by :meth:`WindowRunner.retry`,
which also retries the connection; a raster that moved on since its last fault starts counting
again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any, Protocol, TypeVar

import numpy as np

from controller.config import RetryConfig
from controller.session_keys import RasterKey
from controller.store import RasterData, SessionStore
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    DeviceTimeoutError,
    LimitError,
    ProtocolError,
)
from drivers.interface import ScannerDriver, ScanSettings
from selscan.windows import ScanWindow

RECOVERABLE: tuple[type[Exception], ...] = (
    DeviceTimeoutError,
    ProtocolError,
    DeviceConnectionError,
    DeviceFault,
)
T = TypeVar("T")


class Emit(Protocol):
    """Sends one job event (:meth:`controller.job.ScanJob.emit`)."""

    def __call__(self, kind: str, **fields: Any) -> None:
        """Send the event ``kind`` with ``fields``."""
        ...


class WindowRunner:
    """Acquires rasters into the store on one driver, retrying recoverable faults.

    ``safe_point`` is called before every attempt (it pauses or aborts the session by raising);
    ``stop_requested`` is polled between blocks and ends a stream early, at a stored block.
    ``scan`` (the stage's settings, set by the job) is applied again after a reopened link: the
    head may have been power-cycled back to its own speeds.
    """

    def __init__(
        self,
        driver: ScannerDriver,
        store: SessionStore,
        retry: RetryConfig,
        *,
        emit: Emit,
        safe_point: Callable[[], None],
        stop_requested: Callable[[], bool],
        sleep: Callable[[float], None],
    ) -> None:
        self.driver = driver
        self.store = store
        self.retry_config = retry
        self.emit = emit
        self.safe_point = safe_point
        self.stop_requested = stop_requested
        self.sleep = sleep
        self.next_row = 0
        self.scan: ScanSettings | None = None
        self.link_down: DeviceConnectionError | None = None
        """The fault that took the link down while reopening it keeps failing (else None)."""

    def retry(
        self,
        what: str,
        action: Callable[[], T],
        *,
        done: Callable[[T], bool] = lambda _: True,
        progress: Callable[[], int] | None = None,
    ) -> T:
        """Call ``action`` until ``done`` accepts its result, retrying recoverable faults.

        With ``progress``, a fault after progress counts as the first attempt again, and the
        retry event names the row reached.

        While the link is down (a reconnect failed), each attempt first reopens it.

        Raises
        ------
        LimitError
            At once (a pose outside the travel limits does not get better by retrying).
        Exception
            The last recoverable fault, once ``max_attempts`` attempts made no progress; when
            the link never came back, the fault that took it down (it names the link, the
            reconnect time and the system's reason) rather than the failed reopening.
        """
        attempts = 0
        while True:
            self.safe_point()
            start = progress() if progress is not None else 0
            try:
                if self.link_down is not None:
                    self._reopen()
                result = action()
            except LimitError:
                raise
            except RECOVERABLE as err:
                moved = progress is not None and progress() > start
                attempts = 1 if moved else attempts + 1
                if attempts >= self.retry_config.max_attempts:
                    self.emit("retry_exhausted", what=what, error=str(err), attempts=attempts)
                    if self.link_down is not None and self.link_down is not err:
                        raise self._lost_link(self.link_down, err) from err
                    raise
                row = {} if progress is None else {"row": progress()}
                self.emit("retry", what=what, error=str(err), attempt=attempts, **row)
                self._recover(err)
                self.sleep(self.retry_config.backoff_s * attempts)
                continue
            if done(result):
                return result

    @staticmethod
    def _lost_link(lost: DeviceConnectionError, reopening: Exception) -> DeviceConnectionError:
        """The fault to report when the link went down and never came back.

        The driver's own message names the link and, when it tried to reconnect itself, for
        how long and why that failed; otherwise the runner's failed reopening is added.
        """
        if "reconnect" in str(lost) or str(lost) == str(reopening):
            return lost
        return DeviceConnectionError(f"{lost}, and reopening the link failed: {reopening}")

    def _reopen(self) -> None:
        """Open the lost link again, with the stage's scan settings (a power-cycled head is back
        at its own speeds)."""
        self.driver.open()
        if self.scan is not None:
            self.driver.set_scan(self.scan)
        self.link_down = None

    def _recover(self, err: Exception) -> None:
        try:
            self.driver.abort()
            if isinstance(err, DeviceConnectionError) and self.link_down is None:
                self.driver.close()
                self.link_down = err  # until it reopens; else the next attempt reopens it
                self._reopen()
        except RECOVERABLE as again:
            self.emit("recover_failed", error=str(again))

    def run(self, key: RasterKey, window: ScanWindow, stage: str) -> RasterData:
        """Acquire (or finish) one raster, storing each block as it arrives.

        Damaged files of the raster are first moved into ``quarantine/`` and their rows
        scanned again (:meth:`~controller.store.SessionStore.set_aside_damaged`).
        """
        for aside in self.store.set_aside_damaged(key):
            self.emit(
                "quarantined",
                path=str(aside.path),
                moved_to=str(aside.moved_to),
                reason=aside.reason,
            )
        self.store.begin_raster(key, window)
        data = self.store.read_raster(key)
        self.emit(
            "raster_begin",
            key=key.name,
            stage=stage,
            rows=window.n_lines,
            rays=window.n_points,
            done_rows=data.next_row,
            done_rays=len(data),
            done_points=int(np.isfinite(data.range_m).sum()),
        )
        self.next_row = data.next_row
        if self.next_row < window.n_lines:
            self.retry(
                key.name,
                lambda: self._stream(key, window, self.next_row),
                done=lambda _: self.next_row >= window.n_lines,
                progress=lambda: self.next_row,
            )
        data = self.store.read_raster(key)
        self.emit("raster_end", key=key.name, stage=stage, rays=len(data), chunks=data.chunks)
        return data

    def _stream(self, key: RasterKey, window: ScanWindow, start_row: int) -> None:
        """Stream rows from ``start_row`` until done or a stop request, storing each block."""
        before = self.driver.device_seconds()
        blocks: Iterator[Any] = iter(self.driver.raster(window, start_row=start_row))
        try:
            for block in blocks:
                self.store.write_chunk(key, block)
                self.next_row = int(window.line_of(block.row, block.col).max()) + 1
                points = int(np.isfinite(block.range_m).sum())
                self.emit(
                    "block", key=key.name, rays=len(block), points=points, next_row=self.next_row
                )
                if self.stop_requested():
                    self.driver.abort()
                    break
        finally:
            close = getattr(blocks, "close", None)
            if close is not None:
                close()
        self.store.write_segment_time(key, start_row, self.driver.device_seconds() - before)
