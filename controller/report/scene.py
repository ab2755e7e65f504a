"""A renderer-neutral description of one report figure: coloured points and line segments.

The figures are built once as layers (:mod:`controller.report.figures`) and drawn by whichever
renderer works on the machine (Open3D offscreen or matplotlib), so both show the same thing.
Every figure is seen from the scanner: the scanner frame has +Z along the beam at pan=tilt=0 and
+Y up, so looking from the origin down +Z puts +X on the left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
RGB = tuple[float, float, float]


@dataclass(frozen=True)
class PointLayer:
    """Points with one colour each, as markers sized to about touch (``scale`` times that).

    ``min_px`` keeps sparse-looking but important points (map nodes) visible.

    Attributes
    ----------
    points : (n, 3) float
        Scanner-frame metres.
    colors : (n, 3) float
        RGB in [0, 1].
    """

    points: FloatArray
    colors: FloatArray
    scale: float = 1.0
    min_px: float = 1.2


@dataclass(frozen=True)
class LineLayer:
    """Line segments, e.g. map edges.

    Attributes
    ----------
    segments : (m, 2, 3) float
        Start and end of every segment, scanner-frame metres.
    colors : (m, 3) float
        RGB in [0, 1].
    width_px : float
        Line width in pixels.
    """

    segments: FloatArray
    colors: FloatArray
    width_px: float = 1.0


@dataclass(frozen=True)
class ColorBar:
    """A continuous colour scale shown beside the figure."""

    cmap: str
    vmin: float
    vmax: float
    label: str


@dataclass(frozen=True)
class FigureSpec:
    """One figure of the report: file stem, title, caption and what to draw, in order."""

    name: str
    title: str
    caption: str
    layers: tuple[PointLayer | LineLayer, ...]
    legend: tuple[tuple[str, RGB], ...] = ()
    colorbar: ColorBar | None = None
    notes: dict[str, str] = field(default_factory=dict)

    def all_points(self) -> FloatArray:
        """(k, 3) every point and segment end of the figure (for framing the view)."""
        parts = [
            layer.points if isinstance(layer, PointLayer) else layer.segments.reshape(-1, 3)
            for layer in self.layers
        ]
        parts = [p for p in parts if p.size]
        return np.concatenate(parts) if parts else np.zeros((0, 3))


def marker_spacing(points: FloatArray, sample: int = 4000) -> float:
    """Typical distance between neighbouring points as seen from the scanner (metres).

    The median nearest-neighbour distance in the front (X, Y) projection of a subsample: it
    sizes markers so that a dense fine patch and a sparse coarse raster both read as surfaces.
    """
    xy = np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, :2]
    if xy.shape[0] < 2:
        return 0.0
    queries = xy
    if xy.shape[0] > sample:
        queries = xy[np.linspace(0, xy.shape[0] - 1, sample).astype(np.int64)]
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(xy).query(queries, k=2)
    nearest = dist[:, 1]
    nearest = nearest[nearest > 0]
    return float(np.median(nearest)) if nearest.size else 0.0
