"""Wiring a session together: config -> store -> recorder -> driver -> job, and its result.

The CLI commands ``run``, ``resume`` and ``demo`` and the tests all start sessions through
:func:`start_session` and :func:`resume_session`, so there is one way a session is put together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, TypedDict, Unpack

from controller.config import SessionConfig, validate_config
from controller.errors import (
    ConfigError,
    InconsistentSessionError,
    NotASessionError,
    RebuildNeedsTheHead,
    SessionAborted,
    SessionStorageError,
)
from controller.exit_codes import ExitCode
from controller.job import JobListener, ScanJob
from controller.recorder import SessionRecorder, now_iso
from controller.resume_checks import (
    SameDeviceCheck,
    as_it_started,
    check_same_config,
    config_digests,
)
from controller.session_keys import MERGED
from controller.session_result import merged_damage, result_from_store
from controller.store import DamagedFileError, SessionStore
from controller.stored_counts import StoredCounts, stored_counts
from drivers.errors import ScannerError
from drivers.interface import ScannerDriver
from drivers.registry import create_driver

DriverFactory = Callable[[SessionConfig], ScannerDriver]


def default_session_dir() -> Path:
    """``selscan-<date>-<time>`` in the working directory."""
    return Path(f"selscan-{datetime.now():%Y%m%d-%H%M%S}")


def driver_from_config(config: SessionConfig) -> ScannerDriver:
    """Build the configured driver (not opened).

    Raises
    ------
    ConfigError
        When no URL is set, the driver is unknown or rejects its options.
    """
    if not config.driver.url:
        raise ConfigError(
            "driver.url is not set: give the device with --device URL or [driver] url = ..."
        )
    try:
        return create_driver(
            config.driver.name,
            config.driver.url,
            dict(config.driver.options),
            allow_import_path=config.driver.allow_import_path,
        )
    except ValueError as err:
        raise ConfigError(f"driver: {err}") from err


@dataclass
class SessionOutcome:
    """How a run ended: the final state, the ``--json`` result and the error, if any."""

    state: str
    result: dict[str, Any]
    error: BaseException | None
    store: SessionStore
    nothing_to_do: bool = False
    """A resume found the session done, with its merged model whole: nothing ran."""

    @property
    def exit_code(self) -> ExitCode:
        """The documented exit code of this outcome."""
        return exit_code_for(self.error)


def exit_code_for(error: BaseException | None) -> ExitCode:
    """Map an error to its documented exit code (0 for none).

    A session file that cannot be read back (damaged, or contradicting the others) is
    unreadable input (3), as ``status`` and ``report`` say of it; 6 is kept for a store that
    cannot be written (a full disk, no permission, another controller holding it).
    """
    if error is None:
        return ExitCode.OK
    if isinstance(error, SessionAborted | KeyboardInterrupt):
        return ExitCode.ABORTED
    if isinstance(error, ConfigError):
        return ExitCode.USAGE
    if isinstance(
        error,
        NotASessionError | DamagedFileError | InconsistentSessionError | RebuildNeedsTheHead,
    ):
        return ExitCode.INPUT
    if isinstance(error, ScannerError):
        return ExitCode.DEVICE
    if isinstance(error, SessionStorageError | OSError):
        return ExitCode.STORAGE
    return ExitCode.INTERNAL


class SessionHooks(TypedDict, total=False):
    """The keywords :func:`start_session` and :func:`resume_session` share, all optional.

    driver_factory
        Builds the (unopened) driver from the session's config; :func:`driver_from_config`
        by default. Tests pass a factory to inject faults or count connections.
    listeners
        Told of every job event (the progress display, tests).
    pause_prompt
        Asked when the operator pauses whether to go on (True) or abort; None goes on.
    on_job
        Called with the :class:`ScanJob` before it runs (to attach operator interrupts).
    """

    driver_factory: DriverFactory
    listeners: Sequence[JobListener]
    pause_prompt: Callable[[], bool] | None
    on_job: Callable[[ScanJob], None] | None


def _driver(config: SessionConfig, hooks: SessionHooks) -> ScannerDriver:
    return hooks.get("driver_factory", driver_from_config)(config)


def _execute(
    config: SessionConfig, store: SessionStore, driver: ScannerDriver, hooks: SessionHooks
) -> SessionOutcome:
    with store.lock():
        return _execute_locked(config, store, driver, hooks)


def _execute_locked(
    config: SessionConfig, store: SessionStore, driver: ScannerDriver, hooks: SessionHooks
) -> SessionOutcome:
    same_device = SameDeviceCheck(store.read_manifest().get("device"))  # before it is replaced
    recorder = SessionRecorder(store, device_url=config.driver.url)
    job = ScanJob(
        config,
        store,
        driver,
        machine_listeners=[recorder],
        listeners=[same_device, recorder, *hooks.get("listeners", ())],
        pause_prompt=hooks.get("pause_prompt"),
    )
    if (on_job := hooks.get("on_job")) is not None:
        on_job(job)
    error: BaseException | None = None
    try:
        job.run()
    except (Exception, KeyboardInterrupt) as err:
        error = err
    counts = _counts(store)
    totals = _totals(job, counts)
    try:
        recorder.finish(job.state, totals, error)
    except SessionStorageError as err:  # the disk failed as well: report the first error
        error = error or err
    result = result_from_store(store, recorder.manifest, counts)
    return SessionOutcome(job.state, result, error, store)


def _counts(store: SessionStore) -> StoredCounts | None:
    """What the session holds on disk now, or None when its rasters cannot be counted."""
    try:
        return stored_counts(store)
    except SessionStorageError:
        return None


def _totals(job: ScanJob, counts: StoredCounts | None) -> dict[str, Any]:
    """The manifest's totals: counted on disk, so a run that stopped early counts its rows.

    The job's own totals miss what a stage stored before it stopped (the rows of a lost link,
    an abort, a full disk); for a finished session both agree.
    """
    t = job.totals
    totals: dict[str, Any] = {
        "points_coarse": t.points_coarse,
        "points_fine": t.points_fine,
        "points_merged": t.merged_points,
        "rays": t.rays,
        "rois": t.rois,
        "device_seconds": round(t.device_seconds, 6),
        "per_level": {str(k): v for k, v in t.per_level.items()},
    }
    if counts is not None:
        totals.update(
            points_coarse=counts.points_coarse,
            points_fine=counts.points_fine,
            rays=counts.rays_coarse + counts.rays_fine,
            rois=counts.rois,
            device_seconds=round(counts.device_seconds, 6),
        )
    if job.state == "done":
        totals["merged"] = MERGED  # relative to the session root
    return totals


def start_session(
    config: SessionConfig,
    *,
    session_dir: Path | None = None,
    **hooks: Unpack[SessionHooks],
) -> SessionOutcome:
    """Create a session directory and run the session in it (``hooks``: :class:`SessionHooks`).

    Raises
    ------
    ConfigError, SessionStorageError
        Before anything is written or moved (bad driver settings, unusable directory).
    """
    root = session_dir or (Path(config.output.dir) if config.output.dir else default_session_dir())
    driver = _driver(config, hooks)
    data = config.model_dump(mode="json")
    store = SessionStore.create(
        root,
        {"created": now_iso(), "state": "idle", "config": data,
         "config_digests": config_digests(data)},
    )  # fmt: skip
    return _execute(config, store, driver, hooks)


def resume_session(
    session_dir: Path,
    *,
    device_url: str | None = None,
    rebuild: bool = False,
    **hooks: Unpack[SessionHooks],
) -> SessionOutcome:
    """Continue a session from what its directory holds (optionally at a new device URL).

    A done session is left as it is (``nothing_to_do``), or, when its merged model is damaged
    or missing, reported with that error. With ``rebuild``, a done session's merged model (and
    any damaged model or plan) is made again from its stored rasters, without the head.
    ``hooks`` are those of :func:`start_session` (:class:`SessionHooks`).

    Raises
    ------
    SessionStorageError
        When the directory is not a session; ConfigError when its config no longer validates
        or ``rebuild`` is asked of a session that is not done; RebuildNeedsTheHead when a
        rebuild finds rows missing.
    """
    store = SessionStore.open(session_dir)
    manifest = store.read_manifest()
    if "config" not in manifest:
        raise SessionStorageError(f"{store.root}: the manifest holds no configuration")
    data = dict(manifest["config"])
    where = str(store.manifest_path)
    check_same_config(manifest, data, where)
    data = as_it_started(data)
    if device_url:
        data["driver"] = {**data.get("driver", {}), "url": device_url}
    config = validate_config(data, where)
    state = manifest.get("state")
    if state == "done" and rebuild:
        return _rebuild(config, store, manifest, hooks)
    if state == "done":  # nothing to run or write: no lock held (a read-only copy)
        store.tidy()
        return SessionOutcome("done", result_from_store(store), merged_damage(store), store, True)
    if rebuild:
        raise ConfigError(
            f"{store.root} is {state}, not done: --rebuild remakes a finished session's merged "
            f"model; finish this one on the head with `selscan resume {store.root}`"
        )
    driver = _driver(config, hooks)
    if device_url:  # only the URL changes: the rest stays as recorded (and as digested)
        recorded = dict(manifest["config"])
        recorded["driver"] = {**recorded.get("driver", {}), "url": config.driver.url}
        manifest["config"] = recorded
        store.write_manifest(manifest)
    return _execute(config, store, driver, hooks)


def _rebuild(
    config: SessionConfig, store: SessionStore, manifest: dict[str, Any], hooks: SessionHooks
) -> SessionOutcome:
    """Run a done session's stages again on its stored rasters, with the recorded head."""
    from controller.rebuild import StoredHead, check_rebuildable, device_from_dict

    try:
        info = device_from_dict(manifest["device"])
    except (KeyError, TypeError, ValueError) as err:
        raise DamagedFileError(store.manifest_path, "manifest", f"device record: {err}") from err
    with store.lock():
        check_rebuildable(store)
        damage = merged_damage(store)
        if damage is not None and damage.path.exists():  # kept aside, never overwritten
            moved = store.quarantine(damage.path)
            store.append_event(
                {"time": now_iso(), "kind": "quarantined", "path": str(damage.path),
                 "moved_to": str(moved), "reason": str(damage)}
            )  # fmt: skip
        head = StoredHead(info, str(store.root))
        return _execute_locked(config, store, head, hooks)
