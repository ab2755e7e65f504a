"""GNG: parameters, stopping rules, determinism and agreement with the plain reference."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from selscan.gng import GNGParams, train_gng
from selscan.normalize import fit_normalization
from selscan.quantization import quantization_error
from selscan.synthetic import panel_with_handle

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_gng import reference_train_gng


@pytest.fixture(scope="module")
def panel() -> np.ndarray:
    pts = panel_with_handle(1500, np.random.default_rng(3))
    return fit_normalization(pts).apply(pts)


def _same_graph(a, b) -> None:  # type: ignore[no-untyped-def]
    assert a.size == b.size
    assert a.signals == b.signals
    assert a.stop_reason == b.stop_reason
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.edge_ages, b.edge_ages)
    np.testing.assert_allclose(a.errors, b.errors, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "params",
    [
        GNGParams(),
        GNGParams(lam=10, a_max=4, max_signals=6000),
        GNGParams(lam=40, a_max=30, max_nodes=120, insertion="tutorial1997"),
        GNGParams(lam=5, target_error=0.09, check_every=150),
        GNGParams(lam=3, a_max=1, eps_b=0.5, eps_n=0.1, max_epochs=2),
    ],
)
def test_compiled_gng_equals_plain_reference(panel: np.ndarray, params: GNGParams) -> None:
    a = train_gng(panel, params, np.random.default_rng(11))
    b = reference_train_gng(panel, params, np.random.default_rng(11))
    _same_graph(a, b)


def test_default_rule_is_one_pass_about_n_over_lambda_nodes(panel: np.ndarray) -> None:
    m = train_gng(panel, GNGParams(), np.random.default_rng(0))
    assert m.stop_reason == "max_epochs"
    assert m.signals == panel.shape[0]
    assert m.epochs == 1.0
    assert m.size <= 2 + panel.shape[0] // 3
    assert m.size > 0.25 * panel.shape[0]


def test_max_nodes_stops_training_not_only_growth(panel: np.ndarray) -> None:
    m = train_gng(panel, GNGParams(lam=10, max_nodes=50), np.random.default_rng(0))
    assert m.size == 50
    assert m.stop_reason == "max_nodes"
    assert m.signals == 480  # 2 start nodes + 48 insertions, one every 10 signals


def test_target_error_stops_at_or_below_target(panel: np.ndarray) -> None:
    m = train_gng(panel, GNGParams(lam=5, target_error=0.1), np.random.default_rng(0))
    assert m.stop_reason == "target_error"
    assert quantization_error(panel, m.nodes) <= 0.1


def test_same_seed_same_map_other_seed_other_map(panel: np.ndarray) -> None:
    a = train_gng(panel, GNGParams(), np.random.default_rng(7))
    b = train_gng(panel, GNGParams(), np.random.default_rng(7))
    c = train_gng(panel, GNGParams(), np.random.default_rng(8))
    _same_graph(a, b)
    assert not np.array_equal(a.nodes[: min(a.size, c.size)], c.nodes[: min(a.size, c.size)])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"eps_b": 0.0}, "eps_b"),
        ({"eps_n": 1.5}, "eps_n"),
        ({"lam": 0}, "lam"),
        ({"a_max": -1}, "a_max"),
        ({"alpha": 2.0}, "alpha"),
        ({"d": float("nan")}, "d must"),
        ({"max_nodes": 2}, "max_nodes"),
        ({"target_error": -1.0}, "target_error"),
        ({"max_signals": 0}, "max_signals"),
        ({"insertion": "fritzke"}, "insertion"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GNGParams(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((10, 2)), "shape"),
        (np.zeros((1, 3)), "at least 2"),
        (np.array([[0.0, 0.0, 0.0], [1.0, np.inf, 0.0], [1.0, 1.0, 1.0]]), "NaN or inf"),
    ],
)
def test_bad_clouds_are_refused(points: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        train_gng(points, GNGParams(), np.random.default_rng(0))


@pytest.mark.parametrize(
    "points",
    [
        np.ones((40, 3)),  # one point repeated: every distance ties
        np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
        np.c_[np.linspace(0.0, 1.0, 120), np.zeros(120), np.zeros(120)],  # flat in two axes
        np.random.default_rng(0).normal(size=(200, 3)) * 1e-3 + 1e6,  # far from the origin
        np.repeat(np.random.default_rng(1).normal(size=(20, 3)), 8, axis=0),  # duplicates
    ],
    ids=["identical", "two-points", "line", "offset", "duplicates"],
)
def test_degenerate_clouds_match_the_reference(points: np.ndarray) -> None:
    params = GNGParams(lam=5, a_max=3, max_epochs=4)
    a = train_gng(points, params, np.random.default_rng(0))
    b = reference_train_gng(points, params, np.random.default_rng(0))
    _same_graph(a, b)
    assert np.isfinite(a.nodes).all()
