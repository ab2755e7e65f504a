"""The session recorder: a listener that keeps the manifest and ``events.jsonl`` up to date.

It listens to the state machine (every transition goes into the manifest's state history with
its time, and the manifest is rewritten atomically) and to the job (progress, retries, pauses
and stage summaries go to ``events.jsonl``; summaries also into the manifest's ``stages``). A
resumed session appends a new entry to ``runs`` and continues the same history, after cutting a
torn last line of ``events.jsonl`` back (kept in a side file, :meth:`SessionStore.cut_torn_events`).
"""

from __future__ import annotations

import platform
import time
from datetime import UTC, datetime
from importlib import metadata
from typing import Any

from controller.store import SessionStore

_PACKAGES = (
    "selscan",
    "numpy",
    "scipy",
    "numba",
    "open3d",
    "pydantic",
    "python-statemachine",
    "pyserial",
    "plyfile",
)
_QUIET_KINDS = frozenset({"block"})


def now_iso() -> str:
    """The current UTC time, ISO 8601 with milliseconds."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def software_versions() -> dict[str, str]:
    """Versions of Python and of the packages a session's result depends on."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


class SessionRecorder:
    """Persists what happens to a session; attach to the machine and to the job."""

    def __init__(self, store: SessionStore, *, device_url: str | None = None) -> None:
        self.store = store
        torn = store.cut_torn_events()  # a run killed mid-append left a line without its end
        self.manifest = store.read_manifest()
        runs = self.manifest.setdefault("runs", [])
        self.run = len(runs) + 1
        self._started = time.monotonic()
        self._entered = self._started
        runs.append({"run": self.run, "started": now_iso(), "device_url": device_url})
        self.manifest.setdefault("history", [])
        self.manifest.setdefault("stages", {})
        self.manifest.setdefault("timings", {})
        self.manifest["versions"] = software_versions()
        self.store.write_manifest(self.manifest)
        self._event({"kind": "run_started", "run": self.run, "device_url": device_url})
        if torn is not None:
            self._event({"kind": "events_torn", "moved_to": str(torn)})

    # ----------------------------------------------------------------- machine listener
    def after_transition(self, event: str, source: Any, target: Any) -> None:
        """Record one transition (python-statemachine listener callback)."""
        now = time.monotonic()
        timings = self.manifest["timings"]
        timings[source.id] = timings.get(source.id, 0.0) + (now - self._entered)
        self._entered = now
        entry = {
            "run": self.run,
            "event": event,
            "from": source.id,
            "to": target.id,
            "time": now_iso(),
            "elapsed_s": round(now - self._started, 6),
        }
        self.manifest["history"].append(entry)
        self.manifest["state"] = target.id
        self.store.write_manifest(self.manifest)
        self._event({"kind": "transition", **entry})

    # ----------------------------------------------------------------- job listener
    def on_job_event(self, event: dict[str, Any]) -> None:
        """Log a job event; stage summaries and the device identity also go to the manifest."""
        kind = event.get("kind")
        if kind == "connected":
            self.manifest["device"] = event["device"]
            if "grid" in event:  # the effective steps and window (selscan.device_grid)
                self.manifest["grid"] = event["grid"]
            self.store.write_manifest(self.manifest)
        elif kind == "stage_summary":
            stage = str(event["stage"])
            detail = {k: v for k, v in event.items() if k not in ("kind", "stage", "state")}
            name = str(event.get("key", event.get("roi_id", event.get("level", stage))))
            if stage in ("coarse", "merging"):
                self.manifest["stages"][stage] = detail
            else:
                self.manifest["stages"].setdefault(stage, {})[name] = detail
            self.store.write_manifest(self.manifest)
        elif kind in ("paused", "resumed"):  # a pause shows in the manifest while it lasts
            self.manifest["paused"] = kind == "paused"
            self.store.write_manifest(self.manifest)
        self._event(event, sync=kind not in _QUIET_KINDS)

    def _event(self, event: dict[str, Any], sync: bool = True) -> None:
        self.store.append_event({"time": now_iso(), "run": self.run, **event}, sync=sync)

    # ----------------------------------------------------------------- end of a run
    def finish(self, state: str, totals: dict[str, Any], error: BaseException | None) -> None:
        """Close this run's entry with its outcome and the session's totals."""
        run = self.manifest["runs"][-1]
        run["ended"] = now_iso()
        run["final_state"] = state
        run["wall_seconds"] = round(time.monotonic() - self._started, 3)
        if error is not None:
            run["error"] = f"{type(error).__name__}: {error}"
        self.manifest["state"] = state
        self.manifest.pop("paused", None)  # a run that ends is no longer paused
        self.manifest.update(totals)
        self.manifest["wall_seconds"] = round(
            sum(float(r.get("wall_seconds", 0.0)) for r in self.manifest["runs"]), 3
        )
        self.store.write_manifest(self.manifest)
        self._event({"kind": "run_finished", "state": state, "error": run.get("error")})
