"""The paper's Table 1 on generated scenes: GNG map size vs the NG map size for a similar error.

For clouds of 2,445, 3,065, 4,075, 6,113 and 16,384 points of each generated scene (figurine,
cushion, panel with handle; stand-ins for the paper's triceratops, foam chair and car door),
normalised to unit variance:
  - GNG with the paper's lambda=3, a_max=20 and the default stopping rule (one pass over the
    data): its map size as a percentage of N, its mean quantisation error and training time;
  - NG trained on the same number of signals (one pass): the smallest map size whose error is at
    most the GNG's (bisection on the size), its error and training time.

    .venv/bin/python benchmarks/paper_table1.py              # prints the table
    .venv/bin/python benchmarks/paper_table1.py --write      # also updates docs/results.md

The paper (Table 1) reports GNG maps of 16-49 % of N and NG maps of 10-100 % of N, with a lower
error and a shorter training for GNG.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _results_doc import replace_section

from selscan.gng import GNGParams, train_gng
from selscan.neural_gas import NGParams, train_ng
from selscan.neural_map import NeuralMap
from selscan.normalize import fit_normalization
from selscan.quantization import quantization_error
from selscan.synthetic import SCENES

REPEATS = 3
SIZES = (2445, 3065, 4075, 6113, 16384)
HEADING = "## Table 1: GNG vs NG map size"
TUNED = GNGParams(lam=10, a_max=50)
"""More signals per inserted node: the GNG that wins at equal map size (see the docs)."""
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results.md"


@dataclass
class Row:
    """One scene at one cloud size."""

    scene: str
    n: int
    gng_nodes: int
    gng_qe_mm: float
    gng_ms: float
    ng_nodes: int
    ng_qe_mm: float
    ng_ms: float
    ng_reached: bool
    tuned_qe_mm: float
    tuned_ms: float


def smallest_ng(pts_n: np.ndarray, target: float, seed: int) -> tuple[int, float, float, bool]:
    """Smallest NG size (bisection) whose QE is at most target: (size, qe, seconds, reached)."""
    n = pts_n.shape[0]
    cache: dict[int, tuple[float, float]] = {}

    def qe_of(size: int) -> tuple[float, float]:
        if size not in cache:
            m = train_ng(pts_n, NGParams(n_nodes=size), np.random.default_rng(seed))
            cache[size] = (quantization_error(pts_n, m.nodes), m.train_seconds)
        return cache[size]

    lo, hi = 2, n
    if qe_of(hi)[0] > target:
        return hi, *qe_of(hi), False
    while hi - lo > max(1, n // 200):  # 0.5 % of N resolution
        mid = (lo + hi) // 2
        if qe_of(mid)[0] <= target:
            hi = mid
        else:
            lo = mid
    return hi, *qe_of(hi), True


def fastest(train: Callable[[], NeuralMap], repeats: int = REPEATS) -> NeuralMap:
    """The run with the shortest training time of identical seeded runs (the map is the same)."""
    return min((train() for _ in range(repeats)), key=lambda m: m.train_seconds)


def measure(scene: str, n: int, seed: int) -> Row:
    """GNG and the matching NG for one scene and size (times: best of REPEATS runs)."""
    pts = SCENES[scene](n, np.random.default_rng(seed))
    norm = fit_normalization(pts)
    pts_n = norm.apply(pts)
    gng = fastest(lambda: train_gng(pts_n, GNGParams(lam=3, a_max=20), np.random.default_rng(seed)))
    qe = quantization_error(pts_n, gng.nodes)
    size, ng_qe, _, reached = smallest_ng(pts_n, qe, seed)
    ng = fastest(lambda: train_ng(pts_n, NGParams(n_nodes=size), np.random.default_rng(seed)))
    tuned_params = dataclasses.replace(TUNED, max_nodes=size)
    tuned = fastest(lambda: train_gng(pts_n, tuned_params, np.random.default_rng(seed)))
    tuned_qe = quantization_error(pts_n, tuned.nodes)
    mm = float(norm.scale_length(1.0)) * 1000.0
    return Row(
        scene, n, gng.size, qe * mm, gng.train_seconds * 1e3, size, ng_qe * mm,
        ng.train_seconds * 1e3, reached, tuned_qe * mm, tuned.train_seconds * 1e3,
    )  # fmt: skip


def table(rows: list[Row]) -> str:
    """Markdown table, one row per scene and size, then a per-size summary."""
    out = [
        "| N | scene | GNG nodes | GNG % of N | GNG QE (mm) | GNG train (ms) "
        "| NG nodes for QE <= GNG's | NG % of N | NG QE (mm) | NG train (ms) "
        "| GNG lambda=10 at the NG's size: QE (mm) | its train (ms) |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        flag = "" if r.ng_reached else " (not reached at N)"
        out.append(
            f"| {r.n} | {r.scene} | {r.gng_nodes} | {100 * r.gng_nodes / r.n:.1f} "
            f"| {r.gng_qe_mm:.3f} | {r.gng_ms:.1f} | {r.ng_nodes}{flag} "
            f"| {100 * r.ng_nodes / r.n:.1f} | {r.ng_qe_mm:.3f} | {r.ng_ms:.1f} "
            f"| {r.tuned_qe_mm:.3f} | {r.tuned_ms:.1f} |"
        )
    out.append("")
    out.append("| N | GNG % of N (range over scenes) | NG % of N for the same error (range) |")
    out.append("|---:|---|---|")
    for n in sorted({r.n for r in rows}):
        g = [100 * r.gng_nodes / r.n for r in rows if r.n == n]
        s = [100 * r.ng_nodes / r.n for r in rows if r.n == n]
        out.append(f"| {n} | {min(g):.0f}-{max(g):.0f} % | {min(s):.0f}-{max(s):.0f} % |")
    return "\n".join(out)


def verdict(rows: list[Row]) -> str:
    """What the numbers say, computed from them (so a rerun keeps the text true)."""
    gng = np.mean([r.gng_nodes / r.n for r in rows]) * 100
    ng = np.mean([r.ng_nodes / r.n for r in rows]) * 100
    faster = sum(r.gng_ms < r.ng_ms for r in rows)
    tuned_wins = sum(r.tuned_qe_mm < r.ng_qe_mm for r in rows)
    tuned_faster = sum(r.tuned_ms < r.ng_ms for r in rows)
    smaller = "smaller" if gng < ng else "larger"
    return (
        f"What the numbers say: with the paper's settings (lambda=3, one pass) the GNG map is "
        f"{gng:.0f} % of N on average, inside the paper's 16-49 %, but NG reaches the same error "
        f"with {ng:.0f} % of N, so here the GNG map is the {smaller} one, against the paper's "
        f"claim. GNG trains faster in {faster} of {len(rows)} cases. The reason is lambda=3: a "
        "node is inserted every third signal, so nodes never settle (the notes measured the "
        "same). Giving GNG more signals per node fixes it: GNG with lambda=10, a_max=50, "
        f"stopped at the NG's map size, has a lower error than that NG in {tuned_wins} of "
        f"{len(rows)} cases and trains faster in {tuned_faster} of {len(rows)}."
    )


def main() -> None:
    """Measure every scene and size, print the table, optionally write it to the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="update docs/results.md")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    args = parser.parse_args()
    t0 = time.perf_counter()
    rows = [
        measure(scene, n, args.seed + i)
        for n in SIZES
        for i, scene in enumerate(args.scenes.split(","))
    ]
    body = table(rows)
    elapsed = time.perf_counter() - t0
    print(body)
    print("\n" + verdict(rows))
    print(f"\n({elapsed:.0f} s)", file=sys.stderr)
    if args.write:
        command = "`.venv/bin/python benchmarks/paper_table1.py --write`"
        replace_section(
            RESULTS,
            HEADING,
            f"Made by {command} on {time.strftime('%Y-%m-%d')} ({elapsed:.0f} s on the shared "
            "2-core machine; times are the best of 3 runs). GNG: lambda=3, a_max=20, "
            "eps_b=0.2, eps_n=0.006, alpha=0.5, "
            "d=0.995, default stopping rule (one pass). NG: eps 0.5->0.005, lambda 10->0.01, "
            "T 20->200, one pass (the same number of signals); its size is the smallest (to "
            "0.5 % of N, by bisection) whose mean quantisation error is at most the GNG's. "
            "Errors are the mean distance from each point to its nearest node, in mm; clouds are "
            "normalised to unit variance (isotropic) before training.\n\n"
            + body
            + "\n\n"
            + verdict(rows)
            + "\n",
        )


if __name__ == "__main__":
    main()
