"""Cues of a GNG (or NG) map, drawn onto the cells of the scan's range image.

A map trained on the coarse cloud links nearby nodes. Two properties of the map point at the
geometry a coarse raster resolves badly:

- **long edges**: an edge whose 3-D length is large against the angular separation of its two
  nodes as seen from the scanner. On a surface facing the scanner, neighbouring nodes ``u, v``
  at range ``r`` and angle ``a`` apart are about ``r * a`` apart; an edge much longer than that
  (``length / (min(r_u, r_v) * a) > edge_ratio``) spans a depth step or a surface seen at
  grazing incidence. Every cell the edge's pan/tilt segment crosses is flagged, since the step
  lies somewhere between the two nodes;
- **node curvature**: the PCA surface variation ``l0 / (l0 + l1 + l2)`` of a node and its map
  neighbours (at least three). A node above ``curvature`` sits on a crease or a tight bend;
  its own cell is flagged.

Nodes are taken back to scanner-frame metres with the map's normalisation first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan.geometry import polar_from_points
from selscan.strategies.base import MapModel
from selscan.strategies.range_image import RangeImage

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class MapCueParams:
    """Thresholds of the map cues; ``curvature = 0`` switches node curvature off."""

    edge_ratio: float = 3.0
    curvature: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.edge_ratio) and self.edge_ratio > 1.0):
            raise ValueError(f"edge_ratio must be a number above 1, got {self.edge_ratio}")
        if not (0.0 <= self.curvature < 1.0 / 3.0):
            raise ValueError(
                f"curvature must lie in [0, 1/3) (0 switches it off), got {self.curvature}"
            )


@dataclass(frozen=True)
class MapCues:
    """Cells flagged by each map cue, and how many edges / nodes triggered them."""

    long_edge: BoolArray
    curved_node: BoolArray
    long_edges: int
    curved_nodes: int

    @property
    def any(self) -> BoolArray:
        """Cells flagged by at least one map cue."""
        return np.asarray(self.long_edge | self.curved_node, dtype=bool)


def edge_ratios(nodes_m: FloatArray, edges: IntArray) -> FloatArray:
    """``length / (min range x angular separation)`` of every edge (inf for coincident rays)."""
    if edges.size == 0:
        return np.zeros(0)
    a, b = nodes_m[edges[:, 0]], nodes_m[edges[:, 1]]
    length = np.linalg.norm(a - b, axis=1)
    ra, rb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(ra * rb, 1e-300)
    sep = np.arccos(np.clip(cos, -1.0, 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = length / (np.minimum(ra, rb) * sep)
    return np.asarray(np.where(length > 0, ratio, 0.0), dtype=np.float64)


def node_variation(nodes_m: FloatArray, edges: IntArray) -> FloatArray:
    """PCA surface variation of each node with its map neighbours (0 with fewer than three)."""
    n = nodes_m.shape[0]
    out = np.zeros(n)
    if edges.size == 0:
        return out
    both = np.concatenate([edges, edges[:, ::-1]])
    order = np.argsort(both[:, 0], kind="stable")
    src, dst = both[order, 0], both[order, 1]
    starts = np.searchsorted(src, np.arange(n + 1))
    for i in range(n):
        nbrs = dst[starts[i] : starts[i + 1]]
        if nbrs.size < 3:
            continue
        ring = nodes_m[np.concatenate([[i], nbrs])]
        eig = np.linalg.eigvalsh(np.cov(ring.T))
        total = float(eig.sum())
        out[i] = float(max(eig[0], 0.0)) / total if total > 0 else 0.0
    return out


def _segment_cells(
    image: RangeImage, pan: FloatArray, tilt: FloatArray, edges: IntArray
) -> BoolArray:
    """Cells crossed by the pan/tilt segments of ``edges`` (sampled at a quarter cell)."""
    out = np.zeros(image.shape, dtype=bool)
    if edges.size == 0:
        return out
    p0, p1 = pan[edges[:, 0]], pan[edges[:, 1]]
    t0, t1 = tilt[edges[:, 0]], tilt[edges[:, 1]]
    span = np.hypot((p1 - p0) / image.pan_step_deg, (t1 - t0) / image.tilt_step_deg)
    counts = np.ceil(4 * span).astype(np.int64) + 1
    which = np.repeat(np.arange(edges.shape[0]), counts)
    first = np.cumsum(counts) - counts
    frac = (np.arange(which.size) - first[which]) / np.maximum(counts[which] - 1, 1)
    rows, cols, inside = image.cells_of(
        p0[which] + frac * (p1 - p0)[which], t0[which] + frac * (t1 - t0)[which]
    )
    out[rows[inside], cols[inside]] = True
    return out


def map_cues(image: RangeImage, model: MapModel, params: MapCueParams | None = None) -> MapCues:
    """Long edges and curved nodes of ``model``, as cells of ``image``."""
    p = params or MapCueParams()
    none = np.zeros(image.shape, dtype=bool)
    nodes = np.asarray(model.neural_map.nodes, dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(model.neural_map.edges, dtype=np.int64).reshape(-1, 2)
    if nodes.shape[0] == 0 or 0 in image.shape:
        return MapCues(none, none.copy(), 0, 0)
    nodes_m = model.normalization.invert(nodes)
    pan, tilt, _ = polar_from_points(nodes_m)
    long_edges = edges[edge_ratios(nodes_m, edges) > p.edge_ratio]
    long_cells = _segment_cells(image, pan, tilt, long_edges)
    curved = none.copy()
    n_curved = 0
    if p.curvature > 0:
        bent = np.flatnonzero(node_variation(nodes_m, edges) > p.curvature)
        rows, cols, inside = image.cells_of(pan[bent], tilt[bent])
        curved[rows[inside], cols[inside]] = True
        n_curved = int(bent.size)
    return MapCues(long_cells, curved, int(long_edges.shape[0]), n_curved)
