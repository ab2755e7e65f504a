"""Selection rules on the generated scenes (keys, relief, wire, dome), several seeds each.

Runs ``selective_vs_uniform``'s sessions (same head, steps, margin, maps, ground truth and
scoring) on ``FAMILY:SEED`` scenes and prints, per object and rule, the feature completeness at
tau = 0.25 % D next to the dense raster's, the share of the dense raster's points and of its
device seconds. On a relief it adds the bumps' completeness (the ground-truth samples within
one sigma of each crown that have a cloud point within tau): the worst bump, and the mean. The
dome is the featureless control: read its point share only.

    nice python benchmarks/generated_scenes.py --seeds 0,1,2 --rules "refine_edges;refine_curvature"
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree
from selective_vs_uniform import (
    TAU,
    Acquired,
    CoarseScan,
    Row,
    Scanner,
    Setup,
    coarse_scan,
    coarse_window,
    fill_cues_of,
    first_step,
    score,
    selective,
    train_maps,
    uniform,
)

from selscan.evaluation import GroundTruth
from selscan.fill_cues import FillCues
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel
from selscan.windows import ScanWindow
from sim_device.generated_scenes import GENERATED, relief_bumps
from sim_device.scenes import build_scene
from sim_device.urlhandler import register_url_handler

NOISE = "0.2,0"


def bump_completeness(name: str, truth: GroundTruth, points: np.ndarray) -> str:
    """``worst / mean`` bump completeness (%) of a relief's cloud; empty for other kinds."""
    family, _, seed = name.partition(":")
    if family != "relief":
        return ""
    samples = truth.samples[truth.visible]
    near = cKDTree(points).query(samples, distance_upper_bound=TAU * truth.diagonal)[0]
    covered = np.isfinite(near)
    shares = []
    for bump in relief_bumps(int(seed)):
        on = np.linalg.norm(samples - bump.crown, axis=1) < bump.sigma_m
        shares.append(100 * covered[on].mean() if on.any() else float("nan"))
    return f"{min(shares):.0f} / {np.mean(shares):.0f}"


def row_text(name: str, label: str, row: Row, dense: Row, bumps: str) -> str:
    return (
        f"| {name} | {label} | {row.feature_completeness:.1f} | {dense.feature_completeness:.1f} "
        f"| {100 * row.points / dense.points:.0f} % | {100 * row.seconds / dense.seconds:.0f} % "
        f"| {bumps} |"
    )


#: Raster modes of the emulated head (``$RS``): the driver option ``mode``.
MODES = {"stop-and-shoot": 0, "continuous": 3}


def run(name: str, rules: Sequence[str], noise: str, setup: Setup, mode: int = 0) -> list[str]:
    """The table rows of one generated object: dense, then every rule."""
    mesh = build_scene(name)
    truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=setup.max_samples)
    window = coarse_window(mesh, setup.coarse_step)
    scanner = Scanner(f"scansim://?scene={name}&seed={setup.seed}&noise={noise}", mode)
    try:
        shots: dict[tuple[float, FillCues | None], CoarseScan] = {}
        models: dict[tuple[float, FillCues | None], MapModel] = {}
        dense = uniform(scanner, window, setup.fine_pos, setup.fine_pos)
        dense_row = score("dense", dense, truth)
        lines = [
            row_text(
                name, "dense", dense_row, dense_row, bump_completeness(name, truth, dense.points)
            )
        ]
        cache: dict[tuple[ScanWindow, ...], list[tuple[ScanCloud, float]]] = {}
        for rule in rules:
            key = (first_step(rule, setup), fill_cues_of(rule, setup))  # as a session shoots
            if key not in shots:
                shots[key] = coarse_scan(scanner, window, setup, *key)
                models[key] = train_maps(shots[key].cloud, setup.seed)["GNG"]
            sel: Acquired = selective(scanner, shots[key], models[key], rule, setup, cache)
            bumps = bump_completeness(name, truth, sel.points)
            lines.append(row_text(name, rule, score(rule, sel, truth), dense_row, bumps))
    finally:
        scanner.close()
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", default=",".join(GENERATED), help="comma-separated")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated scene seeds")
    parser.add_argument(
        "--rules", default="refine_edges;refine_curvature", help="rule specs, ;-separated"
    )
    parser.add_argument("--noise", default=NOISE, help=f"range noise MM,PPM (default {NOISE})")
    parser.add_argument(
        "--mode", choices=sorted(MODES), default="stop-and-shoot", help="the head's raster mode"
    )
    parser.add_argument(
        "--objects", default="", help="comma-separated scene names, instead of FAMILY:SEED"
    )
    args = parser.parse_args(argv)
    families = [f for f in args.families.split(",") if f]
    unknown = sorted(set(families) - set(GENERATED))
    if unknown:
        parser.error(f"unknown families {unknown}; choose from {', '.join(GENERATED)}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        parser.error(f"--seeds takes whole numbers, got {args.seeds!r}")
    rules = [r for r in args.rules.split(";") if r]
    register_url_handler()
    names = [o for o in args.objects.split(",") if o] or [
        f"{family}:{seed}" for family in families for seed in seeds
    ]
    print(
        f"Range noise {args.noise} (mm, ppm); coarse 0.514 deg, fine 0.103 deg, tau 0.25 % D; "
        f"{args.mode}"
    )
    print("| object | rule | feature compl. | dense | points / dense | seconds / dense | bumps |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        t0 = time.perf_counter()
        print("\n".join(run(name, rules, args.noise, Setup(), MODES[args.mode])), flush=True)
        print(f"# {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
