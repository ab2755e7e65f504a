"""Does the paper's ROI rule find a planted dense patch? Paper settings beside tuned ones.

The cloud is ``planted_patch(2000, 10)`` (a 0.3 m plane with a 60 mm patch ten times denser,
the ROI test of tests/selscan/test_roi.py). For each seed it trains GNG twice, with the paper's
settings (lambda=3, a_max=20, one pass) and with lambda=100, a_max=50 grown to 800 nodes, runs
the ROI rule (factor 1.0) and prints, over the seeds: how much of the patch the largest region
holds, how much of that region lies outside the patch, in how many regions the patch's nodes
fall, the patch's share of the nodes, and the mean edge length inside and outside the patch.

    .venv/bin/python benchmarks/roi_planted_patch.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from selscan.gng import GNGParams, train_gng
from selscan.normalize import fit_normalization
from selscan.quantization import nearest_nodes
from selscan.roi import detect_regions
from selscan.synthetic import planted_patch

SETTINGS = {
    "paper (lambda=3, a_max=20, one pass)": GNGParams(lam=3, a_max=20),
    "lambda=100, a_max=50, 800 nodes": GNGParams(
        lam=100, a_max=50, eps_b=0.2, eps_n=0.006, max_nodes=800, max_epochs=50
    ),
}


def _one(seed: int, params: GNGParams) -> dict[str, float]:
    points, in_patch = planted_patch(2000, 10.0, np.random.default_rng(seed))
    norm = fit_normalization(points)
    normalized = norm.apply(points)
    neural_map = train_gng(normalized, params, np.random.default_rng(seed))
    result = detect_regions(neural_map, points, normalization=norm, factor=1.0)
    winners = nearest_nodes(normalized, neural_map.nodes)
    patch_nodes = np.zeros(neural_map.nodes.shape[0], dtype=bool)
    patch_nodes[np.unique(winners[in_patch])] = True
    in_largest = np.zeros(points.shape[0], dtype=bool)
    if result.regions:
        in_largest[result.regions[0].point_ids] = True
    a, b = neural_map.edges[:, 0], neural_map.edges[:, 1]
    lengths_m = norm.scale_length(np.linalg.norm(neural_map.nodes[a] - neural_map.nodes[b], axis=1))
    inside = patch_nodes[a] & patch_nodes[b]
    regions_with_patch = sum(
        1 for r in result.regions if np.isin(r.node_ids, np.flatnonzero(patch_nodes)).any()
    )
    return {
        "patch in largest %": 100 * in_largest[in_patch].mean(),
        "largest outside patch %": 100 * (~in_patch[in_largest]).mean() if in_largest.any() else 0,
        "found (>= 95 % inside)": float(in_largest[in_patch].mean() >= 0.95),
        "regions": len(result.regions),
        "regions holding patch nodes": regions_with_patch,
        "nodes": neural_map.nodes.shape[0],
        "patch share of points %": 100 * in_patch.mean(),
        "patch share of nodes %": 100 * patch_nodes.mean(),
        "edge mm, patch": 1000 * float(lengths_m[inside].mean()),
        "edge mm, elsewhere": 1000 * float(lengths_m[~inside].mean()),
    }


def main() -> None:
    """Print the figures per setting: mean, min and max over the seeds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    for label, params in SETTINGS.items():
        runs = [_one(seed, params) for seed in range(args.seeds)]
        print(f"{label}, seeds 0-{args.seeds - 1}")
        for key in runs[0]:
            values = [r[key] for r in runs]
            print(
                f"  {key:<28} mean {statistics.mean(values):8.2f}  "
                f"min {min(values):8.2f}  max {max(values):8.2f}"
            )


if __name__ == "__main__":
    main()
