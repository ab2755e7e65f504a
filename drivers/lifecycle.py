"""``with driver:`` for any scanner driver: open on entry, make safe and close on exit.

Every driver needs the same two methods of :class:`drivers.interface.ScannerDriver`; inherit
:class:`ContextManagedDriver` to get them (a third-party driver can too) instead of writing
them again. The driver supplies ``is_open``, ``open()``, ``safe_stop()`` and ``close()``. The
mixin also gives a driver that scans only stop-and-shoot at its own speeds its ``set_scan``.
"""

from __future__ import annotations

from types import TracebackType
from typing import Protocol, TypeVar

from drivers.errors import LimitError
from drivers.interface import STOP_AND_SHOOT, DeviceInfo, ScanSettings


class _Lifecycle(Protocol):
    """What the mixin needs of the driver it is mixed into."""

    @property
    def is_open(self) -> bool: ...

    def open(self) -> object: ...

    def safe_stop(self) -> None: ...

    def close(self) -> None: ...

    def identify(self) -> DeviceInfo: ...


_Driver = TypeVar("_Driver", bound=_Lifecycle)


class ContextManagedDriver:
    """Mixin: ``__enter__`` opens (unless already open), ``__exit__`` stops safely and closes.

    Leaving the block, normally or by an exception, halts the axes and switches the laser off
    (``safe_stop``, which must not raise) before the link closes, so a failed scan never
    leaves the head moving or the laser on. An exception in the block still propagates.
    """

    def __enter__(self: _Driver) -> _Driver:
        if not self.is_open:
            self.open()
        return self

    def __exit__(
        self: _Lifecycle,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.safe_stop()
        self.close()

    def set_scan(self: _Lifecycle, settings: ScanSettings) -> DeviceInfo:
        """The default for a driver that scans one way: stop-and-shoot at its own speeds.

        A driver that can sweep or change speeds overrides this (see the serial driver).

        Raises
        ------
        LimitError
            For continuous mode or a speed or acceleration, which this driver cannot set.
        """
        info = self.identify()
        if settings.mode != STOP_AND_SHOOT:
            raise LimitError(f"{info.model} scans stop-and-shoot only, not {settings.mode}")
        if settings.serpentine:
            raise LimitError(f"{info.model} does not scan rows backwards (serpentine)")
        if settings.speed_deg_s is not None or settings.accel_deg_s2 is not None:
            raise LimitError(f"{info.model} does not let selscan set its speed or acceleration")
        return info
