"""One error tree for every driver, with builtins mixed in so callers can catch either.

::

    ScannerError(Exception)                  optional device ``code`` rendered into str()
    ├── DeviceConnectionError                port open failed or link lost
    ├── DeviceTimeoutError(TimeoutError)     no (complete) reply in time
    │   └── LateReplyError                   replies come, but after the timeout
    ├── ProtocolError                        malformed frame, bad CRC, unexpected reply
    ├── DeviceFault                          the device replied ``! E<nnn> <text>``
    └── LimitError(ValueError)               pose outside travel limits, checked before sending

Errors are translated from pyserial's only at the port boundary, always ``raise ... from err``.
Messages quote device bytes; :class:`ScannerError` escapes every non-printable character in
them (:func:`escape_device_text`), so no ESC or BEL from a device reaches a terminal or a
stored manifest raw.
"""

from __future__ import annotations


def escape_device_text(text: str) -> str:
    r"""``text`` with every non-printable character (ESC, BEL, CR, DEL, ...) as ``\xNN``."""
    if text.isprintable():
        return text
    out = []
    for char in text:
        if char.isprintable():
            out.append(char)
        elif ord(char) < 0x100:
            out.append(f"\\x{ord(char):02x}")
        else:
            out.append(f"\\u{ord(char):04x}")
    return "".join(out)


class ScannerError(Exception):
    """Base of every driver error; ``code`` is the device's numeric error code, if any.

    The message is escaped (:func:`escape_device_text`): it may quote what a device sent.
    """

    def __init__(self, message: str, code: int | None = None) -> None:
        message = escape_device_text(message)
        super().__init__(message)
        self.message = message
        self.code = code

    def __str__(self) -> str:
        if self.code is None:
            return self.message
        return f"{self.message} [device error E{self.code:03d}]"


class DeviceConnectionError(ScannerError):
    """The port could not be opened, or the link was lost."""


class DeviceTimeoutError(ScannerError, TimeoutError):
    """The device did not answer (completely) within the timeout."""


class LateReplyError(DeviceTimeoutError):
    """The device answers, but each reply comes after the timeout (it is dropped, not paired)."""


class ProtocolError(ScannerError):
    """Bytes that break the protocol: a bad frame or CRC, or an unexpected reply."""


class DeviceFault(ScannerError):
    """The device rejected a command with an error reply (``! E<nnn> <text>``)."""


class LimitError(ScannerError, ValueError):
    """A pose outside the device's travel limits; raised before anything is sent."""
