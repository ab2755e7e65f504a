"""``scansim://``: a pyserial port wired in-process to an emulated head (no subprocess).

URL format::

    scansim://[NAME][?option=value[&option=value...]]

NAME (optional) names a shared head in a process-wide registry: every port opened with the same
NAME talks to the same device, so a driver can close the port and reopen it after a link drop
and find the head as it left it (options are read when the name is first opened; call
:func:`release` to forget it). Without a NAME every open builds a fresh head (a power-up).

Options (as the ``sim-device`` options of the same name):

=========================  =============================================================
``scene=NAME``             built-in scene (``door``, ``chair``, ``figurine``; default door)
``mesh=PATH``              a mesh file in scanner-frame metres instead of a scene
``seed=S``                 noise and fault seed (default 0)
``noise=MM[,PPM]``         range noise sigma; ``0`` is noise-free (default 0.5,100)
``corrupt=P``              garble each byte sent with probability P
``drop=P``                 drop each reply line / frame with probability P
``delay_ms=MS``            delay every reply
``link_drop_after_bytes``  ``N[,N...]``: the n-th connection drops after N bytes sent
``fail_command=CMD[:N]``   fault reply to CMD its first N times (repeatable)
``power_cycle_after_s=S``  power-cycle once the device clock passes S seconds
``realtime=1``             hold replies for the device time their command took, pace bytes
``baud_check=0``           accept any port baud rate (default: it must match the head's)
``ptu=1``                  play a plain PTU without the ``$`` laser extensions
``home=1``                 home for 1 s of wall time after power-up, answering ``E101``
=========================  =============================================================

Example: ``serial.serial_for_url("scansim://?scene=door&seed=1&noise=0", baudrate=115200,
timeout=1)``. ``read()`` honours the port timeout as ``loop://`` does. A head's UART runs at
115200 baud after power-up; like a real line, a port at another rate hears garbage (unless
``baud_check=0``), so open it at the head's rate and follow ``@(<baud>,0,F)`` changes.
"""

from __future__ import annotations

import threading
import time
import urllib.parse
from collections import deque
from dataclasses import dataclass
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from sim_device.device import FAULTABLE_COMMANDS
from sim_device.faults import (
    FaultConfig,
    check_command_names,
    parse_byte_counts,
    parse_fail_command,
)
from sim_device.link import DeviceLink, Outgoing
from sim_device.options import EmulatorOptions, build_scanner
from sim_device.rangefinder import NoiseModel

_HIGH_WATER = 65536
_REALTIME_HIGH_WATER = 2048  # a real head buffers about a row ahead of the line
_SLICE = 256
_SLEEP_S = 0.01


@dataclass(frozen=True)
class _Head:
    link: DeviceLink
    check_baud: bool


_REGISTRY: dict[str, _Head] = {}
_REGISTRY_LOCK = threading.Lock()


@dataclass(frozen=True)
class ScansimUrl:
    """A parsed ``scansim://`` URL."""

    name: str
    options: EmulatorOptions


def parse_url(url: str) -> ScansimUrl:
    """Parse a ``scansim://`` URL into a registry name and emulator options.

    Raises
    ------
    ValueError
        For another scheme, an unknown option or a bad value (the message names it).
    """
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "scansim":
        raise ValueError(f"expected a scansim:// URL, got {url!r}")
    query = urllib.parse.parse_qs(parts.query, keep_blank_values=True, strict_parsing=False)
    known = {
        "scene", "mesh", "seed", "noise", "corrupt", "drop", "delay_ms",
        "link_drop_after_bytes", "fail_command", "power_cycle_after_s", "realtime",
        "baud_check", "ptu", "home",
    }  # fmt: skip
    unknown = sorted(set(query) - known)
    if unknown:
        raise ValueError(f"unknown scansim option(s) {unknown}; known: {sorted(known)}")

    def one(key: str) -> str | None:
        values = query.get(key)
        return values[-1] if values else None

    seed = int(one("seed") or 0)
    fails = dict(parse_fail_command(v) for v in query.get("fail_command", []))
    check_command_names(fails, FAULTABLE_COMMANDS)
    cycle = one("power_cycle_after_s")
    faults = FaultConfig(
        seed=seed,
        corrupt_p=float(one("corrupt") or 0.0),
        drop_p=float(one("drop") or 0.0),
        delay_ms=float(one("delay_ms") or 0.0),
        link_drop_after_bytes=parse_byte_counts(query.get("link_drop_after_bytes", [])),
        fail_commands=fails,
        power_cycle_after_s=float(cycle) if cycle else None,
    )
    noise = one("noise")
    options = EmulatorOptions(
        scene=one("scene"),
        mesh=one("mesh"),
        seed=seed,
        noise=NoiseModel.parse(noise) if noise is not None else NoiseModel(),
        faults=faults,
        realtime=_flag(one("realtime"), False),
        check_baud=_flag(one("baud_check"), True),
        ptu_only=_flag(one("ptu"), False),
        home_at_power_up=_flag(one("home"), False),
    )
    return ScansimUrl(parts.netloc, options)


def _flag(text: str | None, default: bool) -> bool:
    if text is None:
        return default
    if text.lower() in ("1", "true", "yes", "on", ""):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected 0 or 1, got {text!r}")


def _open_head(url: str) -> _Head:
    """The device behind ``url``: the registered one for a NAME, else a new one."""
    parsed = parse_url(url)
    with _REGISTRY_LOCK:
        if parsed.name and parsed.name in _REGISTRY:
            return _REGISTRY[parsed.name]
        device = build_scanner(parsed.options)
        link = DeviceLink(device, device.faults, realtime=parsed.options.realtime)
        head = _Head(link, parsed.options.check_baud)
        if parsed.name:
            _REGISTRY[parsed.name] = head
        return head


def open_link(url: str) -> DeviceLink:
    """The :class:`DeviceLink` behind ``url`` (shared for a NAME), for tests and tools."""
    return _open_head(url).link


def release(name: str) -> None:
    """Forget the shared head called ``name`` (the next open builds a new one)."""
    with _REGISTRY_LOCK:
        _REGISTRY.pop(name, None)


class Serial(SerialBase):  # type: ignore[misc]
    """A serial port whose other end is an in-process emulated head."""

    BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
    is_open: bool

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._link: DeviceLink | None = None
        self._rx = bytearray()
        self._scheduled: deque[tuple[float, bytes, int]] = deque()
        self._free_at = 0.0
        self._done_at = 0.0
        self._dead = False
        self._drop_pending = False
        self._check_baud = True
        super().__init__(*args, **kwargs)

    # -------------------------------------------------------------- SerialBase API
    def open(self) -> None:
        """Connect to the head named by the URL (building it if need be)."""
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        try:
            head = _open_head(self._port)
        except ValueError as err:
            raise SerialException(f"{self._port}: {err}") from err
        link = head.link
        self._link = link
        self._check_baud = head.check_baud
        self._rx.clear()
        self._scheduled.clear()
        self._dead = False
        self._drop_pending = False
        boot = getattr(link.device, "take_boot_output", None)
        link.connect()
        if boot is not None:
            self._schedule(Outgoing(b"".join(boot()), 0.0, link.baud))
        self._reconfigure_port()
        self.is_open = True
        # As on POSIX, opening a port flushes what arrived before (the banner, often).
        self.reset_input_buffer()

    def close(self) -> None:
        """Disconnect; the head (if named) keeps its state for the next open."""
        if self.is_open and self._link is not None:
            self._link.disconnect()
        self.is_open = False
        self._link = None

    def _reconfigure_port(self) -> None:
        if not isinstance(self._baudrate, int) or self._baudrate <= 0:
            raise ValueError(f"invalid baudrate: {self._baudrate!r}")

    @property
    def in_waiting(self) -> int:
        """Bytes that have arrived and wait to be read."""
        self._service()
        return len(self._rx)

    @property
    def out_waiting(self) -> int:
        """Always 0: writes reach the head at once."""
        return 0

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes; waits at most the port timeout (forever if None).

        Raises
        ------
        SerialException
            Once the link has been cut and every byte sent before the cut has been read.
        """
        if not self.is_open:
            raise PortNotOpenError()
        timeout = self._timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self._service()
            if len(self._rx) >= size or timeout == 0:
                break
            if self._dead:
                if not self._rx:
                    self._live_link()  # raises: the link is gone
                break
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            wake = self._scheduled[0][0] if self._scheduled else now + _SLEEP_S * 10
            if deadline is not None:
                wake = min(wake, deadline)
            time.sleep(max(min(wake - now, _SLEEP_S * 10), 0.0005))
        data = bytes(self._rx[:size])
        del self._rx[:size]
        return data

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Hand ``data`` to the head; its replies arrive for later reads."""
        link = self._live_link()
        payload = bytes(data)
        if self._check_baud and self._baudrate != link.baud:
            return len(payload)  # a UART at the wrong rate hears only framing errors
        self._schedule(link.receive(payload))
        return len(payload)

    def reset_input_buffer(self) -> None:
        """Discard what has arrived (not what is still on its way)."""
        self._live_link()
        self._service()
        self._rx.clear()

    def reset_output_buffer(self) -> None:
        """Nothing waits in the output buffer."""

    def cancel_read(self) -> None:
        """Nothing to cancel: reads poll."""

    def cancel_write(self) -> None:
        """Nothing to cancel: writes do not block."""

    # ------------------------------------------------------------------ internals
    def _live_link(self) -> DeviceLink:
        if not self.is_open and self._link is None:
            raise PortNotOpenError()
        if self._dead or self._link is None:
            raise SerialException(
                "scansim: the link dropped (fault injection); close the port and reopen it"
            )
        return self._link

    def _schedule(self, out: Outgoing) -> None:
        if out.drop_link:
            self._drop_pending = True
        # The device works through requests one after another (holds add up) while the line
        # sends what it finished before: acquisition and transmission overlap.
        self._done_at = max(time.monotonic(), self._done_at) + out.hold_s
        start = max(self._done_at, self._free_at)
        link = self._link
        pace = link is not None and link.realtime
        for i in range(0, len(out.data), _SLICE):
            piece = out.data[i : i + _SLICE]
            if pace and link is not None:
                start += link.wire_seconds(len(piece), out.baud)  # available once received
            self._scheduled.append((start, piece, out.baud))
        if out.data:
            self._free_at = start

    def _service(self) -> None:
        """Move due bytes into the read buffer; keep a stream flowing; cut the link if due."""
        link = self._link
        if link is None or self._dead:
            return
        high_water = _REALTIME_HIGH_WATER if link.realtime else _HIGH_WATER
        while link.streaming and self._backlog() < high_water and not self._drop_due():
            self._schedule(link.pump())
        now = time.monotonic()
        while self._scheduled and self._scheduled[0][0] <= now:
            _, data, baud = self._scheduled.popleft()
            if self._check_baud and baud != self._baudrate:
                data = bytes(((b * 37) ^ 0xA5) & 0xFF for b in data)
            self._rx += data
        if self._drop_due() and not self._scheduled:
            self._dead = True
            self._drop_pending = False
            link.disconnect()

    def _drop_due(self) -> bool:
        return self._drop_pending

    def _backlog(self) -> int:
        return len(self._rx) + sum(len(d) for _, d, _ in self._scheduled)
