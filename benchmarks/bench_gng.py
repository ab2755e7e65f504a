"""GNG / NG speed: the project's compiled kernels beside plain per-signal numpy references.

Each case runs the project and (where it finishes in reasonable time) the reference on the same
cloud, seed and parameters, in one process, and prints wall time, CPU time of this thread,
signals/s, quantisation error and the ratio. The machine is shared, so the ratio from one run is
the figure to trust; CPU time shows how much of the wall time was lost to other processes.

    .venv/bin/python benchmarks/bench_gng.py            # every case (the references take ~30 s)
    .venv/bin/python benchmarks/bench_gng.py --quick    # skip the slow references

Cases (issue 2, "Speed"):
  mdp6k   6,000-point panel, lambda=100, a_max=50, eps_b=0.2, eps_n=0.006, to 1,400 nodes
          (target: >= 1 M signals/s and >= 60x the reference, identical graphs)
  paper   the paper's lambda=3, a_max=20, one pass over 6,113 points (target < 30 ms)
  1m      1,000,000 points, lambda=3, one pass, about 333,000 nodes (target < 5 s); the
          reference would need hours (its per-signal scan is O(nodes)), so it is not run
  ng      Neural Gas, 1,400 nodes, one pass over 6,000 points (target < 0.3 s)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_gng import reference_train_gng

from selscan.gng import GNGParams, train_gng
from selscan.neural_gas import NGParams, train_ng
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization, fit_normalization
from selscan.quantization import quantization_error
from selscan.synthetic import panel_with_handle


@dataclass
class Run:
    """One timed training run."""

    name: str
    result: NeuralMap
    wall_s: float
    cpu_s: float


def timed(name: str, fn: Callable[[], NeuralMap]) -> Run:
    """Run fn, recording wall time of training (from the map) and this thread's CPU time."""
    cpu0 = time.thread_time()
    result = fn()
    return Run(name, result, result.train_seconds, time.thread_time() - cpu0)


def best_of(repeats: int, name: str, fn: Callable[[], NeuralMap]) -> Run:
    """Fastest of several identical seeded runs (the map is the same each time)."""
    runs = [timed(name, fn) for _ in range(repeats)]
    return min(runs, key=lambda r: r.wall_s)


def cloud(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, Normalization]:
    """The benchmark panel in metres and normalised (isotropic unit variance)."""
    pts = panel_with_handle(n, np.random.default_rng(seed))
    norm = fit_normalization(pts)
    return pts, norm.apply(pts), norm


def row(run: Run, pts_n: np.ndarray, norm: Normalization) -> str:
    """One markdown table row."""
    m = run.result
    qe = quantization_error(pts_n, m.nodes)
    qe_mm = float(norm.scale_length(qe)) * 1000.0
    rate = m.signals / run.wall_s if run.wall_s > 0 else float("inf")
    return (
        f"| {run.name} | {run.wall_s:.4f} | {run.cpu_s:.4f} | {rate / 1e6:.3f} | {m.signals} "
        f"| {m.size} | {m.edges.shape[0]} | {qe:.4f} | {qe_mm:.3f} |"
    )


HEADER = (
    "| run | train wall s | thread CPU s | M signals/s | signals | nodes | edges | QE (norm) "
    "| QE (mm) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def same_graph(a: NeuralMap, b: NeuralMap) -> bool:
    """Identical node positions, edges and edge ages."""
    return (
        a.size == b.size
        and np.array_equal(a.nodes, b.nodes)
        and np.array_equal(a.edges, b.edges)
        and np.array_equal(a.edge_ages, b.edge_ages)
    )


def plain_ng(points: np.ndarray, params: NGParams, rng: np.random.Generator) -> NeuralMap:
    """Textbook NG in numpy (full sort per signal, every node updated), for the NG ratio."""
    t0 = time.perf_counter()
    n = points.shape[0]
    w = points[rng.choice(n, size=params.n_nodes, replace=False)].copy()
    ranks = np.zeros(params.n_nodes)
    t_max = params.max_epochs * n
    for t, idx in enumerate(rng.permutation(n)):
        x = points[idx]
        frac = t / t_max
        eps = params.eps_i * (params.eps_f / params.eps_i) ** frac
        lam = params.lambda_i * (params.lambda_f / params.lambda_i) ** frac
        d = ((w - x) ** 2).sum(axis=1)
        ranks[np.argsort(d)] = np.arange(params.n_nodes)
        w += (eps * np.exp(-ranks / lam))[:, None] * (x - w)
    seconds = time.perf_counter() - t0
    empty = np.zeros((0, 2), np.int64)
    return NeuralMap(w, empty, np.zeros(0, np.int64), np.zeros(len(w)), n, 1.0, seconds, "plain")


def compare_with_reference(
    title: str, points: int, seed: int, params: GNGParams, quick: bool, repeats: int
) -> None:
    """The project's GNG beside the plain reference on one cloud: speed, ratio, graph identity."""
    _, pts_n, norm = cloud(points, seed)
    proj = best_of(repeats, "selscan train_gng", lambda: train_gng(pts_n, params, rng(0)))
    print(f"\n### {title}\n")
    print(HEADER)
    print(row(proj, pts_n, norm))
    if quick:
        return
    ref = timed("plain reference", lambda: reference_train_gng(pts_n, params, rng(0)))
    print(row(ref, pts_n, norm))
    print(
        f"\nratio (reference wall / project wall): {ref.wall_s / proj.wall_s:.0f}x; "
        f"CPU ratio {ref.cpu_s / proj.cpu_s:.0f}x; identical graphs: "
        f"{same_graph(proj.result, ref.result)}"
    )


def case_mdp6k(quick: bool, repeats: int) -> None:
    """Fritzke/MDP settings to 1,400 nodes: speed, ratio and graph identity."""
    params = GNGParams(lam=100, a_max=50, eps_b=0.2, eps_n=0.006, max_nodes=1400)
    title = "6,000 points, lambda=100, a_max=50, eps_b=0.2, eps_n=0.006, to 1,400 nodes"
    compare_with_reference(title, 6000, 1, params, quick, repeats)


def case_paper(quick: bool, repeats: int) -> None:
    """The paper's settings, one pass over 6,113 points."""
    params = GNGParams(lam=3, a_max=20, max_epochs=1)
    title = "Paper settings (lambda=3, a_max=20), one pass over 6,113 points"
    compare_with_reference(title, 6113, 2, params, quick, repeats)


def case_1m(repeats: int) -> None:
    """A million points, paper settings, one pass (the reference is not run)."""
    t0 = time.perf_counter()
    _, pts_n, norm = cloud(1_000_000, 3)
    gen = time.perf_counter() - t0
    params = GNGParams(lam=3, a_max=20, max_epochs=1)
    proj = best_of(repeats, "selscan train_gng", lambda: train_gng(pts_n, params, rng(0)))
    print(f"\n### 1,000,000 points, lambda=3, a_max=20, one pass (cloud made in {gen:.1f} s)\n")
    print(HEADER)
    print(row(proj, pts_n, norm))
    print(
        "\nThe plain reference is not run here: its linear nearest-node scan and E *= d over "
        "every node cost O(nodes) per signal, about 10^11 operations for this run."
    )


def case_ng(quick: bool, repeats: int) -> None:
    """Neural Gas, 1,400 nodes, one pass over 6,000 points."""
    _, pts_n, norm = cloud(6000, 1)
    params = NGParams(n_nodes=1400)
    proj = best_of(repeats, "selscan train_ng", lambda: train_ng(pts_n, params, rng(0)))
    print("\n### Neural Gas, 1,400 nodes, one pass over 6,000 points\n")
    print(HEADER)
    print(row(proj, pts_n, norm))
    if quick:
        return
    ref = timed("plain numpy NG (full sort)", lambda: plain_ng(pts_n, params, rng(0)))
    print(row(ref, pts_n, norm))
    print(f"\nratio: {ref.wall_s / proj.wall_s:.0f}x")


def rng(seed: int) -> np.random.Generator:
    """A fresh seeded generator (every run of a case sees the same randomness)."""
    return np.random.default_rng(seed)


def main() -> None:
    """Run the chosen cases and print markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the slow reference runs")
    parser.add_argument("--repeats", type=int, default=3, help="project runs per case (best)")
    parser.add_argument(
        "--cases", default="mdp6k,paper,1m,ng", help="comma-separated: mdp6k,paper,1m,ng"
    )
    args = parser.parse_args()
    cases = set(args.cases.split(","))
    train_gng(np.random.default_rng(0).normal(size=(50, 3)), GNGParams(), rng(0))  # compile
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"# bench_gng ({time.strftime('%Y-%m-%d %H:%M')}, load average {load}; {sys.argv[1:]})")
    if "mdp6k" in cases:
        case_mdp6k(args.quick, args.repeats)
    if "paper" in cases:
        case_paper(args.quick, args.repeats)
    if "1m" in cases:
        case_1m(max(1, min(args.repeats, 2)))
    if "ng" in cases:
        case_ng(args.quick, args.repeats)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"\n(load average at the end: {load})")


if __name__ == "__main__":
    main()
