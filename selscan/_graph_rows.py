"""Adjacency-row helpers of the compiled GNG and NG kernels (numba).

A node's edges sit in a row: the neighbours in one table, a per-edge value (an age stamp) in the
same slot of a second. An edge lives in the rows of both its ends. Rows are unordered, so a slot
is dropped by moving the row's last entry into it: O(1), and the kernels must keep that rule for
the seeded graphs to stay identical to the plain reference. Two layouts: fixed-width rows
(``nbr[u, :deg[u]]``, the NG kernel, whose node count is fixed) and pooled rows (the GNG
kernel, whose degrees are unbounded on degenerate clouds; see below).
"""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True)
def row_find(nbr, deg, u, v):  # type: ignore[no-untyped-def]
    """Slot of ``v`` in the row of ``u``, or -1 when they are not connected."""
    for j in range(deg[u]):
        if nbr[u, j] == v:
            return j
    return -1


@nb.njit(cache=True)
def row_drop(nbr, value, deg, u, j):  # type: ignore[no-untyped-def]
    """Remove slot ``j`` of the row of ``u`` (its last entry moves in); only ``u``'s row."""
    last = deg[u] - 1
    nbr[u, j] = nbr[u, last]
    value[u, j] = value[u, last]
    deg[u] = last


@nb.njit(cache=True)
def edge_drop_at(nbr, value, deg, u, j):  # type: ignore[no-untyped-def]
    """Remove the edge in slot ``j`` of ``u``'s row from both ends' rows."""
    v = nbr[u, j]
    row_drop(nbr, value, deg, u, j)
    row_drop(nbr, value, deg, v, row_find(nbr, deg, v, u))


@nb.njit(cache=True)
def edge_add(nbr, value, deg, u, v, stamp):  # type: ignore[no-untyped-def]
    """Add the edge ``(u, v)`` with ``stamp`` to both ends' rows (the caller knows it is new)."""
    nbr[u, deg[u]] = v
    value[u, deg[u]] = stamp
    deg[u] += 1
    nbr[v, deg[v]] = u
    value[v, deg[v]] = stamp
    deg[v] += 1


# Pooled rows (the GNG kernel): one flat pool holds every row, node u's at
# ``pool[off[u] : off[u] + cap[u]]``. A node's degree is unbounded there (on a degenerate cloud
# one node can gain an edge to most others), so only the row that fills is moved, to twice its
# size at the pool's top, instead of widening every row: memory stays O(edges), not
# O(nodes x largest degree). Rows are searched from their end, where the newest edges are: the
# edges a step looks up at a node joined to most others (the winner's edge to it, refreshed or
# just made, and the newest node's) sit there, so such a node does not cost a scan of its row.
# Same drop-by-moving-the-last-in rule as the fixed-width rows.


@nb.njit(cache=True)
def pool_find(pool, off, deg, u, v):  # type: ignore[no-untyped-def]
    """Slot of ``v`` in the pooled row of ``u`` (searched from its end), or -1."""
    base = off[u]
    for j in range(deg[u] - 1, -1, -1):
        if pool[base + j] == v:
            return j
    return -1


@nb.njit(cache=True)
def pool_slots(pool, off, deg, u, v):  # type: ignore[no-untyped-def]
    """Slots ``(in u's row, in v's row)`` of the edge ``(u, v)``, or (-1, -1) without one.

    The shorter row is searched first, so a missing edge never costs a scan of a long row.
    """
    if deg[u] <= deg[v]:
        ju = pool_find(pool, off, deg, u, v)
        return (-1, -1) if ju < 0 else (ju, pool_find(pool, off, deg, v, u))
    jv = pool_find(pool, off, deg, v, u)
    return (-1, -1) if jv < 0 else (pool_find(pool, off, deg, u, v), jv)


@nb.njit(cache=True)
def pool_drop(pool, value, off, deg, u, j):  # type: ignore[no-untyped-def]
    """Remove slot ``j`` of the pooled row of ``u`` (its last entry moves in)."""
    base = off[u]
    last = deg[u] - 1
    pool[base + j] = pool[base + last]
    value[base + j] = value[base + last]
    deg[u] = last


@nb.njit(cache=True)
def pool_edge_drop(pool, value, off, deg, u, j):  # type: ignore[no-untyped-def]
    """Remove the edge in slot ``j`` of u's row from both ends' rows."""
    v = pool[off[u] + j]
    pool_drop(pool, value, off, deg, u, j)
    pool_drop(pool, value, off, deg, v, pool_find(pool, off, deg, v, u))


@nb.njit(cache=True)
def pool_edge_add(pool, value, off, deg, u, v, stamp):  # type: ignore[no-untyped-def]
    """Add the edge ``(u, v)`` to both pooled rows (the caller knows both have room)."""
    i = off[u] + deg[u]
    pool[i] = v
    value[i] = stamp
    deg[u] += 1
    i = off[v] + deg[v]
    pool[i] = u
    value[i] = stamp
    deg[v] += 1


@nb.njit(cache=True)
def pool_move_row(pool, value, off, cap, deg, u, top):  # type: ignore[no-untyped-def]
    """Move the row of ``u`` to ``top`` with twice its capacity; returns the new pool top.

    The caller checked that ``top + 2 * cap[u]`` fits in the pool; the old slots become
    garbage until the pool is repacked.
    """
    base = off[u]
    for j in range(deg[u]):
        pool[top + j] = pool[base + j]
        value[top + j] = value[base + j]
    off[u] = top
    cap[u] = 2 * cap[u]
    return top + cap[u]
