"""A plain GNG (Fritzke 1995): one Python iteration per signal over numpy arrays.

The oracle for `selscan.gng.train_gng`: the same steps, the same tie rules (lower index wins),
the same swap-remove of isolated nodes (descending index order), the same use of ``rng`` (two
start points, then one permutation per epoch), the same stopping rules and the same insertion
guard (no split of q and f closer than `selscan.gng.coincidence_tolerance`), written the obvious
way: a linear scan for the two nearest nodes, ``E *= d`` over every node on every signal,
``argmax`` for the max-error node and a dict of dicts ``{i: {j: age}}`` for the edges. A seeded
run must give the same graph as the compiled one.
"""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt

from selscan.gng import GNGParams, as_training_points, coincidence_tolerance
from selscan.neural_map import NeuralMap
from selscan.quantization import quantization_error


class ReferenceGNG:
    """State of a plain GNG run (nodes, errors, edges)."""

    def __init__(
        self, params: GNGParams, start_points: npt.NDArray[np.float64], min_split: float = 0.0
    ) -> None:
        self.p = params
        self.min_split = min_split
        self.w = [np.array(start_points[0]), np.array(start_points[1])]
        self.W = np.array(self.w)
        self.E = np.zeros(2)
        self.adj: list[dict[int, int]] = [{}, {}]
        self.t = 0

    def _remove_node(self, k: int) -> None:
        last = len(self.adj) - 1
        if k != last:
            self.W[k] = self.W[last]
            self.E[k] = self.E[last]
            self.adj[k] = self.adj[last]
            for o in self.adj[k]:
                self.adj[o][k] = self.adj[o].pop(last)
        self.adj.pop()
        self.W = self.W[:last]
        self.E = self.E[:last]

    def step(self, x: npt.NDArray[np.float64]) -> bool:
        """One signal; True when an insertion reached max_nodes."""
        p = self.p
        self.t += 1
        dist = ((self.W - x) ** 2).sum(axis=1)
        s1 = int(np.argmin(dist))
        d1 = dist[s1]
        dist[s1] = np.inf
        s2 = int(np.argmin(dist))
        for o in self.adj[s1]:
            self.adj[s1][o] += 1
            self.adj[o][s1] += 1
        self.E[s1] += d1
        self.W[s1] += p.eps_b * (x - self.W[s1])
        for o in self.adj[s1]:
            self.W[o] += p.eps_n * (x - self.W[o])
        self.adj[s1][s2] = 0
        self.adj[s2][s1] = 0
        isolated = []
        for o in [o for o, age in self.adj[s1].items() if age > p.a_max]:
            del self.adj[s1][o]
            del self.adj[o][s1]
            if not self.adj[o]:
                isolated.append(o)
        for o in sorted(isolated, reverse=True):
            self._remove_node(o)
        full = False
        if self.t % p.lam == 0:
            q = int(np.argmax(self.E))
            f = min(self.adj[q], key=lambda o: (-self.E[o], o)) if self.adj[q] else -1
            if f >= 0 and ((self.W[q] - self.W[f]) ** 2).sum() >= self.min_split**2:
                r = len(self.adj)
                self.W = np.vstack([self.W, 0.5 * (self.W[q] + self.W[f])])
                del self.adj[q][f]
                del self.adj[f][q]
                self.adj.append({q: 0, f: 0})
                self.adj[q][r] = 0
                self.adj[f][r] = 0
                self.E[q] *= p.alpha
                self.E[f] *= p.alpha
                e_r = self.E[q] if p.insertion == "nips1995" else 0.5 * (self.E[q] + self.E[f])
                self.E = np.append(self.E, e_r)
                full = p.max_nodes is not None and len(self.adj) >= p.max_nodes
        self.E *= p.d
        return full

    def to_map(self, signals: int, epochs: float, seconds: float, reason: str) -> NeuralMap:
        """The result in the same form as train_gng's."""
        pairs = sorted((i, j, a) for i, row in enumerate(self.adj) for j, a in row.items() if i < j)
        edges = np.array([(i, j) for i, j, _ in pairs], dtype=np.int64).reshape(-1, 2)
        ages = np.array([a for _, _, a in pairs], dtype=np.int64)
        return NeuralMap(
            nodes=self.W.copy(),
            edges=edges,
            edge_ages=ages,
            errors=self.E.copy(),
            signals=signals,
            epochs=epochs,
            train_seconds=seconds,
            stop_reason=reason,
        )


def reference_train_gng(
    points: npt.ArrayLike, params: GNGParams, rng: np.random.Generator
) -> NeuralMap:
    """Same contract as `selscan.gng.train_gng`, written plainly."""
    pts = as_training_points(points)
    n_points = pts.shape[0]
    budget = params.signal_budget(n_points)
    check_every = params.checks_every(n_points) if params.target_error is not None else 0
    start = rng.choice(n_points, size=2, replace=False)
    net = ReferenceGNG(params, pts[start], coincidence_tolerance(pts))
    t0 = time.perf_counter()
    signals = 0
    reason = ""
    while not reason:
        order = rng.permutation(n_points)
        for idx in order:
            full = net.step(pts[idx])
            signals += 1
            if full:
                reason = "max_nodes"
            elif check_every and signals % check_every == 0:
                if quantization_error(pts, net.W) <= float(params.target_error or 0.0):
                    reason = "target_error"
            if not reason and signals >= budget:
                reason = "max_signals" if params.max_signals == signals else "max_epochs"
            if reason:
                break
    return net.to_map(signals, signals / n_points, time.perf_counter() - t0, reason)
