"""Serving an emulated device over a pseudo-terminal or TCP on 127.0.0.1.

Both servers run one client at a time and accept the next one after a client goes away or the
link is cut by a fault, while the device keeps its state (a head unplugged and plugged back in).

- **pty**: ``pty.openpty()``, raw mode on both sides; the server holds only the master, the
  client opens the slave path (:attr:`PtyServer.url`) with pyserial. A real serial line only
  works when both ends agree on the baud rate, so the server compares the slave's baud rate
  (set by the client through termios) with the device's: on a mismatch the device hears nothing
  and the client reads garbage, until they agree (``check_baud=False`` turns this off). A link
  cut makes the device deaf and mute until the client closes the port and opens it again, or
  ``outage_s`` (2 s) has passed, whichever comes first.
- **TCP**: ``socket://127.0.0.1:PORT`` for pyserial; port 0 picks a free port and
  :attr:`TcpServer.url` names the real one. A link cut closes the connection. While a client
  is served, another one that connects gets :data:`BUSY_LINE` and is closed at once, as a
  serial port's exclusive lock refuses a second program (and as ser2net says "Port already in
  use"), instead of waiting unseen in the listen queue.

Without ``realtime`` every byte goes out as fast as the client reads; with it, bytes are paced
to the baud rate and replies wait for the device time their command took.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import pty
import select
import socket
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable

from sim_device.link import DeviceLink, Outgoing

log = logging.getLogger(__name__)

_POLL_S = 0.05
_REFUSE_LINGER_S = 0.5
"""Longest a refused client's bytes are read before its socket closes."""
_HIGH_WATER = 16384
_REALTIME_HIGH_WATER = 2048
"""A real head buffers about a row ahead of the line: an abort then takes effect soon."""
_SLICE = 256
_READ_CHUNK = 65536
BUSY_LINE = b"Port already in use: another host is connected to this sim-device head\r\n"
"""What a second TCP client reads before its connection is closed (not a reply line)."""

_BAUD_CONSTANTS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (
        300,
        600,
        1200,
        2400,
        4800,
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        576000,
        921600,
        1000000,
        1500000,
        2000000,
    )
    if hasattr(termios, f"B{rate}")
}


def _drain(sock: socket.socket, limit_s: float) -> None:
    """Read and drop what ``sock`` receives until its peer closes or ``limit_s`` passes."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        try:
            if not sock.recv(4096):
                return
        except TimeoutError:
            continue
        except OSError:
            return


class _Outbox:
    """Bytes waiting to go out, each slice released at its own time (delay, pacing)."""

    def __init__(self, link: DeviceLink) -> None:
        self.link = link
        self._slices: deque[tuple[float, bytes, int]] = deque()
        self._free_at = 0.0  # when the line is free again
        self._done_at = 0.0  # when the device has finished what it was asked so far
        self.size = 0
        self.drop_after = False

    def add(self, out: Outgoing) -> None:
        if out.drop_link:
            self.drop_after = True
        # The device works through requests one after another (holds add up) while the line
        # sends what it finished before: acquisition and transmission overlap.
        self._done_at = max(time.monotonic(), self._done_at) + out.hold_s
        start = max(self._done_at, self._free_at)
        if not out.data:
            return
        pace = self.link.realtime
        for i in range(0, len(out.data), _SLICE):
            piece = out.data[i : i + _SLICE]
            self._slices.append((start, piece, out.baud))
            if pace:
                start += self.link.wire_seconds(len(piece), out.baud)
        self._free_at = start
        self.size += len(out.data)

    def ready(self) -> bytes:
        """Slices due now, joined."""
        now = time.monotonic()
        parts: list[bytes] = []
        while self._slices and self._slices[0][0] <= now:
            parts.append(self._slices.popleft()[1])
        return b"".join(parts)

    def baud_of_next(self) -> int | None:
        return self._slices[0][2] if self._slices else None

    def unsend(self, data: bytes) -> None:
        """Put back what the OS did not take."""
        if data:
            self._slices.appendleft((0.0, data, self.link.baud))

    def sent(self, n: int) -> None:
        self.size -= n

    def wait_s(self) -> float:
        """How long until the next slice is due (the poll timeout)."""
        if not self._slices:
            return _POLL_S
        return min(max(self._slices[0][0] - time.monotonic(), 0.0), _POLL_S)

    @property
    def due(self) -> bool:
        """Whether a slice may go out now."""
        return bool(self._slices) and self._slices[0][0] <= time.monotonic()

    @property
    def empty(self) -> bool:
        return not self._slices


def _serve_connection(
    link: DeviceLink,
    fd: int,
    read: Callable[[], bytes | None],
    write: Callable[[bytes], int],
    stop: threading.Event,
    host_baud: Callable[[], int | None] = lambda: None,
    between: Callable[[], None] = lambda: None,
) -> str:
    """Serve one client on ``fd`` until it leaves, the link is cut or ``stop`` is set.

    ``read`` returns None when nothing is there and ``b""`` when the client has gone;
    ``between`` runs once per turn (the TCP server refuses other clients there). Returns
    ``"closed"``, ``"dropped"`` or ``"stopped"``.
    """
    box = _Outbox(link)
    high_water = _REALTIME_HIGH_WATER if link.realtime else _HIGH_WATER
    poller = select.poll()
    while not stop.is_set():
        between()
        if link.streaming and box.size < high_water and not box.drop_after:
            box.add(link.pump())
        # Ask for POLLOUT only when a slice is due: else a paced stream would spin.
        mask = select.POLLIN | (select.POLLOUT if box.due else 0)
        poller.register(fd, mask)
        busy = link.streaming and box.size < high_water
        timeout_s = 0.0 if busy else box.wait_s()
        events = poller.poll(timeout_s * 1000.0)
        flags = events[0][1] if events else 0
        if flags & select.POLLIN:
            data = read()
            if data == b"":
                return "closed"
            if data and _bauds_agree(host_baud(), link.baud):
                box.add(link.receive(data))
        elif flags & (select.POLLHUP | select.POLLERR | select.POLLNVAL):
            return "closed"
        if not _flush(box, write, host_baud()):
            return "closed"
        if box.drop_after and box.empty:
            return "dropped"
    return "stopped"


def _flush(box: _Outbox, write: Callable[[bytes], int], host_baud: int | None) -> bool:
    """Write what is due; False if the client went away."""
    baud = box.baud_of_next()
    data = box.ready()
    if not data:
        return True
    if baud is not None and not _bauds_agree(host_baud, baud):
        data = _misframed(data)
    try:
        n = write(data)
    except BlockingIOError:
        n = 0
    except OSError:
        return False
    box.sent(n)
    box.unsend(data[n:])
    return True


def _bauds_agree(host: int | None, device: int) -> bool:
    return host is None or host == device


def _misframed(data: bytes) -> bytes:
    """What a UART at the wrong baud rate makes of ``data``: garbage of the same length."""
    return bytes(((b * 37) ^ 0xA5) & 0xFF for b in data)


class TcpServer:
    """The device on ``socket://127.0.0.1:PORT``, one client at a time."""

    def __init__(self, link: DeviceLink, host: str = "127.0.0.1", port: int = 0) -> None:
        self.link = link
        self._sock = socket.create_server((host, port), backlog=4)
        self._sock.settimeout(_POLL_S)
        self.host, self.port = self._sock.getsockname()[:2]

    @property
    def url(self) -> str:
        """The pyserial URL of this server (with the real port)."""
        return f"socket://{self.host}:{self.port}"

    def serve_forever(self, stop: threading.Event) -> None:
        """Accept and serve clients until ``stop`` is set."""
        try:
            while not stop.is_set():
                client = self._accept()
                if client is None:
                    _run_dark(self.link)
                    continue
                self._serve(client, stop)
        finally:
            self._sock.close()

    def _accept(self) -> socket.socket | None:
        try:
            client, _ = self._sock.accept()
        except TimeoutError:
            return None
        except OSError as err:
            if err.errno in (errno.EBADF, errno.EINVAL):
                raise
            return None
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return client

    def _serve(self, client: socket.socket, stop: threading.Event) -> None:
        self.link.connect()

        def read() -> bytes | None:
            try:
                return client.recv(_READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:
                return b""

        log.info("client connected to %s", self.url)
        try:
            reason = _serve_connection(
                self.link, client.fileno(), read, client.send, stop, between=self._refuse_others
            )
            _log_end(self.url, reason)
        finally:
            self.link.disconnect()
            with contextlib.suppress(OSError):
                client.shutdown(socket.SHUT_RDWR)
            client.close()

    def _refuse_others(self) -> None:
        """Tell every client waiting to connect that the head is taken, and close it."""
        while select.select([self._sock], [], [], 0)[0]:
            try:
                other, _ = self._sock.accept()
            except OSError:
                return
            log.warning("refused a second client on %s: one host at a time", self.url)
            with contextlib.suppress(OSError):
                other.settimeout(_POLL_S)
                other.sendall(BUSY_LINE)
                # Half-close, then read what the client sent: closing with its query unread
                # would reset the connection, and a reset can drop BUSY_LINE before the client
                # reads it (it then sees a lost link instead of the reason).
                other.shutdown(socket.SHUT_WR)
                _drain(other, _REFUSE_LINGER_S)
            other.close()

    def close(self) -> None:
        """Stop listening (``serve_forever`` closes the socket itself on exit)."""
        with contextlib.suppress(OSError):
            self._sock.close()


class PtyServer:
    """The device on a pseudo-terminal; :attr:`url` is the slave path to open with pyserial."""

    def __init__(self, link: DeviceLink, *, check_baud: bool = True, outage_s: float = 2.0) -> None:
        self.link = link
        self.check_baud = check_baud
        self.outage_s = outage_s
        self._master, slave = pty.openpty()
        tty.setraw(self._master)
        tty.setraw(slave)
        self.url = os.ttyname(slave)
        # Holding the slave open would hide the client's hang-up from us.
        os.close(slave)
        os.set_blocking(self._master, False)

    def serve_forever(self, stop: threading.Event) -> None:
        """Serve clients until ``stop`` is set, then release the pty."""
        try:
            while not stop.is_set():
                if not self._wait_for_client(stop):
                    break
                self.link.connect()
                log.info("client opened %s", self.url)
                reason = _serve_connection(
                    self.link, self._master, self._read, self._write, stop, self._host_baud
                )
                self.link.disconnect()
                _log_end(self.url, reason)
                if reason == "dropped":
                    self._stay_dark_until_hangup(stop)
        finally:
            self.close()

    def close(self) -> None:
        """Release the pty (idempotent)."""
        if self._master >= 0:
            with contextlib.suppress(OSError):
                os.close(self._master)
            self._master = -1

    def _client_present(self) -> bool:
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        events = poller.poll(0)
        return not (events and events[0][1] & select.POLLHUP)

    def _wait_for_client(self, stop: threading.Event) -> bool:
        while not stop.is_set():
            if self._client_present():
                return True
            _run_dark(self.link)
            time.sleep(_POLL_S / 2)
        return False

    def _stay_dark_until_hangup(self, stop: threading.Event) -> None:
        """After a link cut: swallow everything until the client closes the port, or until
        ``outage_s`` has passed (the cable is back; a quick close-and-reopen may go unseen)."""
        back_at = time.monotonic() + self.outage_s
        while not stop.is_set() and self._client_present() and time.monotonic() < back_at:
            with contextlib.suppress(OSError):
                os.read(self._master, _READ_CHUNK)
            _run_dark(self.link)
            time.sleep(_POLL_S / 2)

    def _read(self) -> bytes | None:
        try:
            return os.read(self._master, _READ_CHUNK)
        except BlockingIOError:
            return None
        except OSError:
            return b""

    def _write(self, data: bytes) -> int:
        return os.write(self._master, data)

    def _host_baud(self) -> int | None:
        if not self.check_baud:
            return None
        try:
            speed = termios.tcgetattr(self._master)[5]
        except termios.error:
            return None
        return _BAUD_CONSTANTS.get(speed)


def _log_end(url: str, reason: str) -> None:
    if reason == "dropped":
        log.info("link to %s cut by fault injection; waiting for a reconnect", url)
    elif reason == "closed":
        log.info("client left %s; waiting for the next one", url)


def _run_dark(link: DeviceLink, budget_s: float = _POLL_S) -> None:
    """No client: a streaming device keeps streaming into the void (for ``budget_s`` at most)."""
    deadline = time.monotonic() + budget_s
    while link.streaming and time.monotonic() < deadline:
        out = link.pump()
        if link.realtime:
            time.sleep(min(out.hold_s, max(deadline - time.monotonic(), 0.0)))
