"""The host side of the ASCII command channel on a pyserial port.

One job: turn a command into its reply over a byte link, robustly. It owns the port boundary
(pyserial errors become :mod:`drivers.errors` here and nowhere else), reads in chunks into its
own buffers (never a byte per system call once data flows, on every transport), strips echoes,
routes unprompted ``!P``/``!T`` lines to an event queue, ignores noise (banner, verbose
chatter), applies a timeout per command and retries idempotent commands a bounded number of
times. The raster stream reads through :meth:`SerialLink.read_chunk` as well.
"""

from __future__ import annotations

import logging
import select
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import serial
from serial.urlhandler.protocol_socket import Serial as _SocketPort

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceFault,
    DeviceTimeoutError,
    LateReplyError,
    ProtocolError,
)

log = logging.getLogger(__name__)
T = TypeVar("T")

MAX_LINE_BYTES = 4096
# After a timeout, how many more timeouts to wait for the late reply before the next command:
# replies up to three timeouts late still pair with their own command.
LATE_REPLY_WAITS = 2.0


# Commands whose repetition cannot change the outcome (queries, absolute settings, waits).
IDEMPOTENT_OPS = frozenset(
    {"PP", "TP", "PS", "TS", "PA", "TA", "PB", "TB", "PU", "PL", "TU", "TL", "PR", "TR", "PN"}
    | {"PX", "TN"}
    | {"TX", "I", "S", "A", "H", "V", "F", "FT", "FV", "E", "EE", "ED", "L", "LE", "LD"}
    | {"$ID", "$LM", "$LO", "$LF", "$LQ", "$CK", "$RX", "$RQ"}
)


@dataclass(frozen=True)
class DeviceEvent:
    """Something the device reported unprompted: a limit hit or a fault.

    ``kind`` is ``"limit"`` or ``"laser_fault"`` (or ``"event<code>"`` for codes this host does
    not know); ``axis`` is ``"pan"``, ``"tilt"`` or ``""``; ``position`` is set for EVENT frames.
    """

    kind: str
    axis: str
    position: int | None = None
    scan_id: int | None = None
    at_s: float = field(default_factory=time.monotonic)


def event_from_limit(event: p.LimitEvent) -> DeviceEvent:
    """The :class:`DeviceEvent` of an ASCII ``!P``/``!T``."""
    return DeviceEvent("limit", "pan" if event.axis == "P" else "tilt")


def event_from_frame(frame: p.EventFrame) -> DeviceEvent:
    """The :class:`DeviceEvent` of an EVENT frame."""
    kinds = {int(p.EventCode.LIMIT): "limit", int(p.EventCode.LASER_FAULT): "laser_fault"}
    axes = {int(p.EventAxis.PAN): "pan", int(p.EventAxis.TILT): "tilt"}
    kind = kinds.get(frame.code, f"event{frame.code}")
    return DeviceEvent(kind, axes.get(frame.axis, ""), frame.position, frame.scan_id)


@dataclass(frozen=True)
class Timeouts:
    """Seconds allowed per class of command (docs/protocol.md section 7)."""

    query_s: float = 1.0
    move_margin_s: float = 2.0
    reset_s: float = 30.0
    frame_margin_s: float = 2.0
    drain_quiet_s: float = 0.05
    drain_max_s: float = 3.0
    write_s: float = 2.0
    poll_s: float = 0.02
    busy_poll_s: float = 0.25
    reconnect_s: float = 10.0


def open_port(url: str, baudrate: int, timeouts: Timeouts) -> serial.SerialBase:
    """Open ``url`` with :func:`serial.serial_for_url` (any pyserial URL or a device path).

    Raises
    ------
    DeviceConnectionError
        If pyserial cannot open it; the message names the URL and what to check.
    """
    # pyserial's rfc2217:// client refuses any write_timeout (NotImplementedError at open);
    # there the 5 s timeout of its own socket bounds a write instead.
    rfc2217 = url.lower().startswith("rfc2217://")
    try:
        # exclusive: an flock on a device node, so a second selscan (or any program that
        # locks, as pyserial's do) on the same port is refused instead of sharing the head.
        port: serial.SerialBase = serial.serial_for_url(
            url,
            baudrate=baudrate,
            timeout=timeouts.poll_s,
            write_timeout=None if rfc2217 else timeouts.write_s,
            exclusive=True,
        )
    except (serial.SerialException, OSError, ValueError) as err:
        if "exclusively lock" in str(err):
            raise DeviceConnectionError(
                f"{url} is in use by another program (it holds the port's lock): stop the "
                "other selscan or terminal program on it, or give another --device"
            ) from err
        raise DeviceConnectionError(
            f"cannot open {url!r}: {err}; check the device path or URL, that the head is "
            "powered and connected, and that no other program holds the port"
        ) from err
    return port


class _Socket(Protocol):
    """What :func:`_recv_chunk` needs of a socket (select needs ``fileno``)."""

    def fileno(self) -> int: ...

    def recv(self, size: int, /) -> bytes: ...


def _pyserial_socket(port: serial.SerialBase) -> _Socket | None:
    """The connected socket under a pyserial ``socket://`` port, or None for any other port.

    Only pyserial's own class qualifies (not a subclass, which may wrap its reads); the
    attribute is private to pyserial 3.x, so anything unexpected falls back to ``port.read``.
    """
    if type(port) is not _SocketPort:
        return None
    sock = getattr(port, "_socket", None)
    return sock if callable(getattr(sock, "recv", None)) else None


def _recv_chunk(sock: _Socket, timeout_s: float | None, limit: int) -> bytes:
    """One ``recv`` of up to ``limit`` bytes once ``sock`` is readable within ``timeout_s``.

    Raises
    ------
    serial.SerialException
        If the peer closed the connection (as pyserial's own ``read`` does).
    """
    ready, _, _ = select.select([sock], [], [], timeout_s)
    if not ready:
        return b""
    try:
        data = sock.recv(limit)
    except (BlockingIOError, InterruptedError):  # a spurious wake-up: nothing to read after all
        return b""
    if not data:
        raise serial.SerialException("socket disconnected")
    return data


class SerialLink:
    """Command/reply transactions and chunked reads on an open pyserial port."""

    def __init__(
        self,
        port: serial.SerialBase,
        timeouts: Timeouts | None = None,
        retries: int = 2,
        clock: Callable[[], float] = time.monotonic,
        events: deque[DeviceEvent] | None = None,
    ) -> None:
        self.port = port
        self.timeouts = timeouts or Timeouts()
        self.retries = retries
        self.events: deque[DeviceEvent] = deque(maxlen=10000) if events is None else events
        self.stale_replies = 0
        self.clock = clock
        self._buffer = bytearray()
        self.dropped_bytes = 0
        # Commands that timed out, oldest first, with when they were sent: the head answers
        # every command once and in order (docs/protocol.md 3.1), so the next reply lines
        # belong to these, not to whatever is sent next.
        self._owed: deque[tuple[str, float]] = deque()
        self.late_replies = 0
        self.replies_seen = 0  # reply lines heard on this link: has the head ever answered?
        self.last_noise: str | None = None  # the last line that was no reply (banner, garbage)
        self.received_bytes = 0
        self.last_late: tuple[str, float] | None = None  # (command, seconds after sending)
        try:
            if port.timeout != self.timeouts.poll_s:  # None would block, 0 would spin
                port.timeout = self.timeouts.poll_s
        except (serial.SerialException, OSError, ValueError) as err:
            raise DeviceConnectionError(f"cannot configure the port: {err}") from err

    def reopened(self, port: serial.SerialBase) -> SerialLink:
        """A link on ``port`` (a reopened one) with this link's timeouts, retries and events."""
        return SerialLink(port, self.timeouts, self.retries, self.clock, self.events)

    @property
    def port_name(self) -> str:
        """The port's URL or device path, for messages."""
        return str(getattr(self.port, "port", "") or "the port")

    @property
    def baudrate(self) -> int:
        """The port's current rate (0 if the port does not say)."""
        return int(self.port.baudrate or 0)

    def take_events(self) -> list[DeviceEvent]:
        """The unprompted events seen so far, removed from the queue."""
        taken = list(self.events)
        self.events.clear()
        return taken

    # ---------------------------------------------------------------- the port boundary

    def write(self, data: bytes) -> None:
        """Send ``data`` completely."""
        try:
            self.port.write(data)
            self.port.flush()
        except serial.SerialTimeoutException as err:
            raise DeviceTimeoutError(f"writing {data!r} to the port timed out: {err}") from err
        except (serial.SerialException, OSError, ValueError) as err:
            raise DeviceConnectionError(f"the link was lost while writing: {err}") from err

    def read_chunk(self, limit: int = 65536) -> bytes:
        """Up to ``limit`` bytes that are waiting, in one read once data flows.

        Waits up to the port's poll timeout for the first byte and returns ``b""`` if none came.
        pyserial's ``socket://`` port reports ``in_waiting`` as 0 or 1 (a select), so reading
        what it says is waiting would cost a system call per byte or two; that transport is
        read straight from its socket instead (:func:`_pyserial_socket`). Every other port
        class reports real counts and is read through its own ``read``.
        """
        try:
            sock = _pyserial_socket(self.port)
            if sock is not None:
                chunk = _recv_chunk(sock, self.port.timeout, limit)
                self.received_bytes += len(chunk)
                return chunk
            waiting = self.port.in_waiting
            data: bytes = self.port.read(max(1, min(waiting, limit)))
            if data:
                more = self.port.in_waiting
                if more:
                    data += self.port.read(min(more, limit))
        except (serial.SerialException, OSError, ValueError, TypeError) as err:
            raise DeviceConnectionError(f"the link was lost while reading: {err}") from err
        self.received_bytes += len(data)
        return data

    def set_baudrate(self, baud: int) -> None:
        """Change the port's rate (after the head was told to, with ``@(...)``)."""
        try:
            self.port.baudrate = baud
        except (serial.SerialException, OSError, ValueError) as err:
            raise DeviceConnectionError(f"the port cannot run at {baud} baud: {err}") from err

    def close(self) -> None:
        """Close the port; never raises."""
        try:
            self.port.close()
        except Exception as err:  # closing a dead port must not mask the real error
            log.debug("closing the port failed: %s", err)

    # ---------------------------------------------------------------- line handling

    def _pop_line(self) -> bytes | None:
        """The next complete line (CR LF stripped) from the raw buffer, if there is one."""
        end = self._buffer.find(b"\n")
        if end < 0:
            if len(self._buffer) > MAX_LINE_BYTES:  # garbage without line ends: stay bounded
                excess = len(self._buffer) - MAX_LINE_BYTES
                del self._buffer[:excess]
                self.dropped_bytes += excess
            return None
        line = bytes(self._buffer[:end]).rstrip(b"\r")
        del self._buffer[: end + 1]
        return line

    def take_pending(self) -> bytes:
        """Raw bytes read but not consumed as lines (e.g. the start of a binary stream)."""
        pending = bytes(self._buffer)
        self._buffer.clear()
        return pending

    def feed_back(self, data: bytes) -> None:
        """Return bytes read past the end of a binary stream to the line reader."""
        self._buffer += data

    def drain(self, quiet_s: float | None = None, max_s: float | None = None) -> int:
        """Read and discard input until the line is quiet; returns the bytes dropped.

        Limit events found in what is dropped still reach :attr:`events`.
        """
        quiet = self.timeouts.drain_quiet_s if quiet_s is None else quiet_s
        deadline = self.clock() + (self.timeouts.drain_max_s if max_s is None else max_s)
        dropped = 0
        last_data = self.clock()
        while self.clock() < deadline and self.clock() - last_data < quiet:
            data = self.read_chunk()
            if data:
                last_data = self.clock()
                self._buffer += data
            while (line := self._pop_line()) is not None:
                dropped += len(line) + 1
                parsed = p.parse_reply_line(line)
                self._note_events(parsed.events)
                if parsed.noise is not None:
                    self.last_noise = parsed.noise
                if parsed.reply is not None:
                    self._settle_owed()
        dropped += len(self.take_pending())
        self.dropped_bytes += dropped
        return dropped

    def _discard_stale(self) -> None:
        """Handle lines that arrived while nobody asked (events, late replies)."""
        try:
            waiting = self.port.in_waiting
        except (serial.SerialException, OSError, ValueError) as err:
            raise DeviceConnectionError(f"the link was lost: {err}") from err
        if waiting:
            self._buffer += self.read_chunk()
        while (line := self._pop_line()) is not None:
            parsed = p.parse_reply_line(line)
            self._note_events(parsed.events)
            if parsed.reply is not None and not self._settle_owed():
                self.stale_replies += 1
                log.info("discarding a stale reply %r", parsed.reply)

    def _settle_owed(self, *, taken: bool = False) -> bool:
        """Pair a reply line with the oldest timed-out command, if one is owed a reply.

        ``taken``: the reply is used as that command's answer (else it is dropped).
        """
        self.replies_seen += 1
        if not self._owed:
            return False
        command, sent_at = self._owed.popleft()
        late_s = self.clock() - sent_at
        self.late_replies += 1
        self.last_late = (command, late_s)
        what = "taken; the retry's reply is now due" if taken else "dropped as late"
        log.warning("the reply to %r came %.3g s after it was sent; %s", command, late_s, what)
        return True

    def resync(self, wait_s: float) -> int:
        """Before the next command: wait up to ``wait_s`` for the replies still owed, drop them.

        A line that is no reply (a garbled one) settles a debt too: the head sends one line
        per command. A reply owed longer than ``wait_s`` is taken as lost (a dropped line, a
        reset head) and forgotten, so one lost reply does not shift every later pairing.
        Returns how many were forgotten.
        """
        deadline = self.clock() + wait_s
        while self._owed and self.clock() < deadline:
            self._buffer += self.read_chunk()
            while self._owed and (line := self._pop_line()) is not None:
                parsed = p.parse_reply_line(line)
                self._note_events(parsed.events)
                if parsed.reply is not None or parsed.noise is not None:
                    self._settle_owed()
        forgotten = len(self._owed)
        if forgotten:
            log.info("forgetting %d replies that never came", forgotten)
            self._owed.clear()
        return forgotten

    def _note_events(self, events: tuple[p.LimitEvent, ...]) -> None:
        for event in events:
            self.events.append(event_from_limit(event))

    def read_reply(self, sent: bytes, timeout_s: float, *, keep_events: bool = True) -> p.Reply:
        """The next reply line, skipping echo, events and noise; raises on timeout.

        Reading stops right after the reply's line end, so binary frames that follow it stay
        in :meth:`take_pending`.
        """
        echo = sent.strip().decode("ascii", errors="replace").upper()
        deadline = self.clock() + timeout_s
        heard = 0  # bytes that came but made no reply: a wrong rate or another device
        while True:
            while (line := self._pop_line()) is not None:
                text = line.decode("ascii", errors="replace")
                if echo and text.upper().startswith(echo):
                    text = text[len(echo) :]
                parsed = p.parse_reply_line(text)
                if keep_events:
                    self._note_events(parsed.events)
                if parsed.reply is not None:
                    self.replies_seen += 1
                    return parsed.reply
                if parsed.noise is not None:
                    self.last_noise = parsed.noise
                    log.debug("ignoring device line %r", parsed.noise)
            if self.clock() >= deadline:
                command = sent.strip().decode(errors="replace")
                what = f"no reply to {command!r} within {timeout_s:.3g} s"
                if heard:
                    raise DeviceTimeoutError(
                        f"{what}, but {heard} bytes of something else came back: the port's "
                        f"baud rate ({self.port.baudrate}) is not the head's, or another "
                        "device answers on this port; check the driver's baudrate option "
                        "and the --device path"
                    )
                raise DeviceTimeoutError(
                    f"{what}; check the baud rate, cable and that the head is on"
                )
            chunk = self.read_chunk()
            heard += len(chunk)
            self._buffer += chunk

    # ---------------------------------------------------------------- transactions

    def exchange(
        self,
        command: p.AnyCommand,
        timeout_s: float | None = None,
        *,
        retry: bool | None = None,
        keep_events: bool = True,
    ) -> str:
        """Send ``command``, return the value of its ``*`` reply.

        Idempotent commands are retried up to :attr:`retries` times after a timeout, and
        while the head answers ``E101`` (busy homing, e.g. after power-up) for up to
        ``timeouts.reset_s``.

        Raises
        ------
        DeviceFault
            The device rejected the command (``! E<nnn>``); ``code`` carries the number.
        DeviceTimeoutError
            No reply, even after the retries.
        """
        data = p.encode_command(command)
        if retry is None:
            retry = isinstance(command, p.Command) and command.op in IDEMPOTENT_OPS
        attempts = 1 + (self.retries if retry else 0)
        timeout = self.timeouts.query_s if timeout_s is None else timeout_s
        busy_until = self.clock() + self.timeouts.reset_s
        failed = 0
        text = data.strip().decode("ascii", errors="replace")
        late_before = self.late_replies
        forgotten = self.resync(LATE_REPLY_WAITS * timeout)  # what earlier commands still owe
        while True:
            self._discard_stale()
            sent_at = self.clock()
            self.write(data)
            try:
                reply = self.read_reply(data, timeout, keep_events=keep_events)
            except DeviceTimeoutError as err:
                self._owed.append((text, sent_at))
                failed += 1
                # A head that has answered on this link may only be late: let its reply come
                # before asking again. One that never answered is asked again at once (a dead
                # head is reported as fast as before), its earlier attempts still owed.
                waits = self.replies_seen > 0
                if failed < attempts:
                    log.warning("no reply to %r, retrying (%d/%d)", data, failed, self.retries)
                    if waits:
                        forgotten += self.resync(LATE_REPLY_WAITS * timeout)
                    continue
                if waits:  # let a late reply in: it pairs with its own command, names the delay
                    self.resync(LATE_REPLY_WAITS * timeout)
                if self.late_replies > late_before:
                    raise self._late_error(text, timeout, failed) from err
                raise
            if self._owed:
                # Only this command's earlier attempts can be owed here: the reply answers the
                # oldest of them (one reply per command, in order), and this attempt's is due.
                self._settle_owed(taken=True)
                self._owed.append((text, sent_at))
            if forgotten:  # a reply later than the resync may still come: let it, then drop it
                self.drain(quiet_s=timeout, max_s=2 * timeout)
            if isinstance(reply, p.OkReply):
                return reply.value
            if not reply.message.isascii() or not reply.message.isprintable():
                # Line noise that happens to start with "!": the head's own lines are
                # printable ASCII (docs/protocol.md 1), so this is garbage, not a refusal.
                failed += 1
                if failed < attempts:
                    log.warning("garbled error reply %r to %r, asking again", reply.message, data)
                    self.drain(quiet_s=timeout, max_s=2 * timeout)
                    continue
                raise ProtocolError(
                    f"garbled reply to {text!r}: {'! ' + reply.message!r} (not the printable "
                    "ASCII the head sends): the link corrupts bytes; check the cable, the "
                    "baud rate and for electrical noise"
                )
            if reply.code == p.ErrorCode.BUSY_HOMING and retry and self.clock() < busy_until:
                log.info("the head is homing; asking again in %.2g s", self.timeouts.busy_poll_s)
                time.sleep(self.timeouts.busy_poll_s)
                continue
            raise DeviceFault(
                f"the head rejected {data.strip().decode()!r}: {reply.message}", reply.code
            )

    def _late_error(self, command: str, timeout_s: float, attempts: int) -> LateReplyError:
        late_s = self.last_late[1] if self.last_late else float("nan")
        return LateReplyError(
            f"the head answers, but late: its reply to {command!r} came {late_s:.2f} s after "
            f"the command, past the {timeout_s:.3g} s timeout ({attempts} attempts); late "
            "replies are dropped, never taken for the next command's. Check what slows the "
            "link or the head (a loaded terminal server or network, an emulator run with "
            "--delay-ms), or give the driver option query_timeout_s a value above the delay"
        )

    def query(self, command: p.Command, parse: Callable[[str], T]) -> T:
        """Send an idempotent ``command`` and parse its value, asking again if it is garbled.

        A reply that arrives but does not parse (a corrupted byte) is retried like a lost one.
        """
        for attempt in range(self.retries + 1):
            value = self.exchange(command)
            try:
                return parse(value)
            except ProtocolError:
                if attempt == self.retries:
                    raise
                log.warning("garbled reply %r to %s, asking again", value, command.op)
                # It may be a late reply to an earlier command: let the line go quiet for a
                # whole reply timeout so the next answer is this command's own.
                self.drain(quiet_s=self.timeouts.query_s, max_s=2 * self.timeouts.query_s)
        raise ProtocolError(f"no parsable reply to {command.op}")  # unreachable

    def query_int(self, op: str) -> int:
        """An integer query (``PP``, ``PN``, ...)."""
        return self.query(p.Command(op), lambda v: p.parse_int_value(v, op))

    def query_float(self, op: str) -> float:
        """A decimal query (``PR``, ``$CK``)."""
        return self.query(p.Command(op), lambda v: p.parse_float_value(v, op))
