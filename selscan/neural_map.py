"""The trained map that GNG and NG both return, and that ROI detection reads."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class NeuralMap:
    """A node graph in the space it was trained in (normally the normalised cloud's).

    Attributes
    ----------
    nodes : (n, 3) float64
        Node positions.
    edges : (e, 2) int64
        Undirected edges as node index pairs with ``i < j``, sorted, no duplicates.
    edge_ages : (e,) int64
        Age of each edge at the end of training.
    errors : (n,) float64
        Accumulated (squared-distance) error per node; zeros for NG.
    signals : int
        Input signals processed.
    epochs : float
        Signals divided by the number of points.
    train_seconds : float
        Wall time of training alone.
    stop_reason : str
        Which stopping rule ended training (``max_nodes``, ``target_error``, ...).
    """

    nodes: npt.NDArray[np.float64]
    edges: npt.NDArray[np.int64]
    edge_ages: npt.NDArray[np.int64]
    errors: npt.NDArray[np.float64]
    signals: int
    epochs: float
    train_seconds: float
    stop_reason: str

    @property
    def size(self) -> int:
        """Number of nodes."""
        return int(self.nodes.shape[0])
