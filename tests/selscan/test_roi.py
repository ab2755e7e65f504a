"""ROI detection (paper III.B) on hand-built maps, random graphs and a planted dense patch."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.neural_map import NeuralMap
from selscan.normalize import fit_normalization
from selscan.roi import detect_regions


def make_map(nodes: np.ndarray, edges: list[tuple[int, int]] | np.ndarray) -> NeuralMap:
    e = np.sort(np.asarray(edges, dtype=np.int64).reshape(-1, 2), axis=1)
    e = np.unique(e, axis=0)
    n = np.asarray(nodes, dtype=np.float64)
    return NeuralMap(
        nodes=n,
        edges=e,
        edge_ages=np.zeros(e.shape[0], dtype=np.int64),
        errors=np.zeros(n.shape[0]),
        signals=0,
        epochs=0.0,
        train_seconds=0.0,
        stop_reason="hand-built",
    )


def grid_cluster(origin: tuple[float, float], k: int, step: float) -> tuple[np.ndarray, list]:
    """A k x k grid of nodes at z=0 joined to their right and upper neighbours."""
    xs, ys = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    nodes = np.column_stack([origin[0] + step * xs.ravel(), origin[1] + step * ys.ravel(),
                             np.zeros(k * k)])  # fmt: skip
    edges = []
    for i in range(k):
        for j in range(k):
            a = i * k + j
            if i + 1 < k:
                edges.append((a, a + k))
            if j + 1 < k:
                edges.append((a, a + 1))
    return nodes, edges


def two_clusters_and_sparse_chain() -> tuple[NeuralMap, dict[str, np.ndarray]]:
    """A 4x4 cluster (16 nodes) and a 3x3 cluster (9 nodes), 0.1 apart inside, joined by a
    sparse chain of nodes 1.0 apart; plus one isolated node and one dense pair."""
    big, big_e = grid_cluster((0.0, 0.0), 4, 0.1)
    small, small_e = grid_cluster((5.0, 0.0), 3, 0.1)
    chain = np.array([[1.3, 0.0, 0.0], [2.3, 0.0, 0.0], [3.3, 0.0, 0.0], [4.3, 0.0, 0.0]])
    pair = np.array([[0.0, 5.0, 0.0], [0.1, 5.0, 0.0]])
    lonely = np.array([[9.0, 9.0, 9.0]])
    nodes = np.concatenate([big, small, chain, pair, lonely])
    o_small, o_chain, o_pair = 16, 25, 29
    edges = list(big_e) + [(a + o_small, b + o_small) for a, b in small_e]
    edges += [(15, o_chain), (o_chain, o_chain + 1), (o_chain + 1, o_chain + 2)]
    edges += [(o_chain + 2, o_chain + 3), (o_chain + 3, o_small)]
    edges += [(o_pair, o_pair + 1)]
    groups = {
        "big": np.arange(16),
        "small": np.arange(16, 25),
        "chain": np.arange(25, 29),
        "pair": np.arange(29, 31),
        "lonely": np.array([31]),
    }
    return make_map(nodes, edges), groups


def test_dense_clusters_become_regions_and_long_edges_go() -> None:
    neural_map, groups = two_clusters_and_sparse_chain()
    lengths = np.linalg.norm(
        neural_map.nodes[neural_map.edges[:, 0]] - neural_map.nodes[neural_map.edges[:, 1]],
        axis=1,
    )
    result = detect_regions(neural_map, neural_map.nodes, min_nodes=3)
    assert result.mean_edge_length == pytest.approx(lengths.mean())
    assert result.threshold == pytest.approx(lengths.mean())
    assert 0.1 < result.threshold < 1.0  # the chain's edges (>= 1.0) are the long ones
    assert [r.id for r in result.regions] == [0, 1]
    np.testing.assert_array_equal(result.regions[0].node_ids, groups["big"])
    np.testing.assert_array_equal(result.regions[1].node_ids, groups["small"])
    assert result.small_regions == 1  # the dense pair; the chain and the lonely node have no edge
    assert (
        np.linalg.norm(np.diff(neural_map.nodes[result.kept_edges], axis=1), axis=2) <= 0.1 + 1e-12
    ).all()


def test_min_nodes_and_factor() -> None:
    neural_map, _ = two_clusters_and_sparse_chain()
    with_pair = detect_regions(neural_map, neural_map.nodes, min_nodes=2)
    assert [r.node_ids.size for r in with_pair.regions] == [16, 9, 2]
    assert with_pair.small_regions == 0
    # A factor large enough to keep the chain's edges joins everything but the pair.
    loose = detect_regions(neural_map, neural_map.nodes, factor=10.0, min_nodes=2)
    assert [r.node_ids.size for r in loose.regions] == [29, 2]
    # A factor below the dense spacing leaves nothing.
    tight = detect_regions(neural_map, neural_map.nodes, factor=0.1)
    assert tight.regions == ()
    assert tight.kept_edges.shape == (0, 2)


def test_points_boxes_and_centroids() -> None:
    neural_map, groups = two_clusters_and_sparse_chain()
    rng = np.random.default_rng(3)
    # Four points jittered around every node: each one's winner is that node.
    owner = np.repeat(np.arange(neural_map.size), 4)
    points = neural_map.nodes[owner] + rng.uniform(-0.02, 0.02, size=(owner.size, 3))
    result = detect_regions(neural_map, points)
    big = result.regions[0]
    expected = np.flatnonzero(np.isin(owner, groups["big"]))
    np.testing.assert_array_equal(big.point_ids, expected)
    span = np.concatenate([points[expected], neural_map.nodes[groups["big"]]])
    np.testing.assert_allclose(big.bbox_min, span.min(axis=0))
    np.testing.assert_allclose(big.bbox_max, span.max(axis=0))
    np.testing.assert_allclose(big.centroid, points[expected].mean(axis=0))
    labels = result.point_labels(points.shape[0])
    assert (labels[expected] == 0).all()
    assert (labels[np.isin(owner, groups["chain"])] == -1).all()
    node_labels = result.node_labels(neural_map.size)
    assert (node_labels[groups["small"]] == 1).all()
    assert big.to_dict() == {
        "id": 0,
        "nodes": 16,
        "points": 64,
        "bbox_min": list(big.bbox_min),
        "bbox_max": list(big.bbox_max),
        "centroid": list(big.centroid),
    }
    # Precomputed winners give the same answer.
    again = detect_regions(neural_map, points, winners=owner)
    np.testing.assert_array_equal(again.regions[0].point_ids, big.point_ids)


def test_normalization_reports_in_cloud_units() -> None:
    neural_map, _ = two_clusters_and_sparse_chain()
    rng = np.random.default_rng(4)
    cloud_m = rng.normal(size=(500, 3)) * 0.04 + np.array([0.1, -0.2, 1.2])  # metres
    norm = fit_normalization(cloud_m)
    points_norm = norm.apply(cloud_m)
    in_map = detect_regions(neural_map, points_norm)
    in_m = detect_regions(neural_map, cloud_m, normalization=norm)
    assert len(in_map.regions) == len(in_m.regions) > 0
    for a, b in zip(in_map.regions, in_m.regions, strict=True):
        np.testing.assert_array_equal(a.point_ids, b.point_ids)
        np.testing.assert_allclose(b.bbox_min, norm.invert(a.bbox_min[None])[0])
        np.testing.assert_allclose(b.bbox_max, norm.invert(a.bbox_max[None])[0])
        np.testing.assert_allclose(b.centroid, norm.invert(a.centroid[None])[0])


def test_region_without_points_uses_its_nodes() -> None:
    neural_map, groups = two_clusters_and_sparse_chain()
    points = neural_map.nodes[groups["big"]]  # nothing near the small cluster
    small = detect_regions(neural_map, points).regions[1]
    assert small.point_ids.size == 0
    np.testing.assert_allclose(small.centroid, neural_map.nodes[groups["small"]].mean(axis=0))


def test_map_without_edges_has_no_regions() -> None:
    neural_map = make_map(np.eye(3), np.zeros((0, 2)))
    result = detect_regions(neural_map, np.eye(3))
    assert result.regions == ()
    assert np.isnan(result.mean_edge_length)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"factor": 0.0}, "factor must be positive"),
        ({"factor": float("nan")}, "factor must be positive"),
        ({"min_nodes": 1}, "min_nodes must be an integer >= 2"),
        ({"winners": np.zeros(2, dtype=np.int64)}, r"winners must have shape \(3,\)"),
        ({"winners": np.array([0, 1, 7])}, "node indices"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    neural_map = make_map(np.eye(3), [(0, 1), (1, 2)])
    with pytest.raises(ValueError, match=match):
        detect_regions(neural_map, np.eye(3), **kwargs)


def test_bad_points_shape() -> None:
    neural_map = make_map(np.eye(3), [(0, 1)])
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        detect_regions(neural_map, np.zeros((4, 2)))


def _reference_components(n: int, edges: np.ndarray) -> list[set[int]]:
    """Plain breadth-first search over the kept edges."""
    adjacency: dict[int, set[int]] = {}
    for a, b in edges.tolist():
        adjacency.setdefault(a, set()).add(b)
        adjacency.setdefault(b, set()).add(a)
    seen: set[int] = set()
    out = []
    for start in sorted(adjacency):
        if start in seen:
            continue
        group, frontier = {start}, [start]
        while frontier:
            for nxt in adjacency[frontier.pop()]:
                if nxt not in group:
                    group.add(nxt)
                    frontier.append(nxt)
        seen |= group
        out.append(group)
    return out


@settings(max_examples=60, deadline=None)
@given(
    n_nodes=st.integers(2, 40),
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.02, 0.4),
    factor=st.floats(0.3, 3.0),
    min_nodes=st.integers(2, 5),
)
def test_random_maps_match_the_rule(
    n_nodes: int, seed: int, density: float, factor: float, min_nodes: int
) -> None:
    rng = np.random.default_rng(seed)
    nodes = rng.uniform(-1, 1, size=(n_nodes, 3))
    pairs = np.array([(i, j) for i in range(n_nodes) for j in range(i + 1, n_nodes)])
    edges = pairs[rng.random(len(pairs)) < density]
    neural_map = make_map(nodes, edges)
    points = rng.uniform(-1, 1, size=(60, 3))
    result = detect_regions(neural_map, points, factor=factor, min_nodes=min_nodes)

    lengths = np.linalg.norm(nodes[neural_map.edges[:, 0]] - nodes[neural_map.edges[:, 1]], axis=1)
    if lengths.size == 0:
        assert result.regions == ()
        return
    threshold = factor * lengths.mean()
    kept = neural_map.edges[lengths <= threshold]
    np.testing.assert_array_equal(result.kept_edges, kept)
    expected = [g for g in _reference_components(n_nodes, kept) if len(g) >= min_nodes]
    got = [set(r.node_ids.tolist()) for r in result.regions]
    assert sorted(map(sorted, got)) == sorted(map(sorted, expected))
    sizes = [r.node_ids.size for r in result.regions]
    assert sizes == sorted(sizes, reverse=True)
    assert [r.id for r in result.regions] == list(range(len(result.regions)))
    winners = np.argmin(np.linalg.norm(points[:, None] - nodes[None], axis=2), axis=1)
    for region in result.regions:
        np.testing.assert_array_equal(
            region.point_ids, np.flatnonzero(np.isin(winners, region.node_ids))
        )
        assert (region.bbox_min <= region.centroid + 1e-12).all()
        assert (region.centroid <= region.bbox_max + 1e-12).all()


# --------------------------------------------------------------------------- a planted dense patch

# What holds, measured over seeds 0-19 (planted_patch(2000, 10), GNG lambda=100, a_max=50,
# eps_b=0.2, eps_n=0.006, grown to 800 nodes; the largest region each time):
#   factor 1.0 (the paper): patch points inside 100 % (min 1.000); points outside the patch
#              mean 11.5 %, max 18.6 %;
#   factor 0.9:            inside min 99.7 %; outside mean 6.7 %, max 10.4 %.
# The outside points are background fringes: roughly half the background edges are shorter
# than the mean edge, enough for clusters of the plane to stay attached to the patch (they
# reach 2-7 cm out from a 6 cm patch). With the paper's lambda=3, a_max=20 and one pass the
# rule fails on this cloud: each node sees ~3 signals, so nodes sit where insertion put them
# (driven by squared error, large where the cloud is sparse), not where the data is dense. The
# patch holds 29 % of the points but 5.6 % of the 908 nodes (10 % at lambda=100), its edges
# are barely shorter than the background's (8.4 vs 9.0 mm), and its nodes split over 5 of ~80
# regions; the largest region misses the patch in most seeds.


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("factor", "max_outside"), [(1.0, 0.20), (0.9, 0.12)])
def test_planted_patch_lies_in_the_largest_region(
    seed: int, factor: float, max_outside: float
) -> None:
    from selscan.gng import GNGParams, train_gng
    from selscan.synthetic import planted_patch

    points, in_patch = planted_patch(2000, 10.0, np.random.default_rng(seed))
    norm = fit_normalization(points)
    params = GNGParams(lam=100, a_max=50, eps_b=0.2, eps_n=0.006, max_nodes=800, max_epochs=50)
    neural_map = train_gng(norm.apply(points), params, np.random.default_rng(seed))
    result = detect_regions(neural_map, points, normalization=norm, factor=factor)
    largest = result.regions[0]
    in_largest = np.zeros(points.shape[0], dtype=bool)
    in_largest[largest.point_ids] = True
    assert in_largest[in_patch].mean() >= 0.95
    assert (~in_patch[in_largest]).mean() <= max_outside
    # The box is in metres around the 60 mm patch centred at (50, 30) mm.
    assert largest.bbox_min[0] <= 0.02
    assert largest.bbox_max[0] >= 0.08
    assert largest.centroid[2] == pytest.approx(1.2, abs=1e-3)


# The NG baseline's map, same rule (seeds 0-9, 600 nodes, one pass, factor 1.0): patch points
# inside min 99.6 %; outside the patch mean 10.5 %, max 13.3 %.
@pytest.mark.parametrize("seed", [0, 1])
def test_planted_patch_on_the_neural_gas_map(seed: int) -> None:
    from selscan.neural_gas import NGParams, train_ng
    from selscan.synthetic import planted_patch

    points, in_patch = planted_patch(2000, 10.0, np.random.default_rng(seed))
    norm = fit_normalization(points)
    neural_map = train_ng(norm.apply(points), NGParams(n_nodes=600), np.random.default_rng(seed))
    largest = detect_regions(neural_map, points, normalization=norm).regions[0]
    in_largest = np.zeros(points.shape[0], dtype=bool)
    in_largest[largest.point_ids] = True
    assert in_largest[in_patch].mean() >= 0.95
    assert (~in_patch[in_largest]).mean() <= 0.20
