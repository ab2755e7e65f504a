"""Property tests of the GNG invariants and of the kernel's data structures (hypothesis)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selscan import _gng_kernel, _gng_state
from selscan.gng import GNGParams, train_gng
from selscan.normalize import fit_normalization
from selscan.quantization import quantization_error

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_gng import reference_train_gng

seeds = st.integers(0, 2**32 - 1)


def _blob(seed: int, n: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * np.array([1.0, 0.6, 0.1])
    return np.ascontiguousarray(pts)


def _assert_valid(m, params: GNGParams) -> None:  # type: ignore[no-untyped-def]
    n = m.size
    assert m.nodes.shape == (n, 3)
    assert np.isfinite(m.nodes).all()
    assert np.isfinite(m.errors).all()
    assert (m.errors >= 0).all()
    e = m.edges
    assert e.dtype == np.int64
    assert ((e >= 0) & (e < n)).all(), "edges point at live nodes"
    assert (e[:, 0] < e[:, 1]).all()
    assert len({tuple(x) for x in e.tolist()}) == e.shape[0], "no duplicate edges"
    assert (np.diff(e[:, 0] * n + e[:, 1]) > 0).all(), "edges sorted"
    assert ((m.edge_ages >= 0) & (m.edge_ages <= params.a_max)).all()
    if m.signals > 0:
        assert np.unique(e).size == n, "no isolated node survives a step"
    if params.max_nodes is not None:
        assert n <= params.max_nodes


@settings(max_examples=25, deadline=None)
@given(
    seeds,
    st.integers(1, 1500),
    st.integers(1, 12),
    st.integers(0, 8),
    st.sampled_from(["nips1995", "tutorial1997"]),
)
def test_invariants_hold_after_any_number_of_signals(
    seed: int, signals: int, lam: int, a_max: int, insertion: str
) -> None:
    params = GNGParams(
        lam=lam,
        a_max=a_max,
        max_signals=signals,
        max_nodes=60,
        insertion=insertion,  # type: ignore[arg-type]
    )
    m = train_gng(_blob(seed), params, np.random.default_rng(seed))
    _assert_valid(m, params)
    assert m.signals <= signals


@settings(max_examples=15, deadline=None)
@given(seeds, st.integers(1, 6), st.integers(0, 6))
def test_compiled_equals_reference_graph(seed: int, lam: int, a_max: int) -> None:
    params = GNGParams(lam=lam, a_max=a_max, max_signals=700, eps_b=0.3, eps_n=0.02)
    pts = _blob(seed, 150)
    a = train_gng(pts, params, np.random.default_rng(seed))
    b = reference_train_gng(pts, params, np.random.default_rng(seed))
    assert a.size == b.size
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.edge_ages, b.edge_ages)


def test_growing_storage_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    pts = _blob(9, 60)
    params = GNGParams(lam=2, a_max=30, max_signals=3000)
    monkeypatch.setattr(_gng_state, "INITIAL_WIDTH", 2)
    monkeypatch.setattr(_gng_state, "MIN_CAPACITY", 4)
    monkeypatch.setattr(_gng_state, "MIN_CELLS", 1)
    a = train_gng(pts, params, np.random.default_rng(1))
    b = reference_train_gng(pts, params, np.random.default_rng(1))
    assert a.size > 2 * pts.shape[0]  # capacity 2N was outgrown
    assert np.bincount(a.edges.ravel()).max() > 2  # rows of width 2 were widened
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.edges, b.edges)


@settings(max_examples=10, deadline=None)
@given(seeds)
def test_error_falls_as_the_map_grows(seed: int) -> None:
    pts = _blob(seed, 600)
    errors = [
        quantization_error(
            pts, train_gng(pts, GNGParams(lam=20, max_nodes=m), np.random.default_rng(seed)).nodes
        )
        for m in (10, 40, 160)
    ]
    assert errors[0] > errors[1] > errors[2]


@settings(max_examples=10, deadline=None)
@given(seeds, st.integers(3, 200))
def test_max_nodes_is_never_exceeded_and_stops_training(seed: int, max_nodes: int) -> None:
    params = GNGParams(lam=2, max_nodes=max_nodes, max_signals=5000)
    m = train_gng(_blob(seed), params, np.random.default_rng(seed))
    assert m.size <= max_nodes
    if m.stop_reason == "max_nodes":
        assert m.size == max_nodes


coords = st.sampled_from([0.0, 0.25, 0.5, 1.0, -0.75, 2.0])  # few values: many exact ties


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 40), st.just(3)), elements=coords),
    arrays(np.float64, (3,), elements=st.floats(-1.0, 2.0)),
    st.integers(0, 6),
)
def test_grid_search_equals_linear_scan_with_ties(
    nodes: np.ndarray, x: np.ndarray, refinements: int
) -> None:
    _assert_grid_search_is_linear_scan(nodes, x, refinements)


def _assert_grid_search_is_linear_scan(nodes: np.ndarray, x: np.ndarray, refinements: int) -> None:
    pts = np.vstack([nodes, [[-1.0, -1.0, -1.0], [2.0, 2.0, 2.0]]])
    state = _gng_state.GNGState(pts, GNGParams(), nodes.shape[0])
    state.w[:, :3] = nodes
    state.istate[_gng_kernel.I_N] = nodes.shape[0]
    for _ in range(refinements):
        state.gh /= _gng_kernel.GRID_REFINE
        state._allocate_grid()
    state._fill_grid()
    s1, s2, d1 = _gng_kernel.nearest_two(
        x, state.w, state.glo, state.gh, 1.0 / state.gh, state.gdim, state.head,
        np.zeros(27, np.int64), np.zeros(28),
    )  # fmt: skip
    d = ((nodes - x) ** 2).sum(axis=1)
    order = np.lexsort((np.arange(d.size), d))
    assert (s1, s2) == (order[0], order[1])
    assert d1 == d[order[0]]


def _run_until(state: _gng_state.GNGState, pts: np.ndarray, order: np.ndarray, end: int) -> None:
    pos = 0
    while pos < end:
        status, pos = state.run(pts, order, pos, end)
        if status == _gng_kernel.NEED_NODES:
            state.grow_nodes()
        elif status == _gng_kernel.NEED_WIDTH:
            state.widen()
        elif status == _gng_kernel.NEED_GRID:
            state.refine_grid()
        elif status == _gng_kernel.MAX_NODES:
            return


@settings(max_examples=20, deadline=None)
@given(seeds, st.integers(1, 300), st.integers(1, 8), st.integers(0, 10))
def test_adjacency_rows_are_symmetric_and_the_grid_holds_every_node(
    seed: int, signals: int, lam: int, a_max: int
) -> None:
    pts = _blob(seed, 300)
    params = GNGParams(lam=lam, a_max=a_max)
    state = _gng_state.GNGState.start(pts, np.array([0, 1]), params, 300)
    order = np.random.default_rng(seed).permutation(300)
    _run_until(state, pts, order, signals)
    n = state.n
    rows = {u: dict(zip(*state.row(u), strict=True)) for u in range(n)}
    for u, row in rows.items():
        for v, stamp in row.items():
            assert 0 <= v < n
            assert v != u
            assert rows[int(v)][u] == stamp, "both halves of an edge agree"
    # Every live node sits in exactly the cell its position maps to, and in no other.
    seen = []
    for cell in np.flatnonzero(state.head >= 0):
        node = int(state.head[cell])
        while node >= 0:
            seen.append(node)
            assert state.ncell[node] == cell
            inv_h = 1.0 / state.gh
            assert _gng_kernel._cell_of(state.w, node, state.glo, inv_h, state.gdim) == cell
            following = int(state.w[node, 3])
            assert following < 0 or following > node, "a cell's chain ascends"
            node = following
    assert sorted(seen) == list(range(n))
    assert state.istate[_gng_kernel.I_OCC] == np.count_nonzero(state.head >= 0)
    # The heap's top is the max-error node (lowest index on ties).
    errors = state.es[:n]
    assert state.heap[0] == int(np.flatnonzero(errors == errors.max())[0])


# Degenerate clouds (issue 13, item 2): most points on one spot, a few tight clusters, points on a
# line. Coincident data make coincident nodes (one grid cell holding most of the map, which the
# grid cannot split) and a node joined to most others (a row far wider than the rest).


def _assert_reference_graph(pts: np.ndarray, params: GNGParams, seed: int) -> None:
    """The compiled run is valid and grows the plain reference's graph exactly."""
    a = train_gng(pts, params, np.random.default_rng(seed))
    b = reference_train_gng(pts, params, np.random.default_rng(seed))
    _assert_valid(a, params)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.edge_ages, b.edge_ages)


def _clustered(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    centres = rng.normal(size=(int(rng.integers(1, 4)), 3))
    return centres[rng.integers(0, centres.shape[0], size=n)] + spread * rng.normal(size=(n, 3))


def _coincident(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    pts = np.tile(rng.normal(size=(1, 3)), (n, 1))
    few = int(rng.integers(1, 4))
    pts[:few] = rng.normal(size=(few, 3)) + spread
    return pts


def _collinear(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    t = rng.integers(0, 8, size=n) if spread == 0.0 else rng.uniform(size=n)
    return np.outer(t, rng.normal(size=3)) + rng.normal(size=3)


DEGENERATE = {"clustered": _clustered, "coincident": _coincident, "collinear": _collinear}


@settings(max_examples=30, deadline=None)
@given(
    st.sampled_from(sorted(DEGENERATE)),
    seeds,
    st.integers(20, 200),
    st.sampled_from([0.0, 1e-12, 1e-3]),
    st.integers(1, 6),
    st.integers(0, 20),
)
def test_degenerate_clouds_give_the_reference_graph(
    kind: str, seed: int, n: int, spread: float, lam: int, a_max: int
) -> None:
    rng = np.random.default_rng(seed)
    pts = np.ascontiguousarray(DEGENERATE[kind](rng, n, spread))
    if np.unique(pts, axis=0).shape[0] < 2:
        pts[0] += 1.0  # training starts at two distinct points
    params = GNGParams(lam=lam, a_max=a_max, max_signals=800)
    _assert_reference_graph(pts, params, seed)


@settings(max_examples=100, deadline=None)
@given(
    arrays(
        np.float64, st.tuples(st.integers(2, 60), st.just(3)), elements=st.sampled_from([0.0, 1.0])
    ),
    st.integers(0, 59),
    st.integers(0, 8),
)
def test_grid_search_on_coincident_nodes_equals_linear_scan(
    nodes: np.ndarray, at: int, refinements: int
) -> None:
    # The signal sits exactly on a node, so the walk's early stop on two zero distances runs.
    _assert_grid_search_is_linear_scan(nodes, nodes[at % nodes.shape[0]].copy(), refinements)


def test_one_spot_cloud_grows_one_wide_row_not_every_row() -> None:
    # The cloud in small: copies of one point plus one distinct point. One node gains
    # an edge to most others; storage must follow the edges, not nodes x that node's degree.
    pts = np.vstack([np.tile([[0.1, 0.2, 1.5]], (6000, 1)), [[0.3, -0.1, 1.2]]])
    params = GNGParams()
    rng = np.random.default_rng(0)
    state = _gng_state.GNGState.start(pts, rng.choice(pts.shape[0], 2, replace=False), params, 6001)
    state.min_split_sq = 0.0  # without the insertion guard the spot keeps growing nodes
    _run_until(state, pts, rng.permutation(pts.shape[0]), pts.shape[0])
    edges, _ = state.edges()
    degree = np.bincount(edges.ravel())
    assert degree.max() > 64 * _gng_state.INITIAL_WIDTH  # a row far wider than the rest ...
    slots = state.w.shape[0] * _gng_state.INITIAL_WIDTH + 2 * edges.shape[0]
    assert state.pn.size <= 2 * slots  # ... and the pool holds what the edges need
    m = train_gng(pts, params, np.random.default_rng(0))
    b = reference_train_gng(pts, params, np.random.default_rng(0))
    np.testing.assert_array_equal(m.nodes, b.nodes)
    np.testing.assert_array_equal(m.edges, b.edges)


# Near-coincident clouds (issue 13, item 2): spots a rounding error apart, in a cluster or on a
# line. Nodes drawn to them end a few units in the last place apart, so the early stop on exact
# coincidence never fires; step 8's guard must keep the map from growing a cluster per spot.


def _near_spots(rng: np.random.Generator, n: int, kind: str, k: int) -> np.ndarray:
    base = rng.normal(size=3) * 3.0
    step = 1e-12 * float(np.abs(base).max())
    if kind == "collinear":
        spots = base + step * np.arange(k)[:, None] * rng.normal(size=3)
    else:
        spots = base + step * rng.normal(size=(k, 3))
    return np.ascontiguousarray(spots[rng.integers(0, k, size=n)])


near_kinds = st.sampled_from(["clustered", "collinear"])


@settings(max_examples=30, deadline=None)
@given(near_kinds, seeds, st.integers(2, 50), st.integers(1, 6), st.integers(0, 20))
def test_near_coincident_clouds_give_the_reference_graph(
    kind: str, seed: int, k: int, lam: int, a_max: int
) -> None:
    # Unnormalised: the spots are a few units in the last place apart. (Normalised, their nodes'
    # errors tie to rounding, and the kernel's E / S bookkeeping may break such a tie otherwise
    # than the reference's E *= d; the growth test below covers that case.)
    pts = _near_spots(np.random.default_rng(seed), 400, kind, k)
    params = GNGParams(lam=lam, a_max=a_max, max_signals=1500)
    _assert_reference_graph(pts, params, seed)


@settings(max_examples=10, deadline=None)
@given(near_kinds, seeds, st.integers(2, 60), st.booleans())
def test_near_coincident_spots_stop_growing_nodes(
    kind: str, seed: int, k: int, normalised: bool
) -> None:
    # One pass over 60,000 signals grows 20,000 nodes without the guard (lambda = 3), all of them
    # in the spots' few grid cells; with it growth stalls once the spots' nodes have converged.
    rng = np.random.default_rng(seed)
    pts = _near_spots(rng, 60_000, kind, k)
    if normalised:
        pts = fit_normalization(pts).apply(pts)
    params = GNGParams()
    m = train_gng(pts, params, np.random.default_rng(seed))
    _assert_valid(m, params)
    assert m.size < 8_000


@settings(max_examples=20, deadline=None)
@given(seeds, st.integers(100, 3000), st.integers(1, 12), st.integers(0, 30))
def test_insertion_guard_leaves_ordinary_clouds_alone(
    seed: int, signals: int, lam: int, a_max: int
) -> None:
    pts = _blob(seed, 1000)
    params = GNGParams(lam=lam, a_max=a_max)
    order = np.random.default_rng(seed).permutation(pts.shape[0] * 3) % pts.shape[0]
    runs = []
    for guard in (True, False):
        state = _gng_state.GNGState.start(pts, np.array([0, 1]), params, signals)
        if not guard:
            state.min_split_sq = 0.0
        _run_until(state, pts, order, signals)
        runs.append((state.nodes(), *state.edges()))
    for got, want in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(got, want)
