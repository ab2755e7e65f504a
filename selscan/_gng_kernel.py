"""The compiled GNG inner loop (numba), exact to Fritzke 1995 step by step.

Speed comes from three data structures, none of which changes the result:

- **Growing uniform grid** for the two nearest nodes (after Fiser, Faigl, Kulich 2013). Cubic
  cells over the cloud's bounding box (every node is a convex combination of data points, so it
  stays inside); each cell holds a doubly linked list of its nodes. The search visits shells of
  cells around the signal's cell and stops only when no unvisited cell can hold a node at least
  as near as the current second best, so it returns exactly what a linear scan returns (ties go
  to the lower node index). The grid is refined (cell edge / 1.5) when occupied cells average more
  than ``GRID_DENSITY`` nodes, which adapts to surfaces and volumes alike.
- **Error decay by one global factor.** Errors are stored as ``E / S`` with ``S = d**t``: step 9
  (every error times d) becomes ``S *= d``, O(1); an error increment ``e`` is stored as ``e / S``.
  Before ``S`` underflows, all stored errors are multiplied by ``S`` and ``S`` is reset to 1.
  Multiplying every error by one factor keeps their order, which is all GNG reads.
- **Indexed binary max-heap** over the stored errors for the max-error node q, ordered by
  (error descending, node index ascending) so that it picks what ``argmax`` picks. Only the
  nodes a step touches (winner, q, f, the new node, a moved node) are sifted: O(log n).

Edges live in fixed-width adjacency rows (neighbour id and age, both directions). When a new
winner/second edge would overflow a row, or a node would not fit, or the grid needs refining, the
kernel returns a status *before* touching the signal, the caller grows the arrays, and calls
again: nothing is dropped and the run is the same as with unbounded storage.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

# Kernel return codes.
DONE = 0  # processed every signal asked for
MAX_NODES = 1  # the map reached max_nodes (after finishing that signal)
NEED_NODES = 2  # node arrays are full: grow, then call again
NEED_WIDTH = 3  # an adjacency row is full: widen, then call again
NEED_GRID = 4  # the grid is too coarse: refine, then call again

# Integer state slots (istate array).
I_N = 0  # live nodes
I_T = 1  # signals processed so far (the step counter t of Fritzke's algorithm)
I_OCC = 2  # occupied grid cells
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
def _cell_of(w, node, glo, gh, gdim):  # type: ignore[no-untyped-def]
    c = 0
    for a in range(3):
        k = int((w[node, a] - glo[a]) / gh)
        if k < 0:
            k = 0
        elif k >= gdim[a]:
            k = gdim[a] - 1
        c = c * gdim[a] + k
    return c


@nb.njit(cache=True)
def _grid_link(node, cell, head, nxt, prv, ncell, ccount, istate):  # type: ignore[no-untyped-def]
    first = head[cell]
    nxt[node] = first
    prv[node] = -1
    if first >= 0:
        prv[first] = node
    head[cell] = node
    ncell[node] = cell
    ccount[cell] += 1
    if ccount[cell] == 1:
        istate[I_OCC] += 1


@nb.njit(cache=True)
def _grid_unlink(node, head, nxt, prv, ncell, ccount, istate):  # type: ignore[no-untyped-def]
    cell = ncell[node]
    p = prv[node]
    q = nxt[node]
    if p >= 0:
        nxt[p] = q
    else:
        head[cell] = q
    if q >= 0:
        prv[q] = p
    ccount[cell] -= 1
    if ccount[cell] == 0:
        istate[I_OCC] -= 1


@nb.njit(cache=True)
def grid_fill(w, n, glo, gh, gdim, head, nxt, prv, ncell, ccount, istate):  # type: ignore[no-untyped-def]
    """(Re)build every cell list for nodes 0..n-1 (head and ccount must be cleared)."""
    istate[I_OCC] = 0
    for node in range(n - 1, -1, -1):
        _grid_link(node, _cell_of(w, node, glo, gh, gdim), head, nxt, prv, ncell, ccount, istate)


@nb.njit(cache=True)
def _grid_move(w, node, glo, gh, gdim, head, nxt, prv, ncell, ccount, istate):  # type: ignore[no-untyped-def]
    cell = _cell_of(w, node, glo, gh, gdim)
    if cell != ncell[node]:
        _grid_unlink(node, head, nxt, prv, ncell, ccount, istate)
        _grid_link(node, cell, head, nxt, prv, ncell, ccount, istate)


@nb.njit(cache=True)
def nearest_two(x, w, n, glo, gh, gdim, head, nxt):  # type: ignore[no-untyped-def]
    """Exact two nearest nodes of x: (s1, s2, squared distance to s1), ties to the lower index."""
    cx = np.zeros(3, np.int64)
    for a in range(3):
        k = int((x[a] - glo[a]) / gh)
        if k < 0:
            k = 0
        elif k >= gdim[a]:
            k = gdim[a] - 1
        cx[a] = k
    b1 = -1
    b2 = -1
    d1 = np.inf
    d2 = np.inf
    r = 0
    while True:
        lo0 = max(cx[0] - r, 0)
        hi0 = min(cx[0] + r, gdim[0] - 1)
        lo1 = max(cx[1] - r, 0)
        hi1 = min(cx[1] + r, gdim[1] - 1)
        lo2 = max(cx[2] - r, 0)
        hi2 = min(cx[2] + r, gdim[2] - 1)
        for i0 in range(lo0, hi0 + 1):
            e0 = abs(i0 - cx[0]) == r
            for i1 in range(lo1, hi1 + 1):
                e1 = e0 or abs(i1 - cx[1]) == r
                base = (i0 * gdim[1] + i1) * gdim[2]
                if e1:
                    step = 1
                else:
                    # Interior of the shell: only its two z faces are new.
                    step = 2 * r if r > 0 else 1
                i2 = lo2 if e1 else cx[2] - r
                while i2 <= hi2:
                    if i2 >= 0:
                        node = head[base + i2]
                        while node >= 0:
                            dx = x[0] - w[node, 0]
                            dy = x[1] - w[node, 1]
                            dz = x[2] - w[node, 2]
                            dd = dx * dx + dy * dy + dz * dz
                            if dd < d1 or (dd == d1 and node < b1):
                                d2 = d1
                                b2 = b1
                                d1 = dd
                                b1 = node
                            elif dd < d2 or (dd == d2 and node < b2):
                                d2 = dd
                                b2 = node
                            node = nxt[node]
                    i2 += step
        # Distance from x to the nearest face of the searched box that is not the grid's edge.
        bound = np.inf
        covered = True
        for a in range(3):
            if cx[a] - r > 0:
                covered = False
                da = x[a] - (glo[a] + (cx[a] - r) * gh)
                if da < bound:
                    bound = da
            if cx[a] + r < gdim[a] - 1:
                covered = False
                da = glo[a] + (cx[a] + r + 1) * gh - x[a]
                if da < bound:
                    bound = da
        if covered:
            break
        if b2 >= 0 and bound > 0.0 and bound * bound > d2:
            break
        r += 1
    return b1, b2, d1


@nb.njit(cache=True)
def _row_find(nbr, deg, u, v):  # type: ignore[no-untyped-def]
    for j in range(deg[u]):
        if nbr[u, j] == v:
            return j
    return -1


@nb.njit(cache=True)
def _row_drop(nbr, nage, deg, u, j):  # type: ignore[no-untyped-def]
    last = deg[u] - 1
    nbr[u, j] = nbr[u, last]
    nage[u, j] = nage[u, last]
    deg[u] = last


@nb.njit(cache=True)
def _edge_remove(nbr, nage, deg, u, v):  # type: ignore[no-untyped-def]
    _row_drop(nbr, nage, deg, u, _row_find(nbr, deg, u, v))
    _row_drop(nbr, nage, deg, v, _row_find(nbr, deg, v, u))


@nb.njit(cache=True)
def _edge_add(nbr, nage, deg, u, v):  # type: ignore[no-untyped-def]
    nbr[u, deg[u]] = v
    nage[u, deg[u]] = 0
    deg[u] += 1
    nbr[v, deg[v]] = u
    nage[v, deg[v]] = 0
    deg[v] += 1


@nb.njit(cache=True)
def _node_remove(k, w, es, nbr, nage, deg, heap, hpos, head, nxt, prv, ncell, ccount, istate):  # type: ignore[no-untyped-def]
    """Swap-remove node k (isolated): the last node takes index k."""
    n = istate[I_N]
    last = n - 1
    _grid_unlink(k, head, nxt, prv, ncell, ccount, istate)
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
        d = deg[last]
        for j in range(d):
            nbr[k, j] = nbr[last, j]
            nage[k, j] = nage[last, j]
            o = nbr[last, j]
            nbr[o, _row_find(nbr, deg, o, last)] = k
        deg[k] = d
        p = prv[last]
        q = nxt[last]
        if p >= 0:
            nxt[p] = k
        else:
            head[ncell[last]] = k
        if q >= 0:
            prv[q] = k
        prv[k] = p
        nxt[k] = q
        ncell[k] = ncell[last]
        hl = hpos[last]
        heap[hl] = k
        hpos[k] = hl
        heap_sift_up(heap, hpos, es, hl)  # a lower index wins ties: it can only rise
    deg[last] = 0
    istate[I_N] = last


@nb.njit(cache=True)
def run_gng(  # type: ignore[no-untyped-def]
    points, order, pos, end,
    w, es, nbr, nage, deg,
    heap, hpos,
    glo, gh, gdim, head, nxt, prv, ncell, ccount, grid_max_cells,
    istate, fstate,
    eps_b, eps_n, alpha, decay, lam, a_max, max_nodes, variant_mean,
):  # fmt: skip
    """Process signals points[order[pos:end]]; returns (status, next pos)."""
    cap = w.shape[0]
    width = nbr.shape[1]
    removed = np.zeros(width, np.int64)
    ncells_now = gdim[0] * gdim[1] * gdim[2]
    while pos < end:
        n = istate[I_N]
        if n > GRID_DENSITY * istate[I_OCC] and ncells_now * GRID_REFINE**3 <= grid_max_cells:
            return NEED_GRID, pos
        t = istate[I_T] + 1
        insert_now = t % lam == 0
        if insert_now and n >= cap:
            return NEED_NODES, pos
        x = points[order[pos]]
        s1, s2, d1 = nearest_two(x, w, n, glo, gh, gdim, head, nxt)
        j12 = _row_find(nbr, deg, s1, s2)
        if j12 < 0 and (deg[s1] >= width or deg[s2] >= width):
            return NEED_WIDTH, pos
        # Step 3: age the winner's edges (both halves).
        for j in range(deg[s1]):
            nage[s1, j] += 1
            o = nbr[s1, j]
            nage[o, _row_find(nbr, deg, o, s1)] += 1
        # Step 4: the squared distance, stored at the current global scale.
        s = fstate[F_S]
        es[s1] += d1 / s
        heap_sift_up(heap, hpos, es, hpos[s1])
        # Step 5: move the winner and its topological neighbours.
        for a in range(3):
            w[s1, a] += eps_b * (x[a] - w[s1, a])
        _grid_move(w, s1, glo, gh, gdim, head, nxt, prv, ncell, ccount, istate)
        for j in range(deg[s1]):
            o = nbr[s1, j]
            for a in range(3):
                w[o, a] += eps_n * (x[a] - w[o, a])
            _grid_move(w, o, glo, gh, gdim, head, nxt, prv, ncell, ccount, istate)
        # Step 6: refresh or create the winner/second edge.
        if j12 >= 0:
            nage[s1, j12] = 0
            nage[s2, _row_find(nbr, deg, s2, s1)] = 0
        else:
            _edge_add(nbr, nage, deg, s1, s2)
        # Step 7: only the winner's edges aged, so only they can exceed a_max.
        nrem = 0
        for j in range(deg[s1] - 1, -1, -1):
            if nage[s1, j] > a_max:
                o = nbr[s1, j]
                _edge_remove(nbr, nage, deg, s1, o)
                if deg[o] == 0:
                    removed[nrem] = o
                    nrem += 1
        if nrem > 0:
            # Descending order keeps the pending (smaller) indices valid under swap-remove.
            removed[:nrem].sort()
            for i in range(nrem - 1, -1, -1):
                _node_remove(
                    removed[i], w, es, nbr, nage, deg, heap, hpos,
                    head, nxt, prv, ncell, ccount, istate,
                )  # fmt: skip
        # Step 8: insertion every lam signals.
        hit_max = False
        if insert_now:
            n = istate[I_N]
            q = heap[0]
            f = -1
            for j in range(deg[q]):
                o = nbr[q, j]
                if f < 0 or es[o] > es[f] or (es[o] == es[f] and o < f):
                    f = o
            if f >= 0:
                r = n
                for a in range(3):
                    w[r, a] = 0.5 * (w[q, a] + w[f, a])
                _edge_remove(nbr, nage, deg, q, f)
                _edge_add(nbr, nage, deg, q, r)
                _edge_add(nbr, nage, deg, r, f)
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
                _grid_link(r, _cell_of(w, r, glo, gh, gdim), head, nxt, prv, ncell, ccount, istate)
                hit_max = max_nodes > 0 and n + 1 >= max_nodes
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
