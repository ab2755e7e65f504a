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

Every path inside the directory is computed here from a typed key
(:mod:`controller.session_keys`), and every stored file is parsed here (plans through
:mod:`controller.records`). Files are written all or nothing and read by loaders that name a
damaged file (:mod:`controller.store_io`), so each file is complete or absent and a kill loses
at most the block in flight. Leftover temporary files (``*.tmp``) are ignored, and removed once a
controller holds the session's lock (``.lock``, one controller per session).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from controller.errors import InconsistentSessionError, NotASessionError, SessionStorageError
from controller.records import (
    LevelPlan,
    plan_from_json,
    plan_to_json,
    window_from_dict,
    window_to_dict,
)
from controller.session_keys import (
    MERGED,
    MODELS,
    PLANS,
    QUARANTINE,
    RASTERS,
    SECOND_PASS_PLAN,
    ModelKey,
    PlanKey,
    RasterKey,
    stage_cloud_relpath,
)
from controller.store_io import DamagedFileError as DamagedFileError
from controller.store_io import atomic_file as atomic_file
from controller.store_io import load_arrays, load_json, move_aside
from controller.store_io import write_json_atomic as write_json_atomic
from drivers.interface import SampleBlock
from selscan.cloud_io import CloudFormatError, PointCloud, read_cloud
from selscan.neural_map import Convergence, NeuralMap
from selscan.normalize import Normalization
from selscan.windows import ScanWindow

MANIFEST = "manifest.json"
EVENTS = "events.jsonl"
FORMAT = "selscan-session/1"
_CHUNK = re.compile(r"^rows-(\d{5,})-(\d{5,})\.npz$")
_BLOCK_FIELDS = tuple(f.name for f in fields(SampleBlock))
_BLOCK_DTYPES: dict[str, type[np.generic]] = {
    "row": np.int32,
    "col": np.int32,
    "pan_deg": np.float64,
    "tilt_deg": np.float64,
    "range_m": np.float64,
    "strength": np.uint16,
    "flags": np.uint16,
}
_Key = TypeVar("_Key", RasterKey, ModelKey, PlanKey)
_MODEL_FIELDS = ("nodes", "edges", "edge_ages", "errors", "mean", "scale", "trained_on", "meta")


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
        return self.next_row >= self.window.n_lines


@dataclass(frozen=True)
class SetAside:
    """A session file moved into ``quarantine/``: from where, to where, and why."""

    path: Path
    moved_to: Path
    reason: str


class SessionStore:
    """Reads and writes one session directory."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self._windows: dict[RasterKey, ScanWindow] = {}  # checked by begin_raster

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

        try:
            fd = os.open(self.root / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise SessionStorageError(
                f"{self.root}: cannot take the session's lock ({err.strerror or err}); a run "
                "writes into its session directory: make it writable, or copy it elsewhere "
                "and resume the copy"
            ) from err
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

    def tidy(self) -> None:
        """Remove the temp files a killed run left, if the session is free and writable.

        A run killed after it recorded ``done`` leaves a session that resume does not lock (it
        has nothing to write), so the clean-up :meth:`lock` does would never come. A read-only
        copy, or a session another process holds, is left exactly as it is.
        """
        with contextlib.suppress(SessionStorageError, OSError), self.lock():
            pass

    # ----------------------------------------------------------------- manifest / events
    def read_manifest(self) -> dict[str, Any]:
        """The manifest as a dict.

        Raises
        ------
        NotASessionError
            When it is missing.
        DamagedFileError
            When it is not a JSON object (unreadable input, as for every stored file).
        """
        path = self.root / MANIFEST
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError as err:
            raise NotASessionError(f"{self.root}: not a selscan session (no {MANIFEST})") from err
        except (OSError, ValueError) as err:
            raise DamagedFileError(path, "manifest", err) from err
        if not isinstance(data, dict):
            raise DamagedFileError(path, "manifest", "not a JSON object")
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

    def cut_torn_events(self) -> Path | None:
        """Cut a torn last line of ``events.jsonl`` back to the last whole line.

        A controller killed in the middle of an append (or a full disk) can leave a line
        without its newline, and the next run would append to it. The torn bytes are first
        kept in ``events.jsonl.torn-<n>`` (never overwritten), then the log is truncated.
        Returns the side file, or None when the log was whole.

        Raises
        ------
        SessionStorageError
            When the side file cannot be written or the log cannot be truncated.
        """
        path = self.root / EVENTS
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as err:
            raise SessionStorageError(f"{path}: cannot read: {err.strerror or err}") from err
        if not data or data.endswith(b"\n"):
            return None
        whole = data.rfind(b"\n") + 1
        n = 1
        while (side := self.root / f"{EVENTS}.torn-{n}").exists():
            n += 1
        with atomic_file(side) as f:
            f.write(data[whole:])
        try:
            os.truncate(path, whole)
        except OSError as err:
            raise SessionStorageError(f"{path}: cannot truncate: {err.strerror or err}") from err
        return side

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

    # ----------------------------------------------------------------- listings
    def rasters(self) -> list[RasterKey]:
        """Every raster begun or stored, in the order of their directory names.

        A raster directory holding neither ``window.json`` nor a chunk is left out: a
        controller killed between making it and writing the window had not begun the raster.
        """
        listed = self._listed(RASTERS, RasterKey.parse, directories=True)
        return [key for key in listed if self.raster_begun(key)]

    def coarse_rasters(self) -> list[RasterKey]:
        """The coarse stage's rasters begun, in scan order: the coarse raster (the first pass
        of two), then the second pass's (:mod:`controller.coarse_passes`)."""
        coarse = [key for key in self.rasters() if key.is_coarse]
        return sorted(coarse, key=lambda key: key.window)

    def raster_begun(self, key: RasterKey) -> bool:
        """Whether the raster's window or any of its chunks is on disk."""
        return self.has_raster(key) or bool(self._chunks(key))

    def models(self) -> list[ModelKey]:
        """Every stored model, in the order of their file names."""
        return self._listed(MODELS, ModelKey.parse, directories=False)

    def plans(self) -> list[PlanKey]:
        """Every stored level plan, by level."""
        return sorted(self._listed(PLANS, PlanKey.parse, directories=False))

    def _listed(
        self, folder: str, parse: Callable[[str], _Key | None], *, directories: bool
    ) -> list[_Key]:
        """The keys of the entries of ``folder`` that are one (anything else is not ours)."""
        path = self.root / folder
        if not path.is_dir():
            return []
        entries = (p for p in sorted(path.iterdir()) if p.is_dir() == directories)
        return [k for k in (parse(p.name) for p in entries) if k is not None]

    # ----------------------------------------------------------------- rasters
    def raster_dir(self, key: RasterKey) -> Path:
        """Directory of one raster."""
        return self.root / key.relpath

    def begin_raster(self, key: RasterKey, window: ScanWindow) -> None:
        """Record the window of a raster (once; a resumed raster must keep its window).

        Raises
        ------
        SessionStorageError
            When the stored window differs (the session was changed under us).
        """
        path = self.raster_dir(key) / "window.json"
        if path.exists():
            stored = self._read_window(key)
            if stored != window:
                raise InconsistentSessionError(
                    f"{path}: the stored window {stored} differs from the planned {window}; "
                    "the session directory does not match its plan"
                )
        else:
            write_json_atomic(path, window_to_dict(window))
        self._windows[key] = window

    def write_chunk(self, key: RasterKey, block: SampleBlock) -> Path:
        """Store a block of whole lines (rows; columns of a column window) as one file."""
        if len(block) == 0:
            raise ValueError("an empty block has no rows to store")
        window = self._windows.get(key) or self._read_window(key)  # no read per block
        lines = window.line_of(block.row, block.col)
        first, last = int(lines.min()), int(lines.max())
        path = self.raster_dir(key) / f"rows-{first:05d}-{last:05d}.npz"
        arrays: dict[str, Any] = {name: np.asarray(getattr(block, name)) for name in _BLOCK_FIELDS}
        with atomic_file(path) as f:
            np.savez(f, **arrays)
        return path

    def write_segment_time(self, key: RasterKey, first_row: int, device_seconds: float) -> None:
        """Record the device time of one raster call that started at ``first_row``.

        The device cannot be asked for its clock while it streams, so the time of a stream is
        known only when it ends; a stream cut by a crash leaves no time record.
        """
        n = len(list(self.raster_dir(key).glob("time-*.json")))
        path = self.raster_dir(key) / f"time-{first_row:05d}-{n:03d}.json"
        write_json_atomic(path, {"first_row": first_row, "device_seconds": device_seconds})

    def read_window(self, key: RasterKey) -> ScanWindow:
        """The window a raster was begun with (raises DamagedFileError if unreadable)."""
        return self._read_window(key)

    def _read_window(self, key: RasterKey) -> ScanWindow:
        path = self.raster_dir(key) / "window.json"
        try:
            return window_from_dict(load_json(path, "raster window"))
        except ValueError as err:
            raise DamagedFileError(path, "raster window", err) from err

    def read_raster(
        self, key: RasterKey, *, on_damaged: Callable[[DamagedFileError], None] | None = None
    ) -> RasterData:
        """Every complete chunk of a raster, in row order, and where to continue.

        With ``on_damaged``, a damaged chunk is passed to it and left out instead of raising
        (for readers that report on what is there); ``next_row`` then stops at its first row.

        Raises
        ------
        SessionStorageError
            When the window is missing or unreadable, chunks overlap, or (without
            ``on_damaged``) a chunk is damaged (:class:`DamagedFileError`, naming it).
        """
        folder = self.raster_dir(key)
        seconds = 0.0
        window = self._read_window(key)
        for segment in folder.glob("time-*.json"):
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                seconds += float(json.loads(segment.read_text())["device_seconds"])
        chunks = self._chunks(key)
        parts: dict[str, list[npt.NDArray[Any]]] = {name: [] for name in _BLOCK_FIELDS}
        next_row, stored_to = 0, None
        for first, last, path in chunks:
            if first != next_row:
                raise InconsistentSessionError(
                    f"{path}: rows {first}-{last} do not continue row {next_row - 1}; "
                    "the raster's chunks overlap or have a gap"
                )
            next_row = last + 1
            try:
                arrays = load_arrays(path, "measurement chunk", _BLOCK_FIELDS)
            except DamagedFileError as err:
                if on_damaged is None:
                    raise
                on_damaged(err)
                stored_to = first if stored_to is None else stored_to
                continue
            for name in _BLOCK_FIELDS:
                parts[name].append(arrays[name])
        arrays = {
            name: np.concatenate(parts[name]).astype(_BLOCK_DTYPES[name], copy=False)
            if parts[name]
            else np.zeros(0, dtype=_BLOCK_DTYPES[name])
            for name in _BLOCK_FIELDS
        }
        return RasterData(
            **arrays,
            window=window,
            next_row=next_row if stored_to is None else stored_to,
            device_seconds=seconds,
            chunks=len(chunks),
        )

    def _chunks(self, key: RasterKey) -> list[tuple[int, int, Path]]:
        """The raster's chunk files as (first row, last row, path), in row order."""
        if not self.raster_dir(key).is_dir():
            return []
        return sorted(
            (int(m.group(1)), int(m.group(2)), p)
            for p in self.raster_dir(key).iterdir()
            if (m := _CHUNK.match(p.name))
        )

    def set_aside_damaged(self, key: RasterKey) -> list[SetAside]:
        """Move a raster's damaged files into ``quarantine/`` so its rows can be scanned again.

        A damaged ``window.json`` goes (:meth:`begin_raster` writes the planned window again).
        A damaged chunk goes with every chunk after it: a raster continues from its first
        missing row, so the rows after a hole are scanned again too. Nothing is deleted.
        """
        if not self.raster_dir(key).is_dir():
            return []
        moved: list[SetAside] = []
        try:
            self._read_window(key)
        except DamagedFileError as err:
            if err.path.exists():
                moved.append(SetAside(err.path, self.quarantine(err.path), str(err)))
        hole: int | None = None
        for first, _, path in self._chunks(key):
            if hole is None:
                try:
                    load_arrays(path, "measurement chunk", _BLOCK_FIELDS)
                    continue
                except DamagedFileError as err:
                    hole, reason = first, str(err)
            else:
                reason = f"{path}: follows the damaged rows from {hole}"
            moved.append(SetAside(path, self.quarantine(path), reason))
        return moved

    def quarantine(self, path: Path) -> Path:
        """Move one session file into ``quarantine/`` at the same relative path; never deletes."""
        return move_aside(path, self.root / QUARANTINE / path.relative_to(self.root))

    def has_raster(self, key: RasterKey) -> bool:
        """Whether a raster was begun."""
        return (self.raster_dir(key) / "window.json").exists()

    # ----------------------------------------------------------------- models
    def write_model(
        self,
        key: ModelKey,
        neural_map: NeuralMap,
        norm: Normalization,
        trained_on: npt.NDArray[Any],
    ) -> None:
        """Store a trained map, its normalisation and the sample ids it was trained on.

        The metadata holds the map's training record, its convergence (quantisation errors
        before and after the adaptation, epochs, seconds) included; a model stored before
        convergence was recorded reads back with ``convergence`` None.
        """
        meta = json.dumps(
            {
                "signals": neural_map.signals,
                "epochs": neural_map.epochs,
                "train_seconds": neural_map.train_seconds,
                "stop_reason": neural_map.stop_reason,
                "mode": norm.mode,
                "convergence": _convergence_json(neural_map.convergence),
            }
        )
        with atomic_file(self.root / key.relpath) as f:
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

    def read_model(
        self, key: ModelKey
    ) -> tuple[NeuralMap, Normalization, npt.NDArray[np.int64]] | None:
        """A stored map, or None when the stage has not finished."""
        path = self.root / key.relpath
        if not path.exists():
            return None
        d = load_arrays(path, "model", _MODEL_FIELDS)
        try:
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
                _convergence_from_json(meta.get("convergence")),
            )
            norm = Normalization(d["mean"], d["scale"], meta["mode"])
        except (ValueError, KeyError, TypeError) as err:
            raise DamagedFileError(path, "model", err) from err
        return nm, norm, d["trained_on"].astype(np.int64)

    # ----------------------------------------------------------------- plans
    def write_plan(self, plan: LevelPlan) -> None:
        """Store a level's plan (``plans/level-<L>.json``)."""
        write_json_atomic(self.root / PlanKey(plan.level).relpath, plan_to_json(plan))

    def read_plan(self, key: PlanKey) -> LevelPlan | None:
        """A stored level plan, or None when the level has not been planned.

        Raises
        ------
        SessionStorageError
            When the file is unreadable or is not a level plan.
        """
        path = self.root / key.relpath
        if not path.exists():
            return None
        data = load_json(path, "level plan")
        try:
            return plan_from_json(data)
        except ValueError as err:
            raise DamagedFileError(path, "level plan", err) from err

    @property
    def second_pass_path(self) -> Path:
        """The coarse stage's second-pass plan (written once it is planned)."""
        return self.root / SECOND_PASS_PLAN

    def write_second_pass(self, windows: Sequence[ScanWindow], rows_between: str) -> None:
        """Store the coarse stage's second pass as planned (``plans/coarse-second-pass.json``),
        before its first raster begins, with how it chose its rows between (``"cues"``,
        ``"returns"`` or ``"all"``: :data:`controller.coarse_passes.ROWS_BETWEEN`)."""
        data = {"windows": [window_to_dict(w) for w in windows], "rows_between": rows_between}
        write_json_atomic(self.second_pass_path, data)

    def second_pass_rows_between(self) -> str | None:
        """How the stored second pass chose its rows between (``"returns"`` for a plan stored
        before that was recorded), or None when it is not planned or its plan is unreadable
        (:meth:`read_second_pass` says why)."""
        try:
            data = load_json(self.second_pass_path, "second-pass plan")
        except DamagedFileError:  # missing too
            return None
        form = data.get("rows_between", "returns") if isinstance(data, dict) else None
        return form if isinstance(form, str) else None

    def read_second_pass(self) -> tuple[ScanWindow, ...] | None:
        """The coarse stage's second pass as planned, or None when it has not been planned.

        Raises
        ------
        SessionStorageError
            When the file is unreadable or holds no list of windows.
        """
        path = self.second_pass_path
        if not path.exists():
            return None
        data = load_json(path, "second-pass plan")
        try:
            return tuple(window_from_dict(w) for w in data["windows"])
        except (KeyError, TypeError, ValueError) as err:
            raise DamagedFileError(path, "second-pass plan", err) from err

    # ----------------------------------------------------------------- clouds
    def stage_cloud_path(self, level: int) -> Path:
        """Where the cloud of one stage goes (level 0: the coarse scan); its folder is made."""
        path = self.root / stage_cloud_relpath(level)
        path.parent.mkdir(exist_ok=True)
        return path

    def read_merged(self) -> PointCloud | None:
        """The merged model, or None when the session has not been merged.

        Raises
        ------
        DamagedFileError
            When ``merged.ply`` is not a readable cloud.
        """
        if not self.merged_path.exists():
            return None
        try:
            return read_cloud(self.merged_path, drop_nonfinite=True)
        except CloudFormatError as err:
            raise DamagedFileError(self.merged_path, "merged model", err.problem) from err

    @property
    def merged_path(self) -> Path:
        """Where the merged model goes (``merged.ply``)."""
        return self.root / MERGED

    @property
    def manifest_path(self) -> Path:
        """The session's manifest (``manifest.json``)."""
        return self.root / MANIFEST


def _convergence_json(record: Convergence | None) -> dict[str, float | int] | None:
    """A map's convergence record as the model metadata holds it."""
    if record is None:
        return None
    return {
        "error_grown": record.error_grown,
        "error_converged": record.error_converged,
        "epochs": record.epochs,
        "seconds": record.seconds,
    }


def _convergence_from_json(data: Any) -> Convergence | None:
    """The record back from the metadata (absent in models stored before it was recorded)."""
    if data is None:
        return None
    return Convergence(
        float(data["error_grown"]),
        float(data["error_converged"]),
        int(data["epochs"]),
        float(data["seconds"]),
    )
