"""The page: viser's 3D scene (clouds by level, ROI outlines, GNG map) and its side panel.

Everything drawn comes from a :class:`~controller.console.feed.FeedSnapshot` and the batches of
:class:`~controller.console.cloud.StoreWatcher`; :class:`ConsoleView` only turns them into viser
nodes and widgets, and skips a widget whose content did not change.
"""

from __future__ import annotations

import html
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from controller.console.cloud import CloudBatch, FloatArray
from controller.console.feed import FeedSnapshot, StageProgress
from controller.machine import ACTIVE_STATES

#: RGB per level: coarse blue-grey, then orange, green, magenta for fine levels 1, 2, 3.
LEVEL_COLOURS: tuple[tuple[int, int, int], ...] = (
    (96, 140, 200), (245, 140, 40), (60, 185, 90), (205, 70, 170),
)  # fmt: skip
MAP_COLOUR = (230, 40, 40)
OUTLINE_COLOUR = (235, 235, 200)
STATE_ORDER = ("idle", *ACTIVE_STATES, "done")
LOG_LINES = 14


def level_colour(level: int) -> tuple[int, int, int]:
    """The colour of ``level`` (the last one repeats for deeper levels)."""
    return LEVEL_COLOURS[min(level, len(LEVEL_COLOURS) - 1)]


@dataclass(frozen=True)
class Controls:
    """What the console's buttons call (live sessions only)."""

    pause: Callable[[], None]
    resume: Callable[[], None]
    abort: Callable[[], None]


def _count(n: float) -> str:
    return f"{n:,.0f}"


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    seconds = round(seconds)
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds >= 60 else f"{seconds} s"


def state_chips(snapshot: FeedSnapshot) -> str:
    """The state machine as a row of chips: visited, current (blue), still to come."""
    final = snapshot.state if snapshot.state in ("failed", "aborted") else None
    chips = []
    for state in (*STATE_ORDER, *(s for s in ("failed", "aborted") if s == final)):
        if state == snapshot.state:
            style = "background:#1c7ed6;color:#fff;font-weight:600"
            if final or snapshot.paused:
                style = "background:#e8590c;color:#fff;font-weight:600"
        elif state in snapshot.visited:
            style = "background:#495057;color:#f1f3f5"
        else:
            style = "background:transparent;color:#868e96;border:1px dashed #868e96"
        label = f"{state} (paused)" if state == snapshot.state and snapshot.paused else state
        chips.append(
            f'<span class="state-chip" data-state="{state}" style="{style};padding:1px 6px;'
            f'border-radius:8px;margin:1px;display:inline-block;font-size:0.8em">{label}</span>'
        )
    return (
        f'<div id="selscan-state" data-state="{snapshot.state}" '
        f'data-paused="{str(snapshot.paused).lower()}">' + "".join(chips) + "</div>"
    )


def stage_rows(stages: list[StageProgress]) -> str:
    """One row per stage: a bar of rays done of planned, points, points/s and time left."""
    rows = []
    for s in stages:
        planned = s.planned_rays
        share = min(s.rays / planned, 1.0) if planned else (1.0 if s.finished else 0.0)
        rate = s.points_per_s()
        rows.append(
            f'<div class="stage" data-stage="{html.escape(s.name)}" data-points="{s.points}" '
            f'data-rays="{s.rays}" style="margin:4px 0;font-size:0.85em">'
            f"<b>{html.escape(s.name)}</b> {_count(s.rays)} of "
            f"{_count(planned) if planned is not None else '?'} rays · "
            f"<span class='points'>{_count(s.points)} points</span>"
            f"{f' · {_count(rate)} pts/s' if rate else ''} · "
            f"{'done' if s.finished else _duration(s.seconds_left()) + ' left'}"
            f'<div style="background:#495057;height:6px;border-radius:3px">'
            f'<div style="background:#1c7ed6;height:6px;border-radius:3px;'
            f'width:{share * 100:.1f}%"></div></div></div>'
        )
    return "".join(rows) or "<i>no scan yet</i>"


def result_lines(results: list[str]) -> str:
    """The stages that are not rasters (maps, ROI selection, merge), one line each."""
    return "".join(
        f"<div class='stage-result' style='font-size:0.8em'>{html.escape(r)}</div>" for r in results
    )


def log_lines(log: list[dict[str, Any]]) -> str:
    """The newest events first, one line each."""
    lines = []
    for event in reversed(log[-LOG_LINES:]):
        at = event.get("time")
        stamp = time.strftime("%H:%M:%S", time.localtime(at)) if isinstance(at, float) else ""
        detail = " ".join(
            f"{k}={v}"
            for k, v in event.items()
            if k in ("to", "stage", "key", "rays", "points", "message", "error", "rois", "what")
        )
        lines.append(
            f"<div style='font-size:0.75em;font-family:monospace'>{stamp} "
            f"<b>{html.escape(str(event.get('kind')))}</b> {html.escape(detail)[:160]}</div>"
        )
    return "".join(lines) or "<i>no events yet</i>"


def device_text(device: dict[str, Any] | None) -> str:
    """The identity the head reported at connect."""
    if not device:
        return "*not connected yet*"
    pan, tilt = device.get("pan", {}), device.get("tilt", {})
    return (
        f"**{device.get('model', '?')}** serial `{device.get('serial', '?')}`, firmware "
        f"{device.get('firmware', '?')}, protocol {device.get('protocol_version', '?')}  \n"
        f"pan {pan.get('min_deg', 0):.1f}..{pan.get('max_deg', 0):.1f} deg, tilt "
        f"{tilt.get('min_deg', 0):.1f}..{tilt.get('max_deg', 0):.1f} deg, resolution "
        f"{pan.get('resolution_deg', 0):.4f} deg"
    )


class ConsoleView:
    """The widgets and scene nodes of one console page (shared by every browser)."""

    def __init__(self, server: viser.ViserServer, title: str, controls: Controls | None) -> None:
        self.server = server
        self._last: dict[str, str] = {}
        self._clouds: list[Any] = []
        self._nodes: dict[str, Any] = {}
        self._camera_set = False
        server.scene.set_up_direction("+y")
        gui = server.gui
        gui.configure_theme(control_width="large", show_logo=False, dark_mode=True)
        self.title = gui.add_markdown(f"**selscan console** · `{title}`")
        self.state = gui.add_html("")
        self.control_buttons: list[viser.GuiButtonHandle] = []
        if controls is not None:
            self._add_controls(controls)
        with gui.add_folder("Progress"):
            self.progress = gui.add_html("")
        with gui.add_folder("Device"):
            self.device = gui.add_markdown("")
        with gui.add_folder("Layers"):
            self.show_coarse = gui.add_checkbox("Coarse cloud", True)
            self.show_fine = gui.add_checkbox("Fine clouds", True)
            self.show_rois = gui.add_checkbox("ROI windows", True)
            self.show_map = gui.add_checkbox("GNG map", False)
        for box in (self.show_coarse, self.show_fine, self.show_rois, self.show_map):
            box.on_update(lambda _: self._apply_visibility())
        self.result = gui.add_markdown("", visible=False)
        with gui.add_folder("Event log", expand_by_default=True):
            self.log = gui.add_html("")

    # ------------------------------------------------------------- widgets
    def _add_controls(self, controls: Controls) -> None:
        gui = self.server.gui
        pause = gui.add_button("Pause", color="yellow", hint="stop at the next safe point")
        resume = gui.add_button("Resume", color="green", disabled=True)
        abort = gui.add_button("Abort", color="red", hint="end the session (resumable)")
        pause.on_click(lambda _: controls.pause())
        resume.on_click(lambda _: controls.resume())

        @abort.on_click
        def _(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            if event.client is None:
                return
            with event.client.gui.add_modal("Abort the session?") as modal:
                event.client.gui.add_markdown(
                    "The head is halted and the laser switched off; everything acquired stays "
                    "on disk and `selscan resume DIR` continues it."
                )
                yes = event.client.gui.add_button("Abort session", color="red")
                no = event.client.gui.add_button("Cancel")

                @yes.on_click
                def _(_: object) -> None:
                    modal.close()
                    controls.abort()

                no.on_click(lambda _: modal.close())

        self.pause_button, self.resume_button, self.abort_button = pause, resume, abort
        self.control_buttons = [pause, resume, abort]

    def _set(self, name: str, handle: Any, content: str) -> None:
        if self._last.get(name) != content:
            self._last[name] = content
            handle.content = content

    def show(self, snapshot: FeedSnapshot) -> None:
        """Redraw the panel from a snapshot (unchanged widgets are not sent again)."""
        self._set("state", self.state, state_chips(snapshot))
        self._set(
            "progress", self.progress, stage_rows(snapshot.stages) + result_lines(snapshot.results)
        )
        self._set("device", self.device, device_text(snapshot.device))
        self._set("log", self.log, log_lines(snapshot.log))
        if self.control_buttons:
            active = snapshot.state not in ("done", "failed", "aborted")
            self.pause_button.disabled = not active or snapshot.paused
            self.resume_button.disabled = not snapshot.paused
            self.abort_button.disabled = not active

    def show_result(self, status: dict[str, Any], links: dict[str, str]) -> None:
        """The numbers of ``selscan status`` and the links, once the session has ended."""
        lines = [
            f"**{status.get('state')}** after {status.get('runs')} run(s)  ",
            f"points {status.get('points_coarse')} coarse + {status.get('points_fine')} fine"
            f" = {status.get('points_total')}, {status.get('rois')} ROIs, "
            f"{status.get('rays')} rays  ",
            f"device {float(status.get('device_seconds') or 0):.1f} s, wall "
            f"{float(status.get('wall_seconds') or 0):.1f} s  ",
        ]
        if status.get("last_error"):
            lines.append(f"last error: {status['last_error']}  ")
        if status.get("resumable"):
            lines.append(f"continue with `selscan resume {status.get('session_dir')}`  ")
        lines.append(" · ".join(f"[{name}]({url})" for name, url in links.items()))
        self._set("result", self.result, "\n".join(lines))
        self.result.visible = True

    # ------------------------------------------------------------- scene
    def add_batch(self, batch: CloudBatch, range_m: float | None) -> None:
        """Draw one batch of new points in its level's colour."""
        size = 0.008 * (range_m or 1.0) * (0.6 if batch.level else 1.0)
        handle = self.server.scene.add_point_cloud(
            f"/cloud/L{batch.level}/{len(self._clouds)}",
            batch.points.astype(np.float32),
            level_colour(batch.level),
            point_size=size,
            point_shape="circle",
            point_shading="flat",
            visible=self._level_visible(batch.level),
        )
        self._clouds.append((batch.level, handle))
        if not self._camera_set and batch.level == 0:
            self._aim(batch.points)

    def _aim(self, points: FloatArray) -> None:
        centre = points.mean(axis=0)
        distance = float(np.linalg.norm(centre)) or 1.0
        camera = self.server.initial_camera
        camera.look_at = (float(centre[0]), float(centre[1]), float(centre[2]))
        camera.position = (0.35 * distance, 0.3 * distance, -0.25 * distance)
        camera.up = (0.0, 1.0, 0.0)
        for client in self.server.get_clients().values():
            client.camera.look_at = camera.look_at
            client.camera.position = camera.position
        self._camera_set = True

    def set_outlines(self, outlines: dict[int, FloatArray]) -> None:
        """The planned ROI windows' borders, per level."""
        for level, segments in outlines.items():
            self._nodes[f"roi{level}"] = self.server.scene.add_line_segments(
                f"/roi/L{level}",
                segments.astype(np.float32),
                OUTLINE_COLOUR,
                thickness=1.2,
                thickness_units="screen",
                visible=self.show_rois.value,
            )

    def set_map(self, segments: FloatArray) -> None:
        """The coarse scan's GNG map (its edges)."""
        self._nodes["map"] = self.server.scene.add_line_segments(
            "/gng", segments.astype(np.float32), MAP_COLOUR, thickness=1.5,
            thickness_units="screen", visible=self.show_map.value,
        )  # fmt: skip

    def clear(self) -> None:
        """Remove every drawn cloud, outline and map (another session is chosen)."""
        for _, handle in self._clouds:
            handle.remove()
        for handle in self._nodes.values():
            handle.remove()
        self._clouds, self._nodes = [], {}
        self._camera_set = False
        self._last.pop("result", None)
        self.result.visible = False

    def _level_visible(self, level: int) -> bool:
        return bool(self.show_coarse.value if level == 0 else self.show_fine.value)

    def _apply_visibility(self) -> None:
        for level, handle in self._clouds:
            handle.visible = self._level_visible(level)
        for name, handle in self._nodes.items():
            handle.visible = bool(self.show_map.value if name == "map" else self.show_rois.value)
