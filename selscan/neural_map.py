"""The trained map that GNG and NG both return, and that ROI detection reads."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Convergence:
    """What adapting a grown map without insertion did to it.

    ``error_grown`` and ``error_converged`` are the mean Euclidean quantisation errors over all
    points (in the space trained in) when growth stopped and after ``epochs`` whole passes of
    adaptation; ``epochs == 0`` is the grown map as it is (the paper's form). ``seconds`` is
    the wall time of the adaptation and of its error checks.
    """

    error_grown: float
    error_converged: float
    epochs: int
    seconds: float

    @property
    def converged(self) -> bool:
        """Whether the map was adapted at all after growth."""
        return self.epochs > 0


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
    convergence : Convergence or None
        The adaptation after growth (:func:`selscan.gng.train_converged_gng`); None for a map
        trained without that step (NG, :func:`selscan.gng.train_gng`, or a map stored before
        the step existed).
    """

    nodes: npt.NDArray[np.float64]
    edges: npt.NDArray[np.int64]
    edge_ages: npt.NDArray[np.int64]
    errors: npt.NDArray[np.float64]
    signals: int
    epochs: float
    train_seconds: float
    stop_reason: str
    convergence: Convergence | None = None

    @property
    def size(self) -> int:
        """Number of nodes."""
        return int(self.nodes.shape[0])
