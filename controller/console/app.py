"""The console: viser, the gateway and one drawing thread, over a live or stored session.

:class:`LiveConsole` follows a session this process runs (``selscan run --ui``): it is a job
listener, a state-machine listener and the pause prompt, and its buttons call the job's
``request_pause``/``request_abort`` like Ctrl-C does. :class:`StoredConsole` shows session
directories (``selscan ui DIR``): one, or a folder of them to choose from, re-read while
another process may still be writing them. Both draw from the same feed and store watcher.
"""

from __future__ import annotations

import contextlib
import io
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any

import viser

from controller.console.address import ListenAddress
from controller.console.cloud import StoreWatcher
from controller.console.feed import SessionFeed
from controller.console.gateway import Gateway
from controller.console.view import ConsoleView, Controls
from controller.machine import FINAL_STATES

REDRAW_S = 0.2
"""Redraw period: at most 5 updates a second (the issue allows ~10)."""
POLL_S = 0.5
"""How often the store is looked at for new chunks, plans and maps."""
REPLAY_S = 1.0
"""How often a stored session's events are looked at again (another process may be running it)."""
REPORT_FILES = {"report": "report/report.html", "merged model": "merged.ply"}


def session_status(root: Path) -> dict[str, Any]:
    """What ``selscan status --json`` prints for ``root``."""
    from controller.commands.status import collect

    return collect(root)


def find_sessions(folder: Path) -> list[Path]:
    """The session directories directly inside ``folder`` (those with a manifest), by name."""
    return sorted(p for p in folder.iterdir() if (p / "manifest.json").is_file())


class _Console:
    """What both consoles share: the servers, the view and the drawing thread."""

    def __init__(
        self, address: ListenAddress, token: str | None, title: str, controls: Controls | None
    ) -> None:
        self.address, self.token = address, token
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner regardless
            self.viser = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.view = ConsoleView(self.viser, title, controls)
        self.root: Path | None = None
        self.feed = SessionFeed()
        self.watcher: StoreWatcher | None = None
        self.gateway = Gateway(
            address.host,
            address.port,
            self.viser.get_port(),
            api={"status": self._api_status, "console": self._api_console},
            files=self._file,
            token=token,
        )
        self._stop = threading.Event()
        self._result_shown = False
        self._thread = threading.Thread(target=self._draw_loop, name="console-draw", daemon=True)

    # ------------------------------------------------------------- life cycle
    def start(self) -> str:
        """Serve, start drawing, and return the URL to open.

        Raises
        ------
        OSError
            When the address cannot be bound.
        """
        try:
            self.gateway.start()
        except OSError:
            with contextlib.redirect_stdout(io.StringIO()):
                self.viser.stop()
            raise
        self._thread.start()
        return self.url

    @property
    def url(self) -> str:
        """The console's address, with the token when it needs one."""
        host = self.address.host
        host = f"[{host}]" if ":" in host else host
        suffix = f"/?token={self.token}" if self.token else "/"
        return f"http://{host}:{self.gateway.port}{suffix}"

    def close(self) -> None:
        """Draw once more, then stop serving."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.gateway.stop()
        with contextlib.redirect_stdout(io.StringIO()):
            self.viser.stop()

    def __enter__(self) -> _Console:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------- drawing
    def _draw_loop(self) -> None:
        version, polled = -1, 0.0
        while True:
            stopping = self._stop.is_set()
            try:
                version, polled = self._draw(version, polled, force=stopping)
            except Exception as err:  # the console must never take the session down
                self.feed.log("console_error", f"{type(err).__name__}: {err}")
            if stopping or self._stop.wait(REDRAW_S):
                if stopping:
                    return

    def _draw(self, version: int, polled: float, force: bool) -> tuple[int, float]:
        self.refresh()
        snapshot = self.feed.snapshot()
        if snapshot.version != version or force:
            self.view.show(snapshot)
            version = snapshot.version
        now = time.monotonic()
        if self.watcher is not None and (force or now - polled >= POLL_S):
            polled = now
            found = self.watcher.poll()
            for batch in found.batches:
                self.view.add_batch(batch, self.watcher.coarse_range_m)
            if found.plans:
                self.view.set_outlines(self.watcher.outlines(found.plans))
            if found.map_segments is not None:
                self.view.set_map(found.map_segments)
            if snapshot.state in FINAL_STATES and not self._result_shown and self.root:
                self.view.show_result(session_status(self.root), self.links())
                self._result_shown = True
        return version, polled

    def refresh(self) -> None:
        """Hook for the stored console: re-read a session another process writes."""

    def links(self) -> dict[str, str]:
        """Links to the session's report and merged model, where they exist."""
        if self.root is None:
            return {}
        return {
            name: f"/files/{relpath}"
            for name, relpath in REPORT_FILES.items()
            if (self.root / relpath).is_file()
        }

    # ------------------------------------------------------------- API
    def _api_status(self, query: dict[str, str]) -> dict[str, Any]:
        if self.root is None:
            from controller.session_result import empty_result

            return empty_result()
        return session_status(self.root)

    def _api_console(self, query: dict[str, str]) -> dict[str, Any]:
        s = self.feed.snapshot()
        return {
            "session_dir": str(self.root) if self.root else None,
            "state": s.state,
            "paused": s.paused,
            "pause_requested": s.pause_requested,
            "stages": [
                {
                    "name": st.name,
                    "rays": st.rays,
                    "planned_rays": st.planned_rays,
                    "points": st.points,
                    "points_per_s": st.points_per_s(),
                    "seconds_left": st.seconds_left(),
                    "finished": st.finished,
                }
                for st in s.stages
            ],
            "displayed_points": dict(self.watcher.stored_points) if self.watcher else {},
            "device": s.device,
        }

    def _file(self, relpath: str) -> Path | None:
        if self.root is None:
            return None
        path = (self.root / relpath).resolve()
        root = self.root.resolve()
        return path if path.is_relative_to(root) else None


class LiveConsole(_Console):
    """The console of the session this process runs: listener, pause prompt and buttons."""

    def __init__(self, address: ListenAddress, token: str | None = None) -> None:
        controls = Controls(pause=self.pause, resume=self.resume, abort=self.abort)
        super().__init__(address, token, "waiting for the session", controls)
        self.job: Any = None
        self._decisions: queue.Queue[bool] = queue.Queue()

    def attach(self, job: Any) -> None:
        """Follow ``job`` (a :class:`~controller.job.ScanJob`), before it runs."""
        self.job = job
        self.root = Path(job.store.root)
        job.machine.add_listener(self.feed)
        self.view.title.content = f"**selscan console** · `{self.root}`"
        self.watcher = StoreWatcher(self.root)

    def on_job_event(self, event: dict[str, Any]) -> None:
        """Job listener: the feed does the counting."""
        self.feed.on_job_event(event)

    def pause(self) -> None:
        """What Ctrl-C once does: pause at the next safe point."""
        if self.job is not None:
            self.job.request_pause()
            self.feed.note_pause_requested()
            self.feed.log("console", "pause requested from the console")

    def resume(self) -> None:
        """Go on from a pause."""
        self.feed.log("console", "resume requested from the console")
        self._decisions.put(True)

    def abort(self) -> None:
        """What Ctrl-C twice does: abort at the next safe point (at once when paused)."""
        self.feed.log("console", "abort requested from the console")
        if self.feed.snapshot().paused:
            self._decisions.put(False)
        elif self.job is not None:
            self.job.request_abort("the operator (console)")

    def prompt(self) -> bool:
        """The pause prompt: wait for Resume (True) or Abort (False) in the console."""
        while not self._decisions.empty():  # a click from before this pause does not count
            self._decisions.get_nowait()
        sys.stderr.write(
            "selscan: paused; the head is halted and the laser off. Resume or Abort in the "
            f"console at {self.url} (Ctrl-C aborts)\n"
        )
        sys.stderr.flush()
        return self._decisions.get()


class StoredConsole(_Console):
    """The console over stored sessions: one directory, or a folder to choose from."""

    def __init__(self, path: Path, address: ListenAddress, token: str | None = None) -> None:
        self.folder = None if (path / "manifest.json").is_file() else path
        super().__init__(address, token, str(path), None)
        self._events_size = -1
        self._refreshed = -REPLAY_S
        self.sessions: list[Path] = find_sessions(path) if self.folder else [path]
        self.gateway.api["sessions"] = self._api_sessions
        if self.folder is not None:
            self._add_chooser()
        if self.sessions:
            self.select(self.sessions[-1] if self.folder else path)

    def _add_chooser(self) -> None:
        names = [p.name for p in self.sessions] or ["(no sessions)"]
        gui = self.viser.gui
        self.listing = gui.add_markdown(self._listing(), order=-1)
        self.chooser = gui.add_dropdown("Session", names, initial_value=names[-1], order=-0.5)

        @self.chooser.on_update
        def _(_: object) -> None:
            chosen = [p for p in self.sessions if p.name == self.chooser.value]
            if chosen:
                self.select(chosen[0])

    def _listing(self) -> str:
        rows = ["| session | state | points |", "|---|---|---|"]
        for p in self.sessions:
            try:
                s = session_status(p)
                rows.append(f"| {p.name} | {s['state']} | {s['points_total']} |")
            except Exception as err:  # a damaged directory is listed, not fatal
                rows.append(f"| {p.name} | unreadable: {err} | |")
        return "\n".join(rows)

    def select(self, root: Path) -> None:
        """Show ``root`` (clears what was drawn of another session)."""
        self.view.clear()
        self.root = root
        self.feed = SessionFeed()
        self.watcher = StoreWatcher(root)
        self._events_size = -1
        self._refreshed = -REPLAY_S
        self._result_shown = False
        self.view.title.content = f"**selscan console** · `{root}`"

    def refresh(self) -> None:
        """Replay ``events.jsonl`` again when it grew (a session still running elsewhere)."""
        if self.root is None:
            return
        from controller.store import SessionStore

        now = time.monotonic()
        if now - self._refreshed < REPLAY_S:
            return
        self._refreshed = now
        events = self.root / "events.jsonl"
        size = events.stat().st_size if events.is_file() else 0
        if size == self._events_size:
            return
        self._events_size = size
        feed = SessionFeed()
        feed.replay(SessionStore(self.root).read_events())
        self.feed = feed
        self._result_shown = False

    def _api_sessions(self, query: dict[str, str]) -> list[dict[str, Any]]:
        return [{"name": p.name, **session_status(p)} for p in self.sessions]

    def _api_status(self, query: dict[str, str]) -> dict[str, Any]:
        name = query.get("session")
        if name is None:
            return super()._api_status(query)
        for p in self.sessions:
            if p.name == name:
                return session_status(p)
        raise LookupError(f"no session {name!r}; GET /api/sessions lists them")
