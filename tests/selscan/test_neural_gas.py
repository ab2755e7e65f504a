"""Neural Gas: fixed size, annealed adaptation, competitive Hebbian edges with ageing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan import neural_gas
from selscan.neural_gas import NGParams, train_ng
from selscan.normalize import fit_normalization
from selscan.quantization import quantization_error
from selscan.synthetic import panel_with_handle


@pytest.fixture(scope="module")
def panel() -> np.ndarray:
    pts = panel_with_handle(1200, np.random.default_rng(5))
    return fit_normalization(pts).apply(pts)


def _plain_ng(points: np.ndarray, params: NGParams, rng: np.random.Generator) -> np.ndarray:
    """Textbook NG positions (full argsort of the distances, every node updated)."""
    n = points.shape[0]
    w = points[rng.choice(n, size=params.n_nodes, replace=False)].copy()
    t_max = params.max_epochs * n
    t = 0
    for _ in range(params.max_epochs):
        for idx in rng.permutation(n):
            x = points[idx]
            frac = t / t_max
            eps = params.eps_i * (params.eps_f / params.eps_i) ** frac
            lam = params.lambda_i * (params.lambda_f / params.lambda_i) ** frac
            d = ((w - x) ** 2).sum(axis=1)
            ranks = np.empty(params.n_nodes)
            ranks[np.lexsort((np.arange(params.n_nodes), d))] = np.arange(params.n_nodes)
            w += (eps * np.exp(-ranks / lam))[:, None] * (x - w)
            t += 1
    return w


def test_fixed_size_one_pass_and_edges_valid(panel: np.ndarray) -> None:
    m = train_ng(panel, NGParams(n_nodes=200), np.random.default_rng(0))
    assert m.size == 200
    assert m.signals == panel.shape[0]
    assert m.stop_reason == "max_epochs"
    assert m.edges.shape[0] > 150
    assert (m.edges[:, 0] < m.edges[:, 1]).all()
    assert m.edges.max() < 200
    assert len({tuple(e) for e in m.edges.tolist()}) == m.edges.shape[0]
    assert (m.edge_ages >= 0).all()
    # The lifetime anneals to life_f: no surviving edge is older than that.
    assert m.edge_ages.max() <= 200


def test_matches_textbook_ng_up_to_the_rank_cut(panel: np.ndarray) -> None:
    params = NGParams(n_nodes=60, lambda_i=5.0)
    m = train_ng(panel[:400], params, np.random.default_rng(4))
    ref = _plain_ng(panel[:400], params, np.random.default_rng(4))
    # Ranks with weight < 1e-5 are skipped: positions agree far below the map's resolution.
    assert np.abs(m.nodes - ref).max() < 1e-4


def test_more_nodes_lower_error(panel: np.ndarray) -> None:
    errors = [
        quantization_error(panel, train_ng(panel, NGParams(n_nodes=n), rng).nodes)
        for n, rng in ((50, np.random.default_rng(1)), (200, np.random.default_rng(1)))
    ]
    assert errors[1] < errors[0]


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40))
def test_same_seed_same_map(seed: int, n_nodes: int) -> None:
    pts = np.random.default_rng(seed).normal(size=(60, 3))
    a = train_ng(pts, NGParams(n_nodes=n_nodes, max_epochs=2), np.random.default_rng(seed))
    b = train_ng(pts, NGParams(n_nodes=n_nodes, max_epochs=2), np.random.default_rng(seed))
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.edge_ages, b.edge_ages)


def test_row_overflow_is_widened_not_dropped(
    panel: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    params = NGParams(n_nodes=150)
    wide = train_ng(panel, params, np.random.default_rng(2))
    monkeypatch.setattr(neural_gas, "INITIAL_WIDTH", 2)
    narrow = train_ng(panel, params, np.random.default_rng(2))
    assert np.bincount(wide.edges.ravel()).max() > 2  # so the narrow run had to widen
    np.testing.assert_array_equal(wide.nodes, narrow.nodes)
    np.testing.assert_array_equal(wide.edges, narrow.edges)
    np.testing.assert_array_equal(wide.edge_ages, narrow.edge_ages)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_nodes": 1}, "at least 2"),
        ({"n_nodes": 10, "eps_i": 0.0}, "eps_i"),
        ({"n_nodes": 10, "lambda_f": -1.0}, "lambda_f"),
        ({"n_nodes": 10, "life_i": float("inf")}, "life_i"),
        ({"n_nodes": 10, "max_epochs": 0}, "max_epochs"),
        ({"n_nodes": 10, "max_signals": 0}, "max_signals"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        NGParams(**kwargs)  # type: ignore[arg-type]


def test_more_nodes_than_points_is_refused() -> None:
    with pytest.raises(ValueError, match="exceeds"):
        train_ng(np.eye(3), NGParams(n_nodes=4), np.random.default_rng(0))
