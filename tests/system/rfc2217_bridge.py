"""A minimal RFC 2217 port server for tests: a TCP socket bridged to a serial port.

pyserial ships its RFC 2217 server only as a script (``examples/rfc2217_server.py``), so this
is the same design, importable: :class:`serial.rfc2217.PortManager` does the Telnet and
RFC 2217 negotiation and applies the client's settings (baud rate, data bits, parity, purges,
control lines) to the real serial port; two loops copy the data, escaping 0xFF (Telnet IAC)
on the way out and filtering the Telnet commands out on the way in.

One client at a time, as a terminal server port: the serial port is opened when a client
connects and closed when it leaves, so the device behind it sees the line come and go. An
RFC 2217 client sends its baud rate and framing as it opens, so each starts from its own.

    with Rfc2217Bridge(emulator_pty_path) as bridge:  # bridge.url: "rfc2217://127.0.0.1:PORT"
        driver = create_driver("serial", bridge.url)
"""

from __future__ import annotations

import contextlib
import errno
import logging
import select
import socket
import threading
import time
from collections.abc import Iterator

import serial
import serial.rfc2217

log = logging.getLogger(__name__)

_POLL_S = 0.05  # how often the loops look at the stop flag
_MODEM_POLL_S = 0.5  # how often modem-line changes are sent to the client (the example: 1 s)


class ThreeWirePort(serial.Serial):
    """A serial port read as a three-wire line (RX, TX, ground): no modem lines.

    A pty has none: its modem-line ioctls fail with ENOTTY, which pyserial's own ``open``
    ignores for DTR and RTS but PortManager does not (it reads CTS, DSR, RI and CD when the
    client agrees to RFC 2217, and sets DTR and RTS when asked). Here the inputs read low,
    as on a three-wire cable, and the outputs go nowhere; a port with real lines keeps them.
    """

    def _update_dtr_state(self) -> None:
        with _no_modem_lines():
            super()._update_dtr_state()

    def _update_rts_state(self) -> None:
        with _no_modem_lines():
            super()._update_rts_state()

    cts = property(lambda self: self._modem_input("cts"))
    dsr = property(lambda self: self._modem_input("dsr"))
    ri = property(lambda self: self._modem_input("ri"))
    cd = property(lambda self: self._modem_input("cd"))

    def _modem_input(self, name: str) -> bool:
        with _no_modem_lines():
            return bool(getattr(super(), name))
        return False  # no such line: low


@contextlib.contextmanager
def _no_modem_lines() -> Iterator[None]:
    try:
        yield
    except OSError as err:
        if err.errno != errno.ENOTTY:
            raise


class _Connection:
    """The ``connection`` PortManager writes Telnet replies to: a locked ``sendall``."""

    def __init__(self, client: socket.socket) -> None:
        self._client = client
        self._lock = threading.Lock()

    def write(self, data: bytes) -> None:
        with self._lock:
            self._client.sendall(data)


class Rfc2217Bridge:
    """An RFC 2217 server on 127.0.0.1 for the serial port at ``device_path``.

    :attr:`url` is the ``rfc2217://`` URL of the listening socket (port 0 picks a free one).
    As a context manager it serves in a thread until the block ends; or run
    :meth:`serve_forever` in a thread of your own, which returns once ``stop`` is set.
    """

    def __init__(self, device_path: str, port: int = 0) -> None:
        self.device_path = device_path
        self.clients_served = 0
        self._listener = socket.create_server(("127.0.0.1", port))
        self._listener.settimeout(_POLL_S)
        self.url = f"rfc2217://127.0.0.1:{self._listener.getsockname()[1]}"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Rfc2217Bridge:
        """Serve in a daemon thread."""
        self._thread = threading.Thread(target=self.serve_forever, args=(self._stop,), daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop serving, join the thread and close the listening socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._listener.close()

    def serve_forever(self, stop: threading.Event) -> None:
        """Accept one client after the other and bridge each to the serial port."""
        try:
            while not stop.is_set():
                try:
                    client, _ = self._listener.accept()
                except TimeoutError:
                    continue
                with client:
                    client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self._bridge(client, stop)
                self.clients_served += 1
        finally:
            self._listener.close()

    def _bridge(self, client: socket.socket, stop: threading.Event) -> None:
        # timeout: the serial-to-socket loop must see ``done`` even when the line is silent.
        try:
            port = ThreeWirePort(self.device_path, timeout=_POLL_S)
        except serial.SerialException as err:
            log.warning("RFC 2217 bridge: cannot open %s: %s", self.device_path, err)
            return  # the client sees the connection close
        connection = _Connection(client)
        manager = serial.rfc2217.PortManager(port, connection)
        done = threading.Event()
        upstream = threading.Thread(
            target=self._serial_to_socket, args=(port, manager, connection, done), daemon=True
        )
        upstream.start()
        try:
            self._socket_to_serial(client, port, manager, stop, done)
        finally:
            done.set()
            upstream.join(timeout=5)
            port.close()

    @staticmethod
    def _socket_to_serial(
        client: socket.socket,
        port: serial.SerialBase,
        manager: serial.rfc2217.PortManager,
        stop: threading.Event,
        done: threading.Event,
    ) -> None:
        """Client bytes, Telnet commands filtered out (and answered), to the serial port."""
        while not (stop.is_set() or done.is_set()):
            readable, _, _ = select.select([client], [], [], _POLL_S)
            if not readable:
                continue
            try:
                data = client.recv(4096)
            except OSError:
                return
            if not data:
                return  # the client closed the connection
            try:
                port.write(b"".join(manager.filter(data)))
            except (OSError, serial.SerialException) as err:
                log.info("RFC 2217 bridge to %s ended: %s", port.name, err)
                return

    @staticmethod
    def _serial_to_socket(
        port: serial.SerialBase,
        manager: serial.rfc2217.PortManager,
        connection: _Connection,
        done: threading.Event,
    ) -> None:
        """Serial bytes, 0xFF doubled, to the client; modem-line changes reported as asked."""
        next_poll = time.monotonic() + _MODEM_POLL_S
        try:
            while not done.is_set():
                data = port.read(port.in_waiting or 1)
                if data:
                    connection.write(b"".join(manager.escape(data)))
                if time.monotonic() >= next_poll:
                    next_poll += _MODEM_POLL_S
                    manager.check_modem_lines()
        except (OSError, serial.SerialException) as err:
            log.info("RFC 2217 bridge to %s ended: %s", port.name, err)
        finally:
            done.set()
