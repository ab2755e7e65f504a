"""What every transport serves: one sans-I/O device behind its fault injector.

A device (the pan-tilt head or the LWNX rangefinder) turns bytes in into reply units out
(a reply line or a binary frame each) and, while it streams a raster, yields more units from
:meth:`SerialDevice.pump`. :class:`DeviceLink` adds what happens on the wire: faults, the reply
delay and, with ``realtime``, the time the head's motion and measurements take. The pty, TCP
and in-process ``scansim://`` transports all sit on top of it, so they behave alike.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Protocol

from sim_device.faults import FaultInjector

BITS_PER_BYTE = 10
"""8N1 on the wire: a start bit, eight data bits, a stop bit."""


class SerialDevice(Protocol):
    """A byte-level device model: the emulator's firmware, without any I/O."""

    @property
    def baud(self) -> int:
        """The baud rate the device's UART runs at now."""
        ...

    @property
    def device_seconds(self) -> float:
        """The device clock: motion and measurement time since power-up."""
        ...

    @property
    def streaming(self) -> bool:
        """Whether :meth:`pump` has more output to give without any input."""
        ...

    def receive(self, data: bytes) -> list[bytes]:
        """Feed bytes from the host; return the reply units to send."""
        ...

    def pump(self) -> list[bytes]:
        """The next units of a running stream (one raster row, say)."""
        ...

    def link_lost(self) -> None:
        """The link went down: forget half-received commands."""
        ...


@dataclass(frozen=True)
class Outgoing:
    """Bytes to send, when, and whether the link drops once they are out.

    ``hold_s`` is how long to wait before sending (reply delay plus, in realtime, the device
    time the request took); ``baud`` is the rate the device's UART sent them at.
    """

    data: bytes
    hold_s: float
    baud: int
    drop_link: bool = False


class DeviceLink:
    """A device as seen through the wire: faults and timing applied, thread-safe.

    Parameters
    ----------
    device : SerialDevice
        The device model.
    faults : FaultInjector, optional
        Link faults (corruption, drops, delay, link cuts); none by default.
    realtime : bool
        Hold replies for the device time the request took (motion, measurements).
    lock : threading.Lock, optional
        Shared with the other port of a two-port emulator, whose devices share a pose.
    """

    def __init__(
        self,
        device: SerialDevice,
        faults: FaultInjector | None = None,
        *,
        realtime: bool = False,
        lock: threading.Lock | None = None,
    ) -> None:
        self.device = device
        self.faults = faults or FaultInjector()
        self.realtime = realtime
        self.lock = lock or threading.Lock()

    @property
    def baud(self) -> int:
        """The device's baud rate now."""
        return self.device.baud

    @property
    def streaming(self) -> bool:
        """Whether the device has stream output waiting to be pumped."""
        with self.lock:
            return self.device.streaming

    def connect(self) -> None:
        """A client connected: arm the next link drop."""
        with self.lock:
            self.faults.new_connection()

    def disconnect(self) -> None:
        """The client went away, or the link was cut."""
        with self.lock:
            self.device.link_lost()

    def receive(self, data: bytes) -> Outgoing:
        """Bytes from the host in, what to send out."""
        with self.lock:
            return self._run(lambda: self.device.receive(data))

    def pump(self) -> Outgoing:
        """The next part of a running stream."""
        with self.lock:
            return self._run(self.device.pump)

    def _run(self, step: _Step) -> Outgoing:
        baud = self.device.baud
        before = self.device.device_seconds
        units = step()
        spent = max(self.device.device_seconds - before, 0.0)
        data, drop = self.faults.filter(units)
        hold = self.faults.delay_s + (spent if self.realtime else 0.0)
        if not units:
            hold = spent if self.realtime else 0.0
        return Outgoing(data, hold, baud, drop)

    def wire_seconds(self, n_bytes: int, baud: int | None = None) -> float:
        """Time ``n_bytes`` take on the wire at ``baud`` (default: the device's rate)."""
        return n_bytes * BITS_PER_BYTE / float(baud or self.device.baud)


class _Step(Protocol):
    def __call__(self) -> list[bytes]: ...
