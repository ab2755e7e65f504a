"""A converged GNG map and ``gng_curvature``: adaptation without insertion lowers the
quantisation error and never adds a node, zero epochs give the grown map itself, a 1-ring of
coplanar nodes has no surface variation, and the rule adds a low bump's cells but nothing on
a flat wall."""

from __future__ import annotations

import numpy as np
import pytest

from selscan.gng import train_converged_gng, train_gng
from selscan.gng_params import GNGParams
from selscan.normalize import fit_normalization
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel
from selscan.strategies.gng_curvature import ring_variation

from test_curvature import COARSE, bumpy_wall, request  # isort: skip
from test_refine_edges import grid_scan  # isort: skip


def plane_cloud(n: int = 3000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-1, 1, (n, 2)), rng.normal(0, 0.01, n)]


def test_adaptation_lowers_the_error_and_adds_no_node() -> None:
    params = GNGParams(lam=3, a_max=20, max_nodes=150)
    conv = train_converged_gng(plane_cloud(), params, np.random.default_rng(1))
    assert conv.error_converged < 0.9 * conv.error_grown
    assert 1 <= conv.adapt_epochs <= 10
    assert conv.neural_map.size <= 150
    assert conv.neural_map.stop_reason == "max_nodes+adapted"


def test_zero_adaptation_epochs_give_the_grown_map() -> None:
    params = GNGParams(lam=3, a_max=20, max_nodes=150)
    grown = train_gng(plane_cloud(), params, np.random.default_rng(2))
    conv = train_converged_gng(plane_cloud(), params, np.random.default_rng(2), max_adapt_epochs=0)
    np.testing.assert_array_equal(conv.neural_map.nodes, grown.nodes)
    assert conv.error_grown == conv.error_converged


def test_bad_convergence_settings_are_named() -> None:
    with pytest.raises(ValueError, match="max_adapt_epochs"):
        train_converged_gng(plane_cloud(), GNGParams(), np.random.default_rng(0), plateau=-1)


def test_ring_variation_is_zero_on_a_plane_and_positive_on_a_ball() -> None:
    g = np.linspace(-1, 1, 6)
    flat = np.c_[np.repeat(g, 6), np.tile(g, 6), np.zeros(36)]
    edges = np.array([(i, i + 1) for i in range(35)] + [(i, i + 6) for i in range(30)])
    assert np.nanmax(ring_variation(flat, edges, 1)) < 1e-12
    ball = flat.copy()
    ball[:, 2] = -0.3 * (flat[:, 0] ** 2 + flat[:, 1] ** 2)
    assert np.nanmin(ring_variation(ball, edges, 2)) > 1e-4


def session_map(scan: ScanCloud, seed: int = 0) -> MapModel:
    """The session's map: GNG grown to a quarter of the valid coarse points."""
    valid = np.flatnonzero(scan.valid).astype(np.int64)
    norm = fit_normalization(scan.points[valid])
    params = GNGParams(lam=3, a_max=20, max_nodes=valid.size // 4)
    nmap = train_gng(norm.apply(scan.points[valid]), params, np.random.default_rng(seed))
    return MapModel(nmap, norm, valid)


def test_a_low_bump_gets_curvature_cells_and_a_flat_wall_none() -> None:
    bump = (0.03, -0.02, 0.006, 0.015)
    rule = make_strategy("gng_curvature", {"range_noise_m": 0.0002, "min_variation": 0.0005})
    bumpy = grid_scan(bumpy_wall([bump], 0.0002, seed=2), COARSE, half=8.0)
    found = rule.select(bumpy, session_map(bumpy), request(bumpy)).info
    assert found["cues"]["curvature"] >= 4
    assert found["map"]["error_converged"] < found["map"]["error_grown"]
    flat = grid_scan(bumpy_wall([], 0.0002, seed=1), COARSE, half=8.0)
    assert rule.select(flat, session_map(flat), request(flat)).info["cues"]["curvature"] == 0


def test_the_record_travels_with_the_map_and_zero_epochs_keep_the_stop_reason() -> None:
    params = GNGParams(lam=3, a_max=20, max_nodes=150)
    conv = train_converged_gng(plane_cloud(), params, np.random.default_rng(1))
    record = conv.neural_map.convergence
    assert record is not None
    assert record.converged
    assert (record.error_grown, record.error_converged) == (conv.error_grown, conv.error_converged)
    assert record.epochs == conv.adapt_epochs
    assert record.seconds > 0
    grown = train_gng(plane_cloud(), params, np.random.default_rng(1))
    faithful = train_converged_gng(
        plane_cloud(), params, np.random.default_rng(1), max_adapt_epochs=0
    ).neural_map
    assert faithful.stop_reason == grown.stop_reason == "max_nodes"
    assert faithful.convergence is not None
    assert not faithful.convergence.converged
    assert grown.convergence is None


def converged_session_map(scan: ScanCloud, seed: int = 0) -> MapModel:
    """The session's map as a session now trains it: grown, then converged (recorded)."""
    valid = np.flatnonzero(scan.valid).astype(np.int64)
    norm = fit_normalization(scan.points[valid])
    params = GNGParams(lam=3, a_max=20, max_nodes=valid.size // 4)
    conv = train_converged_gng(norm.apply(scan.points[valid]), params, np.random.default_rng(seed))
    return MapModel(conv.neural_map, norm, valid)


def test_a_converged_session_map_is_read_as_it_is_and_a_grown_one_is_regrown() -> None:
    rule = make_strategy("gng_curvature", {"range_noise_m": 0.0002})
    scan = grid_scan(bumpy_wall([(0.03, -0.02, 0.006, 0.015)], 0.0002, seed=2), COARSE, half=8.0)
    model = converged_session_map(scan)
    nodes, edges, info = rule.node_map(scan, model)
    np.testing.assert_allclose(nodes, model.normalization.invert(model.neural_map.nodes))
    np.testing.assert_array_equal(edges, model.neural_map.edges)
    assert info["regrown"] == 0.0
    assert info["adapt_epochs"] >= 1
    grown = session_map(scan)
    nodes, _, info = rule.node_map(scan, grown)
    assert info["regrown"] == 1.0
    assert not np.array_equal(nodes, grown.normalization.invert(grown.neural_map.nodes))
    as_is = make_strategy("gng_curvature", {"range_noise_m": 0.0002, "converge": False})
    assert "regrown" not in as_is.node_map(scan, grown)[2]
