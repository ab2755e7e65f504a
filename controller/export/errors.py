"""What can stop an export, one class per exit code of :mod:`controller.exit_codes`."""

from __future__ import annotations

from controller.errors import ControllerError, SessionStorageError


class ExportInputError(SessionStorageError):
    """The session cannot be exported: not a session, damaged, or nothing of that kind yet."""


class ExportOutputError(SessionStorageError):
    """The output file cannot be written."""


class ExportUsageError(ControllerError, ValueError):
    """A command line that cannot be carried out: a format/extension mismatch, a kept file."""
