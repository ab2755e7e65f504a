"""Files of a session, one at a time: written all or nothing, read back or named as damaged.

Every write goes to a temporary file in the same directory, flushed and fsynced, then renamed over
the target (and the directory fsynced), so each file is complete or absent. Every read of a
stored array or JSON file goes through :func:`load_arrays` or :func:`load_json`, which never
unpickle and raise :class:`DamagedFileError` naming the file, so a reader can flag it and go on.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from controller.errors import SessionStorageError

_ZIP_MAGIC = b"PK\x03\x04"
_DAMAGE: tuple[type[Exception], ...] = (OSError, ValueError, KeyError)


class DamagedFileError(SessionStorageError):
    """A stored file that exists but cannot be read back: truncated, emptied or overwritten.

    ``path`` names the file, so a reader can flag it and go on with the others.
    """

    def __init__(self, path: Path, what: str, reason: BaseException | str) -> None:
        self.path = path
        super().__init__(f"{path}: damaged {what}: {reason}")


def load_arrays(path: Path, what: str, names: Sequence[str]) -> dict[str, npt.NDArray[Any]]:
    """The named arrays of one stored ``.npz``, read without unpickling anything.

    Raises
    ------
    DamagedFileError
        When the file is not a whole ``.npz`` holding every one of ``names``.
    """
    try:
        with path.open("rb") as f:
            head = f.read(len(_ZIP_MAGIC))
    except OSError as err:
        raise DamagedFileError(path, what, err.strerror or err) from err
    if head != _ZIP_MAGIC:  # np.load would take it for a pickle and advise allow_pickle
        raise DamagedFileError(path, what, "the file is empty" if not head else "not a zip archive")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in names}
    except (zipfile.BadZipFile, EOFError) as err:
        raise DamagedFileError(path, what, f"truncated ({err})") from err
    except _DAMAGE as err:
        raise DamagedFileError(path, what, err) from err


def load_json(path: Path, what: str) -> Any:
    """One stored JSON file, parsed.

    Raises
    ------
    DamagedFileError
        When it cannot be read or is not valid JSON (a torn or overwritten file).
    """
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as err:
        raise DamagedFileError(path, what, "the file is missing") from err
    except (OSError, ValueError) as err:
        raise DamagedFileError(path, what, err) from err


def fsync_dir(path: Path) -> None:
    """Make a rename or a new entry in ``path`` durable (best effort)."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[IO[bytes]]:
    """Write ``path`` all or nothing: temp file, fsync, rename, fsync the directory.

    Raises
    ------
    SessionStorageError
        When the file cannot be written (the old one, if any, survives).
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:  # a read-only or full file system, no permission
        raise SessionStorageError(f"{path}: cannot write: {err.strerror or err}") from err
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise SessionStorageError(f"{path}: cannot write: {err.strerror or err}") from err
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json_atomic(path: Path, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    data = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False).encode() + b"\n"
    with atomic_file(path) as f:
        f.write(data)


def move_aside(path: Path, dest: Path) -> Path:
    """Move ``path`` to ``dest`` (or ``dest.1``, ``dest.2``, ... if taken); never overwrites.

    Raises
    ------
    SessionStorageError
        When the file cannot be moved.
    """
    target, n = dest, 0
    while target.exists():
        n += 1
        target = dest.with_name(f"{dest.name}.{n}")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        os.rename(path, target)
    except OSError as err:
        raise SessionStorageError(
            f"{path}: cannot move it aside to {target}: {err.strerror or err}"
        ) from err
    fsync_dir(path.parent)
    fsync_dir(target.parent)
    return target
