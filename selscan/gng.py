"""Growing Neural Gas (Fritzke, NIPS 7, 1995), every step as published, compiled with numba.

For each signal x (a data point): (2) find the nearest node s1 and the second nearest s2;
(3) age every edge of s1 by one; (4) add the *squared* distance |x - w_s1|^2 to s1's error;
(5) move s1 by eps_b (x - w_s1) and each topological neighbour n by eps_n (x - w_n); (6) set the
s1-s2 edge's age to 0, creating it if missing; (7) remove edges older than a_max, then nodes left
without an edge; (8) every lambda-th signal insert r = (w_q + w_f) / 2 between the max-error node q
and q's max-error neighbour f, replace the q-f edge by q-r and r-f, multiply E_q and E_f by alpha,
and set E_r (``insertion="nips1995"``: E_r = the new E_q, as in the NIPS paper;
``"tutorial1997"``: E_r = (E_q + E_f) / 2 as in Fritzke's 1997 tutorial, after the same alpha);
(9) multiply every error by d. Ties (equal distances or errors) go to the lower node index.

Defaults are the paper's lambda = 3 and a_max = 20 and Fritzke's 1995 values for the rest
(eps_b = 0.2, eps_n = 0.006, alpha = 0.5, d = 0.995).

Signals come in a fresh random order each epoch (a permutation drawn from ``rng``); the two start
nodes are two distinct data points drawn from ``rng`` first. Stopping, whichever comes first:
``max_nodes`` (training stops when an insertion reaches it), ``target_error`` (the mean Euclidean
quantisation error over all points, in the space trained in, checked every ``check_every``
signals), ``max_signals``, ``max_epochs``. With none of them given a run makes one pass over the
data (``max_epochs=1``): with lambda = 3 that grows about N/3 nodes, inside the 16-49 % of N the
paper reports. With only ``max_nodes`` and/or ``target_error`` given, ``SAFETY_EPOCHS`` bounds it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from selscan import _gng_state
from selscan._gng_kernel import DONE, MAX_NODES, NEED_GRID, NEED_NODES, NEED_WIDTH
from selscan.neural_map import NeuralMap
from selscan.quantization import quantization_error

InsertionVariant = Literal["nips1995", "tutorial1997"]
SAFETY_EPOCHS = 200
"""Epoch bound when only max_nodes and/or target_error are given (so a run always ends)."""


def _positive_int(name: str, value: int | None, minimum: int = 1) -> None:
    if value is None:
        return
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")


def _unit_interval(name: str, value: float, *, closed_low: bool = False) -> None:
    ok = (0.0 <= value <= 1.0) if closed_low else (0.0 < value <= 1.0)
    if not (math.isfinite(value) and ok):
        side = "[0, 1]" if closed_low else "(0, 1]"
        raise ValueError(f"{name} must lie in {side}; got {value!r}")


@dataclass(frozen=True)
class GNGParams:
    """Growing Neural Gas parameters (validated on construction).

    Attributes
    ----------
    eps_b, eps_n : float
        Step sizes of the winner and of its topological neighbours, in (0, 1].
    lam : int
        Signals between insertions (lambda). The paper: 3.
    a_max : int
        Maximum edge age. The paper: 20.
    alpha : float
        Factor on E_q and E_f at an insertion, in (0, 1].
    d : float
        Factor on every error after every signal, in (0, 1].
    insertion : {"nips1995", "tutorial1997"}
        How the new node's error is set (see the module docstring).
    max_nodes : int or None
        Training stops when an insertion brings the map to this size (>= 3).
    target_error : float or None
        Stop once the mean quantisation error (space trained in) is at or below this.
    check_every : int or None
        Signals between target-error checks; default max(100, ceil(N / 20)).
    max_signals, max_epochs : int or None
        Bounds on signals processed and on passes over the data.
    """

    eps_b: float = 0.2
    eps_n: float = 0.006
    lam: int = 3
    a_max: int = 20
    alpha: float = 0.5
    d: float = 0.995
    insertion: InsertionVariant = "nips1995"
    max_nodes: int | None = None
    target_error: float | None = None
    check_every: int | None = None
    max_signals: int | None = None
    max_epochs: int | None = None

    def __post_init__(self) -> None:
        _unit_interval("eps_b", self.eps_b)
        _unit_interval("eps_n", self.eps_n, closed_low=True)
        _unit_interval("alpha", self.alpha)
        _unit_interval("d", self.d)
        _positive_int("lam", self.lam)
        _positive_int("a_max", self.a_max, minimum=0)
        _positive_int("max_nodes", self.max_nodes, minimum=3)
        _positive_int("check_every", self.check_every)
        _positive_int("max_signals", self.max_signals)
        _positive_int("max_epochs", self.max_epochs)
        if self.insertion not in ("nips1995", "tutorial1997"):
            raise ValueError(
                f"insertion must be 'nips1995' or 'tutorial1997'; got {self.insertion!r}"
            )
        if self.target_error is not None and not (
            math.isfinite(self.target_error) and self.target_error > 0.0
        ):
            raise ValueError(f"target_error must be a positive number; got {self.target_error!r}")

    def signal_budget(self, n_points: int) -> int:
        """Most signals a run on n_points may take, after the default and safety rules."""
        bounds = []
        if self.max_signals is not None:
            bounds.append(self.max_signals)
        epochs = self.max_epochs
        if epochs is None and self.max_signals is None:
            no_rule = self.max_nodes is None and self.target_error is None
            epochs = 1 if no_rule else SAFETY_EPOCHS
        if epochs is not None:
            bounds.append(epochs * n_points)
        return min(bounds)

    def checks_every(self, n_points: int) -> int:
        """Signals between target-error checks for a cloud of n_points."""
        if self.check_every is not None:
            return self.check_every
        return max(100, math.ceil(n_points / 20))


def as_training_points(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Validate a training cloud: C-contiguous finite (n, 3) float64 with n >= 2.

    Raises
    ------
    ValueError
        Naming the problem (shape, NaN/inf rows, too few points).
    """
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must be an (n, 3) array of x, y, z; got shape {arr.shape}")
    if arr.shape[0] < 2:
        raise ValueError(f"training needs at least 2 points; got {arr.shape[0]}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise ValueError(
            f"points has {int(bad.sum())} rows with NaN or inf (first at row "
            f"{int(np.flatnonzero(bad)[0])}); drop them before training"
        )
    return arr


def train_gng(points: npt.ArrayLike, params: GNGParams, rng: np.random.Generator) -> NeuralMap:
    """Grow a GNG map on a cloud (normally the normalised one).

    Parameters
    ----------
    points : (n, 3) float
        Training signals, n >= 2, finite.
    params : GNGParams
    rng : numpy.random.Generator
        Draws the two start points, then one permutation per epoch.

    Returns
    -------
    NeuralMap
        Nodes, edges (i < j, sorted), edge ages and true (decayed) errors, in the space trained in.

    Raises
    ------
    ValueError
        For a malformed cloud.
    """
    pts = as_training_points(points)
    n_points = pts.shape[0]
    budget = params.signal_budget(n_points)
    check_every = params.checks_every(n_points) if params.target_error is not None else 0
    start = rng.choice(n_points, size=2, replace=False)
    state = _gng_state.GNGState.start(pts, start, params, budget)
    _gng_state.warm_up()
    t0 = time.perf_counter()
    reason = ""
    signals = 0
    next_check = check_every
    epochs_done = 0
    while not reason:
        order = rng.permutation(n_points)
        pos = 0
        while pos < n_points and not reason:
            end = min(n_points, pos + budget - signals)
            if check_every:
                end = min(end, pos + next_check - signals)
            status, new_pos = state.run(pts, order, pos, end)
            signals += new_pos - pos
            pos = new_pos
            if status == MAX_NODES:
                reason = "max_nodes"
            elif status == NEED_NODES:
                state.grow_nodes()
            elif status == NEED_WIDTH:
                state.widen()
            elif status == NEED_GRID:
                state.refine_grid()
            elif status != DONE:  # pragma: no cover - kernel contract
                raise RuntimeError(f"GNG kernel returned unknown status {status}")
            if not reason and check_every and signals >= next_check:
                next_check += check_every
                if quantization_error(pts, state.nodes()) <= float(params.target_error or 0.0):
                    reason = "target_error"
            if not reason and signals >= budget:
                reason = "max_signals" if params.max_signals == signals else "max_epochs"
        epochs_done += 1
        if not reason and params.max_epochs is not None and epochs_done >= params.max_epochs:
            reason = "max_epochs"
    seconds = time.perf_counter() - t0
    return state.to_map(signals, signals / n_points, seconds, reason)
