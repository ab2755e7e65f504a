"""The session store: one directory per session, crash-safe.

Layout::

    SESSION/
      manifest.json            config, device, versions, state history, stage counts/timings
      events.jsonl             one JSON object per line, appended as things happen
      rasters/<key>/window.json
      rasters/<key>/rows-RRRRR-RRRRR.npz   measurements, one file per block of whole rows
      models/<key>.npz         trained map + normalisation
      plans/level-<L>.json     the selected ROIs and their planned windows
      clouds/coarse.ply, clouds/level-<L>.ply, merged.ply

Raster keys are ``coarse`` and ``L<level>-R<roi>-W<window>``. Every file is written atomically:
a temporary file in the same directory, flushed and fsynced, then renamed over the target (and
the directory fsynced), so each file is complete or absent; a kill loses at most the block in
flight. Leftover temporary files (``*.tmp``) are ignored, and removed once a controller holds the
session's lock (``.lock``, one controller per session).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from controller.errors import NotASessionError, SessionStorageError
from drivers.interface import SampleBlock
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.windows import ScanWindow

MANIFEST = "manifest.json"
EVENTS = "events.jsonl"
FORMAT = "selscan-session/1"
_CHUNK = re.compile(r"^rows-(\d{5,})-(\d{5,})\.npz$")
_BLOCK_FIELDS = tuple(f.name for f in fields(SampleBlock))


def _fsync_dir(path: Path) -> None:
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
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


def window_to_dict(w: ScanWindow) -> dict[str, float]:
    """The JSON form of a window."""
    return {
        "pan_min_deg": w.pan_min_deg,
        "pan_max_deg": w.pan_max_deg,
        "tilt_min_deg": w.tilt_min_deg,
        "tilt_max_deg": w.tilt_max_deg,
        "pan_step_deg": w.pan_step_deg,
        "tilt_step_deg": w.tilt_step_deg,
    }


def window_from_dict(d: dict[str, Any]) -> ScanWindow:
    """Inverse of :func:`window_to_dict`."""
    return ScanWindow(**{k: float(v) for k, v in d.items()})


@dataclass(frozen=True)
class RasterData(SampleBlock):
    """The rows of one raster on disk, in row order: one :class:`SampleBlock` of them all.

    Beside the sample arrays it holds the raster's window, the first row not yet on disk
    (``next_row``, where a resume continues), the device time stored and the chunk count.
    """

    window: ScanWindow
    next_row: int
    device_seconds: float
    chunks: int

    @property
    def complete(self) -> bool:
        """Every row of the window is on disk."""
        return self.next_row >= self.window.n_rows


class SessionStore:
    """Reads and writes one session directory."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    # ----------------------------------------------------------------- create / open
    @classmethod
    def create(cls, root: str | Path, manifest: dict[str, Any]) -> SessionStore:
        """Start a new session directory (which must not hold a session already).

        Raises
        ------
        SessionStorageError
            When the directory already holds a session or files, or cannot be created.
        """
        path = Path(root)
        if (path / MANIFEST).exists():
            raise SessionStorageError(
                f"{path} already holds a session: continue it with `selscan resume {path}` "
                "or choose another --out"
            )
        if path.exists() and any(path.iterdir()):
            raise SessionStorageError(f"{path} exists and is not empty: choose another --out")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SessionStorageError(f"{path}: cannot create: {err.strerror}") from err
        store = cls(path)
        store.write_manifest({"format": FORMAT, **manifest})
        return store

    @classmethod
    def open(cls, root: str | Path) -> SessionStore:
        """Open an existing session directory (read-only until :meth:`lock`).

        Raises
        ------
        SessionStorageError
            When the directory is missing or is not a session.
        """
        path = Path(root)
        if not path.is_dir():
            raise NotASessionError(f"{path}: no such session directory")
        store = cls(path)
        manifest = store.read_manifest()
        if manifest.get("format") != FORMAT:
            raise NotASessionError(
                f"{path / MANIFEST}: not a selscan session manifest (format "
                f"{manifest.get('format')!r}, expected {FORMAT!r})"
            )
        return store

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the session for one controller; then clean temp files a killed run left.

        The lock is an ``flock`` on ``.lock``, so the kernel releases it when a controller dies,
        even by SIGKILL.

        Raises
        ------
        SessionStorageError
            When another process holds the session (a controller still running on it).
        """
        import fcntl

        fd = os.open(self.root / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as err:
                raise SessionStorageError(
                    f"{self.root} is in use by another selscan process: wait for it to end "
                    "(or stop it) before resuming"
                ) from err
            for tmp in self.root.rglob(".*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()
            yield
        finally:
            os.close(fd)

    # ----------------------------------------------------------------- manifest / events
    def read_manifest(self) -> dict[str, Any]:
        """The manifest as a dict.

        Raises
        ------
        SessionStorageError
            When it is missing or not valid JSON.
        """
        path = self.root / MANIFEST
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError as err:
            raise NotASessionError(f"{self.root}: not a selscan session (no {MANIFEST})") from err
        except (OSError, ValueError) as err:
            raise SessionStorageError(f"{path}: unreadable manifest: {err}") from err
        if not isinstance(data, dict):
            raise SessionStorageError(f"{path}: the manifest is not a JSON object")
        return data

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        """Replace the manifest atomically."""
        write_json_atomic(self.root / MANIFEST, manifest)

    def append_event(self, event: dict[str, Any], *, sync: bool = True) -> None:
        """Append one line to ``events.jsonl`` with a single write (fsynced when ``sync``)."""
        line = (json.dumps(event, allow_nan=False, default=str) + "\n").encode()
        try:
            fd = os.open(self.root / EVENTS, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, line)
                if sync:
                    os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as err:
            raise SessionStorageError(f"{self.root / EVENTS}: cannot append: {err}") from err

    def read_events(self) -> list[dict[str, Any]]:
        """Every complete event line (a torn last line after a kill is skipped)."""
        path = self.root / EVENTS
        if not path.exists():
            return []
        events = []
        for line in path.read_text().splitlines():
            with contextlib.suppress(ValueError):
                events.append(json.loads(line))
        return events

    # ----------------------------------------------------------------- rasters
    def raster_dir(self, key: str) -> Path:
        """Directory of one raster."""
        return self.root / "rasters" / key

    def begin_raster(self, key: str, window: ScanWindow) -> None:
        """Record the window of a raster (once; a resumed raster must keep its window).

        Raises
        ------
        SessionStorageError
            When the stored window differs (the session was changed under us).
        """
        path = self.raster_dir(key) / "window.json"
        if path.exists():
            stored = window_from_dict(json.loads(path.read_text()))
            if stored != window:
                raise SessionStorageError(
                    f"{path}: the stored window {stored} differs from the planned {window}; "
                    "the session directory does not match its plan"
                )
            return
        write_json_atomic(path, window_to_dict(window))

    def write_chunk(self, key: str, block: SampleBlock) -> Path:
        """Store a block of whole rows as one complete file."""
        if len(block) == 0:
            raise ValueError("an empty block has no rows to store")
        first, last = int(block.row.min()), int(block.row.max())
        path = self.raster_dir(key) / f"rows-{first:05d}-{last:05d}.npz"
        arrays: dict[str, Any] = {name: np.asarray(getattr(block, name)) for name in _BLOCK_FIELDS}
        with atomic_file(path) as f:
            np.savez(f, **arrays)
        return path

    def write_segment_time(self, key: str, first_row: int, device_seconds: float) -> None:
        """Record the device time of one raster call that started at ``first_row``.

        The device cannot be asked for its clock while it streams, so the time of a stream is
        known only when it ends; a stream cut by a crash leaves no time record.
        """
        n = len(list(self.raster_dir(key).glob("time-*.json")))
        path = self.raster_dir(key) / f"time-{first_row:05d}-{n:03d}.json"
        write_json_atomic(path, {"first_row": first_row, "device_seconds": device_seconds})

    def read_raster(self, key: str) -> RasterData:
        """Every complete chunk of a raster, in row order, and where to continue.

        Raises
        ------
        SessionStorageError
            When the window is missing or chunks are unreadable or overlap.
        """
        folder = self.raster_dir(key)
        seconds = 0.0
        try:
            window = window_from_dict(json.loads((folder / "window.json").read_text()))
        except (OSError, ValueError, TypeError) as err:
            raise SessionStorageError(f"{folder}: raster without a readable window.json") from err
        for segment in folder.glob("time-*.json"):
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                seconds += float(json.loads(segment.read_text())["device_seconds"])
        chunks = sorted(
            (int(m.group(1)), int(m.group(2)), p)
            for p in folder.iterdir()
            if (m := _CHUNK.match(p.name))
        )
        parts: dict[str, list[npt.NDArray[Any]]] = {name: [] for name in _BLOCK_FIELDS}
        next_row = 0
        for first, last, path in chunks:
            if first != next_row:
                raise SessionStorageError(
                    f"{path}: rows {first}-{last} do not continue row {next_row - 1}; "
                    "the raster's chunks overlap or have a gap"
                )
            try:
                with np.load(path) as data:
                    for name in _BLOCK_FIELDS:
                        parts[name].append(data[name])
            except (OSError, ValueError, KeyError) as err:
                raise SessionStorageError(f"{path}: unreadable measurement chunk: {err}") from err
            next_row = last + 1
        dtypes = {
            "row": np.int32,
            "col": np.int32,
            "pan_deg": np.float64,
            "tilt_deg": np.float64,
            "range_m": np.float64,
            "strength": np.uint16,
            "flags": np.uint16,
        }
        arrays = {
            name: np.concatenate(parts[name]).astype(dtypes[name], copy=False)
            if parts[name]
            else np.zeros(0, dtype=dtypes[name])
            for name in _BLOCK_FIELDS
        }
        return RasterData(
            **arrays, window=window, next_row=next_row, device_seconds=seconds, chunks=len(chunks)
        )

    def has_raster(self, key: str) -> bool:
        """Whether a raster was begun."""
        return (self.raster_dir(key) / "window.json").exists()

    # ----------------------------------------------------------------- models, plans, JSON
    def write_model(
        self, key: str, neural_map: NeuralMap, norm: Normalization, trained_on: npt.NDArray[Any]
    ) -> None:
        """Store a trained map, its normalisation and the sample ids it was trained on."""
        meta = json.dumps(
            {
                "signals": neural_map.signals,
                "epochs": neural_map.epochs,
                "train_seconds": neural_map.train_seconds,
                "stop_reason": neural_map.stop_reason,
                "mode": norm.mode,
            }
        )
        with atomic_file(self.root / "models" / f"{key}.npz") as f:
            np.savez(
                f,
                nodes=neural_map.nodes,
                edges=neural_map.edges,
                edge_ages=neural_map.edge_ages,
                errors=neural_map.errors,
                mean=norm.mean,
                scale=norm.scale,
                trained_on=np.asarray(trained_on, dtype=np.int64),
                meta=np.array(meta),
            )

    def read_model(self, key: str) -> tuple[NeuralMap, Normalization, npt.NDArray[np.int64]] | None:
        """A stored map, or None when the stage has not finished."""
        path = self.root / "models" / f"{key}.npz"
        if not path.exists():
            return None
        try:
            with np.load(path) as d:
                meta = json.loads(str(d["meta"]))
                nm = NeuralMap(
                    d["nodes"],
                    d["edges"],
                    d["edge_ages"],
                    d["errors"],
                    int(meta["signals"]),
                    float(meta["epochs"]),
                    float(meta["train_seconds"]),
                    str(meta["stop_reason"]),
                )
                norm = Normalization(d["mean"], d["scale"], meta["mode"])
                return nm, norm, d["trained_on"].astype(np.int64)
        except (OSError, ValueError, KeyError) as err:
            raise SessionStorageError(f"{path}: unreadable model: {err}") from err

    def write_json(self, relpath: str, obj: Any) -> None:
        """Atomically write a JSON file inside the session."""
        write_json_atomic(self.root / relpath, obj)

    def read_json(self, relpath: str) -> Any | None:
        """A JSON file inside the session, or None when it does not exist."""
        path = self.root / relpath
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise SessionStorageError(f"{path}: unreadable: {err}") from err

    def path(self, relpath: str) -> Path:
        """Absolute path of a file in the session."""
        return self.root / relpath
