"""The compiled GNG inner loop (numba), exact to Fritzke 1995 step by step.

Speed comes from four data structures, none of which changes the result:

- **Growing uniform grid** for the two nearest nodes (after Fiser, Faigl, Kulich 2013). Cubic
  cells over the cloud's bounding box (every node is a convex combination of data points, so it
  stays inside); each cell holds a doubly linked list of its nodes (the forward link lives in
  column 3 of the node array, so walking a cell touches one cache line per node). The search
  visits shells of cells around the signal's cell, skips cells farther than the current second
  best and stops when no unvisited cell can hold a nearer node, so it returns exactly what a
  linear scan returns (ties go to the lower node index). The grid is refined (cell edge / 1.5)
  when occupied cells average more than ``GRID_DENSITY`` nodes, which adapts to surfaces and
  volumes alike.
- **Error decay by one global factor.** Errors are stored as ``E / S`` with ``S = d**t``: step 9
  (every error times d) becomes ``S *= d``, O(1); an error increment ``e`` is stored as ``e / S``.
  Before ``S`` underflows, all stored errors are multiplied by ``S`` and ``S`` is reset to 1.
  Multiplying every error by one factor keeps their order, which is all GNG reads.
- **Indexed binary max-heap** over the stored errors for the max-error node q, ordered by
  (error descending, node index ascending) so that it picks what ``argmax`` picks. Only the
  nodes a step touches (winner, q, f, the new node, a moved node) are sifted: O(log n).
- **Edge ages from win counters.** An edge ages whenever either end is the winner, so its age is
  ``wins[u] + wins[v] - stamp``, where ``stamp`` is that sum when the edge was last set to 0.
  Step 3 (age every edge of the winner) becomes ``wins[s1] += 1``.

Edges live in adjacency rows (neighbour id and stamp, both directions) held in one pool
(:mod:`selscan._graph_rows`): a full row moves alone to twice its size at the pool's top, so a
node joined to most others (a degenerate cloud) costs memory for its own edges only. When a
moved row would not fit in the pool, or a node would not fit, or the grid needs refining, the
kernel returns a status *before* touching the signal, the caller grows the arrays, and calls
again: nothing is dropped and the run is the same as with unbounded storage.

Degenerate clouds (most points on one spot) pile coincident nodes into one cell. The grid
cannot split them, so each cell's chain is kept in ascending node order and a walk stops once
two nodes sit exactly on the signal: the nearest two are then known without visiting the rest.
Nodes a rounding error apart (near-coincident spots) defeat that stop, so step 8 inserts no node
between q and f when they are closer than ``min_split`` (a 1e-9 fraction of the cloud's extent,
:func:`selscan._gng_state.coincidence_tolerance`): they already stand for one location at machine
precision, and a map that kept splitting them would grow a chain the search must walk in full.
The plain reference applies the same rule, and no ordinary cloud brings two nodes that close.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

from selscan._graph_rows import (
    pool_edge_add,
    pool_edge_drop,
    pool_find,
    pool_move_row,
    pool_slots,
)

# Kernel return codes.
DONE = 0  # processed every signal asked for
MAX_NODES = 1  # the map reached max_nodes (after finishing that signal)
NEED_NODES = 2  # node arrays are full: grow, then call again
NEED_WIDTH = 3  # a full adjacency row does not fit in the pool: repack it, then call again
NEED_GRID = 4  # the grid is too coarse: refine, then call again

# Integer state slots (istate array).
I_N = 0  # live nodes
I_T = 1  # signals processed so far (the step counter t of Fritzke's algorithm)
I_OCC = 2  # occupied grid cells
I_TOP = 3  # first free slot at the top of the adjacency pool
# Float state slots (fstate array).
F_S = 0  # global error scale S (true error = stored * S)

GRID_DENSITY = 3.0
GRID_REFINE = 1.5
RENORM_BELOW = 1e-150


@nb.njit(cache=True, inline="always")
def _heap_greater(es: npt.NDArray[np.float64], a: int, b: int) -> bool:
    return es[a] > es[b] or (es[a] == es[b] and a < b)


@nb.njit(cache=True)
def heap_sift_up(heap, hpos, es, i):  # type: ignore[no-untyped-def]
    node = heap[i]
    while i > 0:
        parent = (i - 1) >> 1
        pnode = heap[parent]
        if not _heap_greater(es, node, pnode):
            break
        heap[i] = pnode
        hpos[pnode] = i
        i = parent
    heap[i] = node
    hpos[node] = i


@nb.njit(cache=True)
def heap_sift_down(heap, hpos, es, i, size):  # type: ignore[no-untyped-def]
    node = heap[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _heap_greater(es, heap[right], heap[child]):
            child = right
        cnode = heap[child]
        if not _heap_greater(es, cnode, node):
            break
        heap[i] = cnode
        hpos[cnode] = i
        i = child
    heap[i] = node
    hpos[node] = i


@nb.njit(cache=True)
def heap_rebuild(heap, hpos, es, size):  # type: ignore[no-untyped-def]
    for i in range(size):
        heap[i] = i
        hpos[i] = i
    for i in range(size // 2 - 1, -1, -1):
        heap_sift_down(heap, hpos, es, i, size)


@nb.njit(cache=True)
def heap_update(heap, hpos, es, node, size):  # type: ignore[no-untyped-def]
    i = hpos[node]
    heap_sift_up(heap, hpos, es, i)
    heap_sift_down(heap, hpos, es, hpos[node], size)


@nb.njit(cache=True)
def _cell_of(w, node, glo, inv_h, gdim):  # type: ignore[no-untyped-def]
    c = 0
    for a in range(3):
        k = int((w[node, a] - glo[a]) * inv_h)
        if k < 0:
            k = 0
        elif k >= gdim[a]:
            k = gdim[a] - 1
        c = c * gdim[a] + k
    return c


@nb.njit(cache=True)
def _grid_link(node, cell, head, nxt, prv, ncell, istate):  # type: ignore[no-untyped-def]
    """Put ``node`` into ``cell``'s chain, which is kept in ascending node order.

    ``nxt`` ends a chain with -1; ``prv`` of a chain's first node points at its last, so a new
    node (always the highest index) is appended in O(1), as is a prepend.
    """
    ncell[node] = cell
    first = head[cell]
    if first < 0:
        istate[I_OCC] += 1
        head[cell] = node
        nxt[node] = -1
        prv[node] = node
        return
    last = prv[first]
    if node > last:
        nxt[last] = node
        prv[node] = last
        nxt[node] = -1
        prv[first] = node
    elif node < first:
        nxt[node] = first
        prv[node] = last
        prv[first] = node
        head[cell] = node
    else:
        p = first
        q = int(nxt[p])
        while q < node:
            p = q
            q = int(nxt[q])
        nxt[p] = node
        prv[node] = p
        nxt[node] = q
        prv[q] = node


@nb.njit(cache=True)
def _grid_unlink(node, head, nxt, prv, ncell, istate):  # type: ignore[no-untyped-def]
    cell = ncell[node]
    first = head[cell]
    q = int(nxt[node])
    if node == first:
        if q < 0:
            head[cell] = -1
            istate[I_OCC] -= 1
        else:
            prv[q] = prv[node]
            head[cell] = q
        return
    p = prv[node]
    nxt[p] = q
    if q >= 0:
        prv[q] = p
    else:
        prv[first] = p


@nb.njit(cache=True)
def grid_fill(w, n, glo, gh, gdim, head, nxt, prv, ncell, istate):  # type: ignore[no-untyped-def]
    """(Re)build every cell list for nodes 0..n-1 (head must be all -1)."""
    istate[I_OCC] = 0
    inv_h = 1.0 / gh
    for node in range(n - 1, -1, -1):
        _grid_link(node, _cell_of(w, node, glo, inv_h, gdim), head, nxt, prv, ncell, istate)


@nb.njit(cache=True)
def _grid_move(w, node, cell, head, nxt, prv, ncell, istate):  # type: ignore[no-untyped-def]
    _grid_unlink(node, head, nxt, prv, ncell, istate)
    _grid_link(node, cell, head, nxt, prv, ncell, istate)


@nb.njit(cache=True, inline="always")
def _clamp(k: int, dim: int) -> int:
    if k < 0:
        return 0
    if k >= dim:
        return dim - 1
    return k


@nb.njit(cache=True, inline="always")
def _gap(i: int, c: int, xa: float, lo: float, gh: float, margin: float) -> float:
    """Distance along one axis from x (in cell c) to cell i, shrunk by a safety margin."""
    if i < c:
        g = xa - (lo + (i + 1) * gh) - margin
    elif i > c:
        g = (lo + i * gh) - xa - margin
    else:
        return 0.0
    return g if g > 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def _box_bound(r, c0, c1, c2, x0, x1, x2, glo, gh, gdim):  # type: ignore[no-untyped-def]
    """Distance from x to the nearest face of the cell box of Chebyshev radius r around its
    cell, ignoring faces on the grid's edge (inf when the box covers the whole grid)."""
    bound = np.inf
    if c0 - r > 0:
        bound = min(bound, x0 - (glo[0] + (c0 - r) * gh))
    if c0 + r < gdim[0] - 1:
        bound = min(bound, glo[0] + (c0 + r + 1) * gh - x0)
    if c1 - r > 0:
        bound = min(bound, x1 - (glo[1] + (c1 - r) * gh))
    if c1 + r < gdim[1] - 1:
        bound = min(bound, glo[1] + (c1 + r + 1) * gh - x1)
    if c2 - r > 0:
        bound = min(bound, x2 - (glo[2] + (c2 - r) * gh))
    if c2 + r < gdim[2] - 1:
        bound = min(bound, glo[2] + (c2 + r + 1) * gh - x2)
    return bound


@nb.njit(cache=True, inline="always")
def _walk_cell(node, w, x0, x1, x2, d1, b1, d2, b2):  # type: ignore[no-untyped-def]
    """Update the nearest two ``(d1, b1, d2, b2)`` with one cell's chain from ``node`` on.

    A cell's nodes are chained through ``w[:, 3]`` (-1 ends the chain) in ascending node order.
    Ties go to the lower node index, so the result does not depend on the order cells are
    visited in. Once two nodes sit exactly on x, no later (higher) node of the chain can beat
    them: the walk stops there, so a cell of many coincident nodes costs O(1), not O(nodes).
    """
    if d2 == 0.0 and node > b2:
        return d1, b1, d2, b2  # two nodes on x already, and all of this chain sort after them
    while node >= 0:
        dx = x0 - w[node, 0]
        dy = x1 - w[node, 1]
        dz = x2 - w[node, 2]
        dd = dx * dx + dy * dy + dz * dz
        if dd < d1 or (dd == d1 and node < b1):
            d2 = d1
            b2 = b1
            d1 = dd
            b1 = node
        elif dd < d2 or (dd == d2 and node < b2):
            d2 = dd
            b2 = node
            if dd == 0.0:
                break  # b1 and b2 sit on x; the rest of the chain sorts after b2
        node = int(w[node, 3])
    return d1, b1, d2, b2


@nb.njit(cache=True)
def nearest_two(x, w, glo, gh, inv_h, gdim, head, sc_node, sc_gap):  # type: ignore[no-untyped-def]  # noqa: C901 (one compiled search loop: see pyproject's mccabe note)
    """Exact two nearest nodes of x: (s1, s2, squared distance to s1), ties to the lower index.

    First the 3 x 3 x 3 block of cells around x's cell: every cell head (and its first node)
    is loaded up front, so the cache misses overlap, then the non-empty cells are walked nearest
    first. Then shells of Chebyshev radius r = 2, 3, ... until the box searched so far is
    farther from x than the second best (or covers the grid). A cell is skipped when its
    nearest point is farther than the current second best. A margin far above the rounding of
    cell indices keeps both tests conservative, hence exact. ``sc_node`` (27,) and ``sc_gap``
    (28,) are scratch space.
    """
    x0 = x[0]
    x1 = x[1]
    x2 = x[2]
    c0 = _clamp(int((x0 - glo[0]) * inv_h), gdim[0])
    c1 = _clamp(int((x1 - glo[1]) * inv_h), gdim[1])
    c2 = _clamp(int((x2 - glo[2]) * inv_h), gdim[2])
    n1 = gdim[1]
    n2 = gdim[2]
    margin = 1e-9 * gh
    b1 = -1
    b2 = -1
    d1 = np.inf
    d2 = np.inf
    # Phase 1: gather the non-empty cells of the 3 x 3 x 3 block with their distance bound.
    m = 0
    touch = 0.0
    for i0 in range(max(c0 - 1, 0), min(c0 + 1, gdim[0] - 1) + 1):
        g0 = _gap(i0, c0, x0, glo[0], gh, margin)
        for i1 in range(max(c1 - 1, 0), min(c1 + 1, n1 - 1) + 1):
            g1 = _gap(i1, c1, x1, glo[1], gh, margin)
            s01 = g0 * g0 + g1 * g1
            base = (i0 * n1 + i1) * n2
            for i2 in range(max(c2 - 1, 0), min(c2 + 1, n2 - 1) + 1):
                node = head[base + i2]
                if node >= 0:
                    g2 = _gap(i2, c2, x2, glo[2], gh, margin)
                    gap = s01 + g2 * g2
                    # Insertion into the list sorted by gap (at most 27 entries).
                    j = m
                    while j > 0 and sc_gap[j - 1] > gap:
                        sc_gap[j] = sc_gap[j - 1]
                        sc_node[j] = sc_node[j - 1]
                        j -= 1
                    sc_gap[j] = gap
                    sc_node[j] = node
                    touch += w[node, 0]
                    m += 1
    sc_gap[27] = touch  # a visible store keeps the prefetching loads alive
    # Phase 2: walk those cells nearest first.
    for j in range(m):
        if sc_gap[j] > d2:
            break
        d1, b1, d2, b2 = _walk_cell(sc_node[j], w, x0, x1, x2, d1, b1, d2, b2)
    r = 1
    while True:
        bound = _box_bound(r, c0, c1, c2, x0, x1, x2, glo, gh, gdim)
        if bound == np.inf:
            break  # the box covers the whole grid
        bound -= margin
        if b2 >= 0 and bound > 0.0 and bound * bound > d2:
            break
        r += 1
        lo0 = max(c0 - r, 0)
        hi0 = min(c0 + r, gdim[0] - 1)
        lo1 = max(c1 - r, 0)
        hi1 = min(c1 + r, n1 - 1)
        lo2 = max(c2 - r, 0)
        hi2 = min(c2 + r, n2 - 1)
        for i0 in range(lo0, hi0 + 1):
            g0 = _gap(i0, c0, x0, glo[0], gh, margin)
            s0 = g0 * g0
            if s0 > d2:
                continue
            e0 = abs(i0 - c0) == r
            for i1 in range(lo1, hi1 + 1):
                g1 = _gap(i1, c1, x1, glo[1], gh, margin)
                s1 = s0 + g1 * g1
                if s1 > d2:
                    continue
                edge = e0 or abs(i1 - c1) == r
                base = (i0 * n1 + i1) * n2
                # Off the shell's x-y rim only the two z faces (c2 -/+ r) are new.
                step = 1 if edge else 2 * r
                i2 = lo2 if edge else c2 - r
                while i2 <= hi2:
                    if i2 >= 0:
                        g2 = _gap(i2, c2, x2, glo[2], gh, margin)
                        if s1 + g2 * g2 <= d2:
                            d1, b1, d2, b2 = _walk_cell(
                                head[base + i2], w, x0, x1, x2, d1, b1, d2, b2
                            )
                    i2 += step
    return b1, b2, d1


@nb.njit(cache=True)
def _node_remove(k, w, es, wins, pn, pa, off, rcap, deg, heap, hpos, head, nxt, prv, ncell, istate):  # type: ignore[no-untyped-def]
    """Swap-remove node k (isolated): the last node takes index k, and k's row, now unused,
    goes to the free slot ``last`` (every slot keeps a row of its own)."""
    n = istate[I_N]
    last = n - 1
    _grid_unlink(k, head, nxt, prv, ncell, istate)
    # Heap: put the last heap entry in k's slot.
    hk = hpos[k]
    tail = heap[n - 1]
    heap[hk] = tail
    hpos[tail] = hk
    if hk < n - 1:
        heap_update(heap, hpos, es, tail, n - 1)
    if k != last:
        # Relabel node `last` as k everywhere.
        w[k, 0] = w[last, 0]
        w[k, 1] = w[last, 1]
        w[k, 2] = w[last, 2]
        es[k] = es[last]
        wins[k] = wins[last]
        d = deg[last]
        base = off[last]
        for j in range(d):
            o = pn[base + j]
            pn[off[o] + pool_find(pn, off, deg, o, last)] = k
        off[k], off[last] = off[last], off[k]
        rcap[k], rcap[last] = rcap[last], rcap[k]
        deg[k] = d
        # k sorts before last: relink it at its place in the cell's ascending chain.
        cell = ncell[last]
        _grid_unlink(last, head, nxt, prv, ncell, istate)
        _grid_link(k, cell, head, nxt, prv, ncell, istate)
        hl = hpos[last]
        heap[hl] = k
        hpos[k] = hl
        heap_sift_up(heap, hpos, es, hl)  # a lower index wins ties: it can only rise
    deg[last] = 0
    wins[last] = 0
    istate[I_N] = last


@nb.njit(cache=True)
def _insert(  # type: ignore[no-untyped-def]
    w, es, wins, pn, pa, off, deg, heap, hpos,
    glo, inv_h, gdim, head, nxt, prv, ncell, istate, alpha, variant_mean, min_split_sq,
):  # fmt: skip
    """Step 8: a node r halfway between the max-error node q and q's max-error neighbour f.

    Returns the new node count, unchanged (and nothing else changed) when q has no neighbour,
    which only the two unconnected start nodes can lack, or when q and f are closer than the
    coincidence tolerance (squared distance < ``min_split_sq``). No row grows: q and f each
    lose the q-f edge before gaining one to r, and r's slot has a row of its own.
    """
    n = istate[I_N]
    q = heap[0]
    f = -1
    jf = -1
    for j in range(deg[q]):
        o = pn[off[q] + j]
        if f < 0 or es[o] > es[f] or (es[o] == es[f] and o < f):
            f = o
            jf = j
    if f < 0:
        return n
    dd = 0.0
    for a in range(3):
        g = w[q, a] - w[f, a]
        dd += g * g
    if dd < min_split_sq:
        return n
    r = n
    for a in range(3):
        w[r, a] = 0.5 * (w[q, a] + w[f, a])
    pool_edge_drop(pn, pa, off, deg, q, jf)
    wins[r] = 0
    pool_edge_add(pn, pa, off, deg, q, r, wins[q])
    pool_edge_add(pn, pa, off, deg, r, f, wins[f])
    # Fix the heap after each change: a sift assumes the rest is a valid heap.
    es[q] *= alpha
    heap_sift_down(heap, hpos, es, hpos[q], n)
    es[f] *= alpha
    heap_sift_down(heap, hpos, es, hpos[f], n)
    if variant_mean:
        es[r] = 0.5 * (es[q] + es[f])
    else:
        es[r] = es[q]
    istate[I_N] = n + 1
    heap[n] = r
    hpos[r] = n
    heap_sift_up(heap, hpos, es, n)
    _grid_link(r, _cell_of(w, r, glo, inv_h, gdim), head, nxt, prv, ncell, istate)
    return n + 1


@nb.njit(cache=True)
def run_gng(  # type: ignore[no-untyped-def]  # noqa: C901 (the compiled training loop: see pyproject's mccabe note)
    points, order, pos, end,
    w, es, wins, pn, pa, off, rcap, deg,
    heap, hpos,
    glo, gh, gdim, head, nxt, prv, ncell, grid_max_cells, grid_density,
    istate, fstate,
    eps_b, eps_n, alpha, decay, lam, a_max, max_nodes, variant_mean, min_split_sq,
):  # fmt: skip
    """Process signals points[order[pos:end]]; returns (status, next pos)."""
    cap = w.shape[0]
    removed = np.zeros(rcap[: istate[I_N]].max(), np.int64)
    sc_node = np.zeros(27, np.int64)
    sc_gap = np.zeros(28, np.float64)
    ncells_now = gdim[0] * gdim[1] * gdim[2]
    inv_h = 1.0 / gh
    while pos < end:
        n = istate[I_N]
        if n > grid_density * istate[I_OCC] and ncells_now * GRID_REFINE**3 <= grid_max_cells:
            return NEED_GRID, pos
        t = istate[I_T] + 1
        insert_now = t % lam == 0
        if insert_now and n >= cap:
            return NEED_NODES, pos
        x = points[order[pos]]
        s1, s2, d1 = nearest_two(x, w, glo, gh, inv_h, gdim, head, sc_node, sc_gap)
        j12, j21 = pool_slots(pn, off, deg, s1, s2)
        if j12 < 0 and (deg[s1] >= rcap[s1] or deg[s2] >= rcap[s2]):
            # The new s1-s2 edge needs room: move each full row to the pool's top.
            full1 = deg[s1] >= rcap[s1]
            full2 = deg[s2] >= rcap[s2]
            top = istate[I_TOP]
            if top + 2 * (full1 * rcap[s1] + full2 * rcap[s2]) > pn.shape[0]:
                return NEED_WIDTH, pos
            if full1:
                top = pool_move_row(pn, pa, off, rcap, deg, s1, top)
            if full2:
                top = pool_move_row(pn, pa, off, rcap, deg, s2, top)
            istate[I_TOP] = top
            if max(rcap[s1], rcap[s2]) > removed.shape[0]:
                removed = np.zeros(max(rcap[s1], rcap[s2]), np.int64)
        # Step 3: age the winner's edges. An edge ages whenever either end wins, so its age is
        # wins[u] + wins[v] - stamp, where stamp is that sum when the edge was (re)set to 0.
        wins[s1] += 1
        # Step 4: the squared distance, stored at the current global scale.
        s = fstate[F_S]
        es[s1] += d1 / s
        heap_sift_up(heap, hpos, es, hpos[s1])
        # Step 5: move the winner and its topological neighbours.
        for a in range(3):
            w[s1, a] += eps_b * (x[a] - w[s1, a])
        # Cell checks are inlined here: the call with all grid arrays costs more than the check.
        cell = _cell_of(w, s1, glo, inv_h, gdim)
        if cell != ncell[s1]:
            _grid_move(w, s1, cell, head, nxt, prv, ncell, istate)
        row = off[s1]
        for j in range(deg[s1]):
            o = pn[row + j]
            for a in range(3):
                w[o, a] += eps_n * (x[a] - w[o, a])
            cell = _cell_of(w, o, glo, inv_h, gdim)
            if cell != ncell[o]:
                _grid_move(w, o, cell, head, nxt, prv, ncell, istate)
        # Step 6: refresh or create the winner/second edge.
        stamp = wins[s1] + wins[s2]
        if j12 >= 0:
            pa[off[s1] + j12] = stamp
            pa[off[s2] + j21] = stamp
        else:
            pool_edge_add(pn, pa, off, deg, s1, s2, stamp)
        # Step 7: only the winner's edges aged, so only they can exceed a_max.
        nrem = 0
        for j in range(deg[s1] - 1, -1, -1):
            o = pn[row + j]
            if wins[s1] + wins[o] - pa[row + j] > a_max:
                pool_edge_drop(pn, pa, off, deg, s1, j)
                if deg[o] == 0:
                    removed[nrem] = o
                    nrem += 1
        if nrem > 0:
            # Descending order keeps the pending (smaller) indices valid under swap-remove.
            removed[:nrem].sort()
            for i in range(nrem - 1, -1, -1):
                _node_remove(
                    removed[i], w, es, wins, pn, pa, off, rcap, deg, heap, hpos,
                    head, nxt, prv, ncell, istate,
                )  # fmt: skip
        # Step 8: insertion every lam signals.
        hit_max = False
        if insert_now:
            n_new = _insert(
                w, es, wins, pn, pa, off, deg, heap, hpos,
                glo, inv_h, gdim, head, nxt, prv, ncell, istate, alpha, variant_mean,
                min_split_sq,
            )  # fmt: skip
            hit_max = max_nodes > 0 and n_new >= max_nodes
        # Step 9: decay every error by d, as one factor.
        s *= decay
        if s < RENORM_BELOW:
            n = istate[I_N]
            for i in range(n):
                es[i] *= s
            s = 1.0
            heap_rebuild(heap, hpos, es, n)
        fstate[F_S] = s
        istate[I_T] = t
        pos += 1
        if hit_max:
            return MAX_NODES, pos
    return DONE, pos
