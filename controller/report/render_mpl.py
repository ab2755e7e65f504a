"""Draw a :class:`~controller.report.scene.FigureSpec` with matplotlib's headless Agg backend.

The view is the scanner's: an orthographic front projection on the (X, Y) plane with X
increasing to the left (the scanner looks down +Z with +Y up), equal axes in metres. Within a
point layer the far points are drawn first so near surfaces stay on top. Markers are sized
from the layer's own point spacing, so a sparse coarse raster and a dense fine patch both read
as surfaces.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

from controller.report.scene import FigureSpec, FloatArray, LineLayer, PointLayer, marker_spacing

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

WIDTH_PX = 900
HEIGHT_PX = 700
DPI = 100
MIN_MARKER_PX = 1.2
MAX_MARKER_PX = 14.0


def new_figure(width_px: int = WIDTH_PX, height_px: int = HEIGHT_PX) -> Figure:
    """A figure on the Agg canvas (no GUI, no global pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes at its own size."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _frame(ax: Axes, pts: FloatArray) -> float:
    """Frame the points with equal axes, +X to the left; return pixels per metre.

    The limits are widened along one direction to the axes box's aspect ratio, so nothing is
    cut off and a metre is as long across as up.
    """
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2 * 1.04, 1e-3)
    box = ax.get_window_extent()
    box_aspect = box.width / box.height
    if half[0] / half[1] < box_aspect:
        half[0] = half[1] * box_aspect
    else:
        half[1] = half[0] / box_aspect
    ax.set_xlim(float(centre[0] + half[0]), float(centre[0] - half[0]))  # +X to the left
    ax.set_ylim(float(centre[1] - half[1]), float(centre[1] + half[1]))
    ax.set_aspect("equal", adjustable="box")
    return float(box.width / (2 * half[0]))


def _marker_area(layer: PointLayer, px_per_m: float) -> float:
    """Scatter marker area (points^2) so neighbouring markers about touch."""
    diameter_px = marker_spacing(layer.points) * px_per_m * layer.scale
    diameter_px = float(np.clip(diameter_px, max(MIN_MARKER_PX, layer.min_px), MAX_MARKER_PX))
    diameter_pt = diameter_px * 72.0 / DPI
    return diameter_pt**2


def draw_layers(ax: Axes, spec: FigureSpec) -> None:
    """Draw every layer of ``spec`` on ``ax`` in the scanner's front view."""
    from matplotlib.collections import LineCollection

    pts = spec.all_points()
    px_per_m = _frame(ax, pts) if pts.size else 1.0
    for layer in spec.layers:
        if isinstance(layer, LineLayer):
            if layer.segments.size:
                lines = LineCollection(
                    list(layer.segments[:, :, :2]),
                    colors=layer.colors,
                    linewidths=layer.width_px * 72.0 / DPI,
                )
                ax.add_collection(lines)
            continue
        if not layer.points.size:
            continue
        order = np.argsort(-layer.points[:, 2], kind="stable")
        ax.scatter(
            layer.points[order, 0],
            layer.points[order, 1],
            s=_marker_area(layer, px_per_m),
            c=layer.colors[order],
            marker="o",
            linewidths=0,
        )
    ax.set_xlabel("x (m): + to the left, as seen from the scanner")
    ax.set_ylabel("y (m): up")
    ax.grid(True, linewidth=0.3, alpha=0.5)


def decorate(fig: Figure, ax: Axes, spec: FigureSpec) -> None:
    """Title and legend."""
    from matplotlib.lines import Line2D

    ax.set_title(spec.title, fontsize=13)
    if spec.legend:
        handles = [
            Line2D([], [], marker="o", linestyle="", color=rgb, markersize=7, label=label)
            for label, rgb in spec.legend
        ]
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)


def add_colorbar(fig: Figure, ax: Axes, spec: FigureSpec) -> None:
    """The colour scale, if the figure has one (it narrows the axes, so add it first)."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    if spec.colorbar is not None:
        cb = spec.colorbar
        mappable = ScalarMappable(Normalize(cb.vmin, cb.vmax), colormaps[cb.cmap])
        fig.colorbar(mappable, ax=ax, label=cb.label, fraction=0.04, pad=0.02)


def render_matplotlib(spec: FigureSpec) -> bytes:
    """The figure as a PNG of WIDTH_PX x HEIGHT_PX pixels."""
    fig = new_figure()
    ax = fig.add_axes((0.1, 0.09, 0.78 if spec.colorbar else 0.86, 0.84))
    add_colorbar(fig, ax, spec)
    draw_layers(ax, spec)
    decorate(fig, ax, spec)
    return png_bytes(fig)
