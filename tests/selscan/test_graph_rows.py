"""The adjacency-row helpers both compiled kernels share (selscan/_graph_rows.py)."""

from __future__ import annotations

import numpy as np

from selscan._graph_rows import edge_drop_at, row_drop, row_find


def _graph() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Edges 0-1 (stamp 5), 0-2 (stamp 6), 1-2 (stamp 7), rows four wide.
    nbr = np.full((3, 4), -1, dtype=np.int64)
    value = np.zeros((3, 4), dtype=np.int64)
    deg = np.zeros(3, dtype=np.int64)
    for u, v, s in ((0, 1, 5), (0, 2, 6), (1, 2, 7)):
        for a, b in ((u, v), (v, u)):
            nbr[a, deg[a]], value[a, deg[a]] = b, s
            deg[a] += 1
    return nbr, value, deg


def test_row_find_gives_the_slot_or_minus_one() -> None:
    nbr, _, deg = _graph()
    assert row_find(nbr, deg, 0, 2) == 1
    assert row_find(nbr, deg, 2, 1) == 1
    assert row_find(nbr, deg, 1, 1) == -1


def test_row_drop_moves_the_last_entry_in() -> None:
    nbr, value, deg = _graph()
    row_drop(nbr, value, deg, 0, 0)
    assert deg[0] == 1
    assert (nbr[0, 0], value[0, 0]) == (2, 6)
    assert deg[1] == 2  # the other end is untouched


def test_edge_drop_at_removes_both_ends_and_keeps_the_rest() -> None:
    nbr, value, deg = _graph()
    edge_drop_at(nbr, value, deg, 1, row_find(nbr, deg, 1, 2))
    assert row_find(nbr, deg, 1, 2) == -1
    assert row_find(nbr, deg, 2, 1) == -1
    assert (deg == [2, 1, 1]).all()
    assert value[1, row_find(nbr, deg, 1, 0)] == 5
    assert value[2, row_find(nbr, deg, 2, 0)] == 6
