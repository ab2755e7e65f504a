"""How far the session's GNG map converges, and what convergence costs.

For the built-in scenes (door, chair, figurine) and one of each generated kind (``keys:0``,
``relief:0``, ``wire:0``, ``dome:0``) it takes the coarse scan of ``selective_vs_uniform``
(0.5143 deg, its window, noise and seed, through the serial driver on the in-process emulator)
and trains the session's map on it with the session's own function
(:func:`controller.modelling.train_scan_map`, ``[gng]`` defaults): grown to 25 % of the points,
then adapted without insertion until the quantisation error (QE) plateaus or ``adapt_epochs``.
It prints the node count, the QE in millimetres when growth stopped and after the adaptation,
the epochs run and the wall time of growth and of adaptation (QE checks included), beside
the QE after ``--reference-epochs`` epochs with no plateau (how far the default stops from
full convergence). With ``--write`` the table becomes ``## GNG map convergence (session map)``
in ``docs/results.md``.

Run ``python benchmarks/gng_convergence.py --write`` (about a minute).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from dataclasses import dataclass

import numpy as np
import selective_vs_uniform as svu
from _results_doc import replace_section

from controller.config import GNGConfig
from controller.modelling import train_scan_map
from selscan.scan_cloud import ScanCloud
from sim_device.scenes import SCENES, build_scene
from sim_device.urlhandler import register_url_handler

SECTION = "## GNG map convergence (session map)"
OBJECTS = (*SCENES, "keys:0", "relief:0", "wire:0", "dome:0")


@dataclass(frozen=True)
class Row:
    """One object's session map."""

    name: str
    points: int
    nodes: int
    qe_grown_mm: float
    qe_converged_mm: float
    epochs: int
    grow_s: float
    adapt_s: float
    qe_reference_mm: float


def coarse_scan(name: str, setup: svu.Setup) -> ScanCloud:
    """The benchmark's coarse scan of one object (its window, noise and seed)."""
    mesh = build_scene(name)
    window = svu.coarse_window(mesh, setup.coarse_step)
    noise = svu.NOISE_LEVELS["default"]
    scanner = svu.Scanner(f"scansim://?scene={name}&seed={setup.seed}&noise={noise}")
    try:
        return scanner.raster(window)[0]
    finally:
        scanner.close()


def measure(name: str, scan: ScanCloud, gng: GNGConfig, seed: int, reference: int) -> Row:
    """Train the session's map (and a long-run reference) on one coarse scan."""
    rows = []
    for config in (gng, replace_gng(gng, reference)):
        trained = train_scan_map(config, scan, np.random.default_rng([seed, 1]))
        if trained is None:
            raise SystemExit(f"{name}: the coarse scan has too few returns for a map")
        rows.append(trained.model)
    model, long_run = rows
    record, ref = model.neural_map.convergence, long_run.neural_map.convergence
    if record is None or ref is None:  # pragma: no cover - train_scan_map always records it
        raise RuntimeError("the session's map has no convergence record")
    mm = model.normalization.scale_length
    return Row(
        name,
        int(model.trained_on.size),
        model.neural_map.size,
        float(mm(record.error_grown)) * 1e3,
        float(mm(record.error_converged)) * 1e3,
        record.epochs,
        model.neural_map.train_seconds - record.seconds,
        record.seconds,
        float(mm(ref.error_converged)) * 1e3,
    )


def replace_gng(gng: GNGConfig, epochs: int) -> GNGConfig:
    """``gng`` adapting for exactly ``epochs`` epochs (no plateau)."""
    return gng.model_copy(update={"adapt_epochs": epochs, "adapt_plateau": 0.0})


def table(rows: list[Row], reference: int) -> list[str]:
    """The markdown table of every object, and a total line."""
    out = [
        f"| object | points | nodes | QE grown (mm) | QE converged (mm) | epochs | "
        f"QE at {reference} epochs (mm) | grow (ms) | adapt (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        out.append(
            f"| {r.name} | {r.points} | {r.nodes} | {r.qe_grown_mm:.2f} | "
            f"{r.qe_converged_mm:.2f} | {r.epochs} | {r.qe_reference_mm:.2f} | "
            f"{r.grow_s * 1e3:.1f} | {r.adapt_s * 1e3:.1f} |"
        )
    return out


def section_body(rows: list[Row], args: argparse.Namespace, setup: svu.Setup) -> str:
    """The docs/results.md section: how it was made, what it shows, the table."""
    command = "python benchmarks/gng_convergence.py --write"
    if (args.adapt_epochs, args.adapt_plateau) != (10, 0.01):
        command += f" --adapt-epochs {args.adapt_epochs} --adapt-plateau {args.adapt_plateau}"
    adapt_ms = [r.adapt_s * 1e3 for r in rows]
    epochs = [r.epochs for r in rows]
    short = [100 * (r.qe_converged_mm / r.qe_reference_mm - 1) for r in rows]
    gain = [100 * (1 - r.qe_converged_mm / r.qe_grown_mm) for r in rows]
    intro = (
        f"`.venv/bin/{command}` on {time.strftime('%Y-%m-%d')}: the coarse scan of "
        f"`selective_vs_uniform` ({setup.coarse_step:.4f} deg, its window, default noise, seed "
        f"{setup.seed}) of each object, and the session's map trained on it with the session's "
        "own function and `[gng]` defaults (grown to 25 % of the points, then at most "
        f"{args.adapt_epochs} epochs of adaptation without insertion, ending once an epoch "
        f"lowers the QE by less than {args.adapt_plateau:g}). QE is the mean distance of the "
        "points to their nearest node (nodes: after convergence); the QE at "
        f"{args.reference_epochs} epochs (no plateau) shows how far the default stops from full "
        f"convergence. Convergence lowers the QE by {min(gain):.0f}-{max(gain):.0f} %; the "
        f"plateau ends it after {min(epochs)}-{max(epochs)} epochs, {min(short):.0f}-"
        f"{max(short):.0f} % above the QE at {args.reference_epochs} epochs, so the bound of "
        f"{args.adapt_epochs} is not what stops it. Wall times on the shared 2-core machine; "
        f"adapt includes the QE checks. Convergence costs {min(adapt_ms):.0f}-"
        f"{max(adapt_ms):.0f} ms per session map here: a one-level session trains one (the "
        "coarse scan's), a two-level session one more per first-level ROI, each in proportion "
        "to its points; against the minutes of head time a session scans, nothing."
    )
    return "\n".join([textwrap.fill(intro, 100), "", *table(rows, args.reference_epochs)])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=",".join(OBJECTS), help="comma-separated names")
    parser.add_argument("--adapt-epochs", type=int, default=GNGConfig().adapt_epochs)
    parser.add_argument("--adapt-plateau", type=float, default=GNGConfig().adapt_plateau)
    parser.add_argument("--reference-epochs", type=int, default=40)
    parser.add_argument("--write", action="store_true", help="write the docs/results.md section")
    args = parser.parse_args(argv)
    register_url_handler()
    setup = svu.Setup()
    gng = GNGConfig(adapt_epochs=args.adapt_epochs, adapt_plateau=args.adapt_plateau)
    names = [n for n in args.objects.split(",") if n]
    scans = {name: coarse_scan(name, setup) for name in names}
    train_scan_map(gng, scans[names[0]], np.random.default_rng(0))  # compile the kernels first
    rows = []
    for name in names:
        rows.append(measure(name, scans[name], gng, setup.seed, args.reference_epochs))
        print("\n".join(table(rows[-1:], args.reference_epochs)[2:]), file=sys.stderr, flush=True)
    lines = table(rows, args.reference_epochs)
    print("\n".join(lines))
    if args.write:
        replace_section(svu.RESULTS, SECTION, section_body(rows, args, setup))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
