"""Nearest-node assignment and the mean quantisation error of a map.

The quantisation error is the paper's "average distance between each data vector and its winning
neuron": the mean *Euclidean* (not squared) distance, in whatever units the inputs are in. A k-d
tree (scipy's cKDTree) over the nodes makes one query per point, O(n log m), fast enough for a
million points against a few hundred thousand nodes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree


def _as_xyz(arr: npt.ArrayLike, what: str) -> npt.NDArray[np.float64]:
    out = np.asarray(arr, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != 3:
        raise ValueError(f"{what} must be an (n, 3) array; got shape {out.shape}")
    if not np.isfinite(out).all():
        raise ValueError(f"{what} contains NaN or inf; drop those rows first")
    return out


def nearest_distances(
    points: npt.ArrayLike, nodes: npt.ArrayLike
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Winning node and its distance for every point.

    Parameters
    ----------
    points : (n, 3) float
    nodes : (m, 3) float, m >= 1

    Returns
    -------
    winners : (n,) int64
        Index of the nearest node per point.
    distances : (n,) float64
        Euclidean distance to that node, in the inputs' units.

    Raises
    ------
    ValueError
        For malformed or non-finite inputs, or an empty node set.
    """
    pts = _as_xyz(points, "points")
    nds = _as_xyz(nodes, "nodes")
    if nds.shape[0] == 0:
        raise ValueError("the map has no nodes: there is nothing to assign points to")
    if pts.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float64)
    dist, idx = cKDTree(nds).query(pts, k=1)
    return np.asarray(idx, dtype=np.int64), np.asarray(dist, dtype=np.float64)


def nearest_nodes(points: npt.ArrayLike, nodes: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Index of the nearest node for every point, (n,) int64 (see `nearest_distances`)."""
    return nearest_distances(points, nodes)[0]


def quantization_error(points: npt.ArrayLike, nodes: npt.ArrayLike) -> float:
    """Mean Euclidean distance from each point to its nearest node, in the inputs' units.

    Raises
    ------
    ValueError
        For malformed inputs, an empty node set or an empty cloud.
    """
    _, dist = nearest_distances(points, nodes)
    if dist.size == 0:
        raise ValueError("the cloud is empty: the quantisation error is undefined")
    return float(dist.mean())
