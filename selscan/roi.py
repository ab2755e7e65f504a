"""Regions of interest: the dense parts of a GNG / NG map (Cretu, Petriu, Payeur 2008, III.B).

The paper's rule: compute the mean length of all map edges, use it as the threshold, remove
the edges longer than it and the nodes left without an edge; what stays connected marks the
regions that deserve a finer scan. A map grows more, and so shorter-edged, nodes where the cloud
is dense or curved, so short edges mean "detail here".

The rule compares lengths, so it runs in the space the map was trained in (normally the
isotropically normalised cloud, where it is the same as in metres). Boxes and centroids are
reported in the coordinates of the points passed in: with a ``normalization`` the points are in
the cloud's own units and the map is mapped back for the report.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from selscan.neural_map import NeuralMap

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]

DEFAULT_FACTOR = 1.0
DEFAULT_MIN_NODES = 3


class _Normalization(Protocol):
    def apply(self, points: npt.ArrayLike) -> FloatArray: ...

    def invert(self, points: npt.ArrayLike) -> FloatArray: ...


@dataclass(frozen=True)
class Region:
    """One region of interest.

    Attributes
    ----------
    id : int
        0 for the largest region, then by decreasing size.
    node_ids : (k,) int64
        Map nodes in the region, ascending.
    point_ids : (m,) int64
        Rows of the input cloud whose winning (nearest) node is in the region, ascending.
    bbox_min, bbox_max : (3,) float64
        Axis-aligned box around the region's nodes and points, in the points' coordinates.
    centroid : (3,) float64
        Mean of the region's points (of its nodes when it wins no point).
    """

    id: int
    node_ids: IntArray
    point_ids: IntArray
    bbox_min: FloatArray
    bbox_max: FloatArray
    centroid: FloatArray

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: counts instead of id lists, plain floats."""
        return {
            "id": self.id,
            "nodes": int(self.node_ids.size),
            "points": int(self.point_ids.size),
            "bbox_min": [float(v) for v in self.bbox_min],
            "bbox_max": [float(v) for v in self.bbox_max],
            "centroid": [float(v) for v in self.centroid],
        }


@dataclass(frozen=True)
class RoiDetection:
    """The regions and how they were found.

    Attributes
    ----------
    regions : tuple of Region
        Largest first, ids 0..k-1; components under ``min_nodes`` nodes are left out.
    mean_edge_length : float
        Mean length of every map edge, in the map's units (nan for a map without edges).
    threshold : float
        ``factor * mean_edge_length``: edges longer than this were dropped.
    kept_edges : (e, 2) int64
        The edges that survived the threshold.
    small_regions : int
        Components dropped for having fewer than ``min_nodes`` nodes.
    """

    regions: tuple[Region, ...]
    mean_edge_length: float
    threshold: float
    kept_edges: IntArray
    small_regions: int

    def point_labels(self, n_points: int) -> IntArray:
        """(n,) int64 region id of every input point, -1 outside every region."""
        labels = np.full(n_points, -1, dtype=np.int64)
        for region in self.regions:
            labels[region.point_ids] = region.id
        return labels

    def node_labels(self, n_nodes: int) -> IntArray:
        """(m,) int64 region id of every map node, -1 outside every region."""
        labels = np.full(n_nodes, -1, dtype=np.int64)
        for region in self.regions:
            labels[region.node_ids] = region.id
        return labels


def detect_regions(
    neural_map: NeuralMap,
    points: npt.ArrayLike,
    *,
    factor: float = DEFAULT_FACTOR,
    min_nodes: int = DEFAULT_MIN_NODES,
    normalization: _Normalization | None = None,
    winners: npt.ArrayLike | None = None,
) -> RoiDetection:
    """Find the regions of interest of a trained map.

    Parameters
    ----------
    neural_map
        The trained map, in its training space.
    points : (n, 3) float
        The cloud the map models: in the map's space, or in the cloud's own units when
        ``normalization`` is given. Boxes and centroids come out in these coordinates.
    factor
        Threshold = ``factor`` x mean edge length (the paper: 1.0). Lower keeps only the
        densest parts.
    min_nodes
        Smallest region kept, in nodes (at least 2: a node needs an edge to stay).
    normalization
        The transform from the points' units to the map's (``apply``/``invert``).
    winners : (n,) int, optional
        Precomputed nearest node of every point (map space), to avoid a second search.

    Raises
    ------
    ValueError
        For a non-positive factor, ``min_nodes < 2``, or points/winners of the wrong shape.
    """
    if not factor > 0.0:
        raise ValueError(f"the threshold factor must be positive; got {factor}")
    if int(min_nodes) != min_nodes or min_nodes < 2:
        raise ValueError(f"min_nodes must be an integer >= 2; got {min_nodes}")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be an (n, 3) array; got shape {pts.shape}")
    nodes = np.asarray(neural_map.nodes, dtype=np.float64)
    edges = np.asarray(neural_map.edges, dtype=np.int64).reshape(-1, 2)
    owner = _winners(pts, nodes, normalization, winners)

    lengths = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    mean_length = float(lengths.mean()) if lengths.size else float("nan")
    threshold = factor * mean_length
    kept = edges[lengths <= threshold]
    components = _components(nodes.shape[0], kept)

    report_nodes = normalization.invert(nodes) if normalization is not None else nodes
    groups = [c for c in components if c.size >= min_nodes]
    region_of_node = np.full(nodes.shape[0], -1, dtype=np.int64)
    for index, group in enumerate(groups):
        region_of_node[group] = index
    point_region = region_of_node[owner] if owner.size else owner
    members = _split_by_label(point_region, len(groups))
    unsorted = [_region(group, members[i], pts, report_nodes) for i, group in enumerate(groups)]
    unsorted.sort(key=lambda r: (-r.node_ids.size, -r.point_ids.size, int(r.node_ids[0])))
    regions = tuple(replace(r, id=i) for i, r in enumerate(unsorted))
    return RoiDetection(regions, mean_length, threshold, kept, len(components) - len(groups))


def _winners(
    pts: FloatArray,
    nodes: FloatArray,
    normalization: _Normalization | None,
    winners: npt.ArrayLike | None,
) -> IntArray:
    if winners is not None:
        owner = np.asarray(winners, dtype=np.int64)
        if owner.shape != (pts.shape[0],):
            raise ValueError(f"winners must have shape ({pts.shape[0]},); got {owner.shape}")
        if owner.size and (owner.min() < 0 or owner.max() >= nodes.shape[0]):
            raise ValueError("winners must be node indices of this map")
        return owner
    if nodes.shape[0] == 0 or pts.shape[0] == 0:
        return np.zeros(0 if nodes.shape[0] == 0 else pts.shape[0], dtype=np.int64)
    from selscan.quantization import nearest_nodes

    in_map_space = normalization.apply(pts) if normalization is not None else pts
    return nearest_nodes(in_map_space, nodes)


def _components(n_nodes: int, edges: IntArray) -> list[IntArray]:
    """Connected components of the graph, ignoring nodes without an edge."""
    if edges.shape[0] == 0:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    ones = np.ones(edges.shape[0], dtype=np.int8)
    graph = coo_matrix((ones, (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    _, labels = connected_components(graph, directed=False)
    linked = np.zeros(n_nodes, dtype=bool)
    linked[edges.ravel()] = True
    labels = np.where(linked, labels, -1)
    return [g for g in _split_by_label(labels, int(labels.max()) + 1) if g.size]


def _split_by_label(labels: IntArray, n_labels: int) -> list[IntArray]:
    """Indices grouped by label 0..n_labels-1 (ascending within each group); -1 is ignored."""
    order = np.argsort(labels, kind="stable")
    sorted_labels = labels[order]
    bounds = np.searchsorted(sorted_labels, np.arange(n_labels + 1))
    return [order[bounds[i] : bounds[i + 1]].astype(np.int64) for i in range(n_labels)]


def _region(
    node_ids: IntArray, point_ids: IntArray, pts: FloatArray, report_nodes: FloatArray
) -> Region:
    member_points = pts[point_ids]
    member_nodes = report_nodes[node_ids]
    span = np.concatenate([member_points, member_nodes])
    centroid = (member_points if point_ids.size else member_nodes).mean(axis=0)
    return Region(-1, node_ids, point_ids, span.min(axis=0), span.max(axis=0), centroid)
