"""The arrays a GNG run keeps between kernel calls, and how they grow.

The compiled kernel (`selscan._gng_kernel.run_gng`) never allocates: when nodes, the adjacency
pool or the grid run out, it returns before touching the signal and this class grows the storage
(doubling the nodes, repacking the pool with room to spare, or refining the grid by 1.5), so a
run behaves as if storage were unbounded. Every node slot, live or free, owns a row in the pool.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from selscan import _gng_kernel as k
from selscan.gng_params import GNGParams
from selscan.neural_map import NeuralMap

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
I32 = np.int32
INITIAL_WIDTH = 16
MIN_CELLS = 4096
MIN_CAPACITY = 1024
#: The lambda of adaptation without insertion: no run's signal count is a multiple of it.
NO_INSERTION = 2**62


COINCIDENT_RELATIVE = 1e-9


def coincidence_tolerance(pts: FloatArray) -> float:
    """Below this distance two nodes stand for one location: step 8 does not split them.

    A ``COINCIDENT_RELATIVE`` fraction of the cloud's largest bounding-box side, far below any
    spacing an ordinary cloud's map reaches, and at least 16 units in the last place of the
    largest coordinate, so a cloud far smaller than its distance from the origin (unnormalised
    near-duplicates) is covered too: nodes that close differ by rounding alone.
    """
    extent = float((pts.max(axis=0) - pts.min(axis=0)).max())
    ulp = float(np.spacing(np.abs(pts).max()))
    return max(COINCIDENT_RELATIVE * extent, 16.0 * ulp)


class GNGState:
    """Node, edge, heap and grid arrays of one run (capacity >= live nodes)."""

    def __init__(self, pts: FloatArray, params: GNGParams, capacity: int) -> None:
        self.params = params
        # Column 3 holds each node's next-in-cell link, so a grid walk touches one cache line.
        self.w = np.zeros((capacity, 4), np.float64)
        self.w[:, 3] = -1.0
        self.es = np.zeros(capacity, np.float64)
        self.wins = np.zeros(capacity, np.int64)
        self.deg = np.zeros(capacity, I32)
        self.rcap = np.full(capacity, INITIAL_WIDTH, np.int64)
        self.off = np.zeros(capacity, np.int64)
        self.pn = np.zeros(0, I32)
        self.pa = np.zeros(0, np.int64)
        self.heap = np.zeros(capacity, I32)
        self.hpos = np.zeros(capacity, I32)
        self.prv = np.full(capacity, -1, I32)
        self.ncell = np.zeros(capacity, I32)
        self.istate = np.zeros(4, np.int64)
        self._repack()
        self.fstate = np.ones(1, np.float64)
        lo = pts.min(axis=0)
        hi = pts.max(axis=0)
        # Pad the box so it has a size even for a flat or single-point cloud far from the origin.
        size = max(float((hi - lo).max()), 1e-9 * max(1.0, float(np.abs(pts).max())))
        pad = 1e-6 * size
        self.glo = lo - pad
        self.extent = (hi - lo) + 2.0 * pad
        self.gh = float(self.extent.max())
        self._allocate_grid()
        # Step 8 splits no pair of nodes closer than this (squared; see coincidence_tolerance).
        self.min_split_sq = coincidence_tolerance(pts) ** 2

    @classmethod
    def start(cls, pts: FloatArray, start: IntArray, params: GNGParams, budget: int) -> GNGState:
        """A two-node state at the start points, sized for the run's likely growth."""
        bound = 2 + budget // params.lam
        if params.max_nodes is not None:
            bound = min(bound, params.max_nodes)
        capacity = max(4, min(bound, max(MIN_CAPACITY, 2 * pts.shape[0])))
        state = cls(pts, params, capacity)
        state.w[0, :3] = pts[start[0]]
        state.w[1, :3] = pts[start[1]]
        state.istate[k.I_N] = 2
        k.heap_rebuild(state.heap, state.hpos, state.es, 2)
        state._fill_grid()
        return state

    @property
    def n(self) -> int:
        """Live nodes."""
        return int(self.istate[k.I_N])

    def _allocate_grid(self) -> None:
        self.gdim = np.maximum(1, np.ceil(self.extent / self.gh - 1e-9)).astype(np.int64)
        cells = int(np.prod(self.gdim))
        self.head = np.full(cells, -1, I32)

    def _fill_grid(self) -> None:
        k.grid_fill(
            self.w, self.n, self.glo, self.gh, self.gdim, self.head,
            self.w[:, 3], self.prv, self.ncell, self.istate,
        )  # fmt: skip

    @property
    def max_cells(self) -> int:
        """Grid size cap: memory stays O(capacity)."""
        return max(MIN_CELLS, 32 * self.w.shape[0])

    def run(
        self, pts: FloatArray, order: IntArray, pos: int, end: int, *, insert: bool = True
    ) -> tuple[int, int]:
        """Feed points[order[pos:end]] to the kernel; (status, next position).

        ``insert=False`` adapts without inserting nodes (a lambda no signal count reaches), for
        the convergence epochs after growth stops.
        """
        p = self.params
        lam = p.lam if insert else NO_INSERTION
        status, new_pos = k.run_gng(
            pts, order, pos, end,
            self.w, self.es, self.wins, self.pn, self.pa, self.off, self.rcap, self.deg,
            self.heap, self.hpos,
            self.glo, self.gh, self.gdim, self.head, self.w[:, 3], self.prv, self.ncell,
            self.max_cells, k.GRID_DENSITY, self.istate, self.fstate,
            p.eps_b, p.eps_n, p.alpha, p.d, lam, p.a_max,
            0 if p.max_nodes is None else p.max_nodes, p.insertion == "tutorial1997",
            self.min_split_sq,
        )  # fmt: skip
        return int(status), int(new_pos)

    def grow_nodes(self) -> None:
        """Double the node capacity."""
        new = 2 * self.w.shape[0]
        if self.params.max_nodes is not None:
            new = min(new, self.params.max_nodes + 1)
        old_capacity = self.w.shape[0]
        for name in ("es", "wins", "deg", "heap", "hpos", "ncell", "off"):
            old = getattr(self, name)
            grown = np.zeros((new, *old.shape[1:]), old.dtype)
            grown[: old.shape[0]] = old
            setattr(self, name, grown)
        w = np.zeros((new, 4), np.float64)
        w[:, 3] = -1.0
        w[: self.w.shape[0]] = self.w
        self.w = w
        for name, fill in (("prv", -1), ("rcap", INITIAL_WIDTH)):
            old = getattr(self, name)
            grown = np.full(new, fill, old.dtype)
            grown[: old.shape[0]] = old
            setattr(self, name, grown)
        self._repack(old_capacity)

    def widen(self) -> None:
        """Repack the adjacency pool, with room for rows to move to its top."""
        self._repack()

    def _repack(self, filled: int | None = None) -> None:
        """Lay every slot's row out afresh (dropping moved rows' old slots) in a new pool.

        ``filled``: slots whose rows hold edges (default all); the rest start empty. The pool
        gets an eighth more than its rows need plus four times the largest row, so repacks stay
        rare (amortised O(1) per moved entry) and the two rows that asked for room get it.
        """
        filled = self.w.shape[0] if filled is None else filled
        start = np.zeros(self.rcap.shape[0], np.int64)
        np.cumsum(self.rcap[:-1], out=start[1:])
        used = int(self.rcap.sum())
        size = used + used // 8 + 4 * int(self.rcap.max())
        pn = np.zeros(size, I32)
        pa = np.zeros(size, np.int64)
        deg = self.deg[:filled].astype(np.int64)
        if deg.sum() > 0:
            within = np.arange(int(deg.sum())) - np.repeat(np.cumsum(deg) - deg, deg)
            src = np.repeat(self.off[:filled], deg) + within
            dst = np.repeat(start[:filled], deg) + within
            pn[dst] = self.pn[src]
            pa[dst] = self.pa[src]
        self.pn, self.pa, self.off = pn, pa, start
        self.istate[k.I_TOP] = used

    def row(self, u: int) -> tuple[npt.NDArray[np.int32], IntArray]:
        """Neighbours of node u and their edges' stamps (views into the pool)."""
        lo = int(self.off[u])
        hi = lo + int(self.deg[u])
        return self.pn[lo:hi], self.pa[lo:hi]

    def refine_grid(self) -> None:
        """Shrink the cell edge by the refinement factor and rebuild the cell lists."""
        self.gh /= k.GRID_REFINE
        self._allocate_grid()
        self._fill_grid()

    def nodes(self) -> FloatArray:
        """Copy of the live node positions, (n, 3)."""
        return self.w[: self.n, :3].copy()

    def edges(self) -> tuple[IntArray, IntArray]:
        """Edges (e, 2) with i < j sorted, and their ages (e,)."""
        n = self.n
        deg = self.deg[:n].astype(np.int64)
        src = np.repeat(np.arange(n), deg)
        slots = (
            np.repeat(self.off[:n], deg)
            + np.arange(src.size)
            - np.repeat(np.cumsum(deg) - deg, deg)
        )
        dst = self.pn[slots].astype(np.int64)
        wins = self.wins[:n]
        age = wins[src] + wins[dst] - self.pa[slots]
        keep = src < dst
        src, dst, age = src[keep], dst[keep], age[keep]
        idx = np.lexsort((dst, src))
        return np.stack([src[idx], dst[idx]], axis=1).astype(np.int64), age[idx].astype(np.int64)

    def to_map(self, signals: int, epochs: float, seconds: float, reason: str) -> NeuralMap:
        """The result as a NeuralMap (errors are the true, decayed values)."""
        edges, ages = self.edges()
        errors = self.es[: self.n] * float(self.fstate[k.F_S])
        return NeuralMap(
            nodes=self.nodes(),
            edges=edges.reshape(-1, 2),
            edge_ages=ages,
            errors=errors,
            signals=signals,
            epochs=epochs,
            train_seconds=seconds,
            stop_reason=reason,
        )


_warm = False


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel once, outside any timed region."""
    global _warm
    if _warm:
        return
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(64, 3))
    params = GNGParams(lam=2, a_max=2, max_signals=64)
    state = GNGState.start(pts, np.array([0, 1]), params, 64)
    state.run(pts, rng.permutation(64), 0, 64)
    _warm = True
