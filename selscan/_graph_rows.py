"""Adjacency-row helpers shared by the compiled GNG and NG kernels (numba).

Both kernels keep a node's edges in a row of a fixed-width table: ``nbr[u, :deg[u]]`` holds
the neighbours, and a per-edge value (an age stamp) sits in the same slot of a second table.
An edge lives in the rows of both its ends. Rows are unordered, so a slot is dropped by moving
the row's last entry into it: O(1), and the two kernels must agree on it for the seeded graphs
to stay identical to the plain reference.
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
