"""The compiled Neural Gas inner loop (numba): rank-based adaptation plus competitive Hebbian edges.

Per signal: squared distances to every node; the nodes whose neighbourhood weight
``exp(-k / lambda)`` is at least ``H_MIN`` are selected by a bounded max-heap (O(n + K log K),
ties to the lower index) and sorted by rank k; each moves by ``eps * exp(-k / lambda) (x - w)``.
Then the edges: every edge of the winner ages by one (win counters, as in the GNG kernel: an
edge's age is ``wins[u] + wins[v] - stamp``), the winner/second edge is set to age 0 (created if
missing), and the winner's edges older than the current lifetime T go. A full adjacency row
makes the kernel return before touching the signal, so the caller can widen it.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from selscan._graph_rows import edge_add, edge_drop_at, row_find

DONE = 0
NEED_WIDTH = 3
H_MIN = 1e-5
"""Neighbourhood weights below this are skipped (moves under 1e-5 of eps)."""


@nb.njit(cache=True)
def _sift_down_from_root(cand, dist, item, size):  # type: ignore[no-untyped-def]
    """Put ``item`` at the root of the max-heap cand[:size] and sift it down to its place.

    The heap is ordered worst on top: farther first, as far with the higher index first.
    """
    j = 0
    while True:
        c = 2 * j + 1
        if c >= size:
            break
        r = c + 1
        cc = cand[c]
        if r < size:
            cr = cand[r]
            if dist[cr] > dist[cc] or (dist[cr] == dist[cc] and cr > cc):
                c = r
                cc = cr
        if dist[cc] < dist[item] or (dist[cc] == dist[item] and cc < item):
            break
        cand[j] = cc
        j = c
    cand[j] = item


@nb.njit(cache=True)
def _select_nearest(dist, k, cand):  # type: ignore[no-untyped-def]
    """Indices of the k nearest nodes in rank order, written to cand[:k]."""
    n = dist.shape[0]
    # cand holds a max-heap (worst on top) of node ids of size <= k.
    size = 0
    for i in range(n):
        di = dist[i]
        if size < k:
            j = size
            size += 1
            while j > 0:
                p = (j - 1) >> 1
                cp = cand[p]
                if dist[cp] > di or (dist[cp] == di and cp > i):
                    break
                cand[j] = cp
                j = p
            cand[j] = i
        else:
            top = cand[0]
            if di < dist[top] or (di == dist[top] and i < top):
                _sift_down_from_root(cand, dist, i, size)
    # Heap-sort in place: repeatedly move the worst to the end.
    for end in range(size - 1, 0, -1):
        worst = cand[0]
        last = cand[end]
        cand[end] = worst
        _sift_down_from_root(cand, dist, last, end)
    return size


@nb.njit(cache=True)
def run_ng(  # type: ignore[no-untyped-def]
    points, order, pos, end, t_done, t_max,
    w, wins, nbr, stamp, deg,
    eps_i, eps_f, lam_i, lam_f, life_i, life_f,
):  # fmt: skip
    """Process signals points[order[pos:end]]; signal t_done + 1 is the first. (status, pos)."""
    n = w.shape[0]
    width = nbr.shape[1]
    dist = np.zeros(n, np.float64)
    cand = np.zeros(n, np.int64)
    log_cut = math.log(1.0 / H_MIN)
    t = t_done
    while pos < end:
        frac = t / t_max
        eps = eps_i * (eps_f / eps_i) ** frac
        lam = lam_i * (lam_f / lam_i) ** frac
        life = life_i * (life_f / life_i) ** frac
        x = points[order[pos]]
        x0 = x[0]
        x1 = x[1]
        x2 = x[2]
        for i in range(n):
            dx = x0 - w[i, 0]
            dy = x1 - w[i, 1]
            dz = x2 - w[i, 2]
            dist[i] = dx * dx + dy * dy + dz * dz
        k = int(lam * log_cut) + 1
        k = min(max(k, 2), n)
        size = _select_nearest(dist, k, cand)
        s1 = cand[0]
        s2 = cand[1]
        j12 = row_find(nbr, deg, s1, s2)
        if j12 < 0 and (deg[s1] >= width or deg[s2] >= width):
            return NEED_WIDTH, pos
        for rank in range(size):
            node = cand[rank]
            step = eps * math.exp(-rank / lam)
            w[node, 0] += step * (x0 - w[node, 0])
            w[node, 1] += step * (x1 - w[node, 1])
            w[node, 2] += step * (x2 - w[node, 2])
        wins[s1] += 1
        st = wins[s1] + wins[s2]
        if j12 >= 0:
            stamp[s1, j12] = st
            stamp[s2, row_find(nbr, deg, s2, s1)] = st
        else:
            edge_add(nbr, stamp, deg, s1, s2, st)
        for j in range(deg[s1] - 1, -1, -1):
            o = nbr[s1, j]
            if wins[s1] + wins[o] - stamp[s1, j] > life:
                edge_drop_at(nbr, stamp, deg, s1, j)
        t += 1
        pos += 1
    return DONE, pos
