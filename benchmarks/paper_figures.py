"""The paper's Figs. 6-8 on generated scenes: GNG vs NG map size, mean error and training time.

For initial scans of 2,445, 3,065, 4,075 and 6,113 points, the clouds and rules of
``paper_table1.py`` (its scenes, normalisation and NG size matching, imported from it):
  - GNG with the paper's lambda=3, a_max=20 and the default stopping rule (one pass);
  - NG trained on as many signals (one pass), at the smallest map size whose mean quantisation
    error is at most the GNG's (bisection to 0.5 % of N).
As in the paper, each figure averages over the objects (the three scenes); here that average is
taken for several seeds (fresh clouds and training streams) and shown as mean +- sd over seeds.
Training time is the final training alone; NG also needed a search for its size, whose total
time is reported beside it (GNG needs none).

    .venv/bin/python benchmarks/paper_figures.py --seeds 5 --write   # PNGs + docs/results.md
    .venv/bin/python benchmarks/paper_figures.py --seeds 2           # quick look, prints only

The paper (Figs. 6-8) reports GNG maps smaller than NG's, with a lower error and a shorter
training, at every size.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results_doc import replace_section
from paper_table1 import SCENES, smallest_ng

from selscan.gng import GNGParams, train_gng
from selscan.neural_gas import NGParams, train_ng
from selscan.normalize import fit_normalization
from selscan.quantization import quantization_error

SIZES = (2445, 3065, 4075, 6113)
HEADING = "## Figures 6-8: GNG vs NG"
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results.md"
FIGURES = ROOT / "docs" / "figures"
METRICS = {
    "nodes": ("Average map size (nodes)", "fig6_map_size.png", "Fig. 6: map size"),
    "qe_mm": ("Average error (mm)", "fig7_error.png", "Fig. 7: mean error"),
    "train_ms": ("Training time (ms)", "fig8_training_time.png", "Fig. 8: training time"),
}


@dataclass(frozen=True)
class Trial:
    """GNG and its matching NG on one scene, size and seed."""

    scene: str
    n: int
    rep: int
    gng: dict[str, float]
    ng: dict[str, float]
    ng_search_ms: float
    ng_reached: bool
    ng_same: dict[str, float]


def trial(scene: str, n: int, rep: int, seed: int) -> Trial:
    """Measure one scene at one size, repetition ``rep`` (the rules of paper_table1.measure)."""
    pts = SCENES[scene](n, np.random.default_rng(seed))
    norm = fit_normalization(pts)
    pts_n = norm.apply(pts)
    mm = float(norm.scale_length(1.0)) * 1000.0
    gng = train_gng(pts_n, GNGParams(lam=3, a_max=20), np.random.default_rng(seed))
    qe = quantization_error(pts_n, gng.nodes)
    t0 = time.perf_counter()
    size, ng_qe, ng_s, reached = smallest_ng(pts_n, qe, seed)
    search_ms = (time.perf_counter() - t0) * 1e3
    same = train_ng(pts_n, NGParams(n_nodes=gng.size), np.random.default_rng(seed))
    return Trial(
        scene,
        n,
        rep,
        {"nodes": gng.size, "qe_mm": qe * mm, "train_ms": gng.train_seconds * 1e3},
        {"nodes": size, "qe_mm": ng_qe * mm, "train_ms": ng_s * 1e3},
        search_ms,
        reached,
        {
            "nodes": same.size,
            "qe_mm": quantization_error(pts_n, same.nodes) * mm,
            "train_ms": same.train_seconds * 1e3,
        },
    )


def warm_up() -> None:
    """Compile the Numba kernels first, so that no trial's time includes compilation."""
    pts = SCENES[next(iter(SCENES))](500, np.random.default_rng(0))
    pts_n = fit_normalization(pts).apply(pts)
    qe = quantization_error(
        pts_n, train_gng(pts_n, GNGParams(lam=3, a_max=20), np.random.default_rng(0)).nodes
    )
    smallest_ng(pts_n, qe, 0)


def per_seed_means(trials: list[Trial], n: int, algo: str, metric: str) -> np.ndarray:
    """For size ``n``: one value per seed, the average over the scenes (the paper's average)."""
    reps = sorted({t.rep for t in trials})
    return np.array(
        [
            np.mean([getattr(t, algo)[metric] for t in trials if t.n == n and t.rep == r])
            for r in reps
        ]
    )


def summary(trials: list[Trial], n: int, algo: str, metric: str) -> tuple[float, float]:
    """Mean and sd over seeds of the scene-averaged value."""
    v = per_seed_means(trials, n, algo, metric)
    return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else 0.0)


def search_summary(trials: list[Trial], n: int) -> tuple[float, float]:
    """Mean and sd over seeds of the scene-averaged NG size search time (ms)."""
    reps = sorted({t.rep for t in trials})
    v = np.array(
        [np.mean([t.ng_search_ms for t in trials if t.n == n and t.rep == r]) for r in reps]
    )
    return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else 0.0)


def plot(trials: list[Trial], metric: str, path: Path) -> None:
    """One grouped bar chart like the paper's, GNG beside NG at each size, sd as error bars."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ylabel, _, title = METRICS[metric]
    fig = Figure(figsize=(6.0, 3.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = np.arange(len(SIZES))
    series = [
        (-0.2, "gng", "growing neural gas", "#1f77b4"),
        (0.2, "ng", "neural gas (smallest size with error <= GNG's)", "#d62728"),
    ]
    width = 0.38
    if metric == "qe_mm":
        series = [
            (-0.27, "gng", "growing neural gas", "#1f77b4"),
            (0.0, "ng", "neural gas (smallest size with error <= GNG's)", "#d62728"),
            (0.27, "ng_same", "neural gas at the GNG's size", "#ff9896"),
        ]
        width = 0.26
    for offset, algo, label, colour in series:
        stats = [summary(trials, n, algo, metric) for n in SIZES]
        ax.bar(
            x + offset,
            [s[0] for s in stats],
            width,
            yerr=[s[1] for s in stats],
            capsize=3,
            label=label,
            color=colour,
        )
    if metric == "train_ms":
        search = [search_summary(trials, n) for n in SIZES]
        ax.errorbar(
            x + 0.2,
            [s[0] for s in search],
            yerr=[s[1] for s in search],
            fmt="k_",
            markersize=14,
            capsize=3,
            label="neural gas incl. its size search",
        )
        ax.set_yscale("log")
    ax.set_xticks(x, [f"{n:,}" for n in SIZES])
    ax.set_xlabel("Number of points in the initial scan")
    ax.set_ylabel(ylabel)
    seeds = len({t.rep for t in trials})
    ax.set_title(f"{title} (mean over scenes; +- sd over {seeds} seeds)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", linewidth=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def table(trials: list[Trial]) -> str:
    """Markdown: one row per size, mean +- sd over seeds of the scene averages."""

    def cell(n: int, algo: str, metric: str, fmt: str) -> str:
        m, s = summary(trials, n, algo, metric)
        return f"{m:{fmt}} +- {s:{fmt}}"

    out = [
        "| N | GNG nodes | NG nodes (QE <= GNG's) | GNG QE (mm) | NG QE (mm) "
        "| GNG train (ms) | NG train (ms) | NG size search (ms) "
        "| NG at the GNG's size: QE (mm) | its train (ms) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in SIZES:
        m, s = search_summary(trials, n)
        out.append(
            f"| {n} | {cell(n, 'gng', 'nodes', '.0f')} | {cell(n, 'ng', 'nodes', '.0f')} "
            f"| {cell(n, 'gng', 'qe_mm', '.3f')} | {cell(n, 'ng', 'qe_mm', '.3f')} "
            f"| {cell(n, 'gng', 'train_ms', '.1f')} | {cell(n, 'ng', 'train_ms', '.1f')} "
            f"| {m:.0f} +- {s:.0f} | {cell(n, 'ng_same', 'qe_mm', '.3f')} "
            f"| {cell(n, 'ng_same', 'train_ms', '.1f')} |"
        )
    unreached = sum(not t.ng_reached for t in trials)
    if unreached:
        out.append("")
        out.append(f"NG did not reach the GNG's error even at N nodes in {unreached} trials.")
    return "\n".join(out)


def verdict(trials: list[Trial]) -> str:
    """What the numbers say, computed from them so a rerun keeps the text true."""

    def wins(metric: str) -> int:
        return sum(summary(trials, n, "gng", metric)[0] < summary(trials, n, "ng", metric)[0]
                   for n in SIZES)  # fmt: skip

    k = len(SIZES)
    ratio = np.mean(
        [summary(trials, n, "gng", "nodes")[0] / summary(trials, n, "ng", "nodes")[0]
         for n in SIZES]
    )  # fmt: skip
    same_wins = sum(
        summary(trials, n, "gng", "qe_mm")[0] < summary(trials, n, "ng_same", "qe_mm")[0]
        for n in SIZES
    )
    faster_all = sum(
        summary(trials, n, "gng", "train_ms")[0] < search_summary(trials, n)[0] for n in SIZES
    )
    return (
        f"What the numbers say: the GNG map is smaller than NG's at {wins('nodes')} of {k} "
        f"sizes (GNG/NG size ratio {ratio:.2f} on average; the paper: smaller at every size). "
        "By construction NG's error is at most the GNG's (its size is the smallest that "
        f"reaches it), so GNG has the lower error at {wins('qe_mm')} of {k} sizes; against an "
        f"NG of the GNG's own size GNG has the lower error at {same_wins} of {k}. GNG's "
        f"training is shorter than NG's final training at {wins('train_ms')} of {k} sizes, "
        f"and shorter than the whole NG size search (every NG trained to find the size) at "
        f"{faster_all} of {k}."
    )


def main() -> None:
    """Measure every scene, size and seed; print the table; optionally write PNGs and docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="repetitions per scene and size")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--write", action="store_true", help="write docs/figures and results.md")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    warm_up()
    t0 = time.perf_counter()
    trials = [
        trial(scene, n, rep, args.seed + 1000 * rep + i)
        for rep in range(args.seeds)
        for n in SIZES
        for i, scene in enumerate(SCENES)
    ]
    elapsed = time.perf_counter() - t0
    body = table(trials)
    print(body)
    print("\n" + verdict(trials))
    print(f"\n({elapsed:.0f} s)", file=sys.stderr)
    if not args.write:
        return
    FIGURES.mkdir(parents=True, exist_ok=True)
    images = []
    for metric, (_, name, title) in METRICS.items():
        plot(trials, metric, FIGURES / name)
        images.append(f"![{title}](figures/{name})")
    command = f"`.venv/bin/python benchmarks/paper_figures.py --seeds {args.seeds} --write`"
    replace_section(
        RESULTS,
        HEADING,
        f"Made by {command} on {time.strftime('%Y-%m-%d')} ({elapsed:.0f} s on the shared "
        f"2-core machine). Scenes: {', '.join(SCENES)} (generated, as in Table 1); for each "
        f"size and seed the three scenes are averaged (the paper's average over objects), then "
        f"mean +- sd over {args.seeds} seeds. GNG: lambda=3, a_max=20, default stopping rule "
        "(one pass). NG: the smallest size (bisection, 0.5 % of N) whose error is at most the "
        "GNG's, one pass. Errors: mean distance from each point to its nearest node, in mm. "
        "Training times: the final training only, on this shared machine (Numba kernels, so "
        "milliseconds where the paper's took seconds to minutes); the NG size search is the "
        "total time of every NG trained while searching.\n\n"
        + body
        + "\n\n"
        + verdict(trials)
        + "\n\n"
        + "\n".join(images)
        + "\n",
    )


if __name__ == "__main__":
    main()
