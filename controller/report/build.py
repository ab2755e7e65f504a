"""Put a session report together: load, build the figures, render them, write the page.

The renderer is chosen once per report: ``open3d`` (offscreen Filament) when asked or, for
``auto``, when :func:`~controller.report.render_o3d.probe_open3d` finds that it works here;
otherwise matplotlib's Agg backend, which needs nothing but the CPU.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from controller.errors import SessionStorageError
from controller.report.data import load_session
from controller.report.figures import build_figures, missing_figures
from controller.report.page import RenderedFigure, render_page
from controller.report.render_mpl import render_matplotlib
from controller.report.scene import FigureSpec
from controller.store import atomic_file

RendererName = Literal["auto", "open3d", "matplotlib"]
RENDERERS: tuple[str, ...] = ("auto", "open3d", "matplotlib")
REPORT_NAME = "report.html"


class RendererUnavailable(RuntimeError):
    """The renderer asked for by name does not work on this machine."""


class ReportOutputError(SessionStorageError):
    """The report folder or one of its files cannot be written."""


@dataclass(frozen=True)
class Report:
    """What was written: the page, the PNG files and which renderer drew them."""

    html: Path
    figures: tuple[Path, ...]
    renderer: str
    missing: tuple[str, ...]


def choose_renderer(name: RendererName) -> tuple[Callable[[FigureSpec], bytes], str]:
    """The drawing function and a note naming it (and why Open3D was not used, if not).

    Raises
    ------
    RendererUnavailable
        When ``open3d`` is asked for and its offscreen renderer does not work here.
    """
    if name == "matplotlib":
        return render_matplotlib, "matplotlib (Agg)"
    from controller.report.render_o3d import probe_open3d, render_open3d

    works, reason = probe_open3d()
    if works:
        return render_open3d, "the Open3D offscreen renderer"
    if name == "open3d":
        raise RendererUnavailable(
            f"Open3D's offscreen renderer does not work on this machine ({reason}); use "
            "--renderer matplotlib or auto"
        )
    return render_matplotlib, f"matplotlib (Agg); Open3D offscreen is unavailable here: {reason}"


def _make_folder(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportOutputError(
            f"{out}: cannot create the report folder ({err.strerror or err}); "
            "choose a writable --out"
        ) from err


def write_report(
    session_dir: Path, out_dir: Path | None = None, renderer: RendererName = "auto"
) -> Report:
    """Write ``report.html`` and one PNG per figure into ``out_dir`` (default: the session's
    ``report/`` folder).

    Raises
    ------
    ReportInputError
        When the directory is not a session or holds no data yet.
    SessionStorageError
        When a session file is unreadable.
    ReportOutputError
        When the output folder or a file in it cannot be written.
    RendererUnavailable
        When the named renderer does not work here.
    """
    view = load_session(session_dir)
    out = Path(out_dir) if out_dir is not None else Path(session_dir) / "report"
    draw, note = choose_renderer(renderer)
    _make_folder(out)
    specs = build_figures(view)
    try:
        rendered = [RenderedFigure(spec, draw(spec)) for spec in specs]
    except RuntimeError as err:  # Open3D passed the probe but failed on a real figure
        if draw is render_matplotlib:
            raise
        if renderer == "open3d":
            raise RendererUnavailable(
                f"Open3D's offscreen renderer failed: {err}; use --renderer matplotlib or auto"
            ) from err
        note = f"matplotlib (Agg); the Open3D offscreen renderer failed: {err}"
        rendered = [RenderedFigure(spec, render_matplotlib(spec)) for spec in specs]
    missing = missing_figures(view)
    files = {f"{fig.spec.name}.png": fig.png for fig in rendered}
    files[REPORT_NAME] = render_page(view, rendered, missing, note).encode("utf-8")
    try:
        for name, data in files.items():
            with atomic_file(out / name) as f:
                f.write(data)
            (out / name).chmod(0o644)  # a report is for sharing (temp files start at 0600)
    except (OSError, SessionStorageError) as err:
        raise ReportOutputError(
            f"{out}: cannot write the report ({err}); choose a writable --out"
        ) from err
    figures = tuple(out / f"{fig.spec.name}.png" for fig in rendered)
    return Report(out / REPORT_NAME, figures, note, tuple(missing))
