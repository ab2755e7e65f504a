"""The figures by which the paper compares GNG with NG (Table 1, Figs. 6-8), for one map.

Map size, edge count, mean quantisation error, training time and signals processed. The error
is the paper's "average distance between each data vector and its winning neuron", given twice:
in normalised units (what training sees, comparable across clouds) and in the cloud's own units
(what an operator reads: metres). The winner is chosen in the space the map was trained in and
the distance to it is then measured in the cloud's units, which stays right for a per-axis
normalisation too, where lengths do not scale by one factor.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from selscan.neural_map import NeuralMap

FloatArray = npt.NDArray[np.float64]


class _Normalization(Protocol):
    def apply(self, points: npt.ArrayLike) -> FloatArray: ...

    def invert(self, points: npt.ArrayLike) -> FloatArray: ...


@dataclass(frozen=True)
class MapMetrics:
    """Size, error and cost of one trained map.

    Attributes
    ----------
    map_size : int
        Nodes.
    edges : int
        Undirected edges.
    quantization_error : float
        Mean distance from each point to its winning node, in the cloud's units.
    quantization_error_normalized : float
        The same in the normalised units the map was trained in.
    train_seconds : float
        Wall time of training alone.
    signals : int
        Input signals processed.
    """

    map_size: int
    edges: int
    quantization_error: float
    quantization_error_normalized: float
    train_seconds: float
    signals: int

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values, keyed by field name."""
        return asdict(self)


def map_metrics(
    neural_map: NeuralMap,
    points: npt.ArrayLike,
    normalization: _Normalization,
    *,
    winners: npt.ArrayLike | None = None,
) -> MapMetrics:
    """Measure a map trained on ``normalization.apply(points)``.

    Parameters
    ----------
    neural_map
        The trained map, in normalised units.
    points : (n, 3) float
        The cloud in its own units, n >= 1.
    normalization
        The transform the map was trained under.
    winners : (n,) int, optional
        Precomputed nearest node of every point (normalised space).

    Raises
    ------
    ValueError
        For an empty cloud or map, or points/winners of the wrong shape.
    """
    from selscan.quantization import nearest_nodes

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (n, 3) array; got shape {pts.shape}")
    nodes = np.asarray(neural_map.nodes, dtype=np.float64)
    if nodes.shape[0] == 0:
        raise ValueError("the map has no nodes: its quantisation error is undefined")
    normalized = normalization.apply(pts)
    if winners is None:
        owner = nearest_nodes(normalized, nodes)
    else:
        owner = np.asarray(winners, dtype=np.int64)
        if owner.shape != (pts.shape[0],):
            raise ValueError(f"winners must have shape ({pts.shape[0]},); got {owner.shape}")
    error_normalized = np.linalg.norm(normalized - nodes[owner], axis=1).mean()
    error = np.linalg.norm(pts - normalization.invert(nodes)[owner], axis=1).mean()
    return MapMetrics(
        map_size=int(nodes.shape[0]),
        edges=int(np.asarray(neural_map.edges).reshape(-1, 2).shape[0]),
        quantization_error=float(error),
        quantization_error_normalized=float(error_normalized),
        train_seconds=float(neural_map.train_seconds),
        signals=int(neural_map.signals),
    )
