"""Documented process exit codes of the ``selscan`` CLI."""

from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    """What a ``selscan`` exit status means."""

    OK = 0
    INTERNAL = 1  # a bug: please report it with the traceback
    USAGE = 2  # bad command line or configuration
    INPUT = 3  # unreadable or invalid input data (cloud, mesh, session directory)
    DEVICE = 4  # the scanner failed: connection, timeout, protocol or device fault
    ABORTED = 5  # the operator aborted; the session is kept and can be resumed
    STORAGE = 6  # the session store could not be written (disk full, permissions)

    @property
    def meaning(self) -> str:
        """One line for ``--help``: what this status tells the operator."""
        return _MEANINGS[self]


_MEANINGS: dict[ExitCode, str] = {
    ExitCode.OK: "done",
    ExitCode.INTERNAL: "a bug: please report it with the traceback",
    ExitCode.USAGE: "bad command line or configuration",
    ExitCode.INPUT: "unreadable or invalid input (cloud, mesh, session directory, scan data)",
    ExitCode.DEVICE: "the scanner failed: connection, timeout, protocol or device fault",
    ExitCode.ABORTED: "aborted by the operator; the session is kept and can be resumed",
    ExitCode.STORAGE: "the session store could not be written (disk full, permissions)",
}
