"""The report's interactive 3D view: the merged model coloured by level, drawn by plotly.js.

plotly embeds its whole library inline (``include_plotlyjs=True``), so the page stays one file
that opens offline: no CDN, no file beside it. Points are sent as base64 float32 typed arrays
(16 bytes a point) and decimated to :data:`MAX_POINTS`, which with plotly.js (about 4.8 MB) and
the PNG figures keeps ``report.html`` under about 20 MB for a session of any size. One trace per
level, so a click on the legend hides or shows a level, and the coarse scan's GNG map as a
trace shown on a click. Before a session is merged, the view shows what was scanned so far (the
coarse cloud and each level's fine points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.report.data import SessionView
from controller.report.figures import LEVEL_COLOURS

MAX_POINTS = 200_000
DECIMATION_SEED = 0  # a report of the same session shows the same points
DIV_ID = "view3d"


@dataclass(frozen=True)
class LevelPoints:
    """The points of one level in the view: what is drawn, out of how many."""

    level: int
    points: npt.NDArray[np.float32]
    total: int


def view_points(view: SessionView) -> tuple[list[LevelPoints], str]:
    """The points to draw per level, decimated together, and what they are (for the caption)."""
    if view.merged is not None and view.merged_level is not None:
        points, levels = view.merged, view.merged_level
        what = "the merged model"
    else:
        parts = [view.coarse, *(f.points for f in view.fine)]
        points = np.concatenate(parts)
        levels = np.concatenate(
            [np.zeros(view.coarse.shape[0], dtype=np.int64)]
            + [np.full(f.points.shape[0], f.level, dtype=np.int64) for f in view.fine]
        )
        what = "the points scanned so far (the session is not merged yet)"
    keep = decimate(points.shape[0], MAX_POINTS)
    return [
        LevelPoints(int(level), points[keep][levels[keep] == level].astype(np.float32),
                    int((levels == level).sum()))
        for level in np.unique(levels)
    ], what  # fmt: skip


def decimate(n: int, budget: int) -> npt.NDArray[np.int64]:
    """Indices of at most ``budget`` of ``n`` points, a uniform random choice kept in order.

    Uniform, so every level keeps its share of the points and dense patches stay dense.
    """
    if n <= budget:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(DECIMATION_SEED)
    return np.sort(rng.choice(n, size=budget, replace=False)).astype(np.int64)


def _hex(level: int) -> str:
    r, g, b = (round(255 * c) for c in LEVEL_COLOURS[level % len(LEVEL_COLOURS)])
    return f"#{r:02x}{g:02x}{b:02x}"


def _label(level: int) -> str:
    return "coarse (level 0)" if level == 0 else f"fine level {level}"


def map_polyline(nodes: npt.NDArray[np.float64], edges: npt.NDArray[np.int64]) -> np.ndarray:
    """(3m, 3) float32: each edge's two ends then a NaN row, which breaks the line there."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    gaps = np.full((e.shape[0], 3), np.nan)
    line = np.stack([nodes[e[:, 0]], nodes[e[:, 1]], gaps], axis=1)
    return line.reshape(-1, 3).astype(np.float32)


def _map_trace(nodes: npt.NDArray[np.float64], edges: npt.NDArray[np.int64]) -> object:
    """The coarse scan's GNG map (edges), hidden until its legend entry is clicked."""
    import plotly.graph_objects as go

    line = map_polyline(nodes, edges)
    return go.Scatter3d(
        x=line[:, 0],
        y=line[:, 1],
        z=line[:, 2],
        mode="lines",
        name=f"GNG map: {nodes.shape[0]} nodes, {len(edges)} edges",
        line={"color": "#40404c", "width": 3},
        visible="legendonly",
        hoverinfo="skip",
    )


def view_html(view: SessionView) -> tuple[str, str]:
    """The view as an HTML fragment (plotly.js inline) and its caption."""
    import plotly.graph_objects as go
    import plotly.io as pio

    levels, what = view_points(view)
    fig = go.Figure()
    for lv in levels:
        fig.add_trace(
            go.Scatter3d(
                x=lv.points[:, 0],
                y=lv.points[:, 1],
                z=lv.points[:, 2],
                mode="markers",
                name=f"{_label(lv.level)}: {lv.points.shape[0]} points",
                marker={"size": 2.5 if lv.level == 0 else 2.0, "color": _hex(lv.level)},
                hovertemplate="x %{x:.4f} m<br>y %{y:.4f} m<br>z %{z:.4f} m<extra>"
                + _label(lv.level)
                + "</extra>",
            )
        )
    if view.map is not None:
        fig.add_trace(_map_trace(view.map.nodes_m, view.map.edges))
    fig.update_layout(
        height=640,
        margin={"l": 0, "r": 0, "t": 0, "b": 0},
        legend={"itemsizing": "constant", "x": 0.01, "y": 0.99},
        scene={
            "aspectmode": "data",
            "xaxis_title": "x (m)",
            "yaxis_title": "y (m)",
            "zaxis_title": "z (m)",
            # from behind the scanner, looking down +Z with +Y up, as the PNG figures
            "camera": {"up": {"x": 0, "y": 1, "z": 0}, "eye": {"x": 0.0, "y": 0.35, "z": -2.1}},
        },
    )
    fragment = pio.to_html(
        fig,
        include_plotlyjs=True,
        full_html=False,
        div_id=DIV_ID,
        config={"displaylogo": False, "responsive": True},
    )
    shown = sum(lv.points.shape[0] for lv in levels)
    total = sum(lv.total for lv in levels)
    share = (
        f"all {total} points" if shown == total else f"{shown} of {total} points (uniform sample)"
    )
    caption = (
        f"Interactive 3D view of {what}, coloured by level: {share}. Drag to rotate, scroll to "
        "zoom, click a level in the legend to hide or show it (or the GNG map to show it); it "
        "opens from the scanner's "
        "viewpoint (+Y up)."
    )
    return fragment, caption
