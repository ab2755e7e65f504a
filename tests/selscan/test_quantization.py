"""Nearest-node assignment and mean quantisation error against a brute-force oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selscan.quantization import nearest_distances, nearest_nodes, quantization_error

xyz = st.floats(-100.0, 100.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 50), st.just(3)), elements=xyz),
    arrays(np.float64, st.tuples(st.integers(1, 30), st.just(3)), elements=xyz),
)
def test_matches_brute_force(points: np.ndarray, nodes: np.ndarray) -> None:
    d = np.linalg.norm(points[:, None, :] - nodes[None, :, :], axis=2)
    idx = nearest_nodes(points, nodes)
    assert idx.dtype == np.int64
    # Ties may pick either node: compare distances, not indices.
    np.testing.assert_allclose(d[np.arange(len(points)), idx], d.min(axis=1), atol=1e-9)
    assert quantization_error(points, nodes) == pytest.approx(d.min(axis=1).mean(), abs=1e-9)


def test_units_follow_the_inputs() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    nodes = np.array([[0.0, 0.0, 0.0]])
    assert quantization_error(pts, nodes) == pytest.approx(2.5)
    assert quantization_error(pts * 1000.0, nodes) == pytest.approx(2500.0)
    idx, dist = nearest_distances(pts, nodes)
    np.testing.assert_array_equal(idx, [0, 0])
    np.testing.assert_allclose(dist, [0.0, 5.0])


@pytest.mark.parametrize(
    ("points", "nodes", "message"),
    [
        (np.zeros((3, 2)), np.zeros((1, 3)), "points must be"),
        (np.zeros((3, 3)), np.zeros((0, 3)), "no nodes"),
        (np.zeros((0, 3)), np.zeros((2, 3)), "empty"),
        (np.array([[np.nan, 0.0, 0.0]]), np.zeros((1, 3)), "NaN"),
    ],
)
def test_bad_inputs(points: np.ndarray, nodes: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        quantization_error(points, nodes)
