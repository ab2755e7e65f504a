"""Neural Gas (Martinetz and Schulten, 1991) with competitive Hebbian edges: the paper's baseline.

A fixed number of nodes, started at distinct data points drawn from ``rng``. For signal t of
t_max (a fresh random permutation of the cloud each epoch), every node moves by
``eps(t) * exp(-k / lambda(t)) * (x - w)`` where k is its distance rank (0 for the winner), and
eps, lambda and the edge lifetime T all anneal exponentially, ``p(t) = p_i (p_f / p_i)^(t/t_max)``.
Edges (Martinetz and Schulten's topology-representing network): the winner's edges age by one,
the winner/second-nearest edge is set to age 0 (created if missing), and the winner's edges older
than T(t) are removed. Nodes are never removed, so a node may end without edges; ROI detection
drops those anyway.

Defaults: eps 0.5 -> 0.005, lambda 10 -> 0.01, T 20 -> 200 (the values of Martinetz, Berkovich
and Schulten 1993 and Fritzke's 1997 tutorial), one pass over the data. Ranks beyond
``lambda * ln(1 / H_MIN)`` (weight below 1e-5) are skipped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan import _ng_kernel as k
from selscan.gng import as_training_points
from selscan.neural_map import NeuralMap

INITIAL_WIDTH = 16


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a positive number; got {value!r}")


@dataclass(frozen=True)
class NGParams:
    """Neural Gas parameters (validated on construction).

    Attributes
    ----------
    n_nodes : int
        Map size, >= 2 and at most the number of points.
    eps_i, eps_f : float
        Initial and final step size, in (0, 1].
    lambda_i, lambda_f : float
        Initial and final neighbourhood range (in ranks), > 0.
    life_i, life_f : float
        Initial and final edge lifetime (in winner steps), > 0.
    max_epochs : int
        Passes over the data (t_max = max_epochs * N) unless max_signals is given.
    max_signals : int or None
        Exact number of signals t_max.
    """

    n_nodes: int
    eps_i: float = 0.5
    eps_f: float = 0.005
    lambda_i: float = 10.0
    lambda_f: float = 0.01
    life_i: float = 20.0
    life_f: float = 200.0
    max_epochs: int = 1
    max_signals: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n_nodes, bool) or int(self.n_nodes) != self.n_nodes:
            raise ValueError(f"n_nodes must be an integer; got {self.n_nodes!r}")
        if self.n_nodes < 2:
            raise ValueError(f"n_nodes must be at least 2; got {self.n_nodes}")
        for name in ("eps_i", "eps_f"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise ValueError(f"{name} must lie in (0, 1]; got {value!r}")
        for name in ("lambda_i", "lambda_f", "life_i", "life_f"):
            _positive(name, getattr(self, name))
        if isinstance(self.max_epochs, bool) or int(self.max_epochs) != self.max_epochs:
            raise ValueError(f"max_epochs must be an integer; got {self.max_epochs!r}")
        if self.max_epochs < 1:
            raise ValueError(f"max_epochs must be at least 1; got {self.max_epochs}")
        if self.max_signals is not None and (
            int(self.max_signals) != self.max_signals or self.max_signals < 1
        ):
            raise ValueError(f"max_signals must be a positive integer; got {self.max_signals!r}")


def _edges(
    nbr: npt.NDArray[np.int32],
    stamp: npt.NDArray[np.int64],
    deg: npt.NDArray[np.int32],
    wins: npt.NDArray[np.int64],
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    n = deg.shape[0]
    slots = np.arange(nbr.shape[1]) < deg[:, None].astype(np.int64)
    src = np.broadcast_to(np.arange(n)[:, None], slots.shape)[slots]
    dst = nbr[slots].astype(np.int64)
    age = wins[src] + wins[dst] - stamp[slots]
    keep = src < dst
    src, dst, age = src[keep], dst[keep], age[keep]
    order = np.lexsort((dst, src))
    return np.stack([src[order], dst[order]], axis=1).reshape(-1, 2), age[order]


_warm = False


def _warm_up() -> None:
    """Compile (or load from numba's cache) the kernel once, outside any timed region."""
    global _warm
    if not _warm:
        pts = np.random.default_rng(0).normal(size=(16, 3))
        _train(pts, NGParams(n_nodes=4), np.random.default_rng(0))
        _warm = True


def _train(pts: npt.NDArray[np.float64], params: NGParams, rng: np.random.Generator) -> NeuralMap:
    n_points = pts.shape[0]
    if params.n_nodes > n_points:
        raise ValueError(
            f"n_nodes={params.n_nodes} exceeds the {n_points} points: NG starts its nodes at "
            "distinct data points; use at most as many nodes as points"
        )
    t_max = params.max_signals if params.max_signals is not None else params.max_epochs * n_points
    w = np.ascontiguousarray(pts[rng.choice(n_points, size=params.n_nodes, replace=False)])
    wins = np.zeros(params.n_nodes, np.int64)
    nbr = np.zeros((params.n_nodes, INITIAL_WIDTH), np.int32)
    stamp = np.zeros((params.n_nodes, INITIAL_WIDTH), np.int64)
    deg = np.zeros(params.n_nodes, np.int32)
    t0 = time.perf_counter()
    done = 0
    while done < t_max:
        order = rng.permutation(n_points)
        pos = 0
        end = min(n_points, t_max - done)
        while pos < end:
            status, new_pos = k.run_ng(
                pts, order, pos, end, done, t_max, w, wins, nbr, stamp, deg,
                params.eps_i, params.eps_f, params.lambda_i, params.lambda_f,
                params.life_i, params.life_f,
            )  # fmt: skip
            done += int(new_pos) - pos
            pos = int(new_pos)
            if status == k.NEED_WIDTH:  # double the row width, then resume at that signal
                nbr = np.concatenate([nbr, np.zeros_like(nbr)], axis=1)
                stamp = np.concatenate([stamp, np.zeros_like(stamp)], axis=1)
    seconds = time.perf_counter() - t0
    edges, ages = _edges(nbr, stamp, deg, wins)
    return NeuralMap(
        nodes=w.copy(),
        edges=edges,
        edge_ages=ages,
        errors=np.zeros(params.n_nodes),
        signals=done,
        epochs=done / n_points,
        train_seconds=seconds,
        stop_reason="max_signals" if params.max_signals is not None else "max_epochs",
    )


def train_ng(points: npt.ArrayLike, params: NGParams, rng: np.random.Generator) -> NeuralMap:
    """Train a fixed-size Neural Gas map on a cloud (normally the normalised one).

    Parameters
    ----------
    points : (n, 3) float
        Training signals, finite, n >= max(2, params.n_nodes).
    params : NGParams
    rng : numpy.random.Generator
        Draws the start nodes, then one permutation per epoch.

    Returns
    -------
    NeuralMap
        Nodes, edges (i < j, sorted) and edge ages; errors are zeros (NG keeps none).

    Raises
    ------
    ValueError
        For a malformed cloud or more nodes than points.
    """
    pts = as_training_points(points)
    _warm_up()
    return _train(pts, params, rng)
