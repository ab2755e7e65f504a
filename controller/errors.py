"""Controller errors, with builtins mixed in so callers can catch either.

::

    ControllerError(Exception)
    ├── ConfigError(ValueError)          an impossible or unknown configuration value
    │   ├── EmptyScanError               the coarse window held (almost) no returns
    │   └── DeviceTimeBudgetError        a stage's estimate is over the budget or the guard
    ├── SessionStorageError(OSError)     the session directory cannot be read or written
    │   ├── NotASessionError             the directory holds no (readable) session
    │   └── InconsistentSessionError     its files contradict each other or the plan
    ├── RebuildNeedsTheHead              ``resume --rebuild`` found rows missing on disk
    ├── SessionAborted                   the operator aborted; the session can be resumed
    └── CliError                         a bad command line or input, with its exit code

``CliError`` lives here rather than in :mod:`controller.cli`, so that the command modules that
raise it do not import the module that imports them.
"""

from __future__ import annotations

from controller.exit_codes import ExitCode


class ControllerError(Exception):
    """Base of the controller's own errors."""


class ConfigError(ControllerError, ValueError):
    """A configuration that cannot run; the message names the key and what to do."""


class EmptyScanError(ConfigError):
    """The coarse scan got too few returns to model: the window misses the object.

    A configuration error (exit code 2) rather than a device one: the head worked, the window
    points it at nothing, and resuming would scan the same window again.
    """


class DeviceTimeBudgetError(ConfigError):
    """A stage's estimated device seconds exceed what is left, or the long-coarse guard.

    Raised before the stage moves the head; a configuration error (exit code 2): the settings,
    not the device, ask for more time than allowed.
    """


class SessionStorageError(ControllerError, OSError):
    """The session store failed (not a session, unreadable, disk full, ...)."""


class NotASessionError(SessionStorageError):
    """The directory is missing or holds no selscan session manifest."""


class InconsistentSessionError(SessionStorageError):
    """The session's files contradict each other or its plan: resuming cannot repair that.

    Chunks of a raster that overlap or leave a gap, a stored window other than the planned
    one: files edited, copied together from two sessions, or a damaged disk, where a damaged
    file (:class:`~controller.store_io.DamagedFileError`) can be set aside and made again.
    """


class RebuildNeedsTheHead(ControllerError):
    """``selscan resume --rebuild`` found rows that are not on disk (damaged or never scanned).

    A rebuild runs without the head, so it can remake models, plans and clouds, but not rows.
    """


class SessionAborted(ControllerError):
    """The operator aborted the session (Ctrl-C twice, or 'a' at the pause prompt)."""


class CliError(ControllerError):
    """A user-facing error: ``message`` names the problem and what to do about it.

    :func:`controller.cli.main` prints it as one line, without a traceback, and exits ``code``.
    """

    def __init__(self, message: str, code: ExitCode = ExitCode.USAGE) -> None:
        super().__init__(message)
        self.code = code
