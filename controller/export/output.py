"""The export's output file: checked before any work, written beside its target, moved in place.

A reader never sees half a file and an existing file survives a failed export: every writer
writes a temporary file in the target's folder (E57's library and laspy want a path or a file of
their own), which :func:`staged_output` renames over the target only once it is complete.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from controller.export.errors import ExportOutputError, ExportUsageError

_HINT = "choose a writable folder or create it first"


def check_output(out: Path, *, force: bool) -> None:
    """Refuse an ``--out`` that is a folder, exists (without ``force``) or cannot be written.

    Raises
    ------
    ExportUsageError
        When ``out`` exists and ``force`` is not set (nothing is overwritten silently).
    ExportOutputError
        When ``out`` is a directory or its folder cannot take a new file.
    """
    if out.is_dir():
        raise ExportOutputError(f"cannot write {out}: it is a directory; name a file for --out")
    if out.exists() and not force:
        raise ExportUsageError(
            f"--out {out} exists and is kept: choose another file, or add --force to overwrite it"
        )
    _temp_beside(out).unlink()  # the folder takes a new file: the write will work


@contextlib.contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """A temporary path beside ``out``; on a clean exit it replaces ``out`` (mode 0644).

    Raises
    ------
    ExportOutputError
        When the temporary file cannot be created or moved into place.
    """
    tmp = _temp_beside(out)
    try:
        yield tmp
        tmp.chmod(0o644)  # an export is for sharing (mkstemp makes 0600)
        os.replace(tmp, out)
    except OSError as err:
        raise ExportOutputError(f"cannot write {out}: {err.strerror or err}; {_HINT}") from err
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _temp_beside(out: Path) -> Path:
    """A new empty temporary file in ``out``'s folder (``.NAME.*.tmp``, which the store skips)."""
    try:
        fd, name = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    except OSError as err:
        raise ExportOutputError(f"cannot write {out}: {err.strerror or err}; {_HINT}") from err
    os.close(fd)
    return Path(name)
