"""Map metrics: sizes, the quantisation error in both unit systems, cost figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selscan.metrics import MapMetrics, map_metrics
from selscan.neural_map import NeuralMap
from selscan.normalize import fit_normalization


def _map(
    nodes: np.ndarray, edges: np.ndarray, signals: int = 123, seconds: float = 0.5
) -> NeuralMap:
    return NeuralMap(
        nodes=nodes,
        edges=edges,
        edge_ages=np.zeros(edges.shape[0], dtype=np.int64),
        errors=np.zeros(nodes.shape[0]),
        signals=signals,
        epochs=1.0,
        train_seconds=seconds,
        stop_reason="hand-built",
    )


def test_hand_computed_error_in_both_units() -> None:
    rng = np.random.default_rng(0)
    cloud = rng.normal(size=(400, 3)) * 0.05 + np.array([0.0, 0.1, 1.2])  # metres
    norm = fit_normalization(cloud)
    nodes_m = cloud[:10] + 0.001  # ten nodes near ten of the points, in metres
    neural_map = _map(norm.apply(nodes_m), np.array([[0, 1], [1, 2], [3, 4]]))
    metrics = map_metrics(neural_map, cloud, norm)

    brute = np.linalg.norm(cloud[:, None] - nodes_m[None], axis=2).min(axis=1).mean()
    assert metrics.quantization_error == pytest.approx(brute, rel=1e-12)
    assert metrics.quantization_error_normalized == pytest.approx(brute / norm.scale[0], rel=1e-12)
    assert metrics.map_size == 10
    assert metrics.edges == 3
    assert metrics.signals == 123
    assert metrics.train_seconds == 0.5


def test_per_axis_normalisation_measures_in_cloud_units() -> None:
    rng = np.random.default_rng(1)
    cloud = rng.normal(size=(300, 3)) * np.array([0.1, 0.05, 0.005])
    norm = fit_normalization(cloud, mode="per_axis")
    nodes_norm = rng.normal(size=(20, 3))
    metrics = map_metrics(_map(nodes_norm, np.zeros((0, 2), dtype=np.int64)), cloud, norm)
    winners = np.linalg.norm(norm.apply(cloud)[:, None] - nodes_norm[None], axis=2).argmin(axis=1)
    expected = np.linalg.norm(cloud - norm.invert(nodes_norm)[winners], axis=1).mean()
    assert metrics.quantization_error == pytest.approx(expected, rel=1e-12)
    # Lengths do not scale by one factor here: the two errors are not a fixed multiple.
    assert metrics.quantization_error != pytest.approx(
        metrics.quantization_error_normalized * norm.scale[0], rel=1e-3
    )


def test_a_node_on_every_point_has_zero_error() -> None:
    cloud = np.random.default_rng(2).uniform(size=(50, 3))
    norm = fit_normalization(cloud)
    metrics = map_metrics(_map(norm.apply(cloud), np.zeros((0, 2), dtype=np.int64)), cloud, norm)
    assert metrics.quantization_error == pytest.approx(0.0, abs=1e-12)


def test_to_dict_is_json_ready() -> None:
    cloud = np.random.default_rng(3).uniform(size=(30, 3))
    norm = fit_normalization(cloud)
    metrics = map_metrics(_map(norm.apply(cloud[:5]), np.array([[0, 1]])), cloud, norm)
    as_dict = json.loads(json.dumps(metrics.to_dict()))
    assert set(as_dict) == {
        "map_size", "edges", "quantization_error", "quantization_error_normalized",
        "train_seconds", "signals",
    }  # fmt: skip
    assert MapMetrics(**as_dict) == metrics


def test_precomputed_winners_are_used() -> None:
    cloud = np.random.default_rng(4).uniform(size=(30, 3))
    norm = fit_normalization(cloud)
    neural_map = _map(norm.apply(cloud[:5]), np.array([[0, 1]]))
    bad_winners = np.zeros(30, dtype=np.int64)  # everything assigned to node 0 on purpose
    forced = map_metrics(neural_map, cloud, norm, winners=bad_winners)
    honest = map_metrics(neural_map, cloud, norm)
    assert forced.quantization_error > honest.quantization_error
    with pytest.raises(ValueError, match=r"winners must have shape \(30,\)"):
        map_metrics(neural_map, cloud, norm, winners=np.zeros(3, dtype=np.int64))


def test_bad_inputs() -> None:
    cloud = np.random.default_rng(5).uniform(size=(30, 3))
    norm = fit_normalization(cloud)
    with pytest.raises(ValueError, match="no nodes"):
        map_metrics(_map(np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64)), cloud, norm)
    with pytest.raises(ValueError, match="non-empty"):
        map_metrics(_map(cloud[:3], np.zeros((0, 2), dtype=np.int64)), np.zeros((0, 3)), norm)
