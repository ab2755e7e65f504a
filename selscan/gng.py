"""Growing Neural Gas (Fritzke, NIPS 7, 1995), every step as published, compiled with numba.

For each signal x (a data point): (2) find the nearest node s1 and the second nearest s2;
(3) age every edge of s1 by one; (4) add the *squared* distance |x - w_s1|^2 to s1's error;
(5) move s1 by eps_b (x - w_s1) and each topological neighbour n by eps_n (x - w_n); (6) set the
s1-s2 edge's age to 0, creating it if missing; (7) remove edges older than a_max, then nodes left
without an edge; (8) every lambda-th signal insert r = (w_q + w_f) / 2 between the max-error node q
and q's max-error neighbour f, replace the q-f edge by q-r and r-f, multiply E_q and E_f by alpha,
and set E_r (``insertion="nips1995"``: E_r = the new E_q, as in the NIPS paper;
``"tutorial1997"``: E_r = (E_q + E_f) / 2 as in Fritzke's 1997 tutorial, after the same alpha);
(9) multiply every error by d. Step 8 inserts nothing when q and f are closer than
:func:`coincidence_tolerance` (1e-9 of the cloud's extent): such nodes stand for one location at
machine precision, and splitting them only grows a cluster on a near-duplicate spot. Ties
(equal distances or errors) go to the lower node index.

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

import time
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from selscan import _gng_state
from selscan._gng_kernel import DONE, MAX_NODES, NEED_GRID, NEED_NODES, NEED_WIDTH
from selscan._gng_state import COINCIDENT_RELATIVE, coincidence_tolerance
from selscan.gng_params import SAFETY_EPOCHS, GNGParams, InsertionVariant
from selscan.neural_map import Convergence, NeuralMap
from selscan.quantization import quantization_error

__all__ = [
    "COINCIDENT_RELATIVE",
    "SAFETY_EPOCHS",
    "ConvergedMap",
    "Convergence",
    "GNGParams",
    "InsertionVariant",
    "as_training_points",
    "coincidence_tolerance",
    "train_converged_gng",
    "train_gng",
]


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
    state, signals, reason, seconds = _grow(pts, params, rng)
    return state.to_map(signals, signals / pts.shape[0], seconds, reason)


def _make_room(state: _gng_state.GNGState, status: int) -> None:
    """Grow the storage the kernel stopped for (nothing for ``DONE``)."""
    if status == NEED_NODES:
        state.grow_nodes()
    elif status == NEED_WIDTH:
        state.widen()
    elif status == NEED_GRID:
        state.refine_grid()
    elif status != DONE:  # pragma: no cover - kernel contract
        raise RuntimeError(f"GNG kernel returned unknown status {status}")


def _grow(
    pts: npt.NDArray[np.float64], params: GNGParams, rng: np.random.Generator
) -> tuple[_gng_state.GNGState, int, str, float]:
    """The growth run: its state, signals fed, stop reason and seconds."""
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
            else:
                _make_room(state, status)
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
    return state, signals, reason, seconds


@dataclass(frozen=True)
class ConvergedMap:
    """A map grown, then adapted without insertion; the quantisation errors around that.

    ``error_grown`` and ``error_converged`` are the mean Euclidean quantisation errors over all
    points (in the space trained in) when growth stopped and after the adaptation epochs;
    ``neural_map.convergence`` holds the same figures, so they travel (and are stored) with it.
    """

    neural_map: NeuralMap
    error_grown: float
    error_converged: float
    adapt_epochs: int


def train_converged_gng(
    points: npt.ArrayLike,
    params: GNGParams,
    rng: np.random.Generator,
    *,
    max_adapt_epochs: int = 10,
    plateau: float = 0.01,
) -> ConvergedMap:
    """Grow a GNG map as :func:`train_gng`, then let it converge.

    A map stopped by a size cap before one pass ends has its nodes in the chains growth left
    (each new node half-way along an edge); it has not yet spread over the cloud. After growth
    stops, whole passes continue steps 2-7 and 9 without insertion (step 8), for at most
    ``max_adapt_epochs`` epochs or until an epoch lowers the quantisation error by less than
    ``plateau`` (relative). The node count can only fall (step 7 still drops nodes left without
    an edge). With ``max_adapt_epochs=0`` the map is :func:`train_gng`'s, node for node, with
    its stop reason; otherwise the reason gains ``+adapted``.

    Raises
    ------
    ValueError
        For a malformed cloud or negative epochs or plateau.
    """
    if max_adapt_epochs < 0 or not plateau >= 0:
        raise ValueError(
            f"max_adapt_epochs and plateau must be >= 0, got {max_adapt_epochs}, {plateau}"
        )
    pts = as_training_points(points)
    n_points = pts.shape[0]
    state, signals, reason, seconds = _grow(pts, params, rng)
    t0 = time.perf_counter()
    before = error = quantization_error(pts, state.nodes())
    epochs = 0
    while epochs < max_adapt_epochs:
        order = rng.permutation(n_points)
        pos = 0
        while pos < n_points:
            status, pos = state.run(pts, order, pos, n_points, insert=False)
            _make_room(state, status)
        epochs += 1
        signals += n_points
        now = quantization_error(pts, state.nodes())
        settled = now >= error * (1.0 - plateau)
        error = now
        if settled:
            break
    adapt_seconds = time.perf_counter() - t0
    reason = f"{reason}+adapted" if epochs else reason
    grown = state.to_map(signals, signals / n_points, seconds + adapt_seconds, reason)
    record = Convergence(before, error, epochs, adapt_seconds)
    return ConvergedMap(replace(grown, convergence=record), before, error, epochs)
